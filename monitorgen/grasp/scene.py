"""The grasp cell: a table with one of the test sets' surfaces, lights, the project's arm under joint position
control with a 2F-85-like gripper beside its flange camera (the sensor), an overview camera, and the objects
of a scene: transfusion bags of both designs (jointed, deformable) among the other classes' objects (rigid),
compiled together with ``mujoco.MjSpec``.

Owns the cell (table, arm, gripper, cameras, parking shelf), its configuration, the compiled model with the
indices the skill needs (:class:`GraspScene`), the per-geom label tables in the scene taxonomy's ids
(:func:`monitorgen.scene.geom_labels.geom_labels`, as the capture's, so
:func:`monitorgen.capture.compose_ground_truth` gives the flange camera's ground truth), putting objects into
the physics and parking a picked bag out of the cell. The objects' bodies (the bag model's panels, lug and
hinges; the rigid others) are :mod:`.bag`'s; the object models are the object sets'
(:func:`.clutter.object_models`; the bag class is the config's ``target_class``, resolved by name). Must not
render, plan or perceive.

The arm: position actuators on its six joints with UR5e-class gains and torque limits (shoulder and elbow
kp 2000 N m/rad, kv 400 N m s/rad, 150 N m; wrists kp 500, kv 100, 28 N m; armature 0.1 kg m^2 of the
geared motors), the controller's gravity compensation (``gravcomp``); the executor sets the planned joint
angles as the set points, so a contact (pads on a bag, on another object, on the table) pushes the arm back.
The fingers: position actuators whose force limit is the grip force (see ``scenes/gripper_2f85_like.xml``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import mujoco
import numpy as np

from ..errors import MonitorgenError
from ..labels import PART_CLASSES
from ..scene.arms import OWN_ARM
from ..scene.description import SCENES_DIR, ObjectAsset
from ..scene.geom_labels import GeomLabels, LabelledObject, geom_labels, named_id
from ..scene.surfaces import SURFACE_KINDS, surface_texture
from ..taxonomy import Taxonomy, default_taxonomy
from .bag import COLLISION_GROUP, SOLID, BagPose, SceneBag, SceneObject, add_bag, add_other, scene_bag, scene_object
from .clutter import object_models

ARM_PREFIX = "arm/"
GRIPPER_PREFIX = "gripper/"
CAMERA = ARM_PREFIX + "flange_camera"
CAMERA_SITE = ARM_PREFIX + "flange_camera_site"
TCP_SITE = GRIPPER_PREFIX + "tcp"
OVERVIEW_CAMERA = "overview"
FINGERS = (GRIPPER_PREFIX + "finger_left", GRIPPER_PREFIX + "finger_right")
PADS = (GRIPPER_PREFIX + "finger_left_pad", GRIPPER_PREFIX + "finger_right_pad")
FINGER_OPEN, FINGER_CLOSED = 0.0, 0.0425
"""Finger slide positions: open (inner pad faces 85 mm apart, the 2F-85's stroke) and closed (touching)."""
PARKING = np.array([2.5, 2.5, 0.0])
"""Where picked bags are put down (a shelf out of every camera's view): the bag is 'hung', out of the scene."""
ARM_GAINS = {"shoulder_pan": (2000.0, 400.0, 150.0), "shoulder_lift": (2000.0, 400.0, 150.0),
             "elbow": (2000.0, 400.0, 150.0), "wrist_1": (500.0, 100.0, 28.0), "wrist_2": (500.0, 100.0, 28.0),
             "wrist_3": (500.0, 100.0, 28.0)}
"""(kp N m/rad, kv N m s/rad, torque limit N m) per joint: a UR5e's rated torques (150 N m for the size-3
joints, 28 N m for the wrists) with position gains of the order MuJoCo Menagerie's UR5e uses."""
ARM_ARMATURE = 0.1


@dataclass(frozen=True)
class GraspSceneConfig:
    """The cell's files, where the arm stands, the bags' physics, the image size, the table's look, the target."""

    cell_xml: Path = field(default_factory=lambda: SCENES_DIR / "grasp_cell.xml")
    arm_xml: Path = field(default_factory=lambda: SCENES_DIR / "arm_ur5e_dh.xml")
    gripper_xml: Path = field(default_factory=lambda: SCENES_DIR / "gripper_2f85_like.xml")
    arm_base: tuple[float, float, float] = (0.0, -0.42, 0.0)
    image_size: int = 480
    """Side of the flange camera's (square) image."""
    hinge_stiffness: float = 0.03
    """N m / rad between panels: a filled bag resists bending a little."""
    hinge_damping: float = 0.004
    bag_friction: float = 0.5
    table_texture_seed: int = 7
    surface: str = "wood"
    """The table's surface: one of :data:`monitorgen.scene.surfaces.SURFACE_KINDS` (the test sets')."""
    target_class: str = "transfusion_bag"
    """The class whose objects are picked (by name; ids from the taxonomy)."""
    target_part: str = "seal"
    """The part of the target class the lug lies opposite of."""


@dataclass
class GraspScene:
    """The compiled cell and the indices the skill needs."""

    config: GraspSceneConfig
    model: mujoco.MjModel
    labels: GeomLabels
    taxonomy: Taxonomy
    assets: tuple[ObjectAsset, ...]
    camera_id: int
    overview_id: int
    arm_qpos_adr: np.ndarray
    arm_dof_adr: np.ndarray
    arm_actuators: np.ndarray
    arm_home: np.ndarray
    finger_qpos_adr: np.ndarray
    finger_actuators: np.ndarray
    pad_geoms: np.ndarray
    bags: list[SceneBag]
    others: list[SceneObject]
    table_geom: int
    arm_kp: np.ndarray = field(default_factory=lambda: np.array([g[0] for g in ARM_GAINS.values()]))
    arm_kv: np.ndarray = field(default_factory=lambda: np.array([g[1] for g in ARM_GAINS.values()]))

    # --- the single-bag scene's view (its only bag) --------------------------------------------------
    @property
    def bag(self) -> SceneBag:
        return self.bags[0]

    @property
    def bag_bodies(self) -> np.ndarray:
        return self.bag.bodies

    @property
    def hinge_qpos_adr(self) -> np.ndarray:
        return self.bag.hinge_qpos_adr

    @property
    def seal_geoms(self) -> np.ndarray:
        return self.bag.seal_geoms

    @property
    def lug_body(self) -> int:
        return self.bag.lug_body

    @property
    def target_class_id(self) -> int:
        return self.taxonomy.class_id(self.config.target_class)

    @property
    def target_part_id(self) -> int:
        return self.taxonomy.part_id(self.config.target_class, self.config.target_part)

    def make_data(self) -> mujoco.MjData:
        return mujoco.MjData(self.model)

    def reset(self, data: mujoco.MjData, joint_angles: np.ndarray | None = None) -> None:
        """Arm at ``joint_angles`` (default home) and held there, gripper open, every object parked."""
        mujoco.mj_resetData(self.model, data)
        q = self.arm_home if joint_angles is None else joint_angles
        data.qpos[self.arm_qpos_adr] = q
        self.set_arm(data, q)
        data.qpos[self.finger_qpos_adr] = FINGER_OPEN
        data.ctrl[self.finger_actuators] = FINGER_OPEN
        for k in range(len(self.assets)):
            self.park(data, k, forward=False)
        mujoco.mj_forward(self.model, data)

    def set_arm(self, data: mujoco.MjData, q: np.ndarray, qdot: np.ndarray | None = None) -> None:
        """The arm servo's references: joint angles ``q`` and velocities ``qdot`` (default 0)."""
        qdot = np.zeros(len(q)) if qdot is None else qdot
        data.ctrl[self.arm_actuators] = self.arm_kp * np.asarray(q) + self.arm_kv * qdot

    def arm_reference(self, data: mujoco.MjData) -> np.ndarray:
        """The servo's joint-angle reference where its velocity reference is 0 (at rest, between segments)."""
        return data.ctrl[self.arm_actuators] / self.arm_kp

    def place(self, data: mujoco.MjData, poses: Sequence[BagPose | None], joint_angles: np.ndarray | None = None
              ) -> None:
        """Reset ``data`` and put object ``k`` at ``poses[k]`` (None: parked), bags flat."""
        self.reset(data, joint_angles)
        for k, pose in enumerate(poses):
            if pose is not None:
                self._put(data, k, pose)
        mujoco.mj_forward(self.model, data)

    def place_bag(self, data: mujoco.MjData, pose: BagPose, joint_angles: np.ndarray | None = None) -> None:
        """The single-bag scene: its bag at ``pose`` (others, if any, parked)."""
        self.place(data, [pose] + [None] * (len(self.assets) - 1), joint_angles)

    def _free(self, k: int) -> tuple[int, int, np.ndarray, float]:
        """(qpos address, dof address, root body's offset in the object frame, face-down height) of object k."""
        for b in self.bags:
            if b.index == k:
                root = self.model.body_pos[b.bodies[0]].copy()
                return b.qpos_adr, b.dof_adr, root, b.layout.height
        for o in self.others:
            if o.index == k:
                return o.qpos_adr, o.dof_adr, np.zeros(3), float(self.assets[k].height)
        raise IndexError(k)

    def _put(self, data: mujoco.MjData, k: int, pose: BagPose) -> None:
        # A face-down object turns half a turn about its own x axis and rests on its top.
        qadr, dadr, root, height = self._free(k)
        rot = np.zeros(9)
        yaw_q = np.array([np.cos(pose.yaw / 2), 0.0, 0.0, np.sin(pose.yaw / 2)])
        flip = np.array([1.0, 0.0, 0.0, 0.0]) if pose.face_up else np.array([0.0, 1.0, 0.0, 0.0])
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, yaw_q, flip)
        mujoco.mju_quat2Mat(rot, quat)
        origin = np.array([pose.x, pose.y, pose.z + (0.0 if pose.face_up else height)])
        data.qpos[qadr: qadr + 3] = origin + rot.reshape(3, 3) @ root
        data.qpos[qadr + 3: qadr + 7] = quat
        data.qvel[dadr: dadr + 6] = 0.0
        for b in self.bags:
            if b.index == k:
                data.qpos[b.hinge_qpos_adr] = 0.0
                data.qvel[[self.model.jnt_dofadr[j] for j in self._hinge_joints(b)]] = 0.0

    def _hinge_joints(self, bag: SceneBag) -> list[int]:
        return [int(self.model.body_jntadr[b]) for b in bag.bodies[1:]]

    def park(self, data: mujoco.MjData, k: int, forward: bool = True) -> None:
        """Put object ``k`` on the parking shelf (a picked bag is taken out of the scene)."""
        self._put(data, k, BagPose(float(PARKING[0] + 0.3 * k), float(PARKING[1]), 0.0, True, 0.0))
        if forward:
            mujoco.mj_forward(self.model, data)

    def is_parked(self, data: mujoco.MjData, k: int) -> bool:
        qadr = self._free(k)[0]
        return bool(np.linalg.norm(data.qpos[qadr: qadr + 2] - PARKING[:2]) < 1.5)

    def object_pose(self, data: mujoco.MjData, k: int) -> np.ndarray:
        """Position (3) and quaternion (4) of object k's root body (for "disturbed")."""
        qadr = self._free(k)[0]
        return data.qpos[qadr: qadr + 7].copy()

    def lug_position(self, data: mujoco.MjData, bag: SceneBag | None = None) -> np.ndarray:
        """World position of a bag's lug centre (the true grasp point, on the tab's mid-plane)."""
        bag = self.bag if bag is None else bag
        b = bag.lug_body
        return data.xpos[b] + data.xmat[b].reshape(3, 3) @ bag.lug_local

    def bag_lowest_z(self, data: mujoco.MjData, bag: SceneBag | None = None) -> float:
        """Lowest point of a bag's collision boxes (world z), from their corners."""
        bag = self.bag if bag is None else bag
        return _lowest(self.model, data, bag.collision_geoms)

    def object_lowest_z(self, data: mujoco.MjData, k: int) -> float:
        for b in self.bags:
            if b.index == k:
                return self.bag_lowest_z(data, b)
        return _lowest(self.model, data, next(o for o in self.others if o.index == k).collision_geoms)

    def nearest_bag(self, data: mujoco.MjData, point: np.ndarray) -> tuple[SceneBag, float]:
        """(the live bag whose lug centre lies nearest ``point`` in the table plane, that distance in mm)."""
        live = [b for b in self.bags if not self.is_parked(data, b.index)]
        dist = [float(np.linalg.norm(point[:2] - self.lug_position(data, b)[:2])) for b in live]
        i = int(np.argmin(dist))
        return live[i], 1000 * dist[i]

    def nearest_seal_mm(self, data: mujoco.MjData, point: np.ndarray) -> float:
        """Distance (table plane, mm) from ``point`` to the nearest live bag's seal (its seal geoms' centre): a
        grasp point nearer a seal than any lug went to the wrong end."""
        seals = [data.geom_xpos[b.seal_geoms].mean(axis=0) for b in self.bags if not self.is_parked(data, b.index)]
        return float(1000 * min(np.linalg.norm(point[:2] - q[:2]) for q in seals))

    def held(self, data: mujoco.MjData, success_height: float) -> tuple[SceneBag | None, bool, dict]:
        """(the bag held at its lug: its lowest point ``success_height`` over the table and both pads on its lug,
        or None; whether some bag was lifted pinched by both pads; the record of the bag the pads touch)."""
        held, lifted, info = None, False, {}
        for b in self.bags:
            if self.is_parked(data, b.index):
                continue
            low = self.bag_lowest_z(data, b)
            left, right = self.finger_contacts(data, bag=b)
            on_lug = all(self.finger_contacts(data, lug_only=True, bag=b))
            if left or right or low >= success_height:
                info = {"bag_height_m": float(low), "contacts": [bool(left), bool(right)], "held_by_lug": on_lug,
                        "held_bag": b.index, "bend_rad": float(np.abs(data.qpos[b.hinge_qpos_adr]).sum())}
            if low >= success_height and left and right:
                lifted = True
                if on_lug:
                    held = b
                    break
        return held, lifted, info

    def finger_contacts(self, data: mujoco.MjData, lug_only: bool = False, bag: SceneBag | None = None
                        ) -> tuple[bool, bool]:
        """Whether each pad touches a bag (``lug_only``: its lug panel, where the bag is to be held)."""
        bag = self.bag if bag is None else bag
        bodies = {int(bag.lug_body)} if lug_only else set(bag.bodies.tolist())
        touching = [False, False]
        for k in range(data.ncon):
            c = data.contact[k]
            for i, pad in enumerate(self.pad_geoms):
                other = c.geom2 if c.geom1 == pad else c.geom1 if c.geom2 == pad else -1
                if other >= 0 and int(self.model.geom_bodyid[other]) in bodies:
                    touching[i] = True
        return touching[0], touching[1]


