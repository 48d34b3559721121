"""Labels without measured object poses (monitorgen.mask.poseless): the boxes from the outlines.

On the real tiny captures (MuJoCo renders, realism on): with only the classes present, every instance is
found with its class, at the placed-pose path's IoU within a small margin; the end of a bag's box (where its
seal prior lies) from the outline's own cues, on a real render of the keyless second bag design; plus the
parts on their own.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest
from conftest import make_tiny_capture

from monitorgen import labels as L
from monitorgen.config import SceneConfig
from monitorgen.formats.dataset import label_rng
from monitorgen.geometry import Camera
from monitorgen.io import read_image, read_json
from monitorgen.mask.config import ClassCue, MaskConfig
from monitorgen.mask.pipeline import mask_pose
from monitorgen.mask.placed import PlacedObject, footprint
from monitorgen.mask.poseless import (box_from_outline, classify, end_cue, label_without_poses,
                                      mask_pose_without_poses, outline_objects, outline_objects_as_placed,
                                      reach_beyond_frame, split_by_shape)
from monitorgen.mask.spec import ColourKey, ColourRange, Near, PartSpec, packaged_spec
from monitorgen.quality import match_instances


def _ious(pred: L.LabelMap, gt: L.LabelMap) -> dict[int, tuple[int, int]]:
    return {c: (int(((pred.semantic == c) & (gt.semantic == c)).sum()),
                int(((pred.semantic == c) | (gt.semantic == c)).sum())) for c in L.THING_IDS}


def test_without_poses_every_instance_is_found_with_its_class_near_the_placed_path(tiny_capture):
    totals = {"poseless": {}, "placed": {}}
    found = visible = spurious = 0
    for k, p in enumerate(read_json(tiny_capture / "manifest.json")["poses"]):
        blue, black = read_image(tiny_capture / p["blue"]), read_image(tiny_capture / p["black"])
        gt = L.LabelMap.read(tiny_capture / p["ground_truth"])
        camera = Camera.from_manifest(p["camera"])
        classes = sorted({L.SEMANTIC_CLASSES[o["class_id"]] for o in p["objects"]})
        poseless = mask_pose_without_poses(blue, black, camera, classes, MaskConfig(), np.random.default_rng(k))
        placed = mask_pose(blue, black, [PlacedObject.from_manifest(o) for o in p["objects"]], camera,
                           MaskConfig(), np.random.default_rng(k))
        g, f, s = match_instances(poseless.labels, gt)  # class-aware: a wrong class is not found
        found, visible, spurious = found + f, visible + g, spurious + s
        for name, res in (("poseless", poseless), ("placed", placed)):
            for c, (i, u) in _ious(res.labels, gt).items():
                a, b = totals[name].get(c, (0, 0))
                totals[name][c] = (a + i, b + u)
    assert visible > 0 and found == visible and spurious == 0
    for c, (i, u) in totals["placed"].items():
        if u:
            pi, pu = totals["poseless"][c]
            assert pi / pu >= i / u - 0.01, f"{L.SEMANTIC_CLASSES[c]}: poseless {pi / pu:.4f}, placed {i / u:.4f}"


def test_split_by_shape_parts_two_touching_discs_and_keeps_a_convex_region():
    m = np.zeros((80, 140), np.uint8)
    cv2.circle(m, (40, 40), 25, 1, -1)
    cv2.circle(m, (95, 40), 25, 1, -1)  # the two discs meet in a neck a few pixels wide
    cv2.rectangle(m, (60, 37), (75, 43), 1, -1)
    comp, n = split_by_shape(m.astype(bool), neck_px=6, min_area=50)
    assert n == 2
    assert comp[40, 30] != comp[40, 105] and comp[40, 30] > 0 and comp[40, 105] > 0
    one = np.zeros((80, 140), np.uint8)
    cv2.ellipse(one, (70, 40), (50, 25), 0, 0, 360, 1, -1)
    _, n1 = split_by_shape(one.astype(bool), neck_px=6, min_area=50)
    assert n1 == 1


def test_classify_takes_the_class_whose_cues_the_region_misses_least():
    cues = MaskConfig().class_cues
    assert classify({"median_alpha": 0.95, "p90_alpha": 1.0, "aspect": 2.6}, cues) == "bottle"
    assert classify({"median_alpha": 0.45, "p90_alpha": 0.7, "aspect": 1.6}, cues) == "medical_bag"
    assert classify({"median_alpha": 0.7, "p90_alpha": 0.97, "aspect": 1.7}, cues) == "transfusion_bag"
    two = (ClassCue("a", aspect=(1.0, 1.5)), ClassCue("b", aspect=(3.0, 5.0)))
    assert classify({"median_alpha": 0.5, "p90_alpha": 0.5, "aspect": 2.8}, two) == "b"


def test_box_from_outline_projects_back_onto_its_region(tiny_capture):
    p = read_json(tiny_capture / "manifest.json")["poses"][0]
    camera = Camera.from_manifest(p["camera"])
    region = np.zeros((camera.height, camera.width), bool)
    region[40:70, 30:90] = True
    box = box_from_outline(region, camera, L.BOTTLE, 1, MaskConfig().screen_plane_z_m, 0.0)
    foot = footprint(box, camera, 0)
    inter, union = (foot & region).sum(), (foot | region).sum()
    assert inter / union >= 0.9
    assert box.half_extent[0] >= box.half_extent[1]  # x along the long side


def test_outline_objects_as_placed_refuses_an_unknown_class_and_several_without_cues(tiny_capture):
    p = read_json(tiny_capture / "manifest.json")["poses"][0]
    blue, black = read_image(tiny_capture / p["blue"]), read_image(tiny_capture / p["black"])
    camera = Camera.from_manifest(p["camera"])
    for classes, cfg in ((["teapot"], MaskConfig()), (["bottle", "medical_bag"], MaskConfig(class_cues=()))):
        try:
            outline_objects_as_placed(blue, black, camera, classes, cfg, np.random.default_rng(0))
        except ValueError:
            continue
        raise AssertionError(f"{classes} accepted")


@pytest.fixture(scope="module")
def port_pose(tmp_path_factory):
    """bag_b's seed 113, pose 2 at 320 px: a bag whose port (nozzle and white cap) leaves a core of its own
    when the region is eroded by the neck disc."""
    out = make_tiny_capture(tmp_path_factory.mktemp("port") / "capture", clean=False, size=320, poses=6,
                            textures=1, seed=113, shard=(2, 6), scene=SceneConfig(objects_set="bag_b"))
    p = read_json(out / "manifest.json")["poses"][0]
    return (read_image(out / p["blue"]), read_image(out / p["black"]), L.LabelMap.read(out / p["ground_truth"]),
            Camera.from_manifest(p["camera"]), sorted({L.SEMANTIC_CLASSES[o["class_id"]] for o in p["objects"]}),
            len(p["objects"]))


def test_a_bags_own_port_is_no_second_object(port_pose):
    """The neck split cut the port off its bag (a core 7 px half-wide, the bag's 45): a spurious bag piece,
    and the bag's box, short of its port, put the seal's -x quarter on the chamber above it (seal 0.38).
    A core must be an object's body (``neck_min_body_mm``)."""
    blue, black, gt, camera, classes, n_objects = port_pose
    config = MaskConfig(parts=packaged_spec("bag_b"))
    seals = {}
    for body in (0.0, config.neck_min_body_mm):
        res = label_without_poses(blue, black, camera, classes, replace(config, neck_min_body_mm=body),
                                  label_rng(0, 2))[0]
        pm, gm = res.labels.part == L.SEAL, gt.part == L.SEAL
        seals[body] = float((pm & gm).sum() / (pm | gm).sum())
        pieces = len(np.unique(res.labels.instance[res.labels.instance > 0]))
        assert pieces == (n_objects + 1 if body == 0.0 else n_objects)
    # measured: 0.378 with the port cut off, 0.977 with it kept
    assert seals[0.0] < 0.6 and seals[config.neck_min_body_mm] >= 0.93


def test_split_by_shape_keeps_a_thin_part_beyond_a_neck():
    m = np.zeros((80, 160), np.uint8)
    cv2.circle(m, (50, 40), 30, 1, -1)  # a body 30 px half-wide
    cv2.rectangle(m, (78, 38), (110, 42), 1, -1)  # a tube 5 px wide
    cv2.circle(m, (118, 40), 9, 1, -1)  # its connector, a core of its own under the neck disc
    _, n_any = split_by_shape(m.astype(bool), neck_px=6, min_area=20)
    _, n_body = split_by_shape(m.astype(bool), neck_px=6, min_area=20, min_body_px=15)
    assert n_any == 2 and n_body == 1


@pytest.fixture(scope="module")
def cut_bag_pose(tmp_path_factory):
    """make train's pose 14 (seed 0 of 40 poses) at 240 px: a bag cut along its side by the frame, its cap
    in view, beside a bottle and a second bag."""
    out = make_tiny_capture(tmp_path_factory.mktemp("cut_bag") / "capture", clean=False, size=240, poses=40,
                            textures=1, seed=0, shard=(14, 40))
    p = read_json(out / "manifest.json")["poses"][0]
    return (read_image(out / p["blue"]), read_image(out / p["black"]), L.LabelMap.read(out / p["ground_truth"]),
            Camera.from_manifest(p["camera"]), p["objects"])


def test_a_bag_cut_by_the_frame_keeps_its_class(cut_bag_pose):
    """The piece in view holds the bag's opaque chambers and cap, not its film margin on the cut side:
    median 0.86, 90th percentile 0.98, aspect 2.5, a bottle's by those cues; its 10th percentile (the
    film margin left, 0.38; bottles 0.72-0.88) is a bag's."""
    blue, black, gt, camera, objects = cut_bag_pose
    classes = sorted({o["class"] for o in objects})
    no_p10 = tuple(replace(c, p10_alpha=(0.0, 1.0)) for c in MaskConfig().class_cues)
    for cues, cut_bag_as in ((no_p10, L.BOTTLE), (MaskConfig().class_cues, L.TRANSFUSION_BAG)):
        res = label_without_poses(blue, black, camera, classes, replace(MaskConfig(), class_cues=cues),
                                  label_rng(0, 0))[0]
        for o in objects:
            truth = (gt.semantic == o["class_id"]) & (gt.instance == o["instance"])
            labelled = np.bincount(res.labels.semantic[truth], minlength=5)
            cut = truth[:, -1].any() and o["class_id"] == L.TRANSFUSION_BAG
            assert labelled.argmax() == (cut_bag_as if cut else o["class_id"]), (o["class"], labelled.tolist())
            assert labelled.max() >= 0.95 * truth.sum()


# --- the end of a box from the outline's own cues -------------------------------------------------------------


@pytest.fixture(scope="module")
def bag_b_192(tmp_path_factory):
    """2 poses at 192 px of the second bag design (no colour key on its seal; seed 3: the outlines' arbitrary
    sign puts the seal's end prior on the wrong end of 2 of its 3 bags)."""
    return make_tiny_capture(tmp_path_factory.mktemp("bag_b_192") / "capture", clean=False, size=192, poses=2,
                             textures=1, seed=3, scene=SceneConfig(objects_set="bag_b"))


def test_a_keyless_seal_end_is_read_from_opacity_and_the_seal_follows(bag_b_192):
    config = MaskConfig(parts=packaged_spec("bag_b"))
    decided, sums = 0, {"poseless": [0, 0], "placed": [0, 0]}
    for k, p in enumerate(read_json(bag_b_192 / "manifest.json")["poses"]):
        blue, black = read_image(bag_b_192 / p["blue"]), read_image(bag_b_192 / p["black"])
        camera, gt = Camera.from_manifest(p["camera"]), L.LabelMap.read(bag_b_192 / p["ground_truth"])
        classes = sorted({L.SEMANTIC_CLASSES[o["class_id"]] for o in p["objects"]})
        truth = [PlacedObject.from_manifest(o) for o in p["objects"] if o["class_id"] == L.TRANSFUSION_BAG]
        boxes, told = outline_objects(blue, black, camera, classes, config, label_rng(0, k))
        for t in told:
            assert t.class_name == "transfusion_bag" and t.part.endswith("seal") and t.cue in ("opacity", "none")
            if t.cue == "none":
                continue
            box = boxes[t.box - 1]
            bag = min(truth, key=lambda o: np.linalg.norm(o.position[:2] - box.position[:2]))
            assert (box.rotation @ [1, 0, 0]) @ (bag.rotation @ [1, 0, 0]) > 0  # its -x end is the seal's
            decided += 1
        placed = [PlacedObject.from_manifest(o) for o in p["objects"]]
        for name, res in (("poseless", label_without_poses(blue, black, camera, classes, config, label_rng(0, k))[0]),
                          ("placed", mask_pose(blue, black, placed, camera, config, label_rng(0, k)))):
            pm, gm = res.labels.part == L.SEAL, gt.part == L.SEAL
            sums[name][0] += int((pm & gm).sum())
            sums[name][1] += int((pm | gm).sum())
    assert decided >= 3
    poseless, placed = (i / u for i, u in (sums["poseless"], sums["placed"]))
    assert placed > 0.8 and poseless >= placed - 0.01, (poseless, placed)


def _seal(key: bool) -> PartSpec:
    return PartSpec("seal", alpha=(0.9, 1.0), key=ColourKey(ColourRange(hue=(100, 130)), min_pixels=5) if key
                    else None, near=Near((0.085, 0.0, 0.006), 18.0))


def test_end_cue_reads_the_key_then_the_frame_and_says_when_neither_tells():
    def bag(cx):
        m = np.zeros((80, 200), np.uint8)
        cv2.ellipse(m, (cx, 40), (50, 15), 0, 0, 360, 1, -1)
        return m.astype(bool)

    region, alpha = bag(100), np.full((80, 200), 0.95, np.float32)
    key = np.zeros_like(region)
    key[37:43, 140:146] = True  # the cap at the right end
    point, cue = end_cue(region, alpha, key, _seal(True))
    assert cue == "key" and point[0] > 130
    point, cue = end_cue(region, alpha, np.zeros_like(region), _seal(True))  # no key, nothing cut
    assert (point, cue) == (None, "none")
    cut = bag(30)  # the left end beyond the frame
    point, cue = end_cue(cut, alpha, np.zeros_like(cut), _seal(True))
    assert cue == "frame" and point[0] == 0
    both = np.zeros((80, 90), bool)
    both[30:50, :] = True  # cut at both ends: no end tells
    assert end_cue(both, alpha[:, :90], np.zeros_like(both), _seal(True)) == (None, "none")
    opaque = alpha.copy()
    opaque[:, 50:70] = 0.99  # a keyless part: the most opaque pixels at the left end
    point, cue = end_cue(region, opaque, None, _seal(False))
    assert cue == "opacity" and point[0] < 70
    assert end_cue(region, alpha, None, _seal(False)) == (None, "none")  # evenly opaque: no end


def test_the_frame_cue_leaves_out_a_side_the_outline_runs_along():
    alpha = np.full((80, 200), 0.95, np.float32)
    lying = np.zeros((80, 200), bool)
    lying[50:, 80:] = True  # along the frame's bottom edge, its right end beyond the right edge
    point, cue = end_cue(lying, alpha, np.zeros_like(lying), _seal(True))
    assert cue == "frame" and point[0] == 199
    squat = np.zeros((80, 200), bool)
    squat[40:, 160:] = True  # a short piece: its axis may lie across the object, every side counts
    assert end_cue(squat, alpha, np.zeros_like(squat), _seal(True)) == (None, "none")


def test_a_box_the_frame_cut_reaches_beyond_it_from_its_far_end():
    yaw = np.pi / 3
    piece = PlacedObject(2, 1, np.array([0.1, 0.2, 0.04]), np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]),
                         np.array([0.05, 0.04, 0.002]))
    for end in (1.0, -1.0):
        grown = reach_beyond_frame(piece, end, 0.085)
        far = piece.position - end * 0.05 * piece.rotation[:, 0]  # the end the frame did not cut
        assert np.allclose(grown.position - end * 0.085 * grown.rotation[:, 0], far)
        assert np.allclose(grown.half_extent, [0.085, 0.04, 0.002]) and np.allclose(grown.quat_wxyz, piece.quat_wxyz)
        # the near point (85 mm from the centre, toward the cut end) now lies beyond the piece
        tip = grown.position + end * 0.085 * grown.rotation[:, 0]
        assert np.linalg.norm(tip - far) == pytest.approx(0.17)
    assert reach_beyond_frame(piece, 1.0, 0.03) is piece  # long enough already
