"""Where detection breaks down (docs/mask.md, "Opacity limit"): clear sheets of one opacity
(``capture --objects-set film_NNN``), real 160 px renders with camera realism. A sheet the pair sees at
opacity 0.10 (material 0.05 on each of its two faces) is found every time; one at 0.02 (material 0.01,
a 4-level pair difference, inside the sensor noise) is not: the limit lies between."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_tiny_capture

from monitorgen import labels as L
from monitorgen.config import SceneConfig
from monitorgen.geometry import Camera
from monitorgen.io import read_image, read_json
from monitorgen.mask.config import MaskConfig
from monitorgen.mask.pipeline import mask_pose
from monitorgen.mask.placed import PlacedObject


def _found(capture) -> tuple[int, int, list[float]]:
    found = visible = 0
    measured = []
    for p in read_json(capture / "manifest.json")["poses"]:
        gt = L.LabelMap.read(capture / p["ground_truth"])
        res = mask_pose(read_image(capture / p["blue"]), read_image(capture / p["black"]),
                        [PlacedObject.from_manifest(o) for o in p["objects"]], Camera.from_manifest(p["camera"]),
                        MaskConfig(), np.random.default_rng(0))
        for inst in np.unique(gt.instance[gt.semantic == L.MEDICAL_BAG]):
            g = (gt.semantic == L.MEDICAL_BAG) & (gt.instance == inst)
            q = (res.labels.semantic == L.MEDICAL_BAG) & (res.labels.instance == inst)
            visible += 1
            found += int((g & q).sum() / max(1, (g | q).sum()) >= 0.5)
            if (res.alpha[g] > 0).any():
                measured.append(float(np.median(res.alpha[g][res.alpha[g] > 0])))
    return found, visible, measured


@pytest.mark.parametrize("objects_set, every_found", [("film_005", True), ("film_001", False)])
def test_clear_sheets_are_found_down_to_opacity_0_10_and_not_at_0_02(objects_set, every_found, tmp_path):
    cap = make_tiny_capture(tmp_path / "capture", clean=False, size=160, poses=3, textures=0,
                            scene=SceneConfig(objects_set=objects_set))
    found, visible, measured = _found(cap)
    assert visible >= 8
    if every_found:
        assert 0.08 <= np.median(measured) <= 0.14  # the pair sees both faces: 1 - (1 - 0.05)^2 = 0.0975
        assert found == visible
    else:
        assert found < visible
