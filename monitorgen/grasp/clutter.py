"""Clutter scenes: which objects lie in a scene, where, on which surface, and which lie on top of which.

Owns the draw of a scene from its generator (pure numpy, no MuJoCo): 3-6 objects of every class of the object
models (transfusion bags of both designs among bottles and medical bags), one of the test sets' surfaces, and
the overlaps the task is about: an object is often dropped partly onto one placed before it (a bag partly
under another, bags touching). The physics then lets the pile settle (:mod:`.trial`). Must not render.

The draw, scene ``i`` of seed ``s`` from ``default_rng([s, i])``:

1. ``n ~ U{min_objects..max_objects}``; ``b ~ U{1..min(max_bags, n - 1)}`` of them transfusion bags, each
   design A or B with probability 1/2, the design missing so far forced on the last bag of a scene with two
   or more (so most scenes hold both); the other ``n - b`` objects drawn from the other models.
2. Order: the other objects first, then the bags (each group shuffled): a bag may lie on anything, the other
   objects only on the table or on each other, since the robot picks bags only and could never uncover a bag
   that a bottle lies on. Object ``k``'s centre: with probability ``overlap_probability`` (and ``k > 0``) at
   a distance ``U(overlap_distance)`` from an earlier object's centre in a random direction (it lies partly
   on it), otherwise uniform in the work rectangle; it is dropped from ``drop_clearance`` above the top of
   the earlier objects whose footprint circle it meets. Any yaw; face up or down with probability 1/2 (a
   bottle lies on its side as modelled).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scene.description import ObjectAsset
from ..scene.objectset import load_object_set
from .bag import BagPose

SURFACES = ("wood", "laminate", "plastic", "cloth", "dark_plastic", "felt", "melamine", "dark_wood")
"""The test sets' surfaces (D1/D2 tabletop, D3/D4 drawer floors: monitorgen.scene.surfaces.SURFACE_KINDS)."""


@dataclass(frozen=True)
class ClutterConfig:
    """How many objects a scene holds, where they lie, how often they overlap."""

    min_objects: int = 3
    max_objects: int = 6
    max_bags: int = 3
    centre: tuple[float, float] = (0.0, 0.05)
    half_extent: tuple[float, float] = (0.075, 0.06)
    """Half-size (x, y) of the rectangle free object centres are drawn in, m."""
    overlap_probability: float = 0.5
    overlap_distance: tuple[float, float] = (0.06, 0.1)
    drop_clearance: float = 0.004
    surfaces: tuple[str, ...] = SURFACES


@dataclass(frozen=True)
class ClutterScene:
    """One scene: its object models (in object-index order), their starting poses, the table's surface."""

    objects: tuple[ObjectAsset, ...]
    poses: tuple[BagPose, ...]
    surface: str
    texture_seed: int

    def to_json(self) -> dict:
        return {"surface": self.surface, "objects": [
            {"model": a.name, "class": a.class_name, **p.to_json()} for a, p in zip(self.objects, self.poses)]}


def sample_scene(seed: int, index: int, bags: tuple[ObjectAsset, ...], others: tuple[ObjectAsset, ...],
                 cfg: ClutterConfig = ClutterConfig()) -> ClutterScene:
    """Scene ``index`` of ``seed`` (see the module docstring); ``bags``: the bag designs, ``others``: the rest."""
    rng = np.random.default_rng([seed, index])
    n = int(rng.integers(cfg.min_objects, cfg.max_objects + 1))
    nb = int(rng.integers(1, min(cfg.max_bags, n - 1) + 1))
    chosen = [bags[int(rng.integers(len(bags)))] for _ in range(nb)]
    if nb >= 2 and len({a.name for a in chosen}) == 1 and len(bags) > 1:
        chosen[-1] = next(a for a in bags if a.name != chosen[0].name)
    rest = [others[int(rng.integers(len(others)))] for _ in range(n - nb)]
    objects = tuple([rest[i] for i in rng.permutation(len(rest))] + [chosen[i] for i in rng.permutation(nb)])
    poses: list[BagPose] = []
    tops: list[float] = []
    radii = [float(np.hypot(*a.half_extent()[:2])) for a in objects]
    for k, asset in enumerate(objects):
        if k > 0 and rng.uniform() < cfg.overlap_probability:
            j = int(rng.integers(k))
            r, phi = rng.uniform(*cfg.overlap_distance), rng.uniform(-np.pi, np.pi)
            x, y = poses[j].x + r * np.cos(phi), poses[j].y + r * np.sin(phi)
            x = float(np.clip(x, cfg.centre[0] - 1.5 * cfg.half_extent[0], cfg.centre[0] + 1.5 * cfg.half_extent[0]))
            y = float(np.clip(y, cfg.centre[1] - 1.5 * cfg.half_extent[1], cfg.centre[1] + 1.5 * cfg.half_extent[1]))
        else:
            x = cfg.centre[0] + rng.uniform(-1, 1) * cfg.half_extent[0]
            y = cfg.centre[1] + rng.uniform(-1, 1) * cfg.half_extent[1]
        below = [tops[j] for j in range(k) if np.hypot(x - poses[j].x, y - poses[j].y) < radii[j] + radii[k]]
        z = max(below) + cfg.drop_clearance if below else 0.0
        yaw = float(rng.uniform(-np.pi, np.pi))
        face_up = bool(asset.class_name == "bottle" or rng.uniform() < 0.5)
        poses.append(BagPose(float(x), float(y), yaw, face_up, float(z)))
        tops.append(z + float(asset.height))
    surface = cfg.surfaces[int(rng.integers(len(cfg.surfaces)))]
    return ClutterScene(objects, tuple(poses), surface, int(rng.integers(2**31)))


def object_models(target_class: str = "transfusion_bag") -> tuple[tuple[ObjectAsset, ...], tuple[ObjectAsset, ...]]:
    """(bag designs, other objects): the object models of the default and bag_b object sets, each model once
    (the sets' files ``scenes/objects/default.toml`` and ``bag_b.toml``, read by
    :func:`monitorgen.scene.objectset.load_object_set`)."""
    pools = [load_object_set(name).pool for name in ("default", "bag_b")]
    seen: dict[str, ObjectAsset] = {}
    for pool in pools:
        for a in pool:
            if getattr(a, "split", "train") == "train":
                seen.setdefault(a.name, a)
    bags = tuple(a for a in seen.values() if a.class_name == target_class)
    others = tuple(a for a in seen.values() if a.class_name != target_class)
    return bags, others
