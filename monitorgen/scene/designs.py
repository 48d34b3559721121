"""Drawn designs in the compiled scene: :class:`DesignSlots` rewrites a family slot's geoms in the
``mujoco.MjModel`` for each pose, so the scene is compiled once whatever design a pose shows.

Owns the per-geom rewrite: type (among primitives), size, position, orientation, colour and material
(specular, shininess, emission), the geom group (a geom the design leaves out goes to the never-drawn group
5, out of every render pass and of the arm's ray checks), and the vertices and normals of pillows, which are
meshes. A pillow compiled at the template's half-sizes ``s_t`` is re-shaped to ``s``: MuJoCo keeps a mesh in
its principal frame, turned by ``A`` (``geom_quat = q_geom * q_A``) and centred on ``c``, so a vertex ``v``
of the compiled mesh becomes ``A^T K A v`` with ``K = diag(s / s_t)``, its normals ``A^T K^-1 A n``
(normalised), the geom's position ``pos + R(q) K c`` and its orientation ``q * q_A``. The caller uploads
the meshes :meth:`DesignSlots.apply` returns to its GL context (no GL here). Pure MuJoCo arrays otherwise;
draws nothing (the designs come drawn, from :mod:`.families`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import mujoco
import numpy as np

from ..errors import MonitorgenError
from ..geometry import quat_matrix, quat_multiply
from .builder import FILM_GROUP, HIDDEN_GROUP, OBJECT_GROUP, BuiltScene, _KINDS
from .description import GeomPart
from .families import Design, Family


@dataclass
class _Pillow:
    """A pillow geom's compiled mesh: id, vertex and normal ranges, their template values, ``A``, ``c``, ``s_t``."""

    mesh: int
    verts: slice
    normals: slice
    vert0: np.ndarray
    normal0: np.ndarray
    turn: np.ndarray
    """``A``: the mesh's principal frame in the geom's frame."""
    turn_quat: np.ndarray
    centre: np.ndarray
    """``c``: the mesh's centre in the geom's frame, at the template's size."""
    size0: np.ndarray


@dataclass
class _GeomSlot:
    geom: int
    material: int
    template: GeomPart
    pillow: _Pillow | None


class DesignSlots:
    """The family slots of a built scene (``families[slot]`` is the family of pool slot ``slot``, or None)."""

    def __init__(self, scene: BuiltScene, families: Sequence[Family | None]) -> None:
        model = scene.model
        self.model = model
        self.slots: dict[int, list[_GeomSlot]] = {}
        for slot, family in enumerate(families):
            if family is None:
                continue
            entries = []
            for g in scene.pool[slot].geoms:
                gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"obj{slot}/{g.name}")
                if gid < 0:
                    raise MonitorgenError(f"scene: no geom obj{slot}/{g.name} for family {family.name!r}")
                entries.append(_GeomSlot(gid, int(model.geom_matid[gid]), g,
                                         _pillow(model, gid, g) if g.kind == "pillow" else None))
            self.slots[slot] = entries

    def apply(self, designs: Mapping[int, Design]) -> list[int]:
        """Show ``designs[slot]`` in each family slot (every slot of the scene needs one); returns the mesh ids
        whose vertices changed (upload them with ``mujoco.mjr_uploadMesh`` before drawing)."""
        meshes: list[int] = []
        for slot, entries in self.slots.items():
            geoms = {g.name: g for g in designs[slot].asset.geoms}
            for entry in entries:
                g = geoms.get(entry.template.name)
                if g is None:
                    self.model.geom_group[entry.geom] = HIDDEN_GROUP
                    continue
                self._geom(entry, g)
                if entry.pillow is not None:
                    meshes.append(entry.pillow.mesh)
        return meshes

    def _geom(self, entry: _GeomSlot, g: GeomPart) -> None:
        m, gid = self.model, entry.geom
        if (g.kind == "pillow") != (entry.pillow is not None):
            raise MonitorgenError(f"design geom {g.name!r}: a {g.kind} cannot take the place of a "
                                  f"{entry.template.kind} (pillows keep their kind)")
        m.geom_group[gid] = FILM_GROUP if g.film else OBJECT_GROUP
        m.geom_rgba[gid] = g.look.rgba
        if entry.material >= 0:
            m.mat_rgba[entry.material] = g.look.rgba
            m.mat_specular[entry.material] = g.look.specular
            m.mat_shininess[entry.material] = g.look.shininess
            m.mat_emission[entry.material] = g.look.emission
        if entry.pillow is None:
            m.geom_type[gid] = _KINDS[g.kind]
            m.geom_size[gid] = list(g.size) + [0.0] * (3 - len(g.size))
            m.geom_pos[gid] = g.pos
            m.geom_quat[gid] = g.quat
            half = g.half_extent()
            m.geom_aabb[gid] = np.concatenate([np.zeros(3), half])
            m.geom_rbound[gid] = _rbound(g)
            return
        p = entry.pillow
        k = np.asarray(g.size, float) / p.size0
        along = p.turn.T @ np.diag(k) @ p.turn
        inverse = p.turn.T @ np.diag(1.0 / k) @ p.turn
        verts = p.vert0 @ along.T
        m.mesh_vert[p.verts] = verts
        normals = p.normal0 @ inverse.T
        m.mesh_normal[p.normals] = normals / np.linalg.norm(normals, axis=1, keepdims=True)
        m.geom_pos[gid] = np.asarray(g.pos) + quat_matrix(g.quat) @ (k * p.centre)
        m.geom_quat[gid] = quat_multiply(g.quat, p.turn_quat)
        m.geom_size[gid] = np.abs(p.turn.T) @ g.size  # the mesh's half-sizes in its own frame
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        m.geom_aabb[gid] = np.concatenate([(lo + hi) / 2, (hi - lo) / 2])
        m.geom_rbound[gid] = float(np.linalg.norm(verts, axis=1).max())


def _pillow(model: mujoco.MjModel, gid: int, g: GeomPart) -> _Pillow:
    mesh = int(model.geom_dataid[gid])
    va, vn = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
    na, nn = int(model.mesh_normaladr[mesh]), int(model.mesh_normalnum[mesh])
    turn_quat = quat_multiply((g.quat[0], -g.quat[1], -g.quat[2], -g.quat[3]), model.geom_quat[gid])
    turn = quat_matrix(turn_quat)
    centre = quat_matrix(g.quat).T @ (model.geom_pos[gid] - np.asarray(g.pos))
    return _Pillow(mesh, slice(va, va + vn), slice(na, na + nn), model.mesh_vert[va: va + vn].copy(),
                   model.mesh_normal[na: na + nn].copy(), turn, np.asarray(turn_quat, float), centre,
                   np.asarray(g.size, float))


def _rbound(g: GeomPart) -> float:
    """MuJoCo's bounding-sphere radius of a primitive."""
    s = g.size
    if g.kind == "sphere":
        return float(s[0])
    if g.kind == "capsule":
        return float(s[0] + s[1])
    if g.kind == "cylinder":
        return float(np.hypot(s[0], s[1]))
    if g.kind == "ellipsoid":
        return float(max(s))
    return float(np.linalg.norm(s))


__all__ = ["DesignSlots"]
