"""Typed configuration of the capture, with documented defaults. The CLI only parses into these.

Owns the defaults and the checks that reject an impossible request before anything is written
(:meth:`CaptureConfig.validate` raises :class:`MonitorgenError` with one line). Must not render or sample.
Angles are in degrees here (people type degrees), metres for lengths.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .depth_sensor import DepthSensorConfig
from .errors import MonitorgenError
from .realism import RealismConfig

MIN_SIZE, MAX_SIZE = 32, 2048
MAX_POSES, MAX_TEXTURES = 1_000_000, 1000


@dataclass(frozen=True)
class ViewpointConfig:
    """Where the flange camera may look from: a spherical cap above the screen centre.

    A camera position is ``centre + distance * (cos(el) cos(az), cos(el) sin(az), sin(el))`` in a frame whose
    azimuth 0 points from the screen centre towards the robot base (-y); elevation 90 is straight above.
    The camera looks at the screen centre; its image x axis follows the screen's long side, turned by a
    random roll within +-``roll_jitter`` and, with probability 1/2, by a half turn.
    """

    distance: tuple[float, float] = (0.30, 0.42)
    """Camera-to-screen-centre distance range, metres. 0.42 m sees a 0.32 m wide patch (fovy 42 deg)."""
    elevation: tuple[float, float] = (65.0, 90.0)
    """Elevation range above the screen plane, degrees (90 = looking straight down)."""
    azimuth: tuple[float, float] = (-180.0, 180.0)
    """Azimuth range around the screen centre, degrees (0 = from the robot's side)."""
    roll_jitter: float = 12.0
    """Largest roll of the image about the optical axis away from the screen's long side, degrees."""
    require_full_screen: bool = True
    """Reject views whose frame is not entirely on the emitting screen (so every pixel has a blue/black
    background; the bezel and the table stay out of the picture)."""
    screen_margin: float = 0.004
    """How far inside the screen edge the frame corners must stay, metres."""
    max_attempts: int = 300
    """Candidate views per pose before giving up (unreachable, arm in view, off the screen)."""
    ik_iterations: int = 120
    """Differential-IK steps (mink + daqp) per candidate."""
    ik_position_tolerance: float = 5e-4
    """Camera position error accepted, metres."""
    ik_orientation_tolerance: float = 2e-3
    """Camera orientation error accepted, radians."""
    arm_check_stride: int = 6
    """Pixel stride of the ray grid that checks the arm is out of the frame (plus every border pixel)."""

    def validate(self) -> None:
        for name in ("distance", "elevation", "azimuth"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise MonitorgenError(f"viewpoint {name} range [{lo}, {hi}] is empty (min > max)")
        if self.distance[0] < 0.15:
            raise MonitorgenError(
                f"viewpoint distance must be at least 0.15 m (objects stand up to 5 cm), got {self.distance[0]}"
            )
        if self.distance[1] > 1.2:
            raise MonitorgenError(f"viewpoint distance {self.distance[1]} m is beyond the arm's reach (<= 1.2 m)")
        if not (0.0 < self.elevation[0] and self.elevation[1] <= 90.0):
            raise MonitorgenError(f"viewpoint elevation must lie in (0, 90] degrees, got {list(self.elevation)}")
        if not (-360.0 <= self.azimuth[0] and self.azimuth[1] <= 360.0):
            raise MonitorgenError(f"viewpoint azimuth must lie in [-360, 360] degrees, got {list(self.azimuth)}")
        if not 0.0 <= self.roll_jitter <= 180.0:
            raise MonitorgenError(f"roll jitter must lie in [0, 180] degrees, got {self.roll_jitter}")
        if self.max_attempts < 1 or self.ik_iterations < 1 or self.arm_check_stride < 1:
            raise MonitorgenError("max_attempts, ik_iterations and arm_check_stride must be positive")


@dataclass(frozen=True)
class SceneConfig:
    """What lies on the screen and how the cell is drawn."""

    objects: tuple[int, int] = (2, 4)
    """Objects per pose, inclusive range; each drawn from the pool without repetition."""
    overlap: bool = False
    """Let objects overlap (stacked, a later one lying on an earlier); training scenes in the paper do not."""
    placement_half_extent: tuple[float, float] = (0.13, 0.11)
    """Object centres lie within +-x, +-y of the screen centre, metres: near the frame edge some objects
    are partly out of view."""
    min_gap: float = 0.006
    """Clearance between non-overlapping objects' footprints, metres."""
    texture_size: tuple[int, int] = (288, 512)
    """Screen texture (height, width), 16:9 like the panel; textures are centre-cropped to it, not stretched."""
    arm: str = "own"
    """``own``: the project's UR5e-dimension arm (no download); ``menagerie``: MuJoCo Menagerie's UR5e via the
    ``mujoco-menagerie`` package (downloaded once; a one-line error where it cannot be)."""
    shadows: bool = True
    """Shadow-mapped key light (the 2048 px shadow map is set in scenes/cell.xml, 4x multisampling too)."""
    objects_set: str = "default"
    """The object set (docs/objects.md): a path to an object-set file (``--objects FILE``), or the short name
    ``NAME`` of ``scenes/objects/NAME.toml`` (``--objects-set NAME``): ``default``, ``bag_b`` (the second
    transfusion-bag design; mask it with ``--parts`` its spec, ``bag_b.toml``), ``families`` (the default's
    classes from design families, one design drawn per object and pose: docs/objects.md, "Design families"),
    ``film_050`` ... The capture compiles its train models (and its families' slots). In the capture's arguments only when not ``default``, as the short name of a
    file in ``scenes/objects/``, else the file's absolute path; the manifest records the file's sha256."""

    def object_set(self):
        """The parsed set (:class:`monitorgen.scene.objectset.ObjectSet`; cached; one line per mistake)."""
        # Here, not at the top: the object set compiles its models with MuJoCo, and jobs that never render
        # (merge) import these configs.
        from .scene.objectset import load_object_set

        return load_object_set(self.objects_set)

    @property
    def objects_name(self) -> str:
        """``objects_set`` as the arguments record it (:func:`monitorgen.scene.objectset.short_name`)."""
        from .scene.objectset import short_name  # MuJoCo's side, as in object_set()

        return short_name(self.objects_set)

    def validate(self) -> None:
        lo, hi = self.objects
        if not 1 <= lo <= hi:
            raise MonitorgenError(f"objects per pose range [{lo}, {hi}] must satisfy 1 <= min <= max")
        if any(v <= 0 for v in self.placement_half_extent):
            raise MonitorgenError("placement_half_extent must be positive")
        th, tw = self.texture_size
        if not (8 <= th <= 4096 and 8 <= tw <= 4096):
            raise MonitorgenError(f"texture size {self.texture_size} must lie in 8..4096 pixels")
        if self.arm not in ("own", "menagerie"):
            raise MonitorgenError(f"arm must be 'own' or 'menagerie', got {self.arm!r}")
        self.object_set()


@dataclass(frozen=True)
class CaptureConfig:
    """One capture: ``poses`` viewpoints, each with a blue, a black and ``textures`` textured frames."""

    out: Path
    poses: int = 20
    textures: int = 4
    size: int = 480
    """Image side in pixels (square images)."""
    seed: int = 0
    texture_dir: Path | None = None
    """A folder of images (searched recursively) instead of the generated DTD-like textures."""
    scene: SceneConfig = field(default_factory=SceneConfig)
    viewpoints: ViewpointConfig = field(default_factory=ViewpointConfig)
    realism: RealismConfig = field(default_factory=RealismConfig)
    progress: bool = True
    """tqdm progress bar on stderr (does not change the bytes written)."""
    workers: int = 1
    """Capture processes (each with one llvmpipe thread); poses are split among them. Same bytes for any N."""
    cell: str = "monitor"
    """The cell the objects lie in: ``monitor`` (the monitor on the table, variant B) or ``tabletop`` (the test
    sets' real-looking table, no monitor: variant A's scene; ``monitorgen.scene.surfaces``). In
    :meth:`arguments` only when not ``monitor``."""
    depth_sensor: DepthSensorConfig | None = None
    """The simulated RGB-D sensor (:mod:`monitorgen.depth_sensor`) whose depth each pose writes beside the
    clean one (``depth_sensor.npy``); None: clean depth only. In :meth:`arguments` only when set, so captures
    without it keep their arguments."""
    shard: tuple[int, int] | None = None
    """``(i, N)``: render only shard i of N, the poses :func:`shard_indices` gives (``monitorgen merge`` joins
    the N shards into the capture an unsharded run writes). Not part of :meth:`arguments`: every shard of
    one capture has the same arguments."""

    def validate(self) -> None:
        """Reject bad arguments with one line, before anything is written."""
        if not MIN_SIZE <= self.size <= MAX_SIZE:
            raise MonitorgenError(f"--size must lie in {MIN_SIZE}..{MAX_SIZE} pixels, got {self.size}")
        if not 1 <= self.poses <= MAX_POSES:
            raise MonitorgenError(f"--poses must lie in 1..{MAX_POSES}, got {self.poses}")
        if not 0 <= self.textures <= MAX_TEXTURES:
            raise MonitorgenError(f"--textures must lie in 0..{MAX_TEXTURES}, got {self.textures}")
        if not 0 <= self.seed < 2**63:
            raise MonitorgenError(f"--seed must lie in 0..2**63-1, got {self.seed}")
        if not 1 <= self.workers <= 64:
            raise MonitorgenError(f"--workers must lie in 1..64, got {self.workers}")
        if self.shard is not None:
            i, n = self.shard
            if not (1 <= n <= self.poses and 0 <= i < n):
                raise MonitorgenError(f"--shard {i}/{n}: needs 0 <= i < N <= --poses ({self.poses})")
        if self.out.exists() and not self.out.is_dir():
            raise MonitorgenError(f"--out {self.out}: exists and is not a directory")
        self.scene.validate()
        self.viewpoints.validate()
        if self.depth_sensor is not None:
            self.depth_sensor.validate()
        if self.cell not in ("monitor", "tabletop"):
            raise MonitorgenError(f"--scene must be 'monitor' or 'tabletop', got {self.cell!r}")

    def arguments(self) -> dict[str, Any]:
        """Everything that determines the bytes written, JSON-ready (the manifest's ``arguments``).

        Re-running into the same OUT must give the same dictionary, or the capture refuses to mix.
        """
        extra = {} if self.depth_sensor is None else {"depth_sensor": self.depth_sensor.as_dict()}
        if self.cell != "monitor":
            extra["cell"] = self.cell
        return _jsonable(
            {
                "poses": self.poses,
                "textures": self.textures,
                "size": self.size,
                "seed": self.seed,
                "overlap": self.scene.overlap,
                "texture_dir": None if self.texture_dir is None else str(self.texture_dir.resolve()),
                "clean": not self.realism.enabled,
                "scene": _scene_arguments(self.scene),
                "viewpoints": dataclasses.asdict(self.viewpoints),
                "realism": self.realism.arguments(),
                **extra,
            }
        )


def _scene_arguments(scene: SceneConfig) -> dict[str, Any]:
    """The scene config as the arguments record it: ``objects_set`` by :attr:`SceneConfig.objects_name`, left
    out for the default set (so captures made before object-set files keep their arguments)."""
    out = dataclasses.asdict(scene)
    name = scene.objects_name
    if name == "default":
        del out["objects_set"]
    else:
        out["objects_set"] = name
    return out


def shard_indices(poses: int, shard: tuple[int, int] | None) -> range:
    """The pose indices of shard ``(i, N)``: the i-th of N contiguous blocks, sizes differing by at most one
    (``range(i * poses // N, (i + 1) * poses // N)``); all poses when ``shard`` is None. Every pose draws from
    ``default_rng([seed, index])`` only, so a shard's poses are byte for byte those of the unsharded run."""
    if shard is None:
        return range(poses)
    i, n = shard
    return range(i * poses // n, (i + 1) * poses // n)


def parse_shard(text: str) -> tuple[int, int]:
    """``"i/N"`` -> ``(i, N)`` (0-based i, as Slurm's ``SLURM_ARRAY_TASK_ID`` and Kubernetes' completion index)."""
    try:
        a, b = text.split("/")
        i, n = int(a), int(b)
    except ValueError:
        raise MonitorgenError(f"--shard {text!r}: expected i/N with integers, e.g. 0/4") from None
    if not (n >= 1 and 0 <= i < n):
        raise MonitorgenError(f"--shard {text}: needs 0 <= i < N")
    return i, n


def _jsonable(obj: Any) -> Any:
    """Tuples to lists, paths to strings, recursively (so a dict equals its JSON round trip)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj
