"""monitorgen.refraction on real MuJoCo renders: the screen map, a slab's shift against Snell's law, and the
capture and the test sets with ``refraction`` on (ground truth untouched, same seed same bytes)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from monitorgen import testsets as TS
from monitorgen.capture import run_capture
from monitorgen.config import CaptureConfig, ViewpointConfig
from monitorgen.errors import MonitorgenError
from monitorgen.realism import RealismConfig
from monitorgen.refraction import Refractor, index_table, refract_directions, sample
from monitorgen.render import SceneRenderer, intrinsics, world_T_camera
from monitorgen.scene import Placement, SceneDescription
from monitorgen.scene.builder import build_scene
from monitorgen.scene.objectset import load_object_set
from monitorgen.viewpoints import ViewpointSampler

SIZE = 128
HALF = (0.035, 0.035, 0.02)
"""The slab's half sizes, metres: 4 cm thick, resting on the screen."""
INDEX = 1.5

SLAB_SET = f'''format = "monitorgen-objects"
version = 1
stuff = ["table"]
[classes.slab]
[materials.acrylic]
rgba = [0.9, 0.95, 1.0, 0.3]
refractive_index = {INDEX}
[materials.clear_fluid]
rgba = [0.6, 0.7, 0.8, 0.1]
[[models]]
name = "slab"
class = "slab"
geoms = [{{ name = "block", kind = "box", size = {list(HALF)}, pos = [0.0, 0.0, {HALF[2]}], material = "acrylic" }}]
'''


@pytest.fixture(scope="module")
def slab(tmp_path_factory):
    """A transparent 7 x 7 x 4 cm slab on the monitor, seen from 0.3 m at 60 degrees elevation."""
    path = tmp_path_factory.mktemp("slab") / "slab.toml"
    path.write_text(SLAB_SET)
    objects = load_object_set(str(path))
    scene = build_scene(SceneDescription(pool=objects.train_pool(), image_size=SIZE))
    renderer = SceneRenderer(scene, SIZE, SIZE, shadows=False)
    sampler = ViewpointSampler(scene, ViewpointConfig(distance=(0.3, 0.3), elevation=(60, 60), azimuth=(30, 30),
                                                      roll_jitter=0), SIZE, SIZE)
    view = sampler.sample(np.random.default_rng(0))
    data = scene.make_data()
    c = scene.screen.centre
    scene.pose_scene(data, view.joint_angles, [Placement(0, 1, (float(c[0]), float(c[1]), float(c[2])), 0.3)])
    renderer.set_screen_emission(1.0)
    renderer.update(data)
    yield objects, scene, renderer, data
    renderer.close()


def _pattern(shape, seed=0, sigma=3.0) -> np.ndarray:
    """A smooth random colour texture (features of a few texels), full contrast."""
    noise = np.random.default_rng(seed).uniform(0, 1, shape).astype(np.float32)
    smooth = cv2.GaussianBlur(noise, (0, 0), sigma)
    lo, hi = smooth.min(axis=(0, 1)), smooth.max(axis=(0, 1))
    return np.round(255 * (smooth - lo) / (hi - lo)).astype(np.uint8)


def _predicted_pixels(scene, data, rows, cols) -> np.ndarray:
    """Where each pixel's refracted ray meets the screen, in the image, for a slab of thickness ``t``
    resting on it (scalar Snell: the ray keeps its azimuth and crosses the slab at theta_t, sideways
    ``t tan(theta_t)`` from its entry point), projected back into the image."""
    K = intrinsics(scene.model, scene.camera_id, SIZE, SIZE)
    pose = world_T_camera(data, scene.camera_id)
    rays = np.linalg.solve(K, np.stack([cols, rows, np.ones_like(cols)]).astype(float)).T @ pose[:3, :3].T
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    eye, floor = pose[:3, 3], scene.screen.centre[2]
    thickness = 2 * HALF[2]
    entry = eye + rays * ((floor + thickness - eye[2]) / rays[:, 2])[:, None]
    sideways = np.linalg.norm(rays[:, :2], axis=1)  # sin(theta_i) about the slab's vertical normal
    sin_t = sideways / INDEX
    q = entry[:, :2] + rays[:, :2] / sideways[:, None] * (thickness * sin_t / np.sqrt(1 - sin_t**2))[:, None]
    camera = (np.column_stack([q, np.full(len(q), floor)]) - eye) @ pose[:3, :3]
    return (camera @ K.T)[:, :2] / camera[:, 2:]


