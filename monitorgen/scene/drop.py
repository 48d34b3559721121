"""Physics drops: how an object comes to rest on the screen when its file says ``rest = { drop = true }``.

The object is a free body above the plane z = 0, every geom colliding as its convex hull (a mesh or a
pillow as MuJoCo's hull of its vertices; a primitive as the hull of :func:`hull_points` on its surface, so
that a round object lying on its side stops rolling like a real, slightly faceted one instead of rolling on
forever on an exact circle), with the hull's inertia at density 1000 kg/m^3. MuJoCo simulates it falling and
settling with:

* elliptic friction cones, sliding friction 1, torsional 0.002 m and rolling 0.0005 m (:data:`FRICTION`):
  enough to stop a spinning or rolling body, too little to hold it tilted on an edge (rolling friction
  ``r`` holds a body whose centre of mass lies up to ``r`` beside its support);
* MuJoCo's no-slip pass (:data:`NOSLIP_ITERATIONS`): its soft contacts otherwise let a resting body creep
  and rock on the contact (0.02-0.06 rad/s for ever on a 2 cm mesh);
* linear and angular damping with the time constant :data:`DAMPING_TIME`: per degree of freedom ``m / T``
  (translation) and ``I / T`` (rotation, ``I`` the mean principal moment), integrated implicitly.

A drop is at rest once no point of the object (within ``R``, the farthest point from its origin) moves more
than :data:`REST_MOTION` for :data:`REST_WINDOW`: the bound ``|p - p0| + R theta(q, q0)`` on the
displacement since the window began (``theta`` the angle between the orientations), which a body that still
jitters by a fraction of a pixel passes and one that rolls or tips does not. Its orientation ``q`` and its
origin's height ``z`` then are a :class:`~.description.RestPose`: a placement puts the origin at ``z`` above
the screen and turns the object by ``yaw * q``. Each of the ``tries`` drops starts from a uniform random
orientation (a normalised 4-D Gaussian) from a generator seeded by the model's name, :data:`CLEARANCE` above
the plane, so a file always gives the same rests. The rest's height is the body's, raised by its deepest
contact's penetration (soft contacts sink it 0.1-0.3 mm), so that its lowest point lies on the screen. A drop
that is not at rest within ``seconds`` is one line naming the object. Runs when the set is loaded (20-90 ms
of CPU per drop of the example's and the default set's models), never during a capture.
"""

from __future__ import annotations

import zlib

import mujoco
import numpy as np

from ..errors import MonitorgenError
from .builder import add_asset_geoms
from .description import ObjectAsset, RestPose
from .meshes import mujoco_reason

TIMESTEP = 0.002
FRICTION = (1.0, 0.002, 0.0005)
"""Sliding, torsional (m) and rolling (m) friction of the plane and of every geom of a dropped object."""
NOSLIP_ITERATIONS = 10
DAMPING_TIME = 0.3
"""Time constant (s) of the drop's velocity damping."""
REST_MOTION = 5e-4
"""Largest displacement (m) of any point of the object during :data:`REST_WINDOW` that counts as at rest."""
REST_WINDOW = 0.2
CLEARANCE = 0.005
"""Gap (m) between the object's lowest possible point and the plane when it is let go."""
HULL_SEGMENTS = 24
"""Points around a primitive's circles (cylinder, capsule, sphere, ellipsoid) for its collision hull."""

_PRIMITIVES = {mujoco.mjtGeom.mjGEOM_BOX: "box", mujoco.mjtGeom.mjGEOM_CYLINDER: "cylinder",
               mujoco.mjtGeom.mjGEOM_CAPSULE: "capsule", mujoco.mjtGeom.mjGEOM_SPHERE: "sphere",
               mujoco.mjtGeom.mjGEOM_ELLIPSOID: "ellipsoid"}


