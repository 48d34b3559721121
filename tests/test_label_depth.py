"""monitorgen.label_depth (variant A): each step on a constructed point cloud, the k-NN projection on a known
case, one pose end to end on a constructed depth image, the command on a real tabletop capture, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from monitorgen import labels as L
from monitorgen.cli import main
from monitorgen.geometry import project
from monitorgen.label_depth import steps as S
from monitorgen.label_depth.pipeline import LabelDepthConfig, label_pose
from monitorgen.label_depth.pointcloud import from_depth


def _table_with_boxes(rng, boxes, n_table=20000, noise=0.0005):
    """Points of a 0.4 m square table (z ~ 0) and of box tops/sides: boxes = [(x0, y0, x1, y1, height)]."""
    table = np.c_[rng.uniform(-0.2, 0.2, (n_table, 2)), rng.normal(0, noise, n_table)]
    inside = np.zeros(n_table, bool)
    parts = []
    for x0, y0, x1, y1, h in boxes:
        inside |= (table[:, 0] > x0) & (table[:, 0] < x1) & (table[:, 1] > y0) & (table[:, 1] < y1)
        n = int((x1 - x0) * (y1 - y0) / 0.16 * n_table)
        parts.append(np.c_[rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), h + rng.normal(0, noise, n)])
    table = table[~inside]
    pts = np.concatenate([table] + parts)
    truth = np.concatenate([np.full(len(table), -1)] + [np.full(len(p), i) for i, p in enumerate(parts)])
    return pts, truth


def test_morphological_filter_separates_objects_from_the_table():
    rng = np.random.default_rng(0)
    pts, truth = _table_with_boxes(rng, [(-0.1, -0.05, 0.0, 0.05, 0.015), (0.05, 0.0, 0.16, 0.1, 0.008)])
    ground = S.progressive_morphological_filter(pts)
    assert ground[truth == -1].mean() > 0.99
    assert (~ground[truth >= 0]).mean() > 0.97
    # A 2 mm sheet stays below dh_0 (3 mm): flat parts are invisible to the filter (a documented limit).
    pts, truth = _table_with_boxes(rng, [(-0.1, -0.05, 0.0, 0.05, 0.002)])
    assert S.progressive_morphological_filter(pts)[truth >= 0].mean() > 0.9


def test_ransac_plane_ignores_outliers_and_takes_back_table_points():
    rng = np.random.default_rng(1)
    xy = rng.uniform(-0.2, 0.2, (5000, 2))
    z = 0.02 * xy[:, 0] - 0.01 * xy[:, 1] + 0.005 + rng.normal(0, 0.0005, 5000)
    out = rng.random(5000) < 0.3
    z[out] += rng.uniform(0.01, 0.05, out.sum())
    pts = np.c_[xy, z]
    plane = S.fit_table_plane(pts, 0.002, rng=rng)
    assert np.allclose(plane, [0.02, -0.01, 0.005], atol=1e-3)
    h = S.height_above_plane(pts, plane)
    assert (h[~out] < 0.002).mean() > 0.99 and (h[out] > 0.009).all()


def test_euclidean_clusters_split_objects_drop_noise_and_assign_ambiguous_points():
    rng = np.random.default_rng(2)
    a = np.c_[rng.uniform(0, 0.05, (800, 2)), rng.uniform(0.006, 0.009, 800)]  # a low box
    b = np.c_[rng.uniform(0.1, 0.15, (800, 2)), np.full(800, 0.02)]
    noise = np.array([[0.3, 0.3, 0.02], [0.3, 0.31, 0.02]])  # a two-point speckle
    low_a = np.c_[rng.uniform(0.0, 0.05, (50, 1)), np.full((50, 1), -0.002), np.full((50, 1), 0.004)]
    low_far = np.array([[0.07, 0.3, 0.004]])  # low and near no object
    pts = np.concatenate([a, b, noise, low_a, low_far])
    height = pts[:, 2]
    objects = np.ones(len(pts), bool)
    c = S.euclidean_clusters(pts, objects, height, tolerance=0.006, min_points=30, core_height=0.005)
    ca, cb = c[:800], c[800:1600]
    assert len(set(ca)) == 1 and len(set(cb)) == 1 and ca[0] != cb[0] and ca[0] >= 0 and cb[0] >= 0
    assert (c[1600:1602] == S.TABLE_CLUSTER).all()
    assert (c[1602:1652] == ca[0]).all()
    assert c[-1] == S.TABLE_CLUSTER


def test_knn_projection_on_a_known_case():
    v, u = np.mgrid[0:10, 0:10]
    uv = np.c_[u.ravel(), v.ravel()].astype(float)
    labels = np.where(uv[:, 0] < 5, 1, 2)
    keep = ~((uv[:, 0] == 2) & (uv[:, 1] == 4))  # pixel (u=2, v=4) has no point
    img = S.knn_pixel_labels(uv[keep], labels[keep], (10, 10), k=5)
    assert img[4, 2] == 1  # filled by its neighbours' vote
    assert (img[:, :5] == 1).all() and (img[:, 5:] == 2).all()
    # k = 1 is the nearest projected point; an isolated wrong label survives it but not a 5-vote.
    labels2 = labels.copy()
    labels2[(uv[:, 0] == 7) & (uv[:, 1] == 7)] = 1
    assert S.knn_pixel_labels(uv, labels2, (10, 10), k=1)[7, 7] == 1
    assert S.knn_pixel_labels(uv, labels2, (10, 10), k=5)[7, 7] == 2
    # Only the query pixels are labelled.
    q = np.zeros((10, 10), bool)
    q[0, 0] = True
    only = S.knn_pixel_labels(uv, labels, (10, 10), k=3, query=q)
    assert only[0, 0] == 1 and only.sum() == 1


def test_colour_thresholds_and_outline_fill():
    cols = np.array([[64, 115, 230], [209, 140, 61], [200, 200, 200], [230, 20, 40]], np.uint8)
    assert S.hsv_in_range(cols, (100, 130), (90, 255)).tolist() == [True, False, False, False]
    assert S.hsv_in_range(cols, (4, 30), (60, 255), (40, 255)).tolist() == [False, True, False, False]
    assert S.hsv_in_range(cols, (170, 190), (90, 255)).tolist() == [False, False, False, True]  # hue wraps
    ring = np.zeros((40, 40), bool)
    ring[10:30, 10:30] = True
    ring[14:26, 14:26] = False
    ring[20, 10:30] = False  # a see-through slit
    filled = S.fill_outline(ring, close_px=2)
    assert filled[10:30, 10:30].all() and not filled[:8].any()


def _look_down(z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # OpenCV camera looking down -z of the world
    T[:3, 3] = (0.0, 0.0, z)
    return T


def test_label_pose_end_to_end_on_a_constructed_depth_image():
    n = 160
    K = np.array([[200.0, 0, (n - 1) / 2], [0, 200.0, (n - 1) / 2], [0, 0, 1]])
    T = _look_down(0.4)
    depth = np.full((n, n), 0.4)
    # A 0.08 x 0.05 x 0.02 m box centred at (0.03, 0.0): its top is 0.38 m from the camera.
    pts = from_depth(depth, K, T).points
    inside = (np.abs(pts[:, 0] - 0.03) < 0.04) & (np.abs(pts[:, 1]) < 0.025)
    depth.ravel()[inside] = 0.38
    holes = np.random.default_rng(0).random((n, n)) < 0.2
    depth[holes & (depth < 0.39)] = 0.4  # see-through returns of the table inside the box
    rgb = np.full((n, n, 3), 120, np.uint8)
    placed = [{"class_id": L.BOTTLE, "instance": 1, "position": [0.03, 0.0, 0.0], "quat_wxyz": [1, 0, 0, 0],
               "half_extent": [0.04, 0.025, 0.01]}]
    res = label_pose(depth.astype(np.float32), rgb, K, T, placed, LabelDepthConfig(), np.random.default_rng(0))
    uv, _ = project(pts[inside], K, T)
    truth = np.zeros((n, n), bool)
    truth[np.rint(uv[:, 1]).astype(int), np.rint(uv[:, 0]).astype(int)] = True
    got = res.labels.semantic == L.BOTTLE
    assert (got & truth).sum() / (got | truth).sum() > 0.9
    assert set(np.unique(res.labels.instance[got])) == {1}
    assert (res.labels.semantic[~got] == L.TABLE).all()


@pytest.fixture(scope="module")
def tabletop_captures(tmp_path_factory):
    from conftest import make_tiny_capture

    from monitorgen.depth_sensor import REALSENSE_D435

    root = tmp_path_factory.mktemp("tabletop")
    with_sensor = make_tiny_capture(root / "sensor", clean=True, cell="tabletop", depth_sensor=REALSENSE_D435,
                                    size=96, poses=2, textures=1, seed=4)
    without = make_tiny_capture(root / "clean", clean=True, cell="tabletop", size=64, poses=1, textures=1)
    return with_sensor, without


def test_label_depth_writes_a_dataset_that_quality_reads(tabletop_captures, tmp_path):
    capture, _ = tabletop_captures
    out = tmp_path / "ds"
    r = CliRunner().invoke(main, ["label-depth", str(capture), "--out", str(out)])
    assert r.exit_code == 0, r.output
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["format"] == "monitorgen-dataset" and meta["mask_config"]["labeller"].startswith("label-depth")
    assert len(meta["images"]) >= 1 and (out / meta["images"][0]["label"]).is_file()
    q = json.loads((out / "quality.json").read_text())
    assert q["poses"] == len({im["pose"] for im in meta["images"]})
    # Same command again: resumed, same labels.
    before = (out / meta["images"][0]["label"]).read_bytes()
    r2 = CliRunner().invoke(main, ["label-depth", str(capture), "--out", str(out), "--no-quality"])
    assert r2.exit_code == 0 and "already done" in r2.output
    assert (out / meta["images"][0]["label"]).read_bytes() == before


@pytest.mark.parametrize("which", ["monitor", "no_sensor", "no_depth", "no_rgb"])
def test_bad_input_one_line_exit_2_nothing_written(which, tabletop_captures, tiny_capture, tmp_path):
    import shutil

    if which == "monitor":
        capture, expected = tiny_capture, "monitor scene"
    elif which == "no_sensor":
        capture, expected = tabletop_captures[1], "no sensor depth"
    else:
        capture = tmp_path / "cap"
        shutil.copytree(tabletop_captures[0], capture)
        m = json.loads((capture / "manifest.json").read_text())
        for p in m["poses"]:
            if which == "no_depth":
                p.pop("depth_sensor")
                p.pop("depth")
            else:
                p["textured"] = []
        (capture / "manifest.json").write_text(json.dumps(m))
        expected = "no sensor depth" if which == "no_depth" else "no pose has an RGB frame"
    out = tmp_path / "ds"
    r = CliRunner().invoke(main, ["label-depth", str(capture), "--out", str(out)])
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error:") and expected in lines[0], r.output
    assert not out.exists()


def test_thin_parts_join_the_bag_they_touch_and_nothing_else():
    rng = np.random.default_rng(3)
    shape = (60, 60)
    v, u = np.mgrid[0:60, 0:60]
    pixels = np.c_[u.ravel(), v.ravel()]
    # Table at 0 +- 1 mm quantisation noise; a 1.2 mm rim strip beside a bag (cols 20-29), and a lone 1.2 mm patch.
    height = rng.choice([-0.001, 0.0, 0.001], size=shape, p=[0.2, 0.6, 0.2])
    rim = (u >= 30) & (u < 38) & (v >= 10) & (v < 50)
    lone = (u >= 48) & (u < 56) & (v >= 5) & (v < 12)
    height[rim | lone] = rng.choice([0.001, 0.002], size=(rim | lone).sum(), p=[0.8, 0.2])
    mean = S.smoothed_height_image(pixels, height.ravel(), shape, window=5)
    thin = mean > 0.0003
    assert thin[rim & (u >= 32) & (u < 36) & (v >= 12) & (v < 48)].mean() > 0.95
    assert thin[(u < 15)].mean() < 0.05  # the table's mean stays below
    bag = (u >= 20) & (u < 30) & (v >= 10) & (v < 50)
    grown = S.grow_thin_parts(bag, thin, grow_px=15)
    assert (grown & rim).sum() > 0.8 * rim.sum()
    assert not (grown & lone).any()  # too far away and not connected
    assert not (grown & bag).any()


def test_parts_from_the_spec_cues_and_their_finish():
    from monitorgen.label_depth.pipeline import FALLBACK_RULES, finish_parts, label_parts

    rules = FALLBACK_RULES[L.TRANSFUSION_BAG]
    placed = {"position": [0.0, 0.0, 0.0], "quat_wxyz": [1, 0, 0, 0]}
    # Points in the bag's frame: a blue cap at the seal end, white nozzle and a table-coloured (clear) film in
    # the near disc, a brown chamber in the middle, grey foil elsewhere.
    pts = np.array([[0.1, 0.0, 0.01], [0.08, 0.0, 0.008], [0.075, 0.012, 0.012], [0.0, 0.0, 0.015],
                    [0.004, 0.0, 0.015], [-0.04, 0.03, 0.015]])
    cols = np.array([[60, 110, 225], [235, 235, 240], [150, 110, 80], [200, 135, 60], [205, 140, 62],
                     [170, 175, 180]], np.uint8)
    parts = label_parts(cols, pts, placed, rules, tolerance=0.006)
    assert parts.tolist() == [L.SEAL, L.SEAL, L.OTHER, L.CENTER, L.CENTER, L.OTHER]
    # Finish: the centre's holes filled and grown by grow_mm into the rest part, never into the seal.
    part = np.full((40, 40), L.OTHER, np.uint8)
    part[10:30, 15:25] = L.CENTER
    part[18:21, 18:21] = L.OTHER  # a hole
    part[10:30, 30:34] = L.SEAL
    region = np.ones((40, 40), bool)
    finish_parts(part, region, rules, L.OTHER, px_per_m=1000.0)  # 2.25 mm -> 2 px
    assert (part[18:21, 18:21] == L.CENTER).all()
    assert (part[10:30, 13:15] == L.CENTER).all() and (part[10:30, 12] == L.OTHER).all()
    assert (part[10:30, 30:34] == L.SEAL).all()
