"""The scene as plain data: looks (materials), geoms with their part labels, object assets, placements.

Owns the vocabulary the builder turns into MuJoCo and the capture turns into ground truth. Knows nothing
about MuJoCo or rendering (Kubric's split: description apart from renderer). Lengths in metres, object
frames with x along the object's length, z up, the object's underside at z = 0 (as modelled). The objects
themselves come from object-set files (:mod:`.objectset`, docs/objects.md), never from Python.

Rotations (the maths in :mod:`monitorgen.geometry`): a quaternion ``q = (w, x, y, z)`` is the matrix
:func:`~monitorgen.geometry.quat_matrix`; an object resting in pose ``q_rest`` and turned by ``yaw`` about the
vertical has the world orientation ``q_yaw * q_rest``, where ``q_yaw = (cos(yaw / 2), 0, 0, sin(yaw / 2))``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..geometry import quat_matrix, quat_multiply
from ..labels import NO_PART
from ..taxonomy import Taxonomy

SCENES_DIR = Path(__file__).resolve().parents[2] / "scenes"
"""The MJCF files of the static cell and the arm (``scenes/`` at the repository root)."""

GEOM_KINDS = ("box", "capsule", "cylinder", "ellipsoid", "sphere", "pillow", "mesh")
"""MuJoCo primitives, plus ``pillow``: a superellipsoid mesh (boxy outline, rounded top) for fluid chambers,
and ``mesh``: a triangle mesh (:class:`MeshShape`, from an OBJ or STL file)."""

IDENTITY = (1.0, 0.0, 0.0, 0.0)
REST_RULES = ("modelled", "faces", "drop")


class MeshShape:
    """A triangle mesh in its own frame: ``vertices`` (N x 3, metres, scale applied) and ``faces`` (M x 3
    vertex indices), as read from ``source`` (``file`` or ``file#group``). Equal when the arrays are equal."""

    def __init__(self, source: str, vertices: np.ndarray, faces: np.ndarray) -> None:
        self.source = source
        self.vertices = np.ascontiguousarray(vertices, np.float64).reshape(-1, 3)
        self.faces = np.ascontiguousarray(faces, np.int32).reshape(-1, 3)
        self.vertices.setflags(write=False)
        self.faces.setflags(write=False)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, MeshShape) and np.array_equal(self.vertices, other.vertices) \
            and np.array_equal(self.faces, other.faces)

    def __hash__(self) -> int:
        return hash((self.vertices.tobytes(), self.faces.tobytes()))

    def __repr__(self) -> str:
        return f"MeshShape({self.source!r}, {len(self.vertices)} vertices, {len(self.faces)} faces)"


FLUID_INDEX, PVC_INDEX, PET_INDEX, GLASS_INDEX = 1.33, 1.49, 1.57, 1.52
"""Refractive indices (sodium D line): an infusion's water, a bag's PVC film and plastics, a bottle's PET, glass."""


def default_refractive_index(material: str) -> float:
    """The refractive index of a material called ``material`` that states none: fluid for a name holding
    ``fluid`` or ``blood``, glass for ``glass``, PET for ``bottle``, else PVC (films, tubes, plastics)."""
    name = material.lower()
    if "fluid" in name or "blood" in name:
        return FLUID_INDEX
    if "glass" in name:
        return GLASS_INDEX
    return PET_INDEX if "bottle" in name else PVC_INDEX


@dataclass(frozen=True)
class Look:
    """A material: RGBA colour (alpha < 1 is transparent), specular strength and shininess in [0, 1], and the
    refractive index of its transparent medium (read only by the renderer's refraction option)."""

    rgba: tuple[float, float, float, float]
    specular: float = 0.5
    shininess: float = 0.5
    emission: float = 0.0
    refractive_index: float = PVC_INDEX

    @property
    def transparent(self) -> bool:
        return self.rgba[3] < 1.0


