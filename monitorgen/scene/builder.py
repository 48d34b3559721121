"""Builds a :class:`~.description.SceneDescription` into a compiled ``mujoco.MjModel`` with ``mujoco.MjSpec``.

Owns the compiled model's layout and the ids the capture needs (screen, camera, arm joints, object mocap
bodies); the per-geom label tables come from :mod:`.geom_labels`. Must not render: no GL here.

Layout: the static cell (``scenes/cell.xml``: table, flat monitor with the emissive textured screen, lights),
the arm (``scenes/arm_ur5e_dh.xml``, or Menagerie's UR5e, see :mod:`.arms`) attached at ``arm_base``,
and one mocap body per pool object, parked under the table (z = -0.5) until a pose places it. Geom groups: 0 cell, 1 arm, 2 object geoms, 3 object
films (5: an imported arm's collision geoms, never drawn), so a render can hide the films by switching
group 3 off.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..errors import MonitorgenError
from ..labels import TABLE, VOID
from .arms import ArmModel, arm_model, load_arm_spec
from .description import ObjectAsset, Placement, SceneDescription
from .geom_labels import GeomLabels, LabelledObject, geom_labels, named_id

CELL_GROUP, ARM_GROUP, OBJECT_GROUP, FILM_GROUP = 0, 1, 2, 3
PARK_Z = -0.5
ARM_PREFIX = "arm/"
CAMERA_NAME = ARM_PREFIX + "flange_camera"
CAMERA_SITE = ARM_PREFIX + "flange_camera_site"
HIDDEN_GROUP = 5  # collision-only geoms of an imported arm: never drawn
LENS_OFFSET = 0.04  # the camera sits this far out along the tool axis from the flange

_KINDS = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "pillow": mujoco.mjtGeom.mjGEOM_MESH,
    "mesh": mujoco.mjtGeom.mjGEOM_MESH,
}
PILLOW_RESOLUTION = 20


@dataclass(frozen=True)
class Screen:
    """The monitor's screen: geom, material and texture ids, the texture's place in ``tex_data``, geometry."""

    geom_id: int
    material_id: int
    texture_id: int
    texture_adr: int
    texture_shape: tuple[int, int, int]
    centre: np.ndarray
    half_size: np.ndarray
    """Half width (x) and half depth (y) of the screen's emitting area, metres."""


@dataclass
class BuiltScene:
    """A compiled scene and what the capture needs to drive it."""

    description: SceneDescription
    model: mujoco.MjModel
    screen: Screen
    labels: GeomLabels
    camera_id: int
    arm_qpos_adr: np.ndarray
    slot_mocap: np.ndarray
    arm_home: np.ndarray
    """The arm's home joint angles (camera above the screen, looking down): the IK's starting point."""

    @property
    def pool(self) -> tuple[ObjectAsset, ...]:
        return self.description.pool

    def make_data(self) -> mujoco.MjData:
        return mujoco.MjData(self.model)

    def pose_scene(self, data: mujoco.MjData, joint_angles: np.ndarray, placements: list[Placement]) -> None:
        """Put the arm at ``joint_angles`` and the placed objects on the screen; park the rest; run kinematics."""
        data.qpos[self.arm_qpos_adr] = joint_angles
        for slot, mocap in enumerate(self.slot_mocap):
            data.mocap_pos[mocap] = (slot * 0.3 - 1.0, 0.0, PARK_Z)
            data.mocap_quat[mocap] = (1.0, 0.0, 0.0, 0.0)
        for p in placements:
            data.mocap_pos[self.slot_mocap[p.slot]] = p.position
            data.mocap_quat[self.slot_mocap[p.slot]] = p.quat_wxyz
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_camlight(self.model, data)


def _add_object(spec: mujoco.MjSpec, slot: int, asset: ObjectAsset) -> None:
    body = spec.worldbody.add_body(name=f"obj{slot}", mocap=True, pos=[slot * 0.3 - 1.0, 0.0, PARK_Z])
    add_asset_geoms(spec, body, f"obj{slot}", asset)


def add_asset_geoms(spec: mujoco.MjSpec, body, prefix: str, asset: ObjectAsset, collide: bool = False) -> None:
    """Add ``asset``'s geoms (``<prefix>/<geom>``), each with its own material, to ``body``.

    Pillows become superellipsoid meshes, mesh geoms mesh assets of their vertices and faces. Drawn-only
    (``contype = conaffinity = 0``) unless ``collide`` (the physics drop of :mod:`.drop`).
    """
    for g in asset.geoms:
        name = f"{prefix}/{g.name}"
        mat = spec.add_material(name=name, rgba=list(g.look.rgba), specular=g.look.specular,
                                shininess=g.look.shininess, emission=g.look.emission)
        size = list(g.size) + [0.0] * (3 - len(g.size))
        extra = {}
        if g.kind == "pillow":
            # A superellipsoid: exponent e shapes the outline (small = boxy), n the profile (round top).
            mesh = spec.add_mesh(name=name, scale=list(g.size), inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
            mesh.make_supersphere(resolution=PILLOW_RESOLUTION, e=0.25, n=0.7)
            extra["meshname"] = name
        elif g.kind == "mesh":
            assert g.mesh is not None
            mesh = spec.add_mesh(name=name)
            mesh.uservert = g.mesh.vertices.ravel().tolist()
            mesh.userface = g.mesh.faces.ravel().tolist()
            extra["meshname"] = name
            size = [0.0, 0.0, 0.0]
        contact = {"contype": 1, "conaffinity": 1} if collide else {"contype": 0, "conaffinity": 0}
        body.add_geom(name=name, type=_KINDS[g.kind], size=size, **extra, pos=list(g.pos), quat=list(g.quat),
                      material=mat.name, rgba=list(g.look.rgba), **contact,
                      group=FILM_GROUP if g.film else OBJECT_GROUP)


def compile_asset(asset: ObjectAsset) -> mujoco.MjModel:
    """``asset`` alone in a bare model, its geoms as the scene compiles them (raises MuJoCo's ValueError)."""
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="obj")
    add_asset_geoms(spec, body, "obj", asset)
    return spec.compile()


