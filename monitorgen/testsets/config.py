"""What a test-set run is: the four sets' specs (:data:`SETS`: scene, overlap, objects per image, camera range),
the run's arguments (:class:`TestSetsConfig`, checked before anything is written, and the arguments that
fingerprint a set's folder), the formats' names and versions, and the one random generator per image.

Owns no rendering and no writing; every other module of :mod:`monitorgen.testsets` reads these.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config import MAX_SIZE, MIN_SIZE
from ..errors import MonitorgenError
from ..formats import dataset as D
from ..formats.runs import check_run_folder
from ..io import read_json
from ..realism import RealismConfig
from ..scene.objectset import check_same_set, load_object_set, short_name
from ..scene.surfaces import DRAWER, TABLETOP, Surface

TESTSETS_FORMAT = "monitorgen-testsets"
VERSION = 1
MAX_IMAGES = 100_000
GENERATOR_VERSION = 3
"""Bumped when the images a given seed makes change: a folder of another version is refused, not mixed."""


@dataclass(frozen=True)
class TestSetSpec:
    """One test set: its scene, whether objects overlap, objects per image, the camera's range."""

    name: str
    number: int
    surface: Surface
    overlap: bool
    objects: tuple[int, int]
    distance: tuple[float, float]
    elevation: tuple[float, float]
    description: str
    target_jitter: float = 0.05
    """The camera looks at a point up to this far (metres, x and y) from the objects' centroid: with the
    placement area larger than the frame, the objects far from it lie partly out of frame."""
    min_gap: float = 0.02
    """Clearance between footprints without overlap: wide enough that a bottle's side does not hide a
    neighbour's edge in an oblique view."""


SETS: dict[str, TestSetSpec] = {
    s.name: s for s in (
        TestSetSpec("D1", 1, TABLETOP, False, (3, 5), (0.35, 0.50), (60.0, 90.0), "tabletop without overlaps"),
        TestSetSpec("D2", 2, TABLETOP, True, (3, 5), (0.35, 0.50), (60.0, 90.0), "tabletop with overlaps"),
        TestSetSpec("D3", 3, DRAWER, False, (2, 4), (0.40, 0.53), (65.0, 90.0),
                    "objects in a cabinet drawer without overlaps"),
        TestSetSpec("D4", 4, DRAWER, True, (3, 5), (0.40, 0.53), (65.0, 90.0),
                    "objects in a cabinet drawer with overlaps"),
    )
}  # fmt: skip


@dataclass(frozen=True)
class TestSetsConfig:
    """``monitorgen testsets``: where, how many images per set, their size, the seed, which sets."""

    out: Path
    images: int = 50
    size: int = 480
    seed: int = 0
    sets: tuple[str, ...] = ("D1", "D2", "D3", "D4")
    realism: RealismConfig = field(default_factory=RealismConfig)
    shadows: bool = True
    progress: bool = True
    objects_set: str = "default"
    """The object set (``--objects FILE``, or a short name of ``scenes/objects/``): its train models are the
    training objects, its ``split = "test"`` models the unseen variants (docs/objects.md)."""

    def object_set(self):
        """The parsed set (:func:`monitorgen.scene.objectset.load_object_set`, cached)."""
        return load_object_set(self.objects_set)

    def validate(self) -> None:
        """Reject bad arguments and an OUT that holds something else, with one line, before writing."""
        unknown = [s for s in self.sets if s not in SETS]
        if unknown or not self.sets:
            raise MonitorgenError(f"--sets: unknown test set {', '.join(unknown) or '(none)'}; "
                                  f"choose from {','.join(SETS)}")
        if len(set(self.sets)) != len(self.sets):
            raise MonitorgenError(f"--sets: a set is named twice ({','.join(self.sets)})")
        if not 1 <= self.images <= MAX_IMAGES:
            raise MonitorgenError(f"--images must lie in 1..{MAX_IMAGES}, got {self.images}")
        if not MIN_SIZE <= self.size <= MAX_SIZE:
            raise MonitorgenError(f"--size must lie in {MIN_SIZE}..{MAX_SIZE} pixels, got {self.size}")
        if not 0 <= self.seed < 2**63:
            raise MonitorgenError(f"--seed must lie in 0..2**63-1, got {self.seed}")
        if not self.object_set().test_pool():
            raise MonitorgenError(f"{self.object_set().path}: no split = \"test\" model: the test sets place one "
                                  "unseen variant in every image")
        out = Path(self.out)
        if out.exists() and not out.is_dir():
            raise MonitorgenError(f"--out {out}: exists and is not a directory")
        index = out / "testsets.json"
        if index.exists():
            meta = read_json(index)
            if not isinstance(meta, dict) or meta.get("format") != TESTSETS_FORMAT:
                raise MonitorgenError(f"{index}: not a monitorgen test-sets index")
        for name in self.sets:
            meta = check_run_folder(out / name, D.DATASET_JSON, f"test set {name}", arguments=self.arguments(name),
                                    kind=lambda meta, name=name: isinstance(meta, dict) and meta.get("testset") == name)
            if isinstance(meta, dict):
                check_same_set(meta.get("object_set"), self.object_set(), f"--out {out}: {name}")

    def arguments(self, name: str) -> dict[str, Any]:
        """What determines set ``name``'s bytes (not the image count: more images extend a set)."""
        objects = short_name(self.objects_set)  # recorded only when not the default set (earlier sets' arguments)
        return {"testset": name, "size": self.size, "seed": self.seed, "shadows": self.shadows,
                "realism": _jsonable(self.realism.arguments()), "generator_version": GENERATOR_VERSION,
                **({} if objects == "default" else {"objects_set": objects})}


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


def image_rng(seed: int, set_number: int, index: int) -> np.random.Generator:
    """The one generator of image ``index`` of set number ``set_number`` (independent of all others)."""
    return np.random.default_rng([seed, set_number, index])


def image_id(index: int) -> str:
    return f"img_{index:05d}"


OCCLUDED_SHARE = 0.05
"""An object counts as overlapped when more than this share of its unoccluded footprint is hidden."""
