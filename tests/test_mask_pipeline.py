"""The mask pipeline on real tiny captures (MuJoCo renders, camera realism on and off).

The goals (object IoU >= 0.98, seal IoU >= 0.95) are for 480 x 480 images. An IoU loss comes from the
boundary, and at a fixed boundary error in pixels it grows with perimeter / area, i.e. as 1 / image side:
at side S the goal becomes 1 - (1 - goal) * 480 / S. The fixtures are 128 px, so the tests ask for the goals
scaled that way (0.925 for objects, 0.8125 for the seal); docs/mask.md reports the 480 px numbers.
The seal at 128 px with realism is a few dozen blurred pixels (its 10 mm nozzle is 2-3 px wide), so the
seal goal with realism is tested on a 256 px capture (scaled goal 0.906), and at 128 px on the clean one.
"""

from __future__ import annotations

import platform

import cv2
import numpy as np
import pytest

from monitorgen import labels as L
from monitorgen.geometry import Camera
from monitorgen.io import read_image, read_json
from monitorgen.mask import steps
from monitorgen.mask.config import MaskConfig
from monitorgen.mask.opacity import opacity
from monitorgen.mask.films import recover_films
from monitorgen.mask.instances import assign_instances, split_by_opacity
from monitorgen.mask.pipeline import mask_pose, retain_freed_memory
from monitorgen.mask.placed import FilmFootprint, PlacedObject, footprint
from monitorgen.mask.screen import screen_level, seed_from_half
from monitorgen.mask.shadows import cast_shadows


def scaled_goal(goal: float, side: int) -> float:
    return 1.0 - (1.0 - goal) * 480.0 / side


def _poses(capture):
    manifest = read_json(capture / "manifest.json")
    for p in manifest["poses"]:
        yield (p, read_image(capture / p["blue"]), read_image(capture / p["black"]),
               L.LabelMap.read(capture / p["ground_truth"]),
               [PlacedObject.from_manifest(o) for o in p["objects"]], Camera.from_manifest(p["camera"]))


def _run(capture, config=MaskConfig()):
    inter, union = {}, {}
    found = visible = 0
    for _, blue, black, gt, placed, camera in _poses(capture):
        res = mask_pose(blue, black, placed, camera, config, np.random.default_rng(0))
        pred = res.labels
        for key, a, b in [(("class", c), pred.semantic == c, gt.semantic == c) for c in L.THING_IDS] + \
                         [(("part", p), pred.part == p, gt.part == p) for p in (L.SEAL,)]:
            inter[key] = inter.get(key, 0) + int((a & b).sum())
            union[key] = union.get(key, 0) + int((a | b).sum())
        for c in L.THING_IDS:
            for i in np.unique(gt.instance[(gt.semantic == c) & (gt.instance > 0)]):
                visible += 1
                g = (gt.semantic == c) & (gt.instance == i)
                p = (pred.semantic == c) & (pred.instance == i)
                found += int((g & p).sum() / max(1, (g | p).sum()) >= 0.5)
    iou = {k: inter[k] / union[k] for k in union if union[k]}
    return iou, found, visible


def test_realistic_capture_reaches_the_scaled_object_goals_and_finds_every_instance(tiny_capture):
    side = read_json(tiny_capture / "manifest.json")["image_size"][0]
    iou, found, visible = _run(tiny_capture)
    goal = scaled_goal(0.98, side)
    classes = {k[1]: v for k, v in iou.items() if k[0] == "class"}
    assert classes, "the fixture shows no objects"
    for c, v in classes.items():
        assert v >= goal, f"{L.SEMANTIC_CLASSES[c]} IoU {v:.4f} < {goal:.4f}"
    assert visible > 0 and found == visible


def test_realistic_256_px_capture_reaches_the_scaled_seal_and_object_goals(capture_256):
    side = read_json(capture_256 / "manifest.json")["image_size"][0]
    iou, found, visible = _run(capture_256)
    assert ("part", L.SEAL) in iou, "the fixture shows no seal"
    assert iou[("part", L.SEAL)] >= scaled_goal(0.95, side)
    for k, v in iou.items():
        if k[0] == "class":
            assert v >= scaled_goal(0.98, side), f"{L.SEMANTIC_CLASSES[k[1]]} IoU {v:.4f}"
    assert found == visible


