"""Where each image's objects lie (pure numpy): a draw of the set's object count with at least one unseen
variant, placed on the tabletop or in the drawer, without overlap (footprints kept apart by a gap) or with
forced overlaps (objects dropped onto earlier ones and stacked as :mod:`monitorgen.scene.placement` stacks).

Owns the draw and its acceptance; the rest poses, footprints and rectangle tests are
:mod:`monitorgen.scene.placement`'s.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..scene.description import Placement
from ..scene.placement import draw_rest, footprint, rectangles_overlap
from .config import TestSetSpec

TRAINING_WEIGHT = 3.0
"""Draw weight of a training object against an unseen variant, for the objects after the guaranteed variant."""


def place_for_set(pool, unseen: np.ndarray, spec: TestSetSpec, centre: np.ndarray, rng: np.random.Generator,
                  tries: int = 80, attempts: int = 10) -> list:
    """Objects for one image: ``spec.objects`` of them, at least one unseen variant (the others drawn with
    training objects :data:`TRAINING_WEIGHT` times as likely), in random order (largest first in the drawer
    without overlap).

    A draw is accepted when the unseen variant found a place, at least two objects did and, with overlap,
    one lies on another; otherwise the whole image is drawn again (up to ``attempts`` times, the last kept).
    """
    placed = []
    for _ in range(attempts):
        placed = _place_once(pool, unseen, spec, centre, rng, tries)
        stacked = any(p.position[2] > float(centre[2]) + 1e-9 for p in placed)
        if (any(p.slot in set(unseen.tolist()) for p in placed) and len(placed) >= min(2, spec.objects[0])
                and (stacked or not spec.overlap)):
            break
    return placed


def _place_once(pool, unseen: np.ndarray, spec: TestSetSpec, centre: np.ndarray, rng: np.random.Generator,
                tries: int) -> list:
    """One draw of :func:`place_for_set`.

    Without overlap, footprints (inflated by ``spec.min_gap``) are disjoint; with overlap, every object after
    the first is dropped onto an earlier one (its centre within the earlier's footprint) until at least one
    overlap exists, then half of them are, the rest anywhere; an object meeting others lies on the highest of
    them (as :func:`monitorgen.scene.placement.place_objects` stacks). In the drawer (``contain``) whole
    footprints stay on the floor. An object that finds no place in ``tries`` draws is left out.
    """
    lo, hi = spec.objects
    count = min(int(rng.integers(lo, hi + 1)), len(pool))  # a small object set: every object at most once
    first = int(rng.choice(unseen))
    rest = np.array([i for i in range(len(pool)) if i != first])
    # Beside the one unseen variant, a training object is TRAINING_WEIGHT times as likely as another variant.
    weight = np.where(np.isin(rest, unseen), 1.0, TRAINING_WEIGHT)
    slots = [first] + [int(s) for s in rng.choice(rest, size=count - 1, replace=False, p=weight / weight.sum())]
    slots = [slots[i] for i in rng.permutation(count)]
    if spec.surface.contain and not spec.overlap:
        # In the drawer, large objects first: placed last they rarely find room (the floor fills up with bottles).
        slots.sort(key=lambda i: -float(np.prod(pool[i].half_extent()[:2])))
    area = np.asarray(spec.surface.placement_half_extent, float)
    placed: list[tuple[Any, np.ndarray, float]] = []
    for slot in slots:
        asset = pool[slot]
        rest = draw_rest(asset, rng)  # as modelled: no draw (docs/objects.md)
        half = rest.half_xy
        drop = spec.overlap and placed and (not any(_overlaps(placed)) or rng.random() < 0.5)
        for _ in range(tries):
            yaw = float(rng.uniform(-np.pi, np.pi))
            if drop:
                _, rect, _ = placed[int(rng.integers(len(placed)))]
                w = rng.uniform(0.1, 0.9, size=4)
                xy = (w / w.sum()) @ rect  # a point inside the earlier footprint (a convex combination)
            else:
                xy = np.asarray(centre[:2], float) + rng.uniform(-1.0, 1.0, size=2) * area
            rect = footprint(xy, yaw, half + (0.0 if spec.overlap else spec.min_gap / 2))
            if spec.surface.contain and np.any(np.abs(rect - centre[:2]) > area):
                continue
            hits = [top for _, other, top in placed if rectangles_overlap(rect, other)]
            if hits and not spec.overlap:
                continue
            if drop and not hits:
                continue
            base = float(centre[2]) + (max(hits) + 0.001 if hits else 0.0)
            p = Placement(slot=slot, instance=len(placed) + 1, position=(float(xy[0]), float(xy[1]), base + rest.lift),
                          yaw=yaw, rest_quat=rest.quat, rest=rest.index)
            placed.append((p, rect, base - float(centre[2]) + rest.height))
            break
    return [p for p, _, _ in placed]


def _overlaps(placed: list) -> list[bool]:
    """For each placed object, whether it lies on another (its base above the surface)."""
    base = min(p.position[2] for p, _, _ in placed)
    return [p.position[2] > base + 1e-6 for p, _, _ in placed]
