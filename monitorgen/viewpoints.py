"""Viewpoints: camera positions on a spherical cap above the screen, and the arm pose that puts the flange
camera there looking at the screen centre.

Owns the maths of the cap, the look-at rotation, the differential IK (mink with the daqp QP solver), and the
acceptance tests of a candidate view: the IK converged within the joint limits, the frame lies on the
screen, the arm itself is not in the frame. Unacceptable candidates are resampled. Must not render: the
arm check casts rays (``mj_multiRay``) through a grid of pixels instead of drawing an image.

Conventions. A MuJoCo camera frame has x right, y up and looks along -z; the camera's site on the flange
has the same frame, so the IK target is that rotation. OpenCV's frame (the manifest's ``world_T_camera``)
is the same with y and z negated.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from .config import ViewpointConfig
from .errors import MonitorgenError
from .geometry import focal_length
from .scene.builder import ARM_GROUP, CAMERA_SITE, BuiltScene

from .scene.arms import OWN_ARM

HOME = np.array(OWN_ARM.home)
"""The default arm's home: the camera roughly above the screen looking down (each scene has ``arm_home``)."""


def cap_position(centre: np.ndarray, distance: float, elevation: float, azimuth: float) -> np.ndarray:
    """A point on the cap: ``centre + distance * direction(elevation, azimuth)``, angles in radians.

    Azimuth 0 points towards -y (the robot's side of the screen), growing counter-clockwise seen from above.
    """
    horizontal = np.cos(elevation)
    direction = np.array([horizontal * np.sin(azimuth), -horizontal * np.cos(azimuth), np.sin(elevation)])
    return np.asarray(centre, float) + distance * direction


def look_at(position: np.ndarray, target: np.ndarray, roll: float) -> np.ndarray:
    """Rotation (columns = camera x, y, z in the world) of a MuJoCo camera at ``position`` looking at ``target``.

    The image x axis is world +x projected onto the image plane (world +y where the view runs along x),
    then turned by ``roll`` about the optical axis; y = z cross x keeps the frame right-handed.
    """
    back = np.asarray(position, float) - np.asarray(target, float)
    back /= np.linalg.norm(back)
    forward = -back
    x0 = np.array([1.0, 0.0, 0.0]) - forward[0] * forward
    if np.linalg.norm(x0) < 1e-6:
        x0 = np.array([0.0, 1.0, 0.0]) - forward[1] * forward
    x0 /= np.linalg.norm(x0)
    # Rodrigues about the optical axis (x0 is perpendicular to it, so no axial term).
    x = np.cos(roll) * x0 + np.sin(roll) * np.cross(forward, x0)
    y = np.cross(back, x)
    return np.stack([x, y, back], axis=1)


def pixel_rays(rotation: np.ndarray, fovy_deg: float, height: int, width: int, stride: int) -> np.ndarray:
    """Unit world directions through a grid of pixel centres (every ``stride``-th, plus the whole border)."""
    rows = np.unique(np.r_[np.arange(0, height, stride), height - 1])
    cols = np.unique(np.r_[np.arange(0, width, stride), width - 1])
    f = focal_length(fovy_deg, height)
    v, u = np.meshgrid(rows, cols, indexing="ij")
    border = (v == 0) | (v == height - 1) | (u == 0) | (u == width - 1)
    grid = np.stack([u.ravel(), v.ravel()], axis=1)
    xs, ys = np.arange(width), np.arange(height)
    edge = np.concatenate([
        np.stack([xs, np.zeros(width)], 1), np.stack([xs, np.full(width, height - 1)], 1),
        np.stack([np.zeros(height), ys], 1), np.stack([np.full(height, width - 1), ys], 1),
    ])
    pix = np.concatenate([grid[~border.ravel()], edge]).astype(float)
    # MuJoCo camera frame: x right, y up, looking along -z; pixel rows grow downwards.
    local = np.stack([pix[:, 0] - (width - 1) / 2, -(pix[:, 1] - (height - 1) / 2), -np.full(len(pix), f)], 1)
    world = local @ rotation.T
    return world / np.linalg.norm(world, axis=1, keepdims=True)


def frame_on_screen(position: np.ndarray, rotation: np.ndarray, fovy_deg: float, height: int, width: int,
                    centre: np.ndarray, half_size: np.ndarray, margin: float) -> bool:
    """Whether the four corner rays of the frame meet the screen plane inside its emitting area.

    The frame's footprint on the plane is the convex quadrilateral of the corners, so corners inside means
    the whole frame is inside.
    """
    f = focal_length(fovy_deg, height)
    hw, hh = width / 2, height / 2
    corners = np.array([[-hw, hh, -f], [hw, hh, -f], [hw, -hh, -f], [-hw, -hh, -f]]) @ rotation.T
    if np.any(corners[:, 2] >= -1e-9):
        return False  # a corner ray does not go down to the screen
    t = (centre[2] - position[2]) / corners[:, 2]
    hits = position[:2] + t[:, None] * corners[:, :2]
    return bool(np.all(np.abs(hits - centre[:2]) <= half_size - margin))


@dataclass(frozen=True)
class Viewpoint:
    """An accepted view: the sampled cap coordinates, the camera pose reached and the arm's joint angles."""

    distance: float
    elevation: float
    azimuth: float
    roll: float
    position: np.ndarray
    rotation: np.ndarray
    joint_angles: np.ndarray
    attempts: int


