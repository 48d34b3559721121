"""The second transfusion-bag design (``capture --objects-set bag_b``: grey nozzle and white cap at the -x
end, red centre) labelled with its own part spec, on a real 256 px render with camera realism.

Goals scaled from 480 px as in tests/test_mask_pipeline.py: ``1 - (1 - goal) * 480 / side``."""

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
from monitorgen.mask.spec import default_spec, packaged_spec

SIDE = 256


@pytest.fixture(scope="module")
def bag_b_capture(tmp_path_factory):
    return make_tiny_capture(tmp_path_factory.mktemp("bag_b") / "capture", clean=False, size=SIDE, poses=3,
                             textures=1, scene=SceneConfig(objects_set="bag_b"))


def _scores(capture, parts):
    config = MaskConfig(parts=parts)
    inter, union, found, visible = {}, {}, 0, 0
    for p in read_json(capture / "manifest.json")["poses"]:
        gt = L.LabelMap.read(capture / p["ground_truth"])
        res = mask_pose(read_image(capture / p["blue"]), read_image(capture / p["black"]),
                        [PlacedObject.from_manifest(o) for o in p["objects"]], Camera.from_manifest(p["camera"]),
                        config, np.random.default_rng(0))
        pred = res.labels
        pairs = [(c, pred.semantic == c, gt.semantic == c) for c in L.THING_IDS] + \
                [("seal", pred.part == L.SEAL, gt.part == L.SEAL)]
        for key, a, b in pairs:
            inter[key] = inter.get(key, 0) + int((a & b).sum())
            union[key] = union.get(key, 0) + int((a | b).sum())
        for c in L.THING_IDS:
            for i in np.unique(gt.instance[(gt.semantic == c) & (gt.instance > 0)]):
                visible += 1
                g, q = (gt.semantic == c) & (gt.instance == i), (pred.semantic == c) & (pred.instance == i)
                found += int((g & q).sum() / max(1, (g | q).sum()) >= 0.5)
    return {k: inter[k] / union[k] for k in union if union[k]}, found, visible


def test_bag_b_seal_and_objects_reach_the_scaled_goals_with_its_spec(bag_b_capture):
    manifest = read_json(bag_b_capture / "manifest.json")
    assert any(o["asset"] == "transfusion_bag_b" for p in manifest["poses"] for o in p["objects"])
    assert manifest["arguments"]["scene"]["objects_set"] == "bag_b"
    iou, found, visible = _scores(bag_b_capture, packaged_spec("bag_b"))
    assert "seal" in iou, "the fixture shows no seal"
    assert iou["seal"] >= 1 - (1 - 0.95) * 480 / SIDE, iou
    for c in L.THING_IDS:
        if c in iou:
            assert iou[c] >= 1 - (1 - 0.98) * 480 / SIDE, (L.SEMANTIC_CLASSES[c], iou[c])
    assert visible > 0 and found == visible
    # The default spec (a blue cap, the seal at +x) finds no seal on this bag: the spec is what carries it.
    iou_default, _, _ = _scores(bag_b_capture, default_spec())
    assert iou_default["seal"] < 0.5
