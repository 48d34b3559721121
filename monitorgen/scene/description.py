"""The scene as plain data: looks (materials), geoms with their part labels, object assets, placements.

Owns the vocabulary the builder turns into MuJoCo and the capture turns into ground truth. Knows nothing
about MuJoCo or rendering (Kubric's split: description apart from renderer). Lengths in metres, object
frames with x along the object's length, z up, the object's underside at z = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..labels import NO_PART, SEMANTIC_CLASSES

SCENES_DIR = Path(__file__).resolve().parents[2] / "scenes"
"""The MJCF files of the static cell and the arm (``scenes/`` at the repository root)."""

GEOM_KINDS = ("box", "capsule", "cylinder", "ellipsoid", "sphere", "pillow")
"""MuJoCo primitives, plus ``pillow``: a superellipsoid mesh (boxy outline, rounded top) for fluid chambers."""


@dataclass(frozen=True)
class Look:
    """A material: RGBA colour (alpha < 1 is transparent), specular strength and shininess in [0, 1]."""

    rgba: tuple[float, float, float, float]
    specular: float = 0.5
    shininess: float = 0.5
    emission: float = 0.0

    @property
    def transparent(self) -> bool:
        return self.rgba[3] < 1.0


@dataclass(frozen=True)
class GeomPart:
    """One geom of an object: a MuJoCo primitive in the object frame, and what it is in the ground truth.

    ``size`` follows MuJoCo's convention per kind: box/ellipsoid/pillow half-sizes (x, y, z); capsule/cylinder
    (radius, half-length) along the geom's local z; sphere (radius,). ``part`` is a global part id from
    :mod:`monitorgen.labels` (0 for objects without parts). ``film`` marks a transparent envelope (a bag's
    foil): whatever part of the same object lies behind it is what an annotator labels, so the ground truth
    composites a second segmentation pass with films hidden.
    """

    name: str
    kind: str
    size: tuple[float, ...]
    pos: tuple[float, float, float]
    look: Look
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    part: int = NO_PART
    film: bool = False

    def __post_init__(self) -> None:
        if self.kind not in GEOM_KINDS:
            raise ValueError(f"geom kind must be one of {GEOM_KINDS}, got {self.kind!r}")

    def half_extent(self) -> np.ndarray:
        """Axis-aligned half-extent of the geom in its own frame (before ``quat``)."""
        s = self.size
        if self.kind in ("box", "ellipsoid", "pillow"):
            return np.array(s[:3], float)
        if self.kind == "sphere":
            return np.full(3, s[0], float)
        r, h = s[0], s[1]
        return np.array([r, r, h + (r if self.kind == "capsule" else 0.0)], float)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned (lower, upper) corners in the object frame, rotation included."""
        w, x, y, z = self.quat
        rot = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        half = np.abs(rot) @ self.half_extent()
        centre = np.array(self.pos, float)
        return centre - half, centre + half


@dataclass(frozen=True)
class ObjectAsset:
    """A rigid object made of geoms: one semantic class, optionally several parts."""

    name: str
    class_name: str
    geoms: tuple[GeomPart, ...]

    def __post_init__(self) -> None:
        if self.class_name not in SEMANTIC_CLASSES[2:]:
            raise ValueError(f"an object's class must be a thing class, got {self.class_name!r}")
        names = [g.name for g in self.geoms]
        if len(set(names)) != len(names):
            raise ValueError(f"{self.name}: geom names must be unique")

    @property
    def class_id(self) -> int:
        return SEMANTIC_CLASSES.index(self.class_name)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = zip(*(g.bounds() for g in self.geoms))
        return np.min(lo, axis=0), np.max(hi, axis=0)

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

    @property
    def quat_wxyz(self) -> tuple[float, float, float, float]:
        return (float(np.cos(self.yaw / 2)), 0.0, 0.0, float(np.sin(self.yaw / 2)))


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
