"""The grasp cell: a table with one of the test sets' surfaces, lights, the project's arm under joint position
control with a 2F-85-like gripper beside its flange camera, and the objects of a scene: transfusion bags of
both designs (jointed, deformable) among the other classes' objects (rigid), built with ``mujoco.MjSpec``.

Owns the compiled physics model, the bags' construction from the object models (the object sets' models,
:func:`.clutter.object_models`; the bag class is the config's ``target_class``, resolved by name), the
per-geom label tables (the capture's :class:`~monitorgen.scene.geom_labels.GeomLabels` with the taxonomy's ids, so
:func:`monitorgen.capture.compose_ground_truth` gives the flange camera's ground truth), putting objects into
the physics and parking a picked bag out of the cell. Must not render, plan or perceive.

A bag. Any transfusion-bag model (lug at one end, the seal at the other; design B's is mirrored so that its lug
is at -x too, which changes nothing of its look) is cut across its length into five bodies joined by hinges
about the bag's width axis: the lug panel (the hanging tab with its hole and the rim's end; rigid, 6 mm thick,
so a pinch there holds), three chamber panels (the chambers' length cut in thirds; each chamber's pillow cut
with the pieces overlapping 5 mm so no seam shows) and the port panel (the rigid seal: nozzle, cap, welded
port film). The layout (lug extent, hinge lines, height) is read from the model's geoms by name (``lug_*``,
``rim``, ``chamber_*_foil``, ``port_film``, ``nozzle``, ``cap``). Hinges have a small stiffness and damping
(filled chambers resist bending a little). Mass: design A 0.45 kg, design B 0.30 kg (filled 1-litre and
0.5-litre three-chamber bags weigh about 0.3-0.6 kg), 90 % in the chambers. Collision shapes are boxes per
panel (group 4, never drawn); drawn geoms (groups 2 and 3) never collide. Jointed panels rather than a flex
film: see docs/grasp.md (Limits) for what a MuJoCo flex film gave and what it did not.

Other objects (bottles, medical bags) are one rigid free body each: their drawn geoms and a collision box of
each drawn geom's bounds (a flat bag's rim stays 1.2 mm thin, its chamber as tall as it is), with a plausible
mass (250 ml bottle 0.28 kg, IV bag 0.3 kg, pouch 0.03 kg, drainage bag 0.25 kg).

The arm: position actuators on its six joints with UR5e-class gains and torque limits (shoulder and elbow
kp 2000 N m/rad, kv 400 N m s/rad, 150 N m; wrists kp 500, kv 100, 28 N m; armature 0.1 kg m^2 of the
geared motors), the controller's gravity compensation (``gravcomp``); the executor sets the planned joint
angles as the set points, so a contact (pads on a bag, on another object, on the table) pushes the arm back.
The fingers: position actuators whose force limit is the grip force (see ``scenes/gripper_2f85_like.xml``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

import mujoco
import numpy as np

from ..errors import MonitorgenError
from ..labels import PART_CLASSES
from ..scene.arms import OWN_ARM
from ..scene.builder import FILM_GROUP, OBJECT_GROUP, PILLOW_RESOLUTION
from ..scene.description import SCENES_DIR, GeomPart, ObjectAsset
from ..scene.geom_labels import GeomLabels, LabelledObject, geom_labels, named_id
from ..taxonomy import Taxonomy, default_taxonomy

ARM_PREFIX = "arm/"
GRIPPER_PREFIX = "gripper/"
CAMERA = ARM_PREFIX + "flange_camera"
CAMERA_SITE = ARM_PREFIX + "flange_camera_site"
TCP_SITE = GRIPPER_PREFIX + "tcp"
OVERVIEW_CAMERA = "overview"
COLLISION_GROUP = 4
LUG_HALF_THICKNESS = 0.003
PILLOW_OVERLAP = 0.005
"""A cut chamber's pieces reach this far past the hinge line into their neighbours (drawn only; no seam)."""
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
PAD_BITS, SOLID, THIN_FILM = 1, 3, 2
"""Collision bits (contype = conaffinity): the pads (1) touch solids (3: table, objects, bag panels) but not the
bags' welded rim strips (2: two 0.25 mm foils, which fold under a pad rather than hold it off, as a rigid
strip level with a face-down lug's top would); rim strips touch solids."""
OTHER_MASS = {"bottle": 0.28, "medical_bag_iv": 0.3, "medical_bag_pouch": 0.03, "medical_bag_drainage": 0.25}
BAG_MASS = {"transfusion_bag": 0.45, "transfusion_bag_b": 0.30}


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


