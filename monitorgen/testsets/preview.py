"""The test sets' contact sheet: a few images of every set under a root, each beside its classes, instances
and parts (``python -m monitorgen.testsets ROOT --out FILE``, :mod:`monitorgen.testsets.__main__`).
"""

from __future__ import annotations

from pathlib import Path

from .. import labels as L
from ..io import read_image, read_json, write_image
from ..sheet import contact_sheet
from .config import OCCLUDED_SHARE


def write_sheet(root: Path, out: Path, per_set: int = 2, tile: int = 200) -> Path:
    """A contact sheet of ``per_set`` images of every set under ``root``: image, classes, instances, parts
    (docs/testsets_preview.jpg is ``python -m monitorgen.testsets out/testsets --out docs/testsets_preview.jpg``)."""
    root = Path(root)
    index = read_json(root / "testsets.json")
    tiles = []
    for entry in index["sets"]:
        meta = read_json(root / entry["path"] / "dataset.json")
        for im in meta["images"][:per_set]:
            rgb = read_image(root / entry["path"] / im["file"])
            lm = L.LabelMap.read(root / entry["path"] / im["label"])
            occluded = sum(o["occluded_share"] > OCCLUDED_SHARE for o in im["objects"])
            tiles += [(f"{entry['name']} {im['pose']} {im['surface']}", rgb),
                      ("classes", L.overlay(rgb, lm, "semantic")),
                      (f"instances ({int(lm.instance.max())}, {occluded} overlapped)", L.overlay(rgb, lm, "instance")),
                      ("parts", L.overlay(rgb, lm, "part", alpha=0.65))]
    write_image(out, contact_sheet(tiles, columns=8, tile=tile), jpeg_quality=85)
    return Path(out)

