"""monitorgen.render: texture swap, screen emission, segmentation, depth, intrinsics (real EGL renders)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from monitorgen.config import ViewpointConfig
from monitorgen.render import SceneRenderer, gl_error_message, intrinsics, world_T_camera
from monitorgen.scene import Placement, SceneDescription
from monitorgen.scene.builder import build_scene
from monitorgen.scene.objectset import load_object_set
from monitorgen.viewpoints import ViewpointSampler

SIZE = 96


@pytest.fixture(scope="module")
def rig():
    scene = build_scene(SceneDescription(pool=load_object_set("default").train_pool(), image_size=SIZE))
    renderer = SceneRenderer(scene, SIZE, SIZE)
    # A straight-down view from 0.35 m, found by the real sampler (IK, on-screen and arm checks).
    sampler = ViewpointSampler(scene, ViewpointConfig(distance=(0.35, 0.35), elevation=(90, 90), roll_jitter=0),
                               SIZE, SIZE)
    view = sampler.sample(np.random.default_rng(0))
    data = scene.make_data()
    yield scene, renderer, data, view
    renderer.close()


def _uniform(scene, colour):
    return np.broadcast_to(np.array(colour, np.uint8), scene.screen.texture_shape).copy()


def test_texture_swap_shows_each_texture_on_the_same_model(rig):
    scene, r, data, view = rig
    model_before = scene.model
    scene.pose_scene(data, view.joint_angles, [])
    r.set_screen_emission(1.0)
    r.update(data)
    seg = r.segmentation()
    assert np.all(seg == scene.screen.geom_id)  # the whole frame is screen
    for colour in ((0, 0, 255), (0, 0, 0), (200, 120, 30)):
        r.set_screen_texture(_uniform(scene, colour))
        image = r.rgb().astype(int)
        assert np.abs(image - np.array(colour)).max() <= 3, colour
    pattern = _uniform(scene, (255, 0, 0))
    pattern[:, pattern.shape[1] // 2:] = (0, 255, 0)
    r.set_screen_texture(pattern)
    image = r.rgb()
    reds = (image[..., 0] > 200) & (image[..., 1] < 50)
    greens = (image[..., 1] > 200) & (image[..., 0] < 50)
    assert reds.mean() > 0.2 and greens.mean() > 0.2
    assert scene.model is model_before


def test_texture_of_the_wrong_shape_is_refused(rig):
    scene, r, _, _ = rig
    with pytest.raises(ValueError):
        r.set_screen_texture(np.zeros((10, 10, 3), np.uint8))


def test_emission_below_one_lets_the_room_light_show_but_never_brightens(rig):
    scene, r, data, view = rig
    scene.pose_scene(data, view.joint_angles, [])
    grey = _uniform(scene, (180, 180, 180))
    frames = {}
    for e in (1.0, 0.5):
        r.set_screen_emission(e)
        r.update(data)
        r.set_screen_texture(grey)
        frames[e] = r.rgb().astype(int)
    # Lit as the centre is, the screen shows the texture; elsewhere the light falls off, never above it.
    centre = frames[0.5][SIZE // 2 - 2: SIZE // 2 + 2, SIZE // 2 - 2: SIZE // 2 + 2]
    assert np.abs(centre - 180).max() <= 6
    assert frames[0.5].max() <= 180 + 6
    assert frames[0.5].mean() < frames[1.0].mean() - 1
    with pytest.raises(ValueError):
        r.set_screen_emission(0.0)
    r.set_screen_emission(1.0)


def test_transparent_object_is_seen_through_in_rgb_and_solid_in_segmentation(rig):
    scene, r, data, view = rig
    iv_bag = next(i for i, a in enumerate(scene.pool) if a.name == "medical_bag_iv")
    scene.pose_scene(data, view.joint_angles, [Placement(iv_bag, 1, tuple(scene.screen.centre), 0.0)])
    r.set_screen_emission(1.0)
    r.update(data)
    r.set_screen_texture(_uniform(scene, (0, 0, 255)))
    image = r.rgb().astype(int)
    seg = r.segmentation()
    bag = scene.labels.slot[seg + 1] == iv_bag
    # Solid: the segmentation covers the bag's footprint without holes around the centre.
    c = SIZE // 2
    assert bag[c - 5: c + 5, c - 5: c + 5].all()
    # Seen through: inside the bag the blue screen still dominates, yet the pixels are not the bare screen.
    inside = image[bag]
    assert np.median(inside[:, 2]) > np.median(inside[:, 0]) + 40
    assert np.abs(inside - np.array([0, 0, 255])).sum(axis=1).mean() > 30
    # Hiding films removes the foil from the segmentation: fewer bag pixels, the screen shows instead.
    r.update(data, hide_films=True)
    seg_behind = r.segmentation()
    assert (scene.labels.slot[seg_behind + 1] == iv_bag).sum() < bag.sum()


def test_depth_is_metres_along_the_optical_axis(rig):
    scene, r, data, view = rig
    scene.pose_scene(data, view.joint_angles, [])
    r.update(data)
    depth = r.depth()
    assert depth.dtype == np.float32 and depth.shape == (SIZE, SIZE)
    # Straight down from 0.35 m: the plane's depth (z, not ray length) is 0.35 everywhere.
    assert np.abs(depth - 0.35).max() < 2e-3


def test_intrinsics_and_pose_project_world_points_onto_their_pixels(rig):
    scene, r, data, view = rig
    scene.pose_scene(data, view.joint_angles, [])
    K = intrinsics(scene.model, scene.camera_id, SIZE, SIZE)
    T = world_T_camera(data, scene.camera_id)
    assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(T[:3, 3], view.position, atol=1e-3)
    # The screen centre projects to the image centre; a point 5 cm along +x lands where the seg says screen.
    for point in (scene.screen.centre, scene.screen.centre + [0.05, 0.03, 0.0]):
        p = np.linalg.inv(T) @ np.append(point, 1.0)
        assert p[2] > 0  # in front of the camera (OpenCV: z forward)
        uv = (K @ p[:3])[:2] / p[2]
        assert 0 <= uv[0] < SIZE and 0 <= uv[1] < SIZE
    p = np.linalg.inv(T) @ np.append(scene.screen.centre, 1.0)
    uv = (K @ p[:3])[:2] / p[2]
    np.testing.assert_allclose(uv, [(SIZE - 1) / 2] * 2, atol=0.6)
    # Depth agrees with the camera-frame z of the screen.
    r.update(data)
    depth = r.depth()
    assert depth[SIZE // 2, SIZE // 2] == pytest.approx(p[2], abs=2e-3)


def test_projection_matches_the_rendered_position_of_an_object(rig):
    scene, r, data, view = rig
    cap_slot = next(i for i, a in enumerate(scene.pool) if a.name == "bottle")
    spot = scene.screen.centre + np.array([0.04, -0.03, 0.0])
    scene.pose_scene(data, view.joint_angles, [Placement(cap_slot, 1, tuple(spot), 0.7)])
    r.update(data)
    seg = r.segmentation()
    K = intrinsics(scene.model, scene.camera_id, SIZE, SIZE)
    T = world_T_camera(data, scene.camera_id)
    # The bottle's body axis passes 2.47 cm above its origin: project a point on it.
    top = spot + np.array([0.0, 0.0, 0.0247])
    p = np.linalg.inv(T) @ np.append(top, 1.0)
    u, v = np.round((K @ p[:3])[:2] / p[2]).astype(int)
    assert scene.labels.slot[seg[v, u] + 1] == cap_slot


def test_gl_error_message_names_the_libraries(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "egl")
    msg = gl_error_message(RuntimeError("eglInitialize failed"))
    assert "libegl1" in msg and "libopengl0" in msg and "\n" not in msg
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert "libosmesa6" in gl_error_message(ImportError("no OSMesa"))


def test_a_missing_gl_backend_is_one_line_and_exit_2(tmp_path):
    """MUJOCO_GL=osmesa: where libOSMesa is installed the capture runs; where not, one line names it."""
    out = tmp_path / "cap"
    env = {**os.environ, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}
    proc = subprocess.run([sys.executable, "-m", "monitorgen.cli", "capture", "--out", str(out), "--poses", "1",
                           "--textures", "0", "--size", "32", "--clean"], env=env, capture_output=True, text=True,
                          cwd=Path(__file__).resolve().parents[1])
    if proc.returncode == 0:
        assert (out / "manifest.json").is_file()
    else:
        lines = [line for line in proc.stderr.splitlines() if line.startswith("Error:") or "Traceback" in line]
        assert proc.returncode == 2 and len(lines) == 1 and "libosmesa6" in lines[0], proc.stderr
        assert not out.exists()


@pytest.mark.parametrize("command", [["capture", "--poses", "1"], ["testsets", "--images", "1"]])
def test_a_gl_backend_that_fails_at_mujocos_import_is_one_line_and_exit_2(tmp_path, command):
    """A MUJOCO_GL naming no backend makes ``import mujoco`` raise: the job says so in one line, writes nothing."""
    out = tmp_path / "out"
    env = {**os.environ, "MUJOCO_GL": "nonexistent-backend"}
    proc = subprocess.run([sys.executable, "-m", "monitorgen.cli", *command, "--out", str(out)], env=env,
                          capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1])
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("Error: ") and len(proc.stderr.splitlines()) == 1, proc.stderr
    assert "MUJOCO_GL=nonexistent-backend" in proc.stderr and "libegl1" in proc.stderr
    assert not out.exists()


def test_segmentation_ids_are_geoms(rig):
    scene, r, data, view = rig
    scene.pose_scene(data, view.joint_angles, [])
    r.update(data)
    seg = r.segmentation()
    assert seg.dtype == np.int32 and seg.min() >= -1 and seg.max() < scene.model.ngeom
    assert mujoco.mj_id2name(scene.model, mujoco.mjtObj.mjOBJ_GEOM, int(seg[0, 0])) == "screen"


@pytest.mark.parametrize("backend", ["egl", "osmesa"])
def test_a_process_can_render_first_and_import_torchvision_after(backend):
    """Rendering (Mesa's llvmpipe loads libLLVM) and then importing torchvision (which pulls in Triton's own
    LLVM) once crashed the process with a segmentation fault; ``import monitorgen`` now loads Triton first.
    A fresh process, since this test's own process imported torch long before. Where libOSMesa is not
    installed, the osmesa run must end in an ordinary error that names OSMesa (exit 1), never a crash."""
    script = (
        "import monitorgen, sys\n"
        "from monitorgen.scene import SceneDescription\n"
        "from monitorgen.scene.objectset import load_object_set\n"
        "from monitorgen.scene.builder import build_scene\n"
        "from monitorgen.render import SceneRenderer\n"
        "assert 'torchvision' not in sys.modules\n"
        "scene = build_scene(SceneDescription(pool=load_object_set().train_pool(), image_size=32))\n"
        "r = SceneRenderer(scene, 32, 32, shadows=False)\n"
        "d = scene.make_data(); r.update(d); rgb = r.rgb()\n"
        "import torch, torchvision\n"
        "y = torchvision.ops.nms(torch.tensor([[0., 0, 1, 1]]), torch.tensor([1.0]), 0.5)\n"
        "print('ok', rgb.shape, int(y[0]))\n"
    )
    env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=240, env=env,
                          cwd=Path(__file__).resolve().parents[1])
    if backend == "osmesa" and proc.returncode == 1 and "osmesa" in proc.stderr.lower():
        return  # libOSMesa is not installed here: an ordinary error, not the crash this test is about
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "ok (32, 32, 3) 0" in proc.stdout.splitlines()  # PyOpenGL on OSMesa prints a line of its own
