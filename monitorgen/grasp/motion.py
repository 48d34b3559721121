"""Motion: the arm poses of a look and of a pinch (mink IK), and their execution in the physics.

Owns the IK on the planner's own model (arm + gripper, no bag: :func:`~.scene.build_grasp_scene` with
``with_bag=False``), the waypoints of a grasp (above, down, close, lift, hold), the joint-space trajectory
between them, and stepping the physics along it. Must not render or perceive (frames go to a callback).

IK. :class:`monitorgen.viewpoints.FlangeCameraIK` (mink frame task + light posture task towards home,
joint limits as QP constraints, daqp) solves for the flange camera's site; :class:`ToolIK` is the same
solver on the gripper's tool centre point (site ``gripper/tcp``, between the fingertip pads).

A pinch at world point ``g`` (fingertip height) with closing direction ``n`` (unit, horizontal) puts the
tool frame at ``R = [n, z x n, z]`` with ``z = (0, 0, -1)`` (tool axis down, fingers closing along ``n``);
``n`` and ``-n`` give the same pinch, so both are solved and the one nearer the current joint angles wins.
Straight vertical moves (down to the pinch, the lift) are IK'd at ``segment_points`` points along the line
and joined in joint space, so the tool stays within a millimetre or so of the line.

Execution. The arm is under joint position control (see :mod:`.scene`): every 2 ms step sets the actuators'
set points to the trajectory's joint angles (a smooth-step time law ``s = 3u^2 - 2u^3`` per segment: zero
velocity at each waypoint), then ``mj_step`` moves the arm (its PD actuators, torque-limited), the fingers
(position actuators, force-limited: the grip force) and the objects. A contact pushes the arm off its set
point; nothing is written into the joint angles.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import mink
import mujoco
import numpy as np

from ..config import ViewpointConfig
from ..viewpoints import FlangeCameraIK, cap_position, look_at
from .scene import FINGER_CLOSED, FINGER_OPEN, TCP_SITE, GraspScene, build_grasp_scene


@dataclass(frozen=True)
class MotionConfig:
    """Heights, durations (s) and the IK's tolerances of a grasp."""

    approach_height: float = 0.10
    """Tool above the pinch point before going straight down, m."""
    lift_height: float = 0.32
    """Lift of the pinch point, m (>= 0.08; 0.32 lets the whole 0.19 m bag hang clear of the table)."""
    fingertip_clearance: float = -0.0015
    """Fingertips this far above the estimated underside of the lug at the pinch, m: below it, so that the pads
    reach the support under the lug and the arm's servos yield (a few newtons down; a lug that is drooping or
    higher than its estimate is still caught across its whole thickness)."""
    pre_open: float = 0.0085
    """Finger set point while approaching and descending, m (0: the full 85 mm stroke): 68 mm between the pads,
    the widest lug (44 mm) plus 12 mm each side, so the pads come down beside the lug, not on its neighbours."""
    move_time: float = 0.8
    descend_time: float = 0.6
    close_time: float = 0.7
    lift_time: float = 1.0
    hold_time: float = 2.0
    release_time: float = 0.4
    segment_points: int = 5
    ik: ViewpointConfig = field(default_factory=lambda: ViewpointConfig(ik_iterations=200))


class _IKScene:
    """What :class:`FlangeCameraIK` reads of a scene: the planner's model, arm joints, home."""

    def __init__(self, model: mujoco.MjModel, arm_qpos_adr: np.ndarray, arm_home: np.ndarray) -> None:
        self.model, self.arm_qpos_adr, self.arm_home = model, arm_qpos_adr, arm_home