def moved_pose(a: np.ndarray, b: np.ndarray, distance: float, angle_deg: float) -> bool:
    """Whether an object moved between poses ``a`` and ``b`` (position, quaternion: :meth:`GraspScene.object_pose`)
    by more than ``distance`` or turned by more than ``angle_deg``."""
    if np.linalg.norm(a[:3] - b[:3]) > distance:
        return True
    dot = abs(float(np.dot(a[3:], b[3:])))
    return 2 * np.degrees(np.arccos(min(1.0, dot))) > angle_deg


def _lowest(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray) -> float:
    low = np.inf
    corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    for g in geoms:
        world = (corners * model.geom_size[g]) @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        low = min(low, float(world[:, 2].min()))
    return low


# --- the cell -----------------------------------------------------------------------------------------


def _table_texture(size: int, cfg: GraspSceneConfig) -> np.ndarray:
    """The table's surface (monitorgen.scene.surfaces, the test scenes' generator)."""
    if cfg.surface not in SURFACE_KINDS:
        raise MonitorgenError(f"grasp scene: surface {cfg.surface!r} is not one of {', '.join(SURFACE_KINDS)}")
    return surface_texture(cfg.surface, size, np.random.default_rng(cfg.table_texture_seed))


def _arm_spec(cfg: GraspSceneConfig) -> mujoco.MjSpec:
    arm = mujoco.MjSpec.from_file(str(cfg.arm_xml))
    for joint in arm.joints:
        joint.armature, joint.damping = ARM_ARMATURE, [0.0, 0.0, 0.0]
    for body in arm.bodies:
        body.gravcomp = 1.0  # the controller's gravity compensation
    for name, (kp, kv, tau) in ARM_GAINS.items():
        # tau = ctrl - kp q - kv qdot with ctrl = kp q_ref + kv qdot_ref (set by the executor): a joint servo
        # with position and velocity references, as an industrial arm's, clamped to the joint's torque limit
        act = arm.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.gainprm[0] = 1.0
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.biasprm[:3] = [0.0, -kp, -kv]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-tau, tau]
    return arm


