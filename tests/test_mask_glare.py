"""Glare past the blue frame's clip is screen light, never an object.

A real MuJoCo render: seed 45's pose 2 (160 px, camera realism on) holds a strong glare spot in the screen's
corner beside a clear pouch (medical_bag). The blue frame's blue channel is at its clip there, so the pair
difference reads the glare as an opacity of 0.3-0.6, and with no screen pixel near to fit the level from,
the patch joined the pouch (at 640 px: 7,235 false pixels, pouch IoU 0.873 on that pose). The pipeline
must find the clipped glare (``steps.clipped_screen``) and keep it out of the pouch.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from monitorgen import labels as L
from monitorgen.io import read_image, read_json
from monitorgen.mask import steps
from monitorgen.mask.config import MaskConfig
from monitorgen.mask.pipeline import Camera, PlacedObject, mask_pose

from conftest import make_tiny_capture


@pytest.fixture(scope="module")
def glare_pose(tmp_path_factory):
    out = make_tiny_capture(tmp_path_factory.mktemp("glare") / "cap", clean=False, poses=3, textures=1,
                            size=160, seed=45, shard=(2, 3))
    p = read_json(out / "manifest.json")["poses"][0]
    return (read_image(out / p["blue"]), read_image(out / p["black"]), L.LabelMap.read(out / p["ground_truth"]),
            [PlacedObject.from_manifest(o) for o in p["objects"]], Camera.from_manifest(p["camera"]))


def _medical_bag(glare_pose, clip_glare: bool):
    blue, black, gt, placed, camera = glare_pose
    res = mask_pose(blue, black, placed, camera, replace(MaskConfig(), clip_glare=clip_glare),
                    np.random.default_rng(0))
    pred, truth = res.labels.semantic == L.MEDICAL_BAG, gt.semantic == L.MEDICAL_BAG
    on_screen = int((pred & (gt.semantic == L.TABLE)).sum())
    return float((pred & truth).sum() / (pred | truth).sum()), on_screen, int(truth.sum()), res.labels, gt


def test_the_render_holds_clipped_glare_beside_the_pouch(glare_pose):
    blue, black, gt, _, _ = glare_pose
    assert (gt.semantic == L.MEDICAL_BAG).sum() > 1000
    bb, kb = blue[..., 2].astype(int), black[..., 2].astype(int)
    screen = gt.semantic == L.TABLE
    # the glare: screen pixels whose black frame is bright and whose pair difference is far below the screen's
    glare = screen & (kb > 100) & (bb - kb < 0.7 * np.median((bb - kb)[screen]))
    assert glare.sum() > 200


def test_clipped_glare_is_kept_out_of_the_pouch(glare_pose):
    iou_off, screen_off, truth, _, _ = _medical_bag(glare_pose, clip_glare=False)
    iou_on, screen_on, _, labels, gt = _medical_bag(glare_pose, clip_glare=True)
    # without the clip test the glare joins the pouch (measured: 982 false pixels, IoU 0.746)
    assert screen_off > 0.25 * truth
    # with it the patch is cut at the pouch (measured: 119 px, the glare's unclipped ramp, IoU 0.932)
    assert screen_on < 0.25 * screen_off
    assert iou_on >= iou_off + 0.1 and iou_on >= 0.9
    # no labelled region that holds none of an object's true pixels
    for i in np.unique(labels.instance[labels.instance > 0]):
        region = labels.instance == i
        assert (gt.semantic[region] >= L.TRANSFUSION_BAG).any()


def test_clipped_screen_finds_the_glare_and_no_object_pixel(glare_pose):
    blue, black, gt, _, _ = glare_pose
    bb, kb = blue[..., 2].copy(), black[..., 2].copy()
    d = bb.astype(np.float32) - kb
    seed = steps.drop_small((gt.semantic == L.TABLE) & (d > 0.9 * np.median(d)), 40)
    clipped = steps.clipped_screen(bb, kb, seed, min_region=4 * MaskConfig().scaled(160, 160).min_seed_area)
    assert clipped.sum() > 200
    # screen light only: at most a blurred rim of the pouch's outline
    assert (clipped & (gt.semantic >= L.TRANSFUSION_BAG)).sum() <= 0.02 * clipped.sum()
    # a frame without glare at the clip has none: the same pair with the black frame's glare removed
    flat = np.minimum(kb, np.uint8(np.median(kb[seed])))
    assert not steps.clipped_screen(bb, flat, seed, min_region=100).any()