def _top_face(scene, renderer, data, margin: int) -> np.ndarray:
    """The pixels of the slab's top face (its depth's world z within 0.5 mm of the top), ``margin`` px in."""
    K = intrinsics(scene.model, scene.camera_id, SIZE, SIZE)
    pose = world_T_camera(data, scene.camera_id)
    v, u = np.mgrid[0:SIZE, 0:SIZE].astype(float)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)
    z = (rays * renderer.depth()[..., None]) @ pose[2, :3] + pose[2, 3]
    slab_geoms = np.flatnonzero(scene.labels.slot[1:] == 0)
    top = np.isin(renderer.segmentation(), slab_geoms) & (np.abs(z - scene.screen.centre[2] - 2 * HALF[2]) < 5e-4)
    return cv2.erode(top.astype(np.uint8), np.ones((2 * margin + 1,) * 2, np.uint8)).astype(bool)


def test_screen_map_predicts_the_rendered_screen(slab):
    """Each screen pixel's texel (the map read from the compiled mesh) samples what MuJoCo drew there."""
    _, scene, renderer, data = slab
    texture = _pattern(scene.screen.texture_shape, sigma=6.0)
    renderer.set_screen_texture(texture)
    frame = renderer.rgb().astype(np.float32)
    refractor = Refractor(scene)
    seg = renderer.segmentation()
    rows, cols = np.nonzero(seg == scene.screen.geom_id)
    K = intrinsics(scene.model, scene.camera_id, SIZE, SIZE)
    pose = world_T_camera(data, scene.camera_id)
    depth = renderer.depth()[rows, cols]
    camera = np.linalg.solve(K, np.stack([cols, rows, np.ones_like(cols)]).astype(float)).T * depth[:, None]
    world = camera @ pose[:3, :3].T + pose[:3, 3]
    error = np.abs(sample(texture, refractor.screen.texels(world)) - frame[rows, cols])
    flipped = world * [1, -1, 1] + [0, 2 * refractor.screen.centre[1], 0]  # the map upside down must miss
    error_flipped = np.abs(sample(texture, refractor.screen.texels(flipped)) - frame[rows, cols])
    assert error.mean() < 3.0 and error_flipped.mean() > 5 * error.mean(), (error.mean(), error_flipped.mean())


def test_slab_shift_matches_snell_and_only_the_slab_changes(slab):
    _, scene, renderer, data = slab
    texture = _pattern(scene.screen.texture_shape)
    renderer.set_screen_texture(texture)
    clean = renderer.rgb()
    refractor = Refractor(scene)
    field = refractor.field(renderer, data, scene.pool, renderer.depth(), renderer.segmentation())
    interior = _top_face(scene, renderer, data, margin=3)
    at = interior[field.rows, field.cols]
    assert at.sum() > 300
    predicted = _predicted_pixels(scene, data, field.rows[at], field.cols[at])
    shift = np.hypot(*(predicted - np.column_stack([field.cols[at], field.rows[at]])).T)
    assert shift.mean() > 2.0  # a shift worth measuring: 4 cm of acrylic at about 30 degrees
    assert np.abs(field.pixel[at] - predicted).max() < 0.25  # measured: 0.015 px

    refracted, summary = refractor.refract_view(renderer, data, scene.pool, texture, clean)
    assert summary["pixels"] == len(field.rows) and summary["shift_px_mean"] > 2.0
    moved = np.zeros(clean.shape[:2], bool)
    moved[field.rows, field.cols] = True
    assert np.array_equal(refracted[~moved], clean[~moved])
    # The picture through the slab is the clean one moved by the predicted shift: align them on the interior.
    inner = _top_face(scene, renderer, data, margin=8)
    expected = (predicted - np.column_stack([field.cols[at], field.rows[at]])).mean(axis=0)
    best = _align(clean, refracted, inner)
    assert np.hypot(best[1] - expected[0], best[2] - expected[1]) < 0.5, (best, expected)
    assert best[0] < 0.5 * float(np.abs(clean[inner].astype(np.float32) - refracted[inner]).mean())


def _align(clean: np.ndarray, refracted: np.ndarray, region: np.ndarray) -> tuple[float, float, float]:
    """(mean absolute difference, dx, dy) of the shift of ``clean`` that best matches ``refracted`` on
    ``region``: a 0.5 px grid over +-6 px, then 0.1 px around its best."""
    def cost(dx: float, dy: float) -> tuple[float, float, float]:
        return float(np.abs(_shifted(clean, dx, dy)[region] - refracted[region]).mean()), dx, dy

    _, x0, y0 = min(cost(dx, dy) for dx in np.arange(-6, 6.01, 0.5) for dy in np.arange(-6, 6.01, 0.5))
    return min(cost(x0 + dx, y0 + dy) for dx in np.arange(-0.5, 0.51, 0.1) for dy in np.arange(-0.5, 0.51, 0.1))