class ToolIK(FlangeCameraIK):
    """:class:`FlangeCameraIK` on the gripper's tool centre point instead of the camera's site."""

    def __init__(self, scene, cfg: ViewpointConfig) -> None:
        super().__init__(scene, cfg)
        self.task = mink.FrameTask(TCP_SITE, "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-4)


def tool_rotation(closing: np.ndarray) -> np.ndarray:
    """Tool frame (columns x, y, z in the world) pointing down and closing along ``closing`` (horizontal)."""
    x = np.array([closing[0], closing[1], 0.0])
    x /= np.linalg.norm(x)
    z = np.array([0.0, 0.0, -1.0])
    return np.stack([x, np.cross(z, x), z], axis=1)


@dataclass
class Segment:
    """Arm moves from the previous joint angles to ``q`` in ``duration`` s, fingers commanded to ``fingers``."""

    q: np.ndarray
    duration: float
    fingers: float
    name: str = ""


class Planner:
    """IK for looks and pinches on the planner's model (built once)."""

    def __init__(self, scene: GraspScene, cfg: MotionConfig = MotionConfig()) -> None:
        self.scene, self.cfg = scene, cfg
        model = build_grasp_scene(scene.config, with_bag=False)
        adr = np.array([model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "arm/" + j)]
                        for j in ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")])
        self._ik_scene = _IKScene(model, adr, scene.arm_home)
        self.camera_ik = FlangeCameraIK(self._ik_scene, cfg.ik)
        self.tool_ik = ToolIK(self._ik_scene, cfg.ik)

    def look(self, target: np.ndarray, distance: float, elevation: float, azimuth: float,
             roll: float = 0.0) -> np.ndarray | None:
        """Joint angles putting the flange camera on the cap around ``target`` (angles in rad), or None."""
        position = cap_position(target, distance, elevation, azimuth)
        return self.camera_ik.solve(position, look_at(position, target, roll))

    def tool(self, position: np.ndarray, closing: np.ndarray) -> np.ndarray | None:
        return self.tool_ik.solve(position, tool_rotation(closing))

    def _line(self, start: np.ndarray, end: np.ndarray, closing: np.ndarray) -> list[np.ndarray] | None:
        qs = []
        for s in np.linspace(0.0, 1.0, self.cfg.segment_points)[1:]:
            q = self.tool(start + s * (end - start), closing)
            if q is None:
                return None
            qs.append(q)
        return qs

    def above(self, point: np.ndarray, closing: np.ndarray, q_now: np.ndarray, height: float
              ) -> tuple[np.ndarray, np.ndarray] | None:
        """(the closing direction, of ``closing`` and ``-closing`` the one nearer ``q_now``; joint angles with
        the tool ``height`` above ``point``), or None if unreachable."""
        best = None
        for n in (np.asarray(closing, float), -np.asarray(closing, float)):
            q = self.tool(point + height * np.array([0.0, 0.0, 1.0]), n)
            if q is None:
                continue
            cost = float(np.abs(q - q_now).max())
            if best is None or cost < best[0]:
                best = (cost, n, q)
        return None if best is None else (best[1], best[2])

    def line(self, start: np.ndarray, end: np.ndarray, closing: np.ndarray) -> list[np.ndarray] | None:
        """Joint angles at ``segment_points - 1`` points along the straight tool line (start excluded)."""
        return self._line(np.asarray(start, float), np.asarray(end, float), closing)

    def grasp(self, point: np.ndarray, closing: np.ndarray, q_now: np.ndarray) -> list[Segment] | None:
        """Segments of a pinch at ``point`` (fingertip height) closing along ``closing``; None if unreachable."""
        c = self.cfg
        up = np.array([0.0, 0.0, 1.0])
        found = self.above(point, closing, q_now, c.approach_height)
        if found is None:
            return None
        n, above = found
        down = self._line(point + c.approach_height * up, point, n)
        lift = self._line(point, point + c.lift_height * up, n)
        if down is None or lift is None:
            return None
        per_down, per_lift = c.descend_time / len(down), c.lift_time / len(lift)
        segments = [Segment(above, c.move_time, c.pre_open, "approach")]
        segments += [Segment(q, per_down, c.pre_open, "descend") for q in down]
        segments += [Segment(down[-1], c.close_time, FINGER_CLOSED, "close")]
        segments += [Segment(q, per_lift, FINGER_CLOSED, "lift") for q in lift]
        segments += [Segment(lift[-1], c.hold_time, FINGER_CLOSED, "hold")]
        return segments


class Executor:
    """Steps the physics along segments: the arm's joint set points follow the trajectory (position actuators:
    the arm lags a little and yields to contacts), fingers and objects are simulated."""

    def __init__(self, scene: GraspScene, data: mujoco.MjData, finger_speed: float = 0.1) -> None:
        self.scene, self.data = scene, data
        self.dt = float(scene.model.opt.timestep)
        self.finger_speed = finger_speed

    def settle(self, seconds: float, on_step: Callable[[float], None] | None = None) -> None:
        """Hold the arm's set points for ``seconds`` (the objects come to rest)."""
        q = self.scene.arm_reference(self.data)
        self.run([Segment(q, seconds, float(self.data.ctrl[self.scene.finger_actuators[0]]))], on_step)

    def run(self, segments: list[Segment], on_step: Callable[[float], None] | None = None,
            stop: Callable[[], bool] | None = None) -> int | None:
        """Execute ``segments``; ``on_step(t)`` is called after every step (t: seconds since the start).
        ``stop`` (a guarded move): checked after every step; when it says so the arm's set point is put where
        the arm is (it stops there, at rest) and the index of the segment it stopped in is returned (else None)."""
        s, d = self.scene, self.data
        t = 0.0
        for i, seg in enumerate(segments):
            q0 = s.arm_reference(d)
            c0 = float(d.ctrl[s.finger_actuators[0]])
            steps = max(1, int(round(seg.duration / self.dt)))
            # the fingers' set point moves at finger_speed (the 2F-85 closes at 20-150 mm/s), so the first pad to
            # touch nudges the tab rather than hits it
            ramp = max(self.dt, abs(seg.fingers - c0) / self.finger_speed)
            for k in range(1, steps + 1):
                u = k / steps
                blend = 3 * u * u - 2 * u ** 3
                rate = (6 * u - 6 * u * u) / seg.duration
                d.ctrl[s.finger_actuators] = c0 + min(1.0, k * self.dt / ramp) * (seg.fingers - c0)
                s.set_arm(d, q0 + blend * (seg.q - q0), rate * (seg.q - q0))
                mujoco.mj_step(s.model, d)
                t += self.dt
                if on_step is not None:
                    on_step(t)
                if stop is not None and stop():
                    s.set_arm(d, d.qpos[s.arm_qpos_adr].copy())
                    return i
            s.set_arm(d, seg.q)
        return None
