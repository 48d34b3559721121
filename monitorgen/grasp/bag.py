"""The objects in the grasp cell's physics: the bag model (its panels, lug and hinges), the other classes'
rigid bodies, the pose an object is put at, and the indices of a compiled object.

Owns how an object model (:class:`~monitorgen.scene.description.ObjectAsset`) becomes MuJoCo bodies: for the
target class, :func:`bag_layout` (the bag's geometry read from its geoms), :func:`split_bag_geoms` (its geoms
shared out to the panels, cut at the hinge lines), :func:`add_bag` (the jointed panels with their masses and
collision boxes); for the others, :func:`add_other`; and :func:`scene_bag` / :func:`scene_object`, where a
compiled object's bodies, joints and collision boxes are. Also the collision conventions the cell shares (the
collision group, the contact bits). Must not compile a whole cell, render, plan or perceive: the cell itself
(table, arm, gripper, cameras) is :mod:`.scene`'s.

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
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import numpy as np

from ..errors import MonitorgenError
from ..scene.builder import FILM_GROUP, OBJECT_GROUP, PILLOW_RESOLUTION
from ..scene.description import GeomPart, ObjectAsset
from ..scene.geom_labels import GeomLabels, named_id

COLLISION_GROUP = 4
LUG_HALF_THICKNESS = 0.003
PILLOW_OVERLAP = 0.005
"""A cut chamber's pieces reach this far past the hinge line into their neighbours (drawn only; no seam)."""
PAD_BITS, SOLID, THIN_FILM = 1, 3, 2
"""Collision bits (contype = conaffinity): the pads (1) touch solids (3: table, objects, bag panels) but not the
bags' welded rim strips (2: two 0.25 mm foils, which fold under a pad rather than hold it off, as a rigid
strip level with a face-down lug's top would); rim strips touch solids."""
OTHER_MASS = {"bottle": 0.28, "medical_bag_iv": 0.3, "medical_bag_pouch": 0.03, "medical_bag_drainage": 0.25}
BAG_MASS = {"transfusion_bag": 0.45, "transfusion_bag_b": 0.30}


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


# --- building ----------------------------------------------------------------------------------------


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


def add_bag(spec: mujoco.MjSpec, asset: ObjectAsset, prefix: str, hinge_stiffness: float, hinge_damping: float,
            friction: float) -> None:
    """Add a bag of ``asset`` (``<prefix>`` names) to ``spec``: its five panels, the lug panel with the free
    joint, each next one hinged to the one before (stiffness N m/rad, damping), with their masses, collision
    boxes (sliding ``friction``) and drawn geoms."""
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
                           pos=[0.0, 0.0, 0.0006], range=[-2.2, 2.2], stiffness=[hinge_stiffness, 0.0, 0.0],
                           damping=[hinge_damping, 0.0, 0.0], armature=1e-4)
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
                          condim=4, friction=[friction, 0.005, 0.0001], density=0, rgba=[1, 0, 0, 0.3])
        for g in geoms:
            _add_drawn(spec, body, prefix, g, x0)
        parent = body


def add_other(spec: mujoco.MjSpec, asset: ObjectAsset, prefix: str, friction: float) -> None:
    """Add an object of another class (``<prefix>`` names) to ``spec``: one rigid free body of its model's
    mass, a collision box per drawn geom (sliding ``friction``) and its drawn geoms."""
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
                      friction=[friction, 0.005, 0.0001], density=0, rgba=[1, 0, 0, 0.3])
    for g in asset.geoms:
        _add_drawn(spec, body, prefix, g)


# --- the compiled bodies ------------------------------------------------------------------------------


def scene_bag(model: mujoco.MjModel, k: int, asset: ObjectAsset, prefix: str, free: int, labels: GeomLabels,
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


def scene_object(model: mujoco.MjModel, k: int, asset: ObjectAsset, prefix: str, free: int) -> SceneObject:
    """Object ``k`` of another class in the compiled model: its body, free joint and collision boxes."""
    body = named_id(model, mujoco.mjtObj.mjOBJ_BODY, f"{prefix}body", "grasp scene")
    collision = [g for g in range(model.ngeom)
                 if int(model.geom_bodyid[g]) == body and int(model.geom_group[g]) == COLLISION_GROUP]
    return SceneObject(k, asset.name, body, int(model.jnt_qposadr[free]), int(model.jnt_dofadr[free]),
                       np.array(collision))