def _shifted(image: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """``image`` sampled at (u + dx, v + dy), bilinear."""
    h, w = image.shape[:2]
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    return cv2.remap(image.astype(np.float32), u + np.float32(dx), v + np.float32(dy), cv2.INTER_LINEAR)


def test_snell_in_vector_form():
    d = np.array([[np.sin(0.5), 0.0, -np.cos(0.5)]])
    t = refract_directions(d, np.array([[0.0, 0.0, 1.0]]), np.array([1.33]))
    assert np.isclose(np.linalg.norm(t), 1.0)
    assert np.isclose(np.sin(0.5), 1.33 * t[0, 0])  # sin(theta_i) = N sin(theta_t)
    down = np.array([[0.0, 0.0, -1.0]])
    assert np.allclose(refract_directions(down, np.array([[0.0, 0.0, 1.0]]), np.array([1.5])), down)  # normal incidence


def test_materials_refractive_index_from_the_file_or_the_name(slab, tmp_path):
    objects, scene, _, _ = slab
    looks = dict(objects.materials)
    assert looks["acrylic"].refractive_index == INDEX and looks["clear_fluid"].refractive_index == 1.33
    table = index_table(scene.model, scene.pool)
    assert INDEX in table and set(np.unique(table)) <= {1.0, INDEX}
    default = dict(load_object_set("default").materials)
    assert default["foil"].refractive_index == 1.49 and default["bottle_plastic"].refractive_index == 1.57
    bad = tmp_path / "bad.toml"
    bad.write_text(SLAB_SET.replace(f"refractive_index = {INDEX}", "refractive_index = 0.5"))
    with pytest.raises(MonitorgenError, match="refractive_index must be a number in"):
        load_object_set(str(bad))


def test_capture_with_refraction_keeps_ground_truth_and_is_deterministic(tmp_path):
    def capture(name: str, refraction: bool) -> Path:
        out = tmp_path / name
        run_capture(CaptureConfig(out=out, poses=1, textures=1, size=64, seed=3, progress=False,
                                  realism=RealismConfig(enabled=False, refraction=refraction)))
        return out / "poses" / "pose_00000"

    on, again, off = capture("on", True), capture("again", True), capture("off", False)
    for name in ("ground_truth.png", "depth.npy"):
        assert (on / name).read_bytes() == (off / name).read_bytes()
    for name in ("blue.png", "black.png", "textured_00.png", "record.json"):
        assert (on / name).read_bytes() == (again / name).read_bytes()
    gt = cv2.imread(str(on / "ground_truth.png"))
    objects = gt[..., 1] > 0  # G: instance (BGR order keeps G in the middle)
    textured = [cv2.imread(str(p / "textured_00.png")).astype(int) for p in (on, off)]
    changed = np.abs(textured[0] - textured[1]).max(axis=2) > 0
    assert changed.any() and not changed[~objects].any()
    record = json.loads((on / "record.json").read_text())
    assert record["refraction"]["pixels"] > 0 and "refraction" not in json.loads((off / "record.json").read_text())
    manifest = json.loads((on.parent.parent / "manifest.json").read_text())
    assert manifest["arguments"]["realism"]["refraction"] is True


def test_arguments_without_refraction_are_those_of_before():
    assert "refraction" not in RealismConfig().arguments()
    assert RealismConfig(refraction=True).arguments()["refraction"] is True
    assert "refraction" not in CaptureConfig(out=Path("x")).arguments()["realism"]


def test_testset_image_with_refraction_same_labels(tmp_path):
    spec = TS.SETS["D1"]
    images = {}
    for refraction in (False, True):
        cfg = TS.TestSetsConfig(out=tmp_path, images=1, size=64, realism=RealismConfig(enabled=False,
                                                                                      refraction=refraction))
        renderer = TS.SetRenderer(spec, cfg)
        try:
            images[refraction] = renderer.render(0)
        finally:
            renderer.close()
    on, off = images[True], images[False]
    assert np.array_equal(on["labels"].encode(), off["labels"].encode())
    assert on["record"]["refraction"]["pixels"] > 0
    changed = np.abs(on["rgb"].astype(int) - off["rgb"]).max(axis=2) > 0
    assert changed.any() and not changed[off["labels"].instance == 0].any()
