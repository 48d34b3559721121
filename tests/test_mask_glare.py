"""Glare past the blue frame's clip is screen light, never an object.

A real MuJoCo render: seed 45's pose 2 (160 px, camera realism on) holds a strong glare spot in the screen's
corner beside a clear pouch (medical_bag). The blue frame's blue channel is at its clip there, so the pair
difference reads the glare as an opacity of 0.3-0.6, and with no screen pixel near to fit the level from,
the patch joined the pouch (at 640 px: 7,235 false pixels, pouch IoU 0.873 on that pose). The pipeline
must find the clipped glare (``screen.clipped_screen``) and keep it out of the pouch.

A screen clipped all over: the example object set's (examples/objects/clinic.toml) seed 106, pose 4
(160 px; its drip chamber at rest by a physics drop): the blue frame's blue channel is at its clip on the
whole screen, and a glare spot beside a drip chamber reads as an opacity of about 0.5. Glare there is found
the same way (it was skipped when the screen's own median lay at the clip): without the clip test the glare
joins the drip chamber (measured: 5,035 false pixels, IoU 0.09). On such a screen a faint film beside the glare lies near the clip too: the
default set's seed 113, pose 2 (320 px), a transfusion bag's lug strip one level below it beside the glare,
must stay object (a tolerance of one level at the clip took 775 of its pixels, bag IoU 0.81).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from monitorgen import labels as L
from monitorgen.config import SceneConfig
from monitorgen.formats.dataset import background_class
from monitorgen.geometry import Camera
from monitorgen.io import read_image, read_json
from monitorgen.mask import steps
from monitorgen.mask.config import MaskConfig
from monitorgen.mask.pipeline import mask_pose
from monitorgen.mask.placed import PlacedObject
from monitorgen.mask.screen import clipped_screen
from monitorgen.taxonomy import Taxonomy

from conftest import make_tiny_capture

CLINIC = Path(__file__).resolve().parents[1] / "examples" / "objects" / "clinic.toml"


@pytest.fixture(scope="module")
def glare_pose(tmp_path_factory):
    out = make_tiny_capture(tmp_path_factory.mktemp("glare") / "cap", clean=False, poses=3, textures=1,
                            size=160, seed=45, shard=(2, 3))
    p = read_json(out / "manifest.json")["poses"][0]
    return (read_image(out / p["blue"]), read_image(out / p["black"]), L.LabelMap.read(out / p["ground_truth"]),
            [PlacedObject.from_manifest(o) for o in p["objects"]], Camera.from_manifest(p["camera"]))


def _medical_bag(glare_pose, clip_glare: bool):
    blue, black, gt, placed, camera = glare_pose
    # without the clip test, without the shadow step as well: it crosses part of the glare's rim here
    # (820 false pixels instead of 982), which would hide what the clip test alone does
    cfg = MaskConfig() if clip_glare else replace(MaskConfig(), clip_glare=False, shadow_step_tolerance=0.0)
    res = mask_pose(blue, black, placed, camera, cfg, np.random.default_rng(0))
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
    clipped = clipped_screen(bb, kb, seed, min_region=4 * MaskConfig().scaled(160, 160).min_seed_area)
    assert clipped.sum() > 200
    # screen light only: at most a blurred rim of the pouch's outline
    assert (clipped & (gt.semantic >= L.TRANSFUSION_BAG)).sum() <= 0.02 * clipped.sum()
    # a frame without glare at the clip has none: the same pair with the black frame's glare removed
    flat = np.minimum(kb, np.uint8(np.median(kb[seed])))
    assert not clipped_screen(bb, flat, seed, min_region=100).any()


def _one_pose(out, objects: str | None, seed: int, index: int, poses: int, size: int):
    """Pose ``index`` of a real capture (realism on, one texture), rendered alone (its shard)."""
    scene = SceneConfig(objects_set=objects) if objects else SceneConfig()
    make_tiny_capture(out, clean=False, poses=poses, textures=1, size=size, seed=seed, shard=(index, poses),
                      scene=scene)
    m = read_json(out / "manifest.json")
    p = m["poses"][0]
    return (read_image(out / p["blue"]), read_image(out / p["black"]), L.LabelMap.read(out / p["ground_truth"]),
            [PlacedObject.from_manifest(o) for o in p["objects"]], Camera.from_manifest(p["camera"]),
            Taxonomy.from_dict(m["taxonomy"]))


@pytest.fixture(scope="module")
def clipped_all_over(tmp_path_factory):
    return _one_pose(tmp_path_factory.mktemp("clip_all") / "cap", str(CLINIC), seed=106, index=4, poses=5,
                     size=160)


def test_the_render_holds_glare_beside_the_drip_chamber_on_a_screen_clipped_all_over(clipped_all_over):
    blue, black, gt, _, _, tax = clipped_all_over
    screen = gt.semantic == background_class(tax)
    bb, kb = blue[..., 2].astype(int), black[..., 2].astype(int)
    assert np.median(bb[screen]) >= 250  # the screen's own blue at its clip (255 less the noise)
    glare = screen & (kb > 120) & (bb - kb < 0.7 * np.median((bb - kb)[screen]))
    near = cv2.dilate((gt.semantic == tax.class_id("drip_chamber")).astype(np.uint8), np.ones((7, 7), np.uint8))
    assert glare.sum() > 1000 and (glare & near.astype(bool)).sum() > 20


def test_glare_on_a_screen_clipped_all_over_is_kept_out_of_the_drip_chamber(clipped_all_over):
    blue, black, gt, placed, camera, tax = clipped_all_over
    res = mask_pose(blue, black, placed, camera, MaskConfig(), np.random.default_rng(0), tax)
    chamber = tax.class_id("drip_chamber")
    pred, truth = res.labels.semantic == chamber, gt.semantic == chamber
    on_screen = int((pred & (gt.semantic == background_class(tax))).sum())
    # without the clip test the glare joins it (measured: 5,035 screen pixels on a 529-pixel chamber, IoU 0.09)
    off = mask_pose(blue, black, placed, camera, replace(MaskConfig(), clip_glare=False), np.random.default_rng(0), tax)
    assert ((off.labels.semantic == chamber) & (gt.semantic == background_class(tax))).sum() > truth.sum()
    assert on_screen < 0.1 * truth.sum()
    assert (pred & truth).sum() / (pred | truth).sum() >= 0.85  # measured 0.947
    # every instance: no region of screen light left (measured: 0 spurious, the vial beside it 0.93)
    for i in np.unique(res.labels.instance[res.labels.instance > 0]):
        region = res.labels.instance == i
        assert (gt.instance[region] == i).sum() >= 0.8 * region.sum()


def test_clipped_screen_finds_glare_on_a_screen_clipped_all_over_and_no_object_pixel(clipped_all_over):
    blue, black, gt, _, _, tax = clipped_all_over
    bb, kb = blue[..., 2].copy(), black[..., 2].copy()
    d = bb.astype(np.float32) - kb
    screen = gt.semantic == background_class(tax)
    seed = steps.drop_small(screen & (d > 0.9 * np.median(d[screen])), 40)
    clipped = clipped_screen(bb, kb, seed, min_region=4 * MaskConfig().scaled(160, 160).min_seed_area)
    assert clipped.sum() > 1000
    assert (clipped & ~screen).sum() <= 0.02 * clipped.sum()


@pytest.fixture(scope="module")
def film_beside_glare(tmp_path_factory):
    return _one_pose(tmp_path_factory.mktemp("film_glare") / "cap", None, seed=113, index=2, poses=4, size=320)


def test_a_film_beside_glare_on_a_screen_clipped_all_over_is_no_clipped_screen(film_beside_glare):
    blue, black, gt, placed, camera, tax = film_beside_glare
    bag = gt.semantic == L.TRANSFUSION_BAG
    bb, kb = blue[..., 2], black[..., 2]
    screen = gt.semantic == background_class(tax)
    assert np.median(bb[screen]) >= 250 and bag.sum() > 10000
    d = bb.astype(np.float32) - kb
    seed = steps.drop_small(screen & (d > 0.9 * np.median(d[screen])), 100)
    clipped = clipped_screen(bb, kb, seed, min_region=4 * MaskConfig().scaled(320, 320).min_seed_area)
    assert clipped.sum() > 2000  # the glare (measured: 6,275 pixels)
    # the lug strip beside it lies a level below the clip (with a tolerance of one level: 775 bag pixels)
    assert (clipped & bag).sum() <= 20
    res = mask_pose(blue, black, placed, camera, MaskConfig(), np.random.default_rng(0), tax)
    pred = res.labels.semantic == L.TRANSFUSION_BAG
    assert (pred & bag).sum() / (pred | bag).sum() >= 0.95  # measured 0.977; with that tolerance 0.81
