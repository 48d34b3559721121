"""A shadow cast on glare is screen, never an object: the level's growth crosses a shadow's edge.

A real MuJoCo render: the default set's seed 115, pose 3 (160 px, camera realism on; the camera looks
straight down, so the arm's shadow falls on the screen). A glare spot lies under the shadow beside a
transfusion bag: glare desaturates the blue frame out of step 3's screen, the shadow dims the clipped blue
below the clip test, and its edge is a step the level's growth took for an object's. Walled off, the
shadowed glare read as an opacity of about 0.4 and joined the bag (at 320 px 9,790 false pixels, bag IoU
0.62 on that pose). Across a shadow's edge the pair difference and the black frame step by one ratio
(``screen.shadow_step_cells``); across an object's they do not.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from monitorgen import labels as L
from monitorgen.geometry import Camera
from monitorgen.io import read_image, read_json
from monitorgen.mask.config import MaskConfig
from monitorgen.mask.pipeline import mask_pose
from monitorgen.mask.placed import PlacedObject
from monitorgen.mask.poseless import label_without_poses
from monitorgen.mask.screen import ShadowStep, shadow_step_cells
from monitorgen.taxonomy import default_taxonomy

from conftest import make_tiny_capture


@pytest.fixture(scope="module")
def shadow_pose(tmp_path_factory):
    out = make_tiny_capture(tmp_path_factory.mktemp("shadow") / "cap", clean=False, poses=6, textures=1,
                            size=160, seed=115, shard=(3, 6))
    p = read_json(out / "manifest.json")["poses"][0]
    return (read_image(out / p["blue"]), read_image(out / p["black"]), L.LabelMap.read(out / p["ground_truth"]),
            [PlacedObject.from_manifest(o) for o in p["objects"]], Camera.from_manifest(p["camera"]))


def _iou(res, gt, cls: int) -> float:
    pred, truth = res.labels.semantic == cls, gt.semantic == cls
    return float((pred & truth).sum() / (pred | truth).sum())


def _bag(shadow_pose, tolerance: float):
    blue, black, gt, placed, camera = shadow_pose
    res = mask_pose(blue, black, placed, camera, replace(MaskConfig(), shadow_step_tolerance=tolerance),
                    np.random.default_rng(0))
    pred, truth = res.labels.semantic == L.TRANSFUSION_BAG, gt.semantic == L.TRANSFUSION_BAG
    on_screen = int((pred & (gt.semantic == L.TABLE)).sum())
    return _iou(res, gt, L.TRANSFUSION_BAG), on_screen, int(truth.sum()), res, gt


def test_the_shadowed_glare_is_kept_out_of_the_bag(shadow_pose):
    iou_off, screen_off, truth, res_off, _ = _bag(shadow_pose, 0.0)
    iou_on, screen_on, _, res, gt = _bag(shadow_pose, MaskConfig().shadow_step_tolerance)
    # without the shadow step the shadowed glare joins the bag (measured: 2,542 false pixels, IoU 0.62)
    assert screen_off > 0.4 * truth and iou_off < 0.75
    # with it the bag's outline is its own (measured: 165 false pixels, IoU 0.95)
    assert screen_on < 0.1 * screen_off
    assert iou_on >= 0.92
    # every object still found; the step never enters the pouch's footprint (a film darker than the glare
    # behind it dims both frames as a shadow does): its labels are the same
    assert len(res.instances) == 3 and all(o.area > 0 for o in res.instances)
    assert _iou(res, gt, L.MEDICAL_BAG) == _iou(res_off, gt, L.MEDICAL_BAG)


def _cells(step_d: float, step_b: float, light: float = 100.0):
    """A 12 x 12 grid: left half settled screen (d = 150, black = light), right half one step off it."""
    d = np.full((12, 12), 150.0, np.float32)
    k = np.full((12, 12), light, np.float32)
    d[:, 6:] *= step_d
    k[:, 6:] *= step_b
    settled = np.zeros((12, 12), bool)
    settled[:, :6] = True
    level = np.full((12, 12), 150.0, np.float32)
    return shadow_step_cells(d, k, settled, ~settled, level, ShadowStep(0.04, 0.7, 0.25), 0.05)


def test_a_shadow_edge_is_crossed_and_an_objects_edge_is_not():
    # a shadow: both frames dimmed by 0.9 -> the first column past the edge joins
    assert _cells(0.9, 0.9)[:, 6].all() and not _cells(0.9, 0.9)[:, 7].any()
    # a clear film under glare (a = 0.1, its own light about the glare's): d steps, the black frame does not
    assert not _cells(0.9, 1.0).any()
    # a bright object's edge: the black frame steps up
    assert not _cells(0.8, 1.3).any()
    # too deep for a shadow on an emitting screen (an opaque dark object's edge)
    assert not _cells(0.5, 0.5).any()
    # a dark black frame (no glare): its ratio is noise, the test does not run
    assert not _cells(0.9, 0.9, light=20.0).any()
    # a step the plain growth takes anyway (within its reject) is left to it
    assert not _cells(0.97, 0.97).any()


def test_without_poses_the_shadowed_glare_is_kept_out_of_the_bag(shadow_pose):
    blue, black, gt, placed, camera = shadow_pose
    classes = sorted({default_taxonomy().semantic_classes[o.class_id] for o in placed})
    off = label_without_poses(blue, black, camera, classes, replace(MaskConfig(), shadow_step_tolerance=0.0),
                              np.random.default_rng(0))[0]
    on = label_without_poses(blue, black, camera, classes, MaskConfig(), np.random.default_rng(0))[0]
    # pass 1 (no footprints) leaves the step out; pass 2, on the outlines' boxes, runs it
    assert _iou(off, gt, L.TRANSFUSION_BAG) < 0.75
    assert _iou(on, gt, L.TRANSFUSION_BAG) >= 0.92