def build_grasp_scene(cfg: GraspSceneConfig = GraspSceneConfig(), with_bag: bool = True,
                      objects: Sequence[ObjectAsset] | None = None, taxonomy: Taxonomy | None = None
                      ) -> GraspScene | mujoco.MjModel:
    """Compile the cell with ``objects`` (default: one design-A bag, the single-bag scene); ``with_bag=False``
    gives the arm + gripper model alone (the planner's IK model). Objects of ``cfg.target_class`` are built as
    jointed bags, the others as rigid bodies; their ids come from ``taxonomy`` (default: the default set's)."""
    for path in (cfg.cell_xml, cfg.arm_xml, cfg.gripper_xml):
        if not Path(path).is_file():
            raise MonitorgenError(f"{path}: scene file not found")
    taxonomy = default_taxonomy() if taxonomy is None else taxonomy
    if objects is None:  # the single-bag scene: the first bag design of the object models
        objects = object_models(cfg.target_class)[0][:1]
    objects = tuple(objects)
    spec = mujoco.MjSpec.from_file(str(cfg.cell_xml))
    side = max(cfg.image_size, 64)
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, side)
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, side)
    spec.attach(_arm_spec(cfg), prefix=ARM_PREFIX, frame=spec.worldbody.add_frame(pos=list(cfg.arm_base)))
    gripper = mujoco.MjSpec.from_file(str(cfg.gripper_xml))
    for body in gripper.bodies:
        body.gravcomp = 1.0
    flange = spec.body(ARM_PREFIX + OWN_ARM.flange_body)
    spec.attach(gripper, prefix=GRIPPER_PREFIX, frame=flange.add_frame())
    # The overview camera: from the table's far corner, looking at the bag area and the lift.
    eye, target = np.array([0.78, 0.62, 0.5]), np.array([0.0, 0.03, 0.19])
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    rot = np.stack([right, np.cross(right, forward), -forward], axis=1)  # MuJoCo camera: x right, y up, -z ahead
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rot.ravel())
    spec.worldbody.add_camera(name=OVERVIEW_CAMERA, pos=list(eye), quat=list(quat), fovy=45.0)
    spec.worldbody.add_geom(name="parking", type=mujoco.mjtGeom.mjGEOM_BOX, size=[2.0, 0.5, 0.02],
                            pos=[PARKING[0] + 1.5, PARKING[1], -0.02], group=COLLISION_GROUP, contype=SOLID,
                            conaffinity=SOLID)
    table = spec.geom("table")
    table.contype, table.conaffinity = SOLID, SOLID
    if with_bag:
        for k, asset in enumerate(objects):
            if asset.class_name == cfg.target_class:
                add_bag(spec, asset, f"obj{k}/", cfg.hinge_stiffness, cfg.hinge_damping, cfg.bag_friction)
            else:
                add_other(spec, asset, f"obj{k}/", cfg.bag_friction)
    try:
        model = spec.compile()
    except ValueError as e:
        raise MonitorgenError(f"grasp scene does not compile: {str(e).splitlines()[0]}") from None
    if not with_bag:
        return model
    _write_table_texture(model, cfg)
    return _index(cfg, model, objects, taxonomy)


