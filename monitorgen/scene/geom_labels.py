"""The per-geom label tables of a compiled scene: which geom shows which class, object slot and part, which
geoms are films, which belong to the robot.

Owns :class:`GeomLabels` and the one indexer that fills it, :func:`geom_labels`, for the capture's scene
(:mod:`.builder`) and the grasp cell (:mod:`monitorgen.grasp.scene`); and :func:`named_id`, a model object's id by
name with a one-line error. Reads a compiled ``mujoco.MjModel`` only: must not build, render or step.

How a compiled geom is found (the builders' naming): object ``k``'s drawn geoms are named ``<prefix><name>``
after the model geom ``name`` they show, or ``<prefix><name>_<i>`` for the pieces of a model geom cut in
pieces (the grasp cell cuts a bag's geoms at its hinge lines); any other geom under the prefix (a collision
box) shows nothing and keeps "no label". The robot's geoms are those of the body tree under its root body
(arm, flange camera housing and an attached gripper).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import mujoco
import numpy as np

from ..errors import MonitorgenError
from ..labels import NO_PART, VOID


@dataclass(frozen=True)
class GeomLabels:
    """Per-geom lookup tables (index = geom id + 1, so row 0 answers "no geom" from segmentation's -1).

    ``semantic``: class id (the stuff class for the surface, void for cell and arm); ``slot``: object slot or
    -1; ``part``: part id; ``film``: transparent envelope; ``arm``: belongs to the robot.
    """

    semantic: np.ndarray
    slot: np.ndarray
    part: np.ndarray
    film: np.ndarray
    arm: np.ndarray


@dataclass(frozen=True)
class LabelledObject:
    """One object of a compiled scene as the indexer needs it: its geoms' name prefix, its class id, and per
    model geom name the (part id, film) its compiled geoms show (ids of the scene's taxonomy)."""

    prefix: str
    class_id: int
    geoms: Mapping[str, tuple[int, bool]]


def named_id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str, where: str = "scene") -> int:
    """The id of the ``kind`` object called ``name``; a MonitorgenError naming it where there is none."""
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise MonitorgenError(f"{where}: no {kind.name.removeprefix('mjOBJ_').lower()} named {name!r}")
    return i


def source_name(name: str, geoms: Mapping[str, object]) -> str | None:
    """The model geom a compiled geom (its name without the object's prefix) shows: ``name`` itself, or the
    geom ``name`` is a numbered piece of (``<geom>_<i>``); None for a geom that shows none."""
    if name in geoms:
        return name
    base, _, piece = name.rpartition("_")
    return base if piece.isdigit() and base in geoms else None


def geom_labels(model: mujoco.MjModel, stuff: Mapping[int, int], objects: Sequence[LabelledObject],
                robot_root: int, where: str = "scene") -> GeomLabels:
    """The label tables of ``model``: ``stuff`` gives geom id -> class id of the cell's labelled surfaces,
    ``objects[k]`` the object in slot ``k``; ``robot_root`` is the body under which every geom is the robot's.
    Every model geom of every object must be in the model (else a MonitorgenError)."""
    n = model.ngeom + 1
    semantic = np.full(n, VOID, np.uint8)
    slot = np.full(n, -1, np.int32)
    part = np.full(n, NO_PART, np.uint8)
    film = np.zeros(n, bool)
    arm = np.zeros(n, bool)
    for geom, class_id in stuff.items():
        semantic[geom + 1] = class_id
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(model.ngeom)]
    for k, obj in enumerate(objects):
        found = set()
        for g, name in enumerate(names):
            src = source_name(name.removeprefix(obj.prefix), obj.geoms) if name.startswith(obj.prefix) else None
            if src is not None:
                semantic[g + 1], slot[g + 1], (part[g + 1], film[g + 1]) = obj.class_id, k, obj.geoms[src]
                found.add(src)
        missing = sorted(set(obj.geoms) - found)
        if missing:
            raise MonitorgenError(f"{where}: no geom named {obj.prefix + missing[0]!r}")
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        while b not in (0, robot_root):
            b = int(model.body_parentid[b])
        arm[g + 1] = b == robot_root
    return GeomLabels(semantic, slot, part, film, arm)