@dataclass(frozen=True)
class GeomPart:
    """One geom of an object: a MuJoCo primitive in the object frame, and what it is in the ground truth.

    ``size`` follows MuJoCo's convention per kind: box/ellipsoid/pillow half-sizes (x, y, z); capsule/cylinder
    (radius, half-length) along the geom's local z; sphere (radius,); mesh: unused (``mesh`` holds the
    vertices, in the geom's frame). ``part`` is a global part id of the object set's taxonomy
    (:meth:`monitorgen.taxonomy.Taxonomy.part_id`; 0 for no part). ``film`` marks a transparent envelope (a
    bag's foil): whatever part of the same object lies behind it is what an annotator labels, so the ground
    truth composites a second segmentation pass with films hidden.
    """

    name: str
    kind: str
    size: tuple[float, ...]
    pos: tuple[float, float, float]
    look: Look
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    part: int = NO_PART
    film: bool = False
    mesh: MeshShape | None = None

    def __post_init__(self) -> None:
        if self.kind not in GEOM_KINDS:
            raise ValueError(f"geom kind must be one of {GEOM_KINDS}, got {self.kind!r}")
        if (self.kind == "mesh") != (self.mesh is not None):
            raise ValueError(f"geom {self.name!r}: a mesh geom needs its mesh, and only a mesh geom has one")

    def half_extent(self) -> np.ndarray:
        """Axis-aligned half-extent of the geom in its own frame (before ``quat``)."""
        s = self.size
        if self.mesh is not None:
            return np.abs(self.mesh.vertices).max(axis=0)
        if self.kind in ("box", "ellipsoid", "pillow"):
            return np.array(s[:3], float)
        if self.kind == "sphere":
            return np.full(3, s[0], float)
        r, h = s[0], s[1]
        return np.array([r, r, h + (r if self.kind == "capsule" else 0.0)], float)

    def bounds(self, turn: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned (lower, upper) corners in the object frame, rotation included; with ``turn`` (3 x 3),
        in the frame of the object turned by it. Primitives: the box of their rotated bounding box; meshes:
        their vertices' exact extent."""
        rot = quat_matrix(self.quat)
        centre = np.array(self.pos, float)
        if turn is not None:
            rot, centre = turn @ rot, turn @ centre
        if self.mesh is not None:
            pts = self.mesh.vertices @ rot.T + centre
            return pts.min(axis=0), pts.max(axis=0)
        half = np.abs(rot) @ self.half_extent()
        return centre - half, centre + half


@dataclass(frozen=True)
class RestPose:
    """One way an object lies on the screen, before the placement's yaw: ``quat`` turns the object frame
    into the resting one; ``lift`` is the height of the object's origin above the screen (None: as low as
    its turned bounds allow, the lowest point on the screen)."""

    quat: tuple[float, float, float, float] = IDENTITY
    lift: float | None = None


@dataclass(frozen=True)
class RestGeometry:
    """What placement needs of one rest: index (-1: as modelled), turn, footprint half-size about the origin
    (x, y), origin height above the screen, top height above the screen."""

    index: int
    quat: tuple[float, float, float, float]
    half_xy: np.ndarray
    lift: float
    height: float


@dataclass(frozen=True)
class ObjectAsset:
    """A rigid object made of geoms: one thing class of ``taxonomy``, optionally several parts.

    ``split`` is ``train`` (the capture's pool) or ``test`` (an unseen variant, test sets only). ``rest`` is
    how it comes to rest (``modelled``, ``faces``, ``drop``: docs/objects.md) and ``rests`` the rest poses a
    placement draws from (empty for ``modelled``).
    """

    name: str
    class_name: str
    geoms: tuple[GeomPart, ...]
    taxonomy: Taxonomy
    split: str = "train"
    rest: str = "modelled"
    rests: tuple[RestPose, ...] = ()

    def __post_init__(self) -> None:
        if self.class_name not in self.taxonomy.things:
            raise ValueError(f"{self.name}: an object's class must be a thing class of taxonomy "
                             f"{self.taxonomy.name!r}, got {self.class_name!r}")
        names = [g.name for g in self.geoms]
        if len(set(names)) != len(names):
            raise ValueError(f"{self.name}: geom names must be unique")
        if not self.geoms:
            raise ValueError(f"{self.name}: an object needs at least one geom")
        if self.split not in ("train", "test"):
            raise ValueError(f"{self.name}: split must be 'train' or 'test', got {self.split!r}")
        if self.rest not in REST_RULES or (self.rest == "modelled") != (not self.rests):
            raise ValueError(f"{self.name}: rest {self.rest!r} with {len(self.rests)} rest poses")
        valid = set(self.taxonomy.parts_of[self.class_id]) | {NO_PART}
        bad = [g.name for g in self.geoms if g.part not in valid]
        if bad:
            raise ValueError(f"{self.name}: geom {bad[0]!r} has a part id not of class {self.class_name!r}")

    @property
    def class_id(self) -> int:
        return self.taxonomy.class_id(self.class_name)

    @property
    def unseen(self) -> bool:
        """A test-set variant (``split = "test"``), never in a training capture."""
        return self.split == "test"

    def bounds(self, turn: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = zip(*(g.bounds(turn) for g in self.geoms))
        return np.min(lo, axis=0), np.max(hi, axis=0)

    def rest_geometry(self, index: int = -1) -> RestGeometry:
        """Footprint and heights of rest pose ``index`` (-1, or a ``modelled`` asset: as modelled)."""
        if index < 0 or not self.rests:
            return RestGeometry(-1, IDENTITY, self.half_extent()[:2], 0.0, self.height)
        r = self.rests[index]
        lo, hi = self.bounds(quat_matrix(r.quat))
        lift = float(-lo[2]) if r.lift is None else float(r.lift)
        half = np.array([max(-lo[0], hi[0]), max(-lo[1], hi[1])])
        return RestGeometry(index, r.quat, half, lift, float(hi[2]) + lift)

    def half_extent(self) -> np.ndarray:
        """Half-size of the object's bounding box, about the object-frame origin in x and y.

        The footprint used for placement is symmetric about the origin (max of |lower|, |upper|), so a
        yawed object never pokes out of its rectangle.
        """
        lo, hi = self.bounds()
        return np.array([max(-lo[0], hi[0]), max(-lo[1], hi[1]), hi[2] / 2.0])

    @property
    def has_parts(self) -> bool:
        return any(g.part != NO_PART for g in self.geoms)

    @property
    def height(self) -> float:
        return float(self.bounds()[1][2])


@dataclass(frozen=True)
class Placement:
    """Where one object of the pool lies for one pose: slot index, world position of its origin, yaw (rad)."""

    slot: int
    instance: int
    position: tuple[float, float, float]
    yaw: float
    rest_quat: tuple[float, float, float, float] = IDENTITY
    """The rest pose's turn (:class:`RestPose`), before the yaw."""
    rest: int = -1
    """Index of the asset's rest pose drawn (-1: as modelled)."""

    @property
    def quat_wxyz(self) -> tuple[float, float, float, float]:
        yaw = (float(np.cos(self.yaw / 2)), 0.0, 0.0, float(np.sin(self.yaw / 2)))
        if self.rest_quat == IDENTITY:
            return yaw
        return tuple(float(v) for v in quat_multiply(yaw, self.rest_quat))  # type: ignore[return-value]


@dataclass(frozen=True)
class SceneDescription:
    """Everything the builder needs: cell and arm MJCF, where the arm stands, the object pool, the texture size.

    The pool is compiled once; each object is a mocap body parked under the table until a pose places it,
    so a new pose moves bodies instead of recompiling (and the renderer keeps its GL context).
    """

    pool: tuple[ObjectAsset, ...]
    cell_xml: Path = field(default_factory=lambda: SCENES_DIR / "cell.xml")
    arm_xml: Path = field(default_factory=lambda: SCENES_DIR / "arm_ur5e_dh.xml")
    arm: str = "own"
    """``own`` (``arm_xml``) or ``menagerie`` (MuJoCo Menagerie's UR5e, see :mod:`.arms`)."""
    arm_base: tuple[float, float, float] = (0.0, -0.42, 0.0)
    texture_size: tuple[int, int] = (288, 512)
    """Screen texture (height, width) in pixels; 16:9 like the panel."""
    image_size: int = 480
    """Largest image side the model's offscreen buffer must hold."""