def test_clean_capture_reaches_the_scaled_seal_goal(tiny_capture_clean):
    side = read_json(tiny_capture_clean / "manifest.json")["image_size"][0]
    iou, found, visible = _run(tiny_capture_clean)
    assert ("part", L.SEAL) in iou, "the fixture shows no seal"
    assert iou[("part", L.SEAL)] >= scaled_goal(0.95, side)
    assert all(v >= scaled_goal(0.98, side) for k, v in iou.items() if k[0] == "class")
    assert found == visible


def test_footprints_from_the_manifest_cover_the_objects_ground_truth(tiny_capture):
    for _, blue, _, gt, placed, camera in _poses(tiny_capture):
        for obj in placed:
            g = (gt.semantic == obj.class_id) & (gt.instance == obj.instance)
            if g.any():
                assert (g & footprint(obj, camera, margin=2)).sum() >= 0.98 * g.sum()


def test_classes_come_from_the_manifest_not_the_pixels(tiny_capture):
    # Swap the classes the robot says it placed: the same regions must come out with the swapped classes.
    p, blue, black, gt, placed, camera = next(_poses(tiny_capture))
    swapped = [PlacedObject(L.BOTTLE if o.class_id != L.BOTTLE else L.MEDICAL_BAG, o.instance, o.position,
                            o.quat_wxyz, o.half_extent) for o in placed]
    a = mask_pose(blue, black, placed, camera, MaskConfig(), np.random.default_rng(0)).labels
    b = mask_pose(blue, black, swapped, camera, MaskConfig(), np.random.default_rng(0)).labels
    assert np.array_equal(a.instance, b.instance)
    for o, s in zip(placed, swapped):
        m = a.instance == o.instance
        if m.any():
            assert (a.semantic[m] == o.class_id).all() and (b.semantic[m] == s.class_id).all()


def test_quantisers_agree_and_the_result_is_deterministic(tiny_capture):
    _, blue, black, _, placed, camera = next(_poses(tiny_capture))
    run = lambda q, seed: mask_pose(blue, black, placed, camera, MaskConfig(quantiser=q),
                                    np.random.default_rng(seed))
    a, b = run("histogram", 3), run("histogram", 3)
    assert np.array_equal(a.labels.encode(), b.labels.encode()) and np.array_equal(a.alpha, b.alpha)
    k = run("kmeans", 3)
    assert (k.labels.semantic == a.labels.semantic).mean() > 0.995


def test_labels_hardly_depend_on_the_quantisers_random_start(capture_256):
    # A stray "screen" speck inside an object once let the level fit eat the object for one seed only.
    _, blue, black, gt, placed, camera = next(_poses(capture_256))
    runs = [mask_pose(blue, black, placed, camera, MaskConfig(), np.random.default_rng(s)).labels.semantic
            for s in range(4)]
    for r in runs[1:]:
        assert (r == runs[0]).mean() > 0.998


