"""A pinch and a push under force control: the descent stops on contact, as a UR5e's wrist force-torque
sensor and the 2F-85's object detection allow, instead of going to a fixed height.

Owns the execution of a chosen pinch (approach, guarded descent, close, lift from where the fingers are, hold)
and of a push (closed fingers pressed on a bag and slid a few centimetres), and what they measured (contact
height and force, whether the gripper detected an object). Must not perceive or choose (:mod:`.fit` chooses).

The wrist's force. MuJoCo's contact ``k`` between geoms ``g1`` and ``g2`` has the frame ``F_k`` (rows: the
normal from ``g1`` to ``g2`` and two tangents) and the force ``f_k`` in it (``mj_contactForce``), which ``g1``
exerts on ``g2``: in the world ``f_w = F_k^T f_k``. The force on the gripper is the sum over the contacts of its
pads, ``+f_w`` where the pad is ``g2`` and ``-f_w`` where it is ``g1``: what a tared wrist F/T sensor reads of
the fingers' contacts (the arm's links do not collide in this cell). The descent is commanded to ``overshoot``
below the estimated fingertip height (not lower than ``floor`` below the support plane) and stops at the first
step where the upward force exceeds ``contact_force`` or the horizontal one ``side_force``: the arm's set point
is then put where the arm is, so it rests there with the pads on what they met (the table beside the lug, or
what the lug lies on). The pads are 37.5 mm tall, so a lug anywhere up to that above the contact is pinched.

A contact more than ``high_contact`` above the expected fingertip height means a pad landed on something
above the lug's top (another object, the lug's own edge): the pinch is given up there, before closing.

Object detection. After the close, each finger's slide is read: both stopped at least ``detect_gap`` short of
closed means an object between the pads (the 2F-85 reports the same from its motor current); both closed
means nothing was caught and the lift is skipped (the trial's outcome says so). Where the pads stopped is the
object's width, ``0.085 - s_l - s_r`` (``s``: the fingers' slides): less than ``min_width_share`` of the lug's
width across the pads (``2 h_w cos(rho)`` for a lug rolled by ``rho``) is not the lug held by its two ends
but its slope or its thickness, and the lift is skipped too.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from .motion import Executor, MotionConfig, Planner, Segment
from .scene import FINGER_CLOSED, FINGER_OPEN, TCP_SITE, GraspScene

NOTHING_CAUGHT = "closed on nothing"
LANDED_HIGH = "pad landed above the lug"
NARROW = "closed narrower than the lug"
FINGER_SPAN = 2 * FINGER_CLOSED
"""Between the pads' inner faces with both fingers open, m (each finger's slide is 0 open, FINGER_CLOSED shut)."""


@dataclass(frozen=True)
class PinchConfig:
    """The guarded descent's thresholds and the push's press."""

    contact_force: float = 4.0
    """Upward force on the pads that ends the descent, N (a UR5e's F/T sensor resolves about 1-3 N)."""
    side_force: float = 8.0
    overshoot: float = 0.012
    floor: float = 0.002
    detect_gap: float = 0.002
    high_contact: float = 0.010
    """A contact this far above the expected fingertip height (the lug's 6 mm and 4 mm more): a pad landed on
    something above the top of the lug where it was seen (the pinch would close over it), so the pinch is given
    up before closing; below that it closes (a clear lug seen partly through is higher than its estimate, and
    the pads stop on what it lies on; on the tuning seeds giving up at 5 mm left the pile as it was, and the
    same pad landed there again in every later trial), m."""
    min_width_share: float = 0.7
    """Fingers closed to less than this share of the lug's width across the pads: they pinched the lug's slope
    or its thickness, not its two ends (the 2F-85 reports where its fingers stopped); no lift. On the tuning
    seeds the held pinches stopped at 32-40 mm (0.75-0.95 of the width), the failed ones at 5-23 mm."""
    push_press: float = 0.002
    """How far below the contact the closed fingers slide (presses the bag so it follows), m."""
    push_time: float = 0.8
    slow_from: float = 0.015
    """The descent slows to ``slow_speed`` this far above the expected contact, m."""
    slow_speed: float = 0.05
    """Guarded speed near the contact, m/s (the pads meet the table or the pile gently)."""


def pad_force(scene: GraspScene, data: mujoco.MjData) -> np.ndarray:
    """The force (world, N) the contacts exert on the gripper's pads, summed (see the module docstring)."""
    total = np.zeros(3)
    f6 = np.zeros(6)
    pads = set(int(g) for g in scene.pad_geoms)
    for k in range(data.ncon):
        c = data.contact[k]
        g1, g2 = int(c.geom1), int(c.geom2)
        if g1 not in pads and g2 not in pads or (g1 in pads and g2 in pads):
            continue
        mujoco.mj_contactForce(scene.model, data, k, f6)
        world = c.frame.reshape(3, 3).T @ f6[:3]
        total += world if g2 in pads else -world
    return total


def pads_touch(scene: GraspScene, data: mujoco.MjData) -> list[str | None]:
    """What each pad (left, right) touches now: ``table``, ``object K`` (its index in the scene), or None."""
    owner = {int(b): o.index for o in scene.others for b in [o.body]}
    owner.update({int(b): bag.index for bag in scene.bags for b in bag.bodies})
    out: list[str | None] = [None, None]
    for k in range(data.ncon):
        c = data.contact[k]
        for i, pad in enumerate(scene.pad_geoms):
            other = c.geom2 if c.geom1 == pad else c.geom1 if c.geom2 == pad else -1
            if other < 0:
                continue
            if other == scene.table_geom:
                out[i] = out[i] or "table"
            elif int(scene.model.geom_bodyid[other]) in owner:
                out[i] = f"object {owner[int(scene.model.geom_bodyid[other])]}"
    return out


def tcp_position(scene: GraspScene, data: mujoco.MjData) -> np.ndarray:
    site = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_SITE, TCP_SITE)
    return data.site_xpos[site].copy()