def _write_table_texture(model: mujoco.MjModel, cfg: GraspSceneConfig) -> None:
    tex = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, "table")
    h, w, c = int(model.tex_height[tex]), int(model.tex_width[tex]), int(model.tex_nchannel[tex])
    image = _table_texture(max(h, w), cfg)[:h, :w]
    adr = int(model.tex_adr[tex])
    model.tex_data[adr: adr + h * w * c] = image[..., :c].reshape(-1)


def _part_id(taxonomy: Taxonomy, asset: ObjectAsset, part: int) -> int:
    """The scene taxonomy's id of a model geom's part (a model's part ids are its own taxonomy's, or the
    default set's where the model carries none)."""
    if part == 0:
        return 0
    cls = asset.class_name
    own = getattr(asset, "taxonomy", None)
    if own is not None:
        return taxonomy.part_id(cls, own.part_name(part))
    name = PART_CLASSES[part]
    if not name.startswith(cls + "_"):
        raise MonitorgenError(f"part {name!r} does not belong to class {cls!r}")
    return taxonomy.part_id(cls, name[len(cls) + 1:])


def _index(cfg: GraspSceneConfig, model: mujoco.MjModel, objects: tuple[ObjectAsset, ...],
           taxonomy: Taxonomy) -> GraspScene:
    def oid(kind: mujoco.mjtObj, name: str) -> int:
        return named_id(model, kind, name, "grasp scene")

    J, B, G = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_GEOM
    arm_joints = [oid(J, ARM_PREFIX + j) for j in OWN_ARM.joints]
    finger_joints = [oid(J, f) for f in FINGERS]
    table = oid(G, "table")
    labelled = [LabelledObject(f"obj{k}/", taxonomy.class_id(a.class_name),
                               {g.name: (_part_id(taxonomy, a, g.part), g.film) for g in a.geoms})
                for k, a in enumerate(objects)]
    labels = geom_labels(model, {table: taxonomy.class_id("table")}, labelled,
                         oid(B, ARM_PREFIX + OWN_ARM.base_body), "grasp scene")
    seal_id = taxonomy.part_id(cfg.target_class, cfg.target_part)
    bags, others = [], []
    for k, asset in enumerate(objects):
        prefix = f"obj{k}/"
        free = oid(J, f"{prefix}free")
        if asset.class_name == cfg.target_class:
            bags.append(scene_bag(model, k, asset, prefix, free, labels, seal_id))
        else:
            others.append(scene_object(model, k, asset, prefix, free))
    return GraspScene(
        config=cfg,
        model=model,
        labels=labels,
        taxonomy=taxonomy,
        assets=objects,
        camera_id=oid(mujoco.mjtObj.mjOBJ_CAMERA, CAMERA),
        overview_id=oid(mujoco.mjtObj.mjOBJ_CAMERA, OVERVIEW_CAMERA),
        arm_qpos_adr=np.array([model.jnt_qposadr[j] for j in arm_joints]),
        arm_dof_adr=np.array([model.jnt_dofadr[j] for j in arm_joints]),
        arm_actuators=np.array([oid(mujoco.mjtObj.mjOBJ_ACTUATOR, ARM_PREFIX + j) for j in OWN_ARM.joints]),
        arm_home=np.array(OWN_ARM.home, float),
        finger_qpos_adr=np.array([model.jnt_qposadr[j] for j in finger_joints]),
        finger_actuators=np.array([oid(mujoco.mjtObj.mjOBJ_ACTUATOR, f) for f in FINGERS]),
        pad_geoms=np.array([oid(G, p) for p in PADS]),
        bags=bags,
        others=others,
        table_geom=table,
    )