def hull_points(kind: str, size, n: int = HULL_SEGMENTS) -> np.ndarray:
    """Points on the surface of a MuJoCo primitive (its own frame, MuJoCo's sizes) whose convex hull is the
    primitive to within ``1 - cos(pi / n)`` of its radius: a box's corners, a cylinder's two rims of ``n``
    points, ``n`` meridians of ``n / 2 + 1`` points for a sphere, an ellipsoid or a capsule's two caps."""
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    if kind == "box":
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * np.asarray(size[:3])
    if kind == "cylinder":
        r, h = size[0], size[1]
        ring = np.stack([r * np.cos(t), r * np.sin(t)], axis=1)
        return np.concatenate([np.c_[ring, np.full(n, -h)], np.c_[ring, np.full(n, h)]])
    u = np.linspace(0.0, np.pi, n // 2 + 1)[:, None]
    unit = np.stack([np.sin(u) * np.cos(t), np.sin(u) * np.sin(t), np.cos(u) * np.ones_like(t)], axis=-1)
    unit = unit.reshape(-1, 3)
    if kind == "sphere":
        return unit * size[0]
    if kind == "ellipsoid":
        return unit * np.asarray(size[:3])
    if kind == "capsule":
        p = unit * size[0]
        p[:, 2] += np.where(p[:, 2] >= 0.0, size[1], -size[1])
        return p
    raise ValueError(f"no hull for a {kind!r}")


def drop_model(asset: ObjectAsset) -> mujoco.MjModel:
    """``asset`` as a damped free body of convex hulls above a plane (raises MuJoCo's ValueError)."""
    spec = mujoco.MjSpec()
    spec.option.timestep = TIMESTEP
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.noslip_iterations = NOSLIP_ITERATIONS
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.worldbody.add_geom(name="plane", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1.0, 1.0, 0.05], condim=6,
                            friction=list(FRICTION))
    body = spec.worldbody.add_body(name="obj", pos=[0.0, 0.0, 0.5])
    body.add_freejoint()
    add_asset_geoms(spec, body, "obj", asset, collide=True)
    for geom in body.geoms:
        geom.condim, geom.friction = 6, list(FRICTION)
        kind = _PRIMITIVES.get(geom.type)
        if kind is not None:
            hull = spec.add_mesh(name=f"{geom.name}/hull")
            hull.uservert = hull_points(kind, list(geom.size)).ravel().tolist()
            geom.type, geom.meshname = mujoco.mjtGeom.mjGEOM_MESH, hull.name
    for mesh in spec.meshes:
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX
    model = spec.compile()
    model.dof_damping[:3] = model.body_mass[1] / DAMPING_TIME
    model.dof_damping[3:6] = float(np.mean(model.body_inertia[1])) / DAMPING_TIME
    return model


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """The angle (rad) between two unit quaternions' rotations."""
    return 2.0 * float(np.arccos(min(1.0, abs(float(a @ b)))))


def _drop(model: mujoco.MjModel, data: mujoco.MjData, radius: float, steps: int) -> tuple[RestPose | None, float]:
    """Simulate one drop from ``data``'s pose; its rest pose, or None and the speed bound ``|v| + R |w|`` of its
    points (m/s) when it is not at rest after ``steps``."""
    window = int(round(REST_WINDOW / TIMESTEP))
    start, since = data.qpos[:7].copy(), 0
    for _ in range(steps):
        mujoco.mj_step(model, data)
        motion = float(np.linalg.norm(data.qpos[:3] - start[:3])) + radius * _angle(data.qpos[3:7], start[3:7])
        if motion > REST_MOTION:
            start, since = data.qpos[:7].copy(), 0
            continue
        since += 1
        if since >= window:
            quat = np.asarray(data.qpos[3:7], float)
            quat /= np.linalg.norm(quat)
            # soft contacts sink a resting body a fraction of a millimetre: lift it by its deepest contact
            depth = min((float(data.contact[i].dist) for i in range(data.ncon)), default=0.0)
            lift = float(data.qpos[2]) - min(depth, 0.0)
            return RestPose(tuple(float(v) for v in quat), lift), 0.0  # type: ignore[arg-type]
    return None, float(np.linalg.norm(data.qvel[:3]) + radius * np.linalg.norm(data.qvel[3:6]))


def settle(asset: ObjectAsset, tries: int, seconds: float, where: str) -> tuple[RestPose, ...]:
    """The rest poses of ``tries`` drops of ``asset`` (one line if one does not come to rest in ``seconds``)."""
    try:
        model = drop_model(asset)
    except ValueError as e:
        raise MonitorgenError(f"{where}: MuJoCo refuses the model for a drop: {mujoco_reason(e)}") from None
    data = mujoco.MjData(model)
    rng = np.random.default_rng(zlib.crc32(asset.name.encode()))
    lo, hi = asset.bounds()
    radius = float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))))
    rests = []
    for k in range(tries):
        q = rng.normal(size=4)
        mujoco.mj_resetData(model, data)
        data.qpos[:3] = (0.0, 0.0, radius + CLEARANCE)
        data.qpos[3:7] = q / np.linalg.norm(q)
        rest, speed = _drop(model, data, radius, int(round(seconds / TIMESTEP)))
        if rest is None:
            raise MonitorgenError(
                f"{where}: drop {k + 1} of {tries} did not settle within {seconds:g} s (its points still move "
                f"{1000 * speed:.1f} mm/s); give it more time (rest = {{ drop = true, seconds = ... }}) or state its "
                "rest faces")
        rests.append(rest)
    return tuple(rests)