def test_matte_is_an_opacity_in_0_1_and_zero_away_from_objects(tiny_capture):
    _, blue, black, gt, placed, camera = next(_poses(tiny_capture))
    res = mask_pose(blue, black, placed, camera, MaskConfig(), np.random.default_rng(0))
    assert res.alpha.dtype == np.float32 and res.alpha.min() >= 0 and res.alpha.max() <= 1
    objects = cv2.dilate((res.labels.semantic >= 2).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert (res.alpha[~objects] == 0).all()
    assert res.alpha[gt.semantic >= 2].mean() > 0.2


def test_mismatched_frames_are_refused(tiny_capture):
    _, blue, black, _, placed, camera = next(_poses(tiny_capture))
    with pytest.raises(ValueError):
        mask_pose(blue, black[:-1], placed, camera, MaskConfig(), np.random.default_rng(0))


def test_level_seed_at_half_resolution_is_the_full_resolution_erosion():
    rng = np.random.default_rng(3)
    half = cv2.GaussianBlur(rng.random((30, 40)).astype(np.float32), (0, 0), 1.5) > 0.5
    half[0, :] = True  # screen at the frame's edge: outside counts as screen for the erosion
    full = cv2.resize(half.view(np.uint8), (80, 60), interpolation=cv2.INTER_NEAREST)
    cross = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    eroded = cv2.erode(full, cross).astype(bool)
    assert np.array_equal(seed_from_half(half, 1), eroded)
    # Regions sized in full-resolution pixels: the same regions survive as at full resolution.
    for min_area in (20, 60, 200):
        assert np.array_equal(seed_from_half(half, min_area), steps.drop_small(eroded, min_area))


def test_retain_freed_memory_is_idempotent_and_on_glibc_only():
    glibc = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"
    assert retain_freed_memory() is glibc
    assert retain_freed_memory() is glibc


def _glare_pair(film: bool):
    """A 128 px pair: the screen level sinks under a glare spot; with ``film``, a nearly clear film (opacity
    0.02 -> 0.12 across it, soft edges) fills the box [40:88, 34:94] under the spot."""
    h = w = 128
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    spot = np.exp(-((yy - 64) ** 2 + (xx - 64) ** 2) / (2 * 30.0 ** 2))
    light = 20 + 40 * spot
    box = np.zeros((h, w), bool)
    box[40:88, 34:94] = True
    film_alpha = np.zeros((h, w), np.float32)
    if film:
        film_alpha[box] = np.broadcast_to(np.linspace(0.02, 0.12, 60, dtype=np.float32), (48, 60)).ravel()
        film_alpha = cv2.GaussianBlur(film_alpha, (0, 0), 1.5)
    black = np.repeat(np.clip(np.rint(light), 0, 255).astype(np.uint8)[..., None], 3, axis=2)
    blue = black.copy()
    blue[..., 2] = np.clip(np.rint(light + 200 * (1 - 0.15 * spot) * (1 - film_alpha)), 0, 255).astype(np.uint8)
    screen = (yy - 64) ** 2 + (xx - 64) ** 2 > 50 ** 2  # the glare washed the rest out of the HSV range
    return blue, black, box, screen


@pytest.mark.parametrize("film", [True, False])
def test_recover_films_finds_a_film_under_glare_and_leaves_a_bare_box_corner(film):
    blue, black, box, screen = _glare_pair(film)
    cfg = MaskConfig().scaled(128, 128)
    level, background = screen_level(blue, black, screen, cfg.opacity_screen_sigma,
                                     iterations=cfg.opacity_iterations, reject=cfg.opacity_reject,
                                     return_background=True)
    alpha = opacity(blue, black, level)
    inner = cv2.erode(box.view(np.uint8), np.ones((9, 9), np.uint8)).view(bool)
    assert background[inner].mean() > 0.5  # the growth took the box (film or not) for screen
    core = cv2.erode(box.view(np.uint8), np.ones((5, 5), np.uint8)).view(bool)
    near = cv2.dilate(box.view(np.uint8), np.ones((7, 7), np.uint8)).view(bool)
    fp = FilmFootprint(slice(0, 128), slice(0, 128), core, box, near)
    found = recover_films(blue, black, blue, black, screen, screen, alpha, background, [fp], cfg)
    if film:
        # The film's rim dims the screen at the box's edge: found, its opacity (median 0.07) restored.
        assert found is not None and found[core].all()
        assert np.median(alpha[inner]) > 0.06
        assert not background[core].any()
    else:
        # Bare screen under the same glare: no step at the box's edge, nothing changes.
        assert found is None
        assert np.median(alpha[inner]) < 0.01


@pytest.mark.parametrize("dims_black", [True, False])
def test_cast_shadows_drops_a_faint_region_darker_than_the_screen_light_and_keeps_a_film(dims_black):
    # A faint region (opacity 0.12) next to an opaque object: a cast shadow on the screen dims the black
    # frame's light below the screen's (own light < 0), a film adds its own light (own light > 0).
    rng = np.random.default_rng(0)
    cfg = MaskConfig().scaled(128, 128)
    alpha = np.zeros((128, 128), np.float32)
    alpha[30:90, 20:60] = 0.8
    alpha[30:90, 60:75] = 0.12
    own = rng.normal(0.0, 1.5, alpha.shape).astype(np.float32)
    own[30:90, 20:60] += 30.0
    own[30:90, 60:75] += -6.0 if dims_black else 6.0
    candidate = alpha >= 0.08
    shadow = cast_shadows(candidate, alpha, own, cfg)
    assert not shadow[30:90, 20:60].any()  # the opaque object is never a shadow
    if dims_black:
        assert shadow[30:90, 60:75].all() and not shadow[~candidate].any()
    else:
        assert not shadow.any()


def test_two_objects_whose_outlines_touch_are_split_along_their_placed_boxes():
    """Seed 21's pose 0: a pouch's blurred outline touched a transfusion bag's, the two made one region and
    the pouch took the bag's class. The region is split between the placed boxes it lies in."""
    size = 200
    K = np.array([[300.0, 0, 99.5], [0, 300.0, 99.5], [0, 0, 1]])
    down = np.diag([1.0, -1.0, -1.0])  # camera above the origin, looking down (OpenCV axes)
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = down, (0, 0, 0.5)
    camera = Camera(K, pose, size, size)
    quat = np.array([1.0, 0, 0, 0])
    a = PlacedObject(L.TRANSFUSION_BAG, 1, np.array([-0.047, 0, 0]), quat, np.array([0.045, 0.04, 0.005]))
    b = PlacedObject(L.MEDICAL_BAG, 2, np.array([0.047, 0, 0]), quat, np.array([0.045, 0.03, 0.005]))
    cfg = MaskConfig().scaled(size, size)
    boxes = [footprint(o, camera, 0) for o in (a, b)]
    objects = (boxes[0] | boxes[1]).astype(np.uint8)
    objects = cv2.dilate(objects, np.ones((5, 5), np.uint8)).view(bool)  # the blur joins them
    feet = np.zeros((size, size), np.uint8)
    for i, o in enumerate((a, b)):
        footprint(o, camera, cfg.footprint_margin, out=feet, value=i + 1)
    merged = assign_instances(objects, feet, [a, b], cfg)  # without the camera: one region, one owner
    assert merged.n == 1
    regions = assign_instances(objects, feet, [a, b], cfg, camera)
    assert regions.n == 2 and sorted(regions.owner[1:].tolist()) == [0, 1]
    owner_map = np.full((size, size), -1)
    owner_map[regions.window] = regions.owner[regions.comp]
    for k, box in enumerate(boxes):
        assert (owner_map[box] == k).mean() > 0.99
    assert [i.class_id for i in regions.instances([a, b])] == [L.TRANSFUSION_BAG, L.MEDICAL_BAG]


def test_split_by_opacity_gives_a_pouch_strip_under_a_slanted_bottles_box_back_to_the_pouch():
    h, w = 40, 60
    bottle_box = np.zeros((h, w), bool)
    bottle_box[:, :36] = True  # the bottle's tall box reaches over the pouch's side (columns 24-35)
    pouch_box = np.zeros((h, w), bool)
    pouch_box[:, 24:] = True
    alpha = np.full((h, w), 0.6, np.float32)
    alpha[:, :28] = 0.95  # the bottle ends at column 28; the pouch (0.6) starts there
    region = np.ones((h, w), bool)
    depth_rule = np.where(np.arange(w) < 34, 0, 1)[None, :].repeat(h, axis=0)[region]  # box 0 = bottle
    best = split_by_opacity(depth_rule, region, alpha, [bottle_box, pouch_box], 0.2, 20)
    owner = np.empty((h, w), int)
    owner[region] = best
    assert (owner[:, :28] == 0).all() and (owner[:, 28:] == 1).all()
    # objects of one opacity (two bags): the depth rule stands
    same = np.full((h, w), 0.6, np.float32)
    assert (split_by_opacity(depth_rule, region, same, [bottle_box, pouch_box], 0.2, 20) == depth_rule).all()