class Guard:
    """The descent's stop test: the pads' force beyond the thresholds (remembers the force that stopped it)."""

    def __init__(self, scene: GraspScene, data: mujoco.MjData, cfg: PinchConfig) -> None:
        self.scene, self.data, self.cfg = scene, data, cfg
        self.force = np.zeros(3)
        self.touched: list[str | None] = [None, None]

    def __call__(self) -> bool:
        if self.data.ncon == 0:
            return False
        f = pad_force(self.scene, self.data)
        if f[2] > self.cfg.contact_force or np.hypot(f[0], f[1]) > self.cfg.side_force:
            self.force, self.touched = f, pads_touch(self.scene, self.data)
            return True
        return False


def guarded_down(planner: Planner, executor: Executor, point: np.ndarray, bottom_z: float, n: np.ndarray,
                 fingers: float, time: float, cfg: PinchConfig, step) -> dict | None:
    """From the tool above ``point`` straight down towards ``bottom_z``, stopping on contact: at the
    descent's pace to ``slow_from`` above ``point``, then at ``slow_speed``. The record (contact, the
    fingertips' height where the arm stopped, the force that stopped it), or None if out of reach."""
    s, d = executor.scene, executor.data
    start = tcp_position(s, d)
    slow = np.array([point[0], point[1], max(bottom_z, min(start[2], point[2] + cfg.slow_from))])
    bottom = np.array([point[0], point[1], bottom_z])
    fast, near = planner.line(start, slow, n), planner.line(slow, bottom, n)
    if fast is None or near is None:
        return None
    guard = Guard(s, d, cfg)
    slow_time = max(0.05, (slow[2] - bottom_z) / cfg.slow_speed)
    stopped = executor.run([Segment(q, time / len(fast), fingers, "descend") for q in fast]
                           + [Segment(q, slow_time / len(near), fingers, "descend slowly") for q in near], step, guard)
    executor.settle(0.05, step)
    tip = tcp_position(s, d)
    return {"contact": stopped is not None, "contact_z": float(tip[2]),
            "contact_force_n": [float(v) for v in guard.force], "pads_touch": guard.touched}