@dataclass(frozen=True)
class BagPose:
    """Where an object lies: its frame's (x, y) on the table, yaw (rad), whether its front faces up, and the
    height its underside starts at (0: on the table; above: dropped onto what lies below)."""

    x: float
    y: float
    yaw: float
    face_up: bool = True
    z: float = 0.0

    def to_json(self) -> dict:
        return {"x": self.x, "y": self.y, "yaw_deg": float(np.rad2deg(self.yaw)), "face_up": self.face_up,
                "z": self.z}


@dataclass(frozen=True)
class BagLayout:
    """A bag model's geometry in its own frame (lug towards -x), read from its geoms."""

    lug_x: tuple[float, float]
    lug_half_width: float
    bounds: tuple[float, float, float, float]
    """x of the four hinge lines."""
    height: float
    """Top of the chambers above the rim's underside."""
    rim: tuple[float, float]
    """Half-size (x, y) of the welded rim."""
    port: tuple[float, float, float, float]
    """Port film: x0, x1, half-width, top."""
    seal: tuple[float, float, float, float, float]
    """Seal box: x0, x1, half-width, z0, z1."""
    mirrored: bool
    """The model's lug was at +x: it is turned half a turn about z to put it at -x."""


@dataclass
class SceneBag:
    """One bag of the compiled scene: its bodies, joints and the indices the skill needs."""

    index: int
    """Its object index in the scene (instance slot)."""
    name: str
    layout: BagLayout
    bodies: np.ndarray
    qpos_adr: int
    dof_adr: int
    hinge_qpos_adr: np.ndarray
    collision_geoms: np.ndarray
    seal_geoms: np.ndarray
    lug_body: int
    lug_local: np.ndarray
    """The lug's centre (the true grasp point) in the lug body's frame."""


@dataclass
class SceneObject:
    """A rigid object of the scene (another class): its body and free joint."""

    index: int
    name: str
    body: int
    qpos_adr: int
    dof_adr: int
    collision_geoms: np.ndarray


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


def _lowest(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray) -> float:
    low = np.inf
    corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    for g in geoms:
        world = (corners * model.geom_size[g]) @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        low = min(low, float(world[:, 2].min()))
    return low


# --- the bag ------------------------------------------------------------------------------------------


def _extent(geoms: list[GeomPart]) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = zip(*(g.bounds() for g in geoms))
    return np.min(lo, axis=0), np.max(hi, axis=0)


def mirrored(asset: ObjectAsset) -> ObjectAsset:
    """The model turned half a turn about z (x, y -> -x, -y; every geom is symmetric under it)."""
    return replace(asset, geoms=tuple(replace(g, pos=(-g.pos[0], -g.pos[1], g.pos[2])) for g in asset.geoms))