def screen_class(description: SceneDescription) -> int:
    """Semantic id of the screen (the surface objects lie on): the object set's stuff class ``table``, else its
    first stuff class, else void. The default set's is ``table`` = 1."""
    if not description.pool:
        return TABLE
    tax = description.pool[0].taxonomy
    if "table" in tax.stuff:
        return tax.class_id("table")
    return tax.stuff_ids[0] if tax.stuff else VOID


def build_scene(description: SceneDescription) -> BuiltScene:
    """Compile the cell, the arm and the object pool into one model."""
    arm_info = arm_model(description.arm)
    for path in (description.cell_xml, description.arm_xml):
        if not path.is_file():
            raise MonitorgenError(f"{path}: scene file not found")
    spec = mujoco.MjSpec.from_file(str(description.cell_xml))
    th, tw = description.texture_size
    texture = spec.texture("screen")
    texture.width, texture.height = tw, th
    side = max(description.image_size, 64)
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, side)
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, side)

    arm = load_arm_spec(arm_info, description.arm_xml)
    frame = spec.worldbody.add_frame(pos=list(description.arm_base))
    spec.attach(arm, prefix=ARM_PREFIX, frame=frame)
    if not arm_info.has_camera:
        _add_flange_camera(spec, arm_info)
    for slot, asset in enumerate(description.pool):
        _add_object(spec, slot, asset)
    model = spec.compile()
    return _index(description, model, arm_info)


def _add_flange_camera(spec: mujoco.MjSpec, arm: ArmModel) -> None:
    """Give an imported arm the flange camera (and its IK site) and draw only its visual geoms, as group 1.

    The camera looks along the tool axis (+z of the flange frame): a MuJoCo camera looks along its own
    -z, so its frame is the flange frame turned half a turn about x, moved out by :data:`LENS_OFFSET`.
    """
    body = spec.body(ARM_PREFIX + arm.flange_body)
    flange_rot = np.zeros(9)
    mujoco.mju_quat2Mat(flange_rot, np.array(arm.flange_quat))
    pos = np.array(arm.flange_pos) + flange_rot.reshape(3, 3) @ np.array([0.0, 0.0, LENS_OFFSET])
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, np.array(arm.flange_quat), np.array([0.0, 1.0, 0.0, 0.0]))
    body.add_camera(name=CAMERA_NAME, pos=list(pos), quat=list(quat), fovy=42.0)
    body.add_site(name=CAMERA_SITE, pos=list(pos), quat=list(quat), size=[0.005, 0.005, 0.005], group=5)
    base = spec.body(ARM_PREFIX + arm.base_body)
    for geom in base.find_all(mujoco.mjtObj.mjOBJ_GEOM):
        visual = geom.contype == 0 and geom.conaffinity == 0
        geom.group = ARM_GROUP if visual else HIDDEN_GROUP
        geom.contype, geom.conaffinity = 0, 0


def _index(description: SceneDescription, model: mujoco.MjModel, arm_info: ArmModel) -> BuiltScene:
    def oid(kind: mujoco.mjtObj, name: str) -> int:
        return named_id(model, kind, name)

    screen_geom = oid(mujoco.mjtObj.mjOBJ_GEOM, "screen")
    material = int(model.geom_matid[screen_geom])
    tex = oid(mujoco.mjtObj.mjOBJ_TEXTURE, "screen")
    h, w, c = int(model.tex_height[tex]), int(model.tex_width[tex]), int(model.tex_nchannel[tex])
    mesh = int(model.geom_dataid[screen_geom])
    verts = model.mesh_vert[model.mesh_vertadr[mesh]: model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
    mujoco_data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, mujoco_data)
    # MuJoCo re-centres and re-orients meshes: place the vertices in the world to get the panel's extent.
    world = verts @ mujoco_data.geom_xmat[screen_geom].reshape(3, 3).T + mujoco_data.geom_xpos[screen_geom]
    centre = (world.max(axis=0) + world.min(axis=0)) / 2
    half = (world.max(axis=0) - world.min(axis=0))[:2] / 2
    screen = Screen(screen_geom, material, tex, int(model.tex_adr[tex]), (h, w, c), centre, half)

    objects = [LabelledObject(f"obj{s}/", asset.class_id, {g.name: (g.part, g.film) for g in asset.geoms})
               for s, asset in enumerate(description.pool)]
    labels = geom_labels(model, {screen_geom: screen_class(description)}, objects,
                         oid(mujoco.mjtObj.mjOBJ_BODY, ARM_PREFIX + arm_info.base_body))
    slot_mocap = np.array([model.body_mocapid[oid(mujoco.mjtObj.mjOBJ_BODY, f"obj{s}")]
                           for s in range(len(description.pool))], np.int32)
    qpos_adr = np.array([model.jnt_qposadr[oid(mujoco.mjtObj.mjOBJ_JOINT, ARM_PREFIX + j)] for j in arm_info.joints])
    return BuiltScene(
        description=description,
        model=model,
        screen=screen,
        labels=labels,
        camera_id=oid(mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME),
        arm_qpos_adr=qpos_adr,
        slot_mocap=slot_mocap,
        arm_home=np.array(arm_info.home, float),
    )
