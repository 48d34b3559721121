"""monitorgen.geometry: pinhole intrinsics, projection and back-projection, quaternions (against MuJoCo's own)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from monitorgen import geometry as G
from monitorgen.render import world_T_camera


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = G.unit_quat_matrix(rng.normal(size=4))
    T[:3, 3] = rng.normal(size=3)
    return T


def test_quat_matrix_is_mujocos_on_random_unit_quaternions():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, q)
        np.testing.assert_allclose(G.quat_matrix(q), mat.reshape(3, 3), atol=1e-12)


def test_unit_quat_matrix_normalises_first():
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.normal(size=4) * rng.uniform(0.1, 10.0)
        R = G.unit_quat_matrix(q)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, q / np.linalg.norm(q))
        np.testing.assert_allclose(R, mat.reshape(3, 3), atol=1e-12)
    # Not normalised, the same formula is no rotation: the unit step matters.
    q = 2 * np.array([np.cos(0.3), 0.0, 0.0, np.sin(0.3)])
    R = G.quat_matrix(q)
    assert not np.allclose(R @ R.T, np.eye(3))
    np.testing.assert_allclose(G.unit_quat_matrix(q), G.quat_matrix(q / 2), atol=1e-15)


def test_quat_multiply_is_mujocos_and_composes_rotations():
    rng = np.random.default_rng(2)
    for _ in range(200):
        a, b = (q / np.linalg.norm(q) for q in rng.normal(size=(2, 4)))
        res = np.zeros(4)
        mujoco.mju_mulQuat(res, a, b)
        ab = np.array(G.quat_multiply(a, b))
        np.testing.assert_allclose(ab, res, atol=1e-12)
        np.testing.assert_allclose(G.quat_matrix(ab), G.quat_matrix(a) @ G.quat_matrix(b), atol=1e-12)


def test_a_turn_about_z_is_the_half_angle_quaternion():
    yaw = 0.7
    q = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    np.testing.assert_allclose(G.quat_matrix(q) @ [1.0, 0.0, 0.0], [np.cos(yaw), np.sin(yaw), 0.0], atol=1e-12)


def test_intrinsics_from_the_vertical_field_of_view():
    K = G.intrinsics(90.0, 480, 640)
    # tan(45 deg) = 1: f is half the height; the principal point the centre of the pixel grid.
    np.testing.assert_allclose(K, [[240.0, 0, 319.5], [0, 240.0, 239.5], [0, 0, 1]], atol=1e-12)
    assert G.focal_length(60.0, 100) == pytest.approx(50.0 / np.tan(np.pi / 6))
    # The top and bottom image edges (rows -0.5 and H - 0.5) lie fovy / 2 off the optical axis.
    K = G.intrinsics(45.0, 96, 128)
    edge = G.back_project(np.array([63.5]), np.array([-0.5]), np.array([1.0]), K)[0]
    assert np.degrees(np.arctan2(-edge[1], edge[2])) == pytest.approx(22.5)


def test_project_and_back_project_are_inverse_on_random_cameras():
    rng = np.random.default_rng(3)
    for _ in range(20):
        T = _random_pose(rng)
        K = G.intrinsics(rng.uniform(30, 100), 480, 640)
        u, v = rng.uniform(0, 640, 300), rng.uniform(0, 480, 300)
        z = rng.uniform(0.1, 5.0, 300)
        world = G.transform(G.back_project(u, v, z, K), T)
        uv, front = G.project(world, K, T)
        assert front.all()
        np.testing.assert_allclose(uv, np.stack([u, v], axis=1), atol=1e-7)
        np.testing.assert_allclose(G.to_camera(world, T)[:, 2], z, atol=1e-9)
        # The camera-frame points by the inverted pose are the same (to rounding).
        np.testing.assert_allclose(G.transform(world, np.linalg.inv(T)), G.to_camera(world, T), atol=1e-9)


def test_points_behind_the_camera_are_flagged_and_stay_finite():
    K = G.intrinsics(60.0, 64, 64)
    cam = np.array([[0.1, 0.0, 1.0], [0.1, 0.0, -1.0], [0.1, 0.0, 0.0]])
    uv, front = G.pinhole(cam, K)
    assert front.tolist() == [True, False, False]
    assert np.isfinite(uv).all()


def test_back_project_of_an_image_grid_keeps_its_shape():
    K = G.intrinsics(60.0, 4, 5)
    v, u = np.mgrid[0:4, 0:5].astype(float)
    pts = G.back_project(u, v, np.full((4, 5), 2.0), K)
    assert pts.shape == (4, 5, 3)
    np.testing.assert_allclose(pts[..., 2], 2.0)
    np.testing.assert_allclose(pts[1, 2, :2], [(2 - K[0, 2]) / K[0, 0] * 2, (1 - K[1, 2]) / K[1, 1] * 2])


BALL_SCENE = """
<mujoco>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <camera name="cam" pos="0.05 -0.4 0.3" xyaxes="1 0.1 0 0 0.6 0.8" fovy="50"/>
    <geom name="ball" type="sphere" size="0.02" pos="0.08 0.03 0.02" rgba="1 0 0 1"/>
  </worldbody>
</mujoco>
"""


def test_a_rendered_ball_is_where_the_camera_projects_it():
    """A real MuJoCo render: the ball's segmentation centroid is its projected centre (the camera's pose in
    OpenCV axes from monitorgen.render.world_T_camera)."""
    model = mujoco.MjModel.from_xml_string(BALL_SCENE)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    h, w = 120, 160
    K = G.intrinsics(float(model.cam_fovy[0]), h, w)
    T = world_T_camera(data, 0)
    with mujoco.Renderer(model, h, w) as renderer:
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, camera=0)
        seg = renderer.render()[..., 0]
    rows, cols = np.nonzero(seg == 0)  # geom id 0: the ball
    assert len(rows) > 50
    uv, front = G.project(data.geom_xpos[:1], K, T)
    assert front[0]
    np.testing.assert_allclose(uv[0], [cols.mean(), rows.mean()], atol=0.35)