def bag_layout(asset: ObjectAsset) -> tuple[ObjectAsset, BagLayout]:
    """The bag model with its lug at -x and its layout, read from its geoms by name (see the module docstring)."""
    by = {g.name: g for g in asset.geoms}
    lug = [g for g in asset.geoms if g.name.startswith("lug")]
    if not lug or "rim" not in by or "cap" not in by:
        raise MonitorgenError(f"{asset.name}: a bag model needs lug_*, rim and cap geoms")
    flip = _extent(lug)[0][0] > 0
    if flip:
        asset = mirrored(asset)
        by = {g.name: g for g in asset.geoms}
        lug = [g for g in asset.geoms if g.name.startswith("lug")]
    lo, hi = _extent(lug)
    chambers = [g for g in asset.geoms if g.name.startswith("chamber") and g.name.endswith("_foil")]
    c_lo, c_hi = _extent(chambers)
    step = (c_hi[0] - c_lo[0]) / 3
    bounds = (float(c_lo[0]), float(c_lo[0] + step), float(c_lo[0] + 2 * step), float(c_hi[0]))
    port = by.get("port_film")
    p_lo, p_hi = _extent([port]) if port else (np.array([bounds[3], 0, 0]), np.array([bounds[3], 0, 0]))
    seal = [by[n] for n in ("nozzle", "cap", "cap_ring") if n in by]
    s_lo, s_hi = _extent(seal)
    cap = by["cap"]
    rim = by["rim"]
    return asset, BagLayout(
        lug_x=(float(lo[0]), float(hi[0])), lug_half_width=float(hi[1]), bounds=bounds, height=float(c_hi[2]),
        rim=(float(rim.size[0]), float(rim.size[1])),
        port=(float(p_lo[0]), float(p_hi[0]), float(p_hi[1]), float(p_hi[2])),
        seal=(float(p_hi[0]), float(s_hi[0]), float(cap.size[0]), max(0.0003, float(s_lo[2])), float(s_hi[2])),
        mirrored=bool(flip))


def _panel_of(x: float, bounds: tuple[float, ...]) -> int:
    return int(np.searchsorted(bounds, x))


def split_bag_geoms(geoms: tuple[GeomPart, ...], bounds: tuple[float, ...]) -> list[list[GeomPart]]:
    """The bag's geoms shared out to the five panels; boxes and pillows crossing a hinge line are cut there
    into pieces (each keeps its look, part and film flag). Lug geoms get the tab's thickness."""
    edges = (-np.inf, *bounds, np.inf)
    panels: list[list[GeomPart]] = [[] for _ in range(len(bounds) + 1)]
    for g in geoms:
        if g.name.startswith("lug"):
            g = replace(g, size=(g.size[0], g.size[1], LUG_HALF_THICKNESS),
                        pos=(g.pos[0], g.pos[1], LUG_HALF_THICKNESS))
        if g.kind in ("box", "pillow") and g.quat == (1.0, 0.0, 0.0, 0.0):
            lo, hi = g.pos[0] - g.size[0], g.pos[0] + g.size[0]
            cuts = [lo] + [b for b in bounds if lo + 1e-4 < b < hi - 1e-4] + [hi]
            for k, (a, b) in enumerate(zip(cuts[:-1], cuts[1:])):
                name = g.name if len(cuts) == 2 else f"{g.name}_{k}"
                if g.kind == "pillow":  # overlap at the cuts, so a chamber shows no seam where it is cut
                    a, b = a - (PILLOW_OVERLAP if k > 0 else 0.0), b + (PILLOW_OVERLAP if k < len(cuts) - 2 else 0.0)
                piece = replace(g, name=name, size=((b - a) / 2, *g.size[1:]), pos=((a + b) / 2, *g.pos[1:]))
                panels[_panel_of((a + b) / 2, bounds)].append(piece)
        else:
            panels[_panel_of(g.pos[0], bounds)].append(g)
    assert all(edges[i] <= min(p.pos[0] for p in panel) <= edges[i + 1] for i, panel in enumerate(panels))
    return panels


Box = tuple[tuple[float, float, float], tuple[float, float, float]]


def _collision_boxes(layout: BagLayout, panel: int) -> list[Box]:
    """(centre, half-size) of each collision box of a panel, in the bag frame."""
    rim_t = 0.0005  # the welded rim: two 0.2-0.3 mm foils (drawn 1.2 mm thick, as in the capture)
    bounds, hy = layout.bounds, layout.rim[1]

    def box(x0, x1, half_y, z0, z1):
        return ((x0 + x1) / 2, 0.0, (z0 + z1) / 2), ((x1 - x0) / 2, half_y, (z1 - z0) / 2)

    if panel == 0:
        return [box(*layout.lug_x, layout.lug_half_width, 0.0, 2 * LUG_HALF_THICKNESS),
                box(layout.lug_x[1], bounds[0], hy, 0.0, rim_t)]
    if panel == len(bounds):
        p0, p1, phy, ptop = layout.port
        s0, s1, shy, sz0, sz1 = layout.seal
        return [box(bounds[-1], layout.rim[0], hy, 0.0, rim_t), box(p0, p1, phy, 0.0, ptop),
                box(s0, s1, shy, sz0, sz1)]
    return [box(bounds[panel - 1], bounds[panel], hy, 0.0, layout.height)]


