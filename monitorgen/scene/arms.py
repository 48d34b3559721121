"""The arms the cell can hold: the project's own UR5e-dimension arm (default, no download) and, optionally,
MuJoCo Menagerie's UR5e through the ``mujoco-menagerie`` package.

Owns what the builder needs to know of an arm (joint names, the body carrying the tool flange, the flange
frame, a home configuration) and loading its MJCF as an ``MjSpec``. Must not render.

Menagerie's package downloads the model the first time (into its cache); where the package is missing or
the download fails, :func:`load_arm_spec` raises a one-line :class:`MonitorgenError`. The Menagerie path
could not be exercised where this was written (no network): its flange frame follows Menagerie's
``attachment_site`` (0, 0.1, 0) in ``wrist_3_link`` with the tool axis along that body's +y.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..errors import MonitorgenError


@dataclass(frozen=True)
class ArmModel:
    """An arm as the builder sees it (names without the attach prefix)."""

    name: str
    joints: tuple[str, ...]
    base_body: str
    flange_body: str
    home: tuple[float, ...]
    """Joint angles holding the camera roughly above the screen, looking down: the IK's starting point."""
    flange_pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    flange_quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    """Tool flange frame in ``flange_body`` (its z is the tool axis)."""
    has_camera: bool = True
    """The MJCF already carries the flange camera and its site; otherwise the builder adds them."""


OWN_ARM = ArmModel(
    name="own",
    joints=("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"),
    base_body="arm_base",
    flange_body="flange",
    # shoulder pan turns the arm (along -x at q = 0) towards +y; the wrist points the tool down.
    home=(-np.pi / 2, -1.9, 1.9, -1.57, -1.57, 0.0),
)

MENAGERIE_UR5E = ArmModel(
    name="menagerie",
    joints=("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
            "wrist_3_joint"),
    base_body="base",
    flange_body="wrist_3_link",
    home=(-1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0),  # Menagerie's "home" keyframe
    flange_pos=(0.0, 0.1, 0.0),
    flange_quat=(float(np.cos(-np.pi / 4)), float(np.sin(-np.pi / 4)), 0.0, 0.0),  # Rx(-90 deg): z -> +y
    has_camera=False,
)

ARMS = {arm.name: arm for arm in (OWN_ARM, MENAGERIE_UR5E)}


def arm_model(name: str) -> ArmModel:
    try:
        return ARMS[name]
    except KeyError:
        raise MonitorgenError(f"unknown arm {name!r}; known: {', '.join(ARMS)}") from None


def load_arm_spec(arm: ArmModel, own_xml) -> mujoco.MjSpec:
    """The arm's MJCF as a spec: the project's file, or Menagerie's UR5e (downloaded once by its package)."""
    if arm.name == "own":
        return mujoco.MjSpec.from_file(str(own_xml))
    try:
        import mujoco_menagerie
    except ImportError:
        raise MonitorgenError(
            "--arm menagerie needs the mujoco-menagerie package: pip install 'monitorgen[menagerie]'"
        ) from None
    try:
        spec = mujoco_menagerie.get("universal_robots_ur5e").spec("ur5e")
    except mujoco_menagerie.MenagerieError as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        reason = first.split(": ", 1)[-1] if first.startswith("http") else first  # drop the download URL
        raise MonitorgenError(f"Menagerie UR5e unavailable ({reason[:120]}); use the default arm (--arm own)") from None
    for light in list(spec.lights):  # the cell has its own lights
        spec.delete(light)
    return spec
