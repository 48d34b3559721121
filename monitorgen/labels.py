"""The one owner of the label format, the class and part tables, and overlay colours.

Every label map in the project (the simulator's ground truth, the mask pipeline's auto-labels, the network's
predictions) is a 3-channel uint8 PNG in the Panoptic Parts prediction format:

* R = semantic id: 0 void, 1 ``table`` (stuff), 2 ``transfusion_bag``, 3 ``medical_bag``, 4 ``bottle``;
* G = instance id: 0 for stuff and void, 1..N per image for things;
* B = part id: 0 = no part; for ``transfusion_bag`` 1 seal, 2 center, 3 other.

Part ids are global (one table for the whole dataset) because only ``transfusion_bag`` has parts; the
parent of each part is in :data:`PART_PARENT`. This module must not import the renderer or the network.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

VOID = 0
TABLE = 1
TRANSFUSION_BAG = 2
MEDICAL_BAG = 3
BOTTLE = 4

SEMANTIC_CLASSES: tuple[str, ...] = ("void", "table", "transfusion_bag", "medical_bag", "bottle")
"""Semantic class names indexed by id."""

THING_IDS: tuple[int, ...] = (TRANSFUSION_BAG, MEDICAL_BAG, BOTTLE)
STUFF_IDS: tuple[int, ...] = (TABLE,)

NO_PART = 0
SEAL = 1
CENTER = 2
OTHER = 3

PART_CLASSES: tuple[str, ...] = (
    "none",
    "transfusion_bag_seal",
    "transfusion_bag_center",
    "transfusion_bag_other",
)
"""Part class names indexed by (global) part id."""

PART_PARENT: dict[int, int] = {SEAL: TRANSFUSION_BAG, CENTER: TRANSFUSION_BAG, OTHER: TRANSFUSION_BAG}
"""Semantic id of the object each part belongs to."""

PARTS_OF: dict[int, tuple[int, ...]] = {
    cid: tuple(p for p, parent in PART_PARENT.items() if parent == cid) for cid in THING_IDS
}
"""Part ids of each thing class (empty for single-part classes)."""


def class_id(name: str) -> int:
    """Semantic id of a class name, with a clear error for an unknown one."""
    try:
        return SEMANTIC_CLASSES.index(name)
    except ValueError:
        raise ValueError(f"unknown class {name!r}; known: {', '.join(SEMANTIC_CLASSES[1:])}") from None


def part_id(name: str) -> int:
    """Global part id of a part name."""
    try:
        return PART_CLASSES.index(name)
    except ValueError:
        raise ValueError(f"unknown part {name!r}; known: {', '.join(PART_CLASSES[1:])}") from None


def panoptic_parts_table() -> dict:
    """The class/part table in the Panoptic Parts dataset-spec style (scene class -> part classes)."""
    return {
        "scene_class2part_classes": {
            name: [PART_CLASSES[p].removeprefix(name + "_") for p in PARTS_OF.get(cid, ())]
            for cid, name in enumerate(SEMANTIC_CLASSES)
            if cid != VOID
        },
        "l": list(SEMANTIC_CLASSES),
        "scene_class_new2part_classes": {
            name: [PART_CLASSES[p] for p in PARTS_OF.get(cid, ())] for cid, name in enumerate(SEMANTIC_CLASSES)
        },
        "countable_pids_groupings": {},
        "thing_ids": list(THING_IDS),
        "stuff_ids": list(STUFF_IDS),
    }


@dataclass(frozen=True)
class LabelMap:
    """Per-pixel semantic, instance and part ids of one image (each H x W, integer)."""

    semantic: np.ndarray
    instance: np.ndarray
    part: np.ndarray

    def __post_init__(self) -> None:
        shapes = {self.semantic.shape, self.instance.shape, self.part.shape}
        if len(shapes) != 1 or self.semantic.ndim != 2:
            raise ValueError(f"semantic, instance and part must be equal 2-D shapes, got {sorted(shapes)}")

    @property
    def shape(self) -> tuple[int, int]:
        return self.semantic.shape  # type: ignore[return-value]

    def encode(self) -> np.ndarray:
        """H x W x 3 uint8 in RGB order (R semantic, G instance, B part)."""
        for name, a in (("semantic", self.semantic), ("instance", self.instance), ("part", self.part)):
            if a.size and (a.min() < 0 or a.max() > 255):
                raise ValueError(f"{name} ids must lie in 0..255")
        return np.stack([self.semantic, self.instance, self.part], axis=-1).astype(np.uint8)

    @classmethod
    def decode(cls, rgb: np.ndarray) -> "LabelMap":
        """Inverse of :meth:`encode` (RGB order)."""
        if rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ValueError(f"a label image has 3 channels, got shape {rgb.shape}")
        return cls(rgb[..., 0].copy(), rgb[..., 1].copy(), rgb[..., 2].copy())

    def write(self, path: str | Path) -> None:
        """Write as a lossless PNG, atomically (temporary name, then rename)."""
        from .io import write_image

        write_image(path, self.encode())

    @classmethod
    def read(cls, path: str | Path) -> "LabelMap":
        from .io import read_image

        return cls.decode(read_image(path))


# Overlay colours (RGB). Semantic colours follow the paper's figures where it shows them
# (table blue, transfusion bag green, seal red).
SEMANTIC_COLOURS = np.array(
    [[0, 0, 0], [40, 90, 220], [30, 200, 60], [230, 160, 20], [200, 50, 200]], dtype=np.uint8
)
PART_COLOURS = np.array([[0, 0, 0], [230, 30, 30], [250, 230, 40], [40, 220, 220]], dtype=np.uint8)


def instance_colours(n: int) -> np.ndarray:
    """n + 1 distinct RGB colours (index 0 black), fixed by golden-ratio hue steps."""
    hues = (np.arange(n + 1) * 0.618033988749895 * 180).astype(np.int64) % 180
    hsv = np.stack([hues, np.full_like(hues, 200), np.full_like(hues, 255)], axis=-1).astype(np.uint8)
    rgb = cv2.cvtColor(hsv[None], cv2.COLOR_HSV2RGB)[0]
    rgb[0] = 0
    return rgb


def id_colours(fixed: np.ndarray, n: int) -> np.ndarray:
    """Colours of ids 0..n: the ``fixed`` table's, then a golden-ratio hue per larger id (as instances have)."""
    if n < len(fixed):
        return fixed
    return np.concatenate([fixed, instance_colours(n)[len(fixed):]])