KINDS = {"box": mujoco.mjtGeom.mjGEOM_BOX, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
         "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE, "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
         "sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "pillow": mujoco.mjtGeom.mjGEOM_MESH}


def _add_drawn(spec: mujoco.MjSpec, body, prefix: str, g: GeomPart, x0: float = 0.0) -> None:
    name = f"{prefix}{g.name}"
    mat = spec.add_material(name=name, rgba=list(g.look.rgba), specular=g.look.specular,
                            shininess=g.look.shininess, emission=g.look.emission)
    extra = {}
    if g.kind == "pillow":
        mesh = spec.add_mesh(name=name, scale=list(g.size), inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
        mesh.make_supersphere(resolution=PILLOW_RESOLUTION, e=0.25, n=0.7)
        extra["meshname"] = name
    size = list(g.size) + [0.0] * (3 - len(g.size))
    body.add_geom(name=name, type=KINDS[g.kind], size=size, pos=[g.pos[0] - x0, g.pos[1], g.pos[2]],
                  quat=list(g.quat), material=mat.name, rgba=list(g.look.rgba), contype=0, conaffinity=0,
                  density=0, group=FILM_GROUP if g.film else OBJECT_GROUP, **extra)


def _add_bag(spec: mujoco.MjSpec, cfg: GraspSceneConfig, asset: ObjectAsset, prefix: str) -> None:
    asset, layout = bag_layout(asset)
    panels = split_bag_geoms(asset.geoms, layout.bounds)
    n = len(panels)
    mass = BAG_MASS.get(asset.name, 0.4)
    masses = [0.033 * mass] + [0.3 * mass] * (n - 2) + [0.067 * mass]
    origins = [layout.lug_x[0]] + list(layout.bounds)  # each body's frame: its lug-side edge
    parent = spec.worldbody
    for k, geoms in enumerate(panels):
        x0 = origins[k]
        pos = [x0 if k == 0 else x0 - origins[k - 1], 0.0, 0.0]
        body = parent.add_body(name=f"{prefix}panel{k}", pos=pos)
        if k == 0:
            body.add_freejoint(name=f"{prefix}free")
        else:
            body.add_joint(name=f"{prefix}hinge{k}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 1.0, 0.0],
                           pos=[0.0, 0.0, 0.0006], range=[-2.2, 2.2], stiffness=[cfg.hinge_stiffness, 0.0, 0.0],
                           damping=[cfg.hinge_damping, 0.0, 0.0], armature=1e-4)
        boxes = _collision_boxes(layout, k)
        lo = min(c[0] - s[0] for c, s in boxes)
        hi = max(c[0] + s[0] for c, s in boxes)
        m = masses[k]  # inertia of a uniform box over the panel's footprint (fluid fills the chambers)
        hx, hy, hz = (hi - lo) / 2, layout.rim[1], layout.height / 2
        body.explicitinertial = True
        body.mass = m
        body.ipos = [(lo + hi) / 2 - x0, 0.0, hz]
        body.inertia = [m / 3 * (hy**2 + hz**2), m / 3 * (hx**2 + hz**2), m / 3 * (hx**2 + hy**2)]
        for j, (c, s) in enumerate(boxes):
            film = s[2] < 0.001  # a welded rim strip: folds under a pad, so the pads pass it (see THIN_FILM)
            bits = THIN_FILM if film else SOLID
            body.add_geom(name=f"{prefix}collide{k}_{j}", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(s),
                          pos=[c[0] - x0, c[1], c[2]], group=COLLISION_GROUP, contype=bits, conaffinity=bits,
                          condim=4, friction=[cfg.bag_friction, 0.005, 0.0001], density=0, rgba=[1, 0, 0, 0.3])
        for g in geoms:
            _add_drawn(spec, body, prefix, g, x0)
        parent = body


def _add_other(spec: mujoco.MjSpec, cfg: GraspSceneConfig, asset: ObjectAsset, prefix: str) -> None:
    body = spec.worldbody.add_body(name=f"{prefix}body")
    body.add_freejoint(name=f"{prefix}free")
    lo, hi = asset.bounds()
    lo = np.maximum(lo, [-np.inf, -np.inf, 0.0])
    m = OTHER_MASS.get(asset.name, 0.2)
    half = (hi - lo) / 2
    body.explicitinertial = True
    body.mass = m
    body.ipos = list((lo + hi) / 2)
    body.inertia = [m / 3 * (half[1]**2 + half[2]**2), m / 3 * (half[0]**2 + half[2]**2),
                    m / 3 * (half[0]**2 + half[1]**2)]
    for j, g in enumerate(asset.geoms):  # one box per drawn geom (its bounds): a flat bag's rim stays flat
        glo, ghi = g.bounds()
        glo = np.maximum(glo, [-np.inf, -np.inf, 0.0])
        body.add_geom(name=f"{prefix}collide{j}", type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=list(np.maximum((ghi - glo) / 2, 0.0003)), pos=list((glo + ghi) / 2),
                      group=COLLISION_GROUP, contype=SOLID, conaffinity=SOLID, condim=4,
                      friction=[cfg.bag_friction, 0.005, 0.0001], density=0, rgba=[1, 0, 0, 0.3])
    for g in asset.geoms:
        _add_drawn(spec, body, prefix, g)


# --- the cell -----------------------------------------------------------------------------------------


def _table_texture(size: int, cfg: GraspSceneConfig) -> np.ndarray:
    """The table's surface (monitorgen.scene.surfaces, the test scenes' generator)."""
    from ..scene.surfaces import SURFACE_KINDS, surface_texture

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
        from .clutter import object_models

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
                _add_bag(spec, cfg, asset, f"obj{k}/")
            else:
                _add_other(spec, cfg, asset, f"obj{k}/")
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
            bags.append(_scene_bag(model, k, asset, prefix, free, labels, seal_id))
        else:
            body = oid(B, f"{prefix}body")
            collision = [g for g in range(model.ngeom)
                         if int(model.geom_bodyid[g]) == body and int(model.geom_group[g]) == COLLISION_GROUP]
            others.append(SceneObject(k, asset.name, body, int(model.jnt_qposadr[free]), int(model.jnt_dofadr[free]),
                                      np.array(collision)))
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


def _scene_bag(model: mujoco.MjModel, k: int, asset: ObjectAsset, prefix: str, free: int, labels: GeomLabels,
               seal_id: int) -> SceneBag:
    """Bag ``k``'s bodies (its panels, lug first), hinges, collision boxes and seal geoms in the compiled model."""
    B, J = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_JOINT
    _, layout = bag_layout(asset)
    bodies = []
    while mujoco.mj_name2id(model, B, f"{prefix}panel{len(bodies)}") >= 0:
        bodies.append(named_id(model, B, f"{prefix}panel{len(bodies)}", "grasp scene"))
    hinges = [named_id(model, J, f"{prefix}hinge{i}", "grasp scene") for i in range(1, len(bodies))]
    collision, seal = [], []
    for g in range(model.ngeom):
        if int(model.geom_bodyid[g]) not in bodies:
            continue
        if int(model.geom_group[g]) == COLLISION_GROUP:
            collision.append(g)
        elif labels.part[g + 1] == seal_id:
            seal.append(g)
    lug_centre = np.array([(layout.lug_x[0] + layout.lug_x[1]) / 2, 0.0, LUG_HALF_THICKNESS])
    return SceneBag(
        index=k, name=asset.name, layout=layout, bodies=np.array(bodies),
        qpos_adr=int(model.jnt_qposadr[free]), dof_adr=int(model.jnt_dofadr[free]),
        hinge_qpos_adr=np.array([model.jnt_qposadr[h] for h in hinges]),
        collision_geoms=np.array(collision), seal_geoms=np.array(seal), lug_body=bodies[0],
        lug_local=lug_centre - np.array([layout.lug_x[0], 0.0, 0.0]))