def pinch(planner: Planner, executor: Executor, point: np.ndarray, closing: np.ndarray, support_z: float,
          motion: MotionConfig, cfg: PinchConfig = PinchConfig(), step=None, lug_width: float | None = None,
          opening: float = 0.0) -> tuple[dict, np.ndarray] | None:
    """Approach, guarded descent, close, and (where an object is detected, no narrower than ``min_width_share``
    of ``lug_width``, the lug's width across the pads) lift and hold, at ``point`` (fingertip height) closing
    along ``closing``, the fingers pre-opened to ``opening`` between the pads (0: the motion's ``pre_open``):
    (the record, the joint angles above, for the retreat); None where the pinch is out of reach (nothing moved)."""
    s, d = executor.scene, executor.data
    found = planner.above(point, closing, d.qpos[s.arm_qpos_adr].copy(), motion.approach_height)
    if found is None:
        return None
    n, q_above = found
    pre_open = motion.pre_open if not opening else (FINGER_SPAN - opening) / 2
    executor.run([Segment(q_above, motion.move_time, pre_open, "approach")], step)
    bottom = max(point[2] - cfg.overshoot, support_z - cfg.floor)
    got = guarded_down(planner, executor, point, bottom, n, pre_open, motion.descend_time, cfg, step)
    if got is None:
        return None
    info = got
    info["expected_z"] = float(point[2])
    info["closing_used"] = [float(v) for v in n[:2]]
    info["landed_high"] = bool(info["contact"] and info["contact_z"] > point[2] + cfg.high_contact)
    if info["landed_high"]:
        info["object_detected"] = False
        return info, q_above
    executor.run([Segment(s.arm_reference(d), motion.close_time, FINGER_CLOSED, "close")], step)
    fingers = d.qpos[s.finger_qpos_adr]
    info["fingers_mm"] = [float(1000 * f) for f in fingers]
    info["object_detected"] = bool(np.all(fingers < FINGER_CLOSED - cfg.detect_gap))
    gap = FINGER_SPAN - float(fingers.sum())
    info["narrow"] = bool(info["object_detected"] and lug_width is not None and gap < cfg.min_width_share * lug_width)
    info["lifted"] = info["object_detected"] and not info["narrow"]
    if not info["lifted"]:
        return info, q_above
    tip = tcp_position(s, d)
    lift = planner.line(tip, tip + np.array([0.0, 0.0, motion.lift_height]), n)
    if lift is None:
        lift = [q_above]
    executor.run([Segment(q, motion.lift_time / len(lift), FINGER_CLOSED, "lift") for q in lift]
                 + [Segment(lift[-1], motion.hold_time, FINGER_CLOSED, "hold")], step)
    return info, q_above


def push(planner: Planner, executor: Executor, press: np.ndarray, direction: np.ndarray, support_z: float,
         distance: float, motion: MotionConfig, cfg: PinchConfig = PinchConfig(), step=None) -> dict | None:
    """The closed fingers lowered onto the bag at ``press`` (x, y) until contact, slid ``distance`` along
    ``direction`` pressing ``push_press`` in, then raised: the record, or None where out of reach."""
    s, d = executor.scene, executor.data
    n = np.array([-direction[1], direction[0]])
    top = np.array([press[0], press[1], support_z + 0.03])
    found = planner.above(top, n, d.qpos[s.arm_qpos_adr].copy(), motion.approach_height)
    if found is None:
        return None
    n, q_above = found
    executor.run([Segment(q_above, motion.move_time, FINGER_CLOSED, "push approach")], step)
    got = guarded_down(planner, executor, top, support_z - cfg.floor, n, FINGER_CLOSED, motion.descend_time, cfg,
                       step)
    if got is None:
        return None
    info = got
    tip = tcp_position(s, d)
    start = tip - np.array([0.0, 0.0, cfg.push_press])
    end = start + distance * np.r_[direction, 0.0]
    slide = planner.line(start, end, n)
    up = planner.line(end, end + np.array([0.0, 0.0, motion.approach_height]), n)
    if slide is None or up is None:
        executor.run([Segment(q_above, motion.move_time, FINGER_OPEN, "push retreat")], step)
        return {**info, "pushed": False}
    executor.run([Segment(q, cfg.push_time / len(slide), FINGER_CLOSED, "push") for q in slide]
                 + [Segment(q, motion.move_time / len(up), FINGER_CLOSED, "push up") for q in up]
                 + [Segment(up[-1], 0.3, FINGER_OPEN, "push open")], step)
    return {**info, "pushed": True, "press": [float(v) for v in press], "direction": [float(v) for v in direction]}