def class_colour(cid: int) -> list[int]:
    """A class's overlay colour as a list (the datasets' and the toolkit specs' ``color``): the paper's where
    :data:`SEMANTIC_COLOURS` has one, else a fixed golden-ratio hue (:func:`id_colours`, as the overlays draw it)."""
    return [int(c) for c in id_colours(SEMANTIC_COLOURS, cid)[cid]]


def colourise(labels: LabelMap, channel: str = "semantic") -> np.ndarray:
    """An RGB picture of one channel ("semantic", "instance" or "part"); a class or part id beyond the fixed
    colours gets its own hue (:func:`id_colours`)."""
    if channel == "semantic":
        return id_colours(SEMANTIC_COLOURS, int(labels.semantic.max()))[labels.semantic]
    if channel == "part":
        return id_colours(PART_COLOURS, int(labels.part.max()))[labels.part]
    if channel == "instance":
        return instance_colours(int(labels.instance.max()))[labels.instance]
    raise ValueError(f"channel must be semantic, instance or part, got {channel!r}")


def overlay(image: np.ndarray, labels: LabelMap, channel: str = "semantic", alpha: float = 0.5) -> np.ndarray:
    """Blend a colourised channel over an RGB uint8 image; void pixels stay as they are. Outlines in white."""
    colours = colourise(labels, channel)
    ids = {"semantic": labels.semantic, "instance": labels.instance, "part": labels.part}[channel]
    keep = (ids > 0)[..., None]
    out = np.where(keep, (1 - alpha) * image + alpha * colours, image).astype(np.uint8)
    edges = cv2.morphologyEx(ids.astype(np.uint8), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0
    out[edges & (ids > 0)] = 255
    return out