class FlangeCameraIK:
    """Differential IK with mink: a frame task on the flange camera's site, a light posture task towards
    the arm's home (keeps the elbow up and the solution unique), joint limits as QP constraints (daqp).

    Each step solves  min ||J dq - e||^2_W + posture  subject to the limits, and integrates dq; the
    pose error ``e`` shrinks geometrically, so ~30-60 steps reach sub-millimetre error when reachable.
    """

    def __init__(self, scene: BuiltScene, cfg: ViewpointConfig) -> None:
        self.scene = scene
        self.cfg = cfg
        self.configuration = mink.Configuration(scene.model)
        self.task = mink.FrameTask(CAMERA_SITE, "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-4)
        self.posture = mink.PostureTask(scene.model, cost=1e-3)
        self.limits = [mink.ConfigurationLimit(scene.model)]
        self._q_home = np.zeros(scene.model.nq)
        self._q_home[scene.arm_qpos_adr] = scene.arm_home
        self.posture.set_target(self._q_home)

    def solve(self, position: np.ndarray, rotation: np.ndarray) -> np.ndarray | None:
        """Joint angles putting the camera site at (position, rotation), or None where it is unreachable."""
        self.configuration.update(self._q_home)
        self.task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rotation), position))
        dt = 0.5
        for _ in range(self.cfg.ik_iterations):
            err = self.task.compute_error(self.configuration)
            if (np.linalg.norm(err[:3]) < self.cfg.ik_position_tolerance
                    and np.linalg.norm(err[3:]) < self.cfg.ik_orientation_tolerance):
                q = self.configuration.q.copy()
                return q[self.scene.arm_qpos_adr]
            try:
                velocity = mink.solve_ik(self.configuration, [self.task, self.posture], dt, "daqp",
                                         damping=1e-3, limits=self.limits)
            except mink.NoSolutionFound:
                return None
            self.configuration.integrate_inplace(velocity, dt)
        return None


class ViewpointSampler:
    """Samples accepted viewpoints for one scene and image size (see the module docstring)."""

    def __init__(self, scene: BuiltScene, cfg: ViewpointConfig, height: int, width: int) -> None:
        self.scene, self.cfg = scene, cfg
        self.height, self.width = height, width
        self.ik = FlangeCameraIK(scene, cfg)
        self.fovy = float(scene.model.cam_fovy[scene.camera_id])
        self._data = mujoco.MjData(scene.model)
        self._groups = np.zeros(mujoco.mjNGROUP, np.uint8)
        self._groups[ARM_GROUP] = 1
        if cfg.require_full_screen:
            # Even straight down, the frame's half-width d tan(fovy / 2) must fit in the screen's half-depth.
            limit = (float(min(scene.screen.half_size)) - cfg.screen_margin) / np.tan(np.deg2rad(self.fovy) / 2)
            if cfg.distance[0] > limit:
                raise MonitorgenError(
                    f"viewpoint distance {cfg.distance[0]} m: from there the frame is larger than the screen "
                    f"(at most {limit:.2f} m with the frame on the screen)"
                )

    def candidate(self, rng: np.random.Generator) -> tuple[float, float, float, float, np.ndarray, np.ndarray]:
        c = self.cfg
        distance = rng.uniform(*c.distance)
        elevation = np.deg2rad(rng.uniform(*c.elevation))
        azimuth = np.deg2rad(rng.uniform(*c.azimuth))
        roll = np.deg2rad(rng.uniform(-c.roll_jitter, c.roll_jitter)) + (np.pi if rng.random() < 0.5 else 0.0)
        position = cap_position(self.scene.screen.centre, distance, elevation, azimuth)
        rotation = look_at(position, self.scene.screen.centre, roll)
        return distance, elevation, azimuth, roll, position, rotation

    def arm_in_frame(self, joint_angles: np.ndarray) -> bool:
        """Cast rays through the pixel grid at the arm's geoms only (group 1); any hit means visible."""
        d = self._data
        d.qpos[self.scene.arm_qpos_adr] = joint_angles
        mujoco.mj_kinematics(self.scene.model, d)
        mujoco.mj_camlight(self.scene.model, d)  # cam_xpos is computed here, not by mj_kinematics
        rotation = d.site_xmat[mujoco.mj_name2id(self.scene.model, mujoco.mjtObj.mjOBJ_SITE, CAMERA_SITE)]
        rays = pixel_rays(rotation.reshape(3, 3), self.fovy, self.height, self.width, self.cfg.arm_check_stride)
        n = len(rays)
        geomid = np.zeros(n, np.int32)
        dist = np.zeros(n, np.float64)
        origin = d.cam_xpos[self.scene.camera_id].copy()
        mujoco.mj_multiRay(self.scene.model, d, origin, rays.ravel(), self._groups, 1, -1, geomid, dist, None, n,
                           mujoco.mjMAXVAL)
        return bool(np.any(geomid >= 0))

    def sample(self, rng: np.random.Generator) -> Viewpoint:
        """Draw candidates until one is reachable, on the screen and free of the arm; raise after max_attempts."""
        for attempt in range(1, self.cfg.max_attempts + 1):
            distance, elevation, azimuth, roll, position, rotation = self.candidate(rng)
            if self.cfg.require_full_screen and not frame_on_screen(
                position, rotation, self.fovy, self.height, self.width, self.scene.screen.centre,
                self.scene.screen.half_size, self.cfg.screen_margin,
            ):
                continue
            q = self.ik.solve(position, rotation)
            if q is None or self.arm_in_frame(q):
                continue
            return Viewpoint(float(distance), float(elevation), float(azimuth), float(roll), position, rotation, q,
                             attempt)
        raise MonitorgenError(
            f"no reachable view in {self.cfg.max_attempts} tries (distance {list(self.cfg.distance)} m, elevation "
            f"{list(self.cfg.elevation)} deg, azimuth {list(self.cfg.azimuth)} deg): widen or move the ranges"
        )
