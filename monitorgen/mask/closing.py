"""Step 8's closing of a part's candidate pixels: it fills a region's specks and notches, and never joins
two regions.

A part's candidates (its opacity and colour ranges) are noisy where the object's opacity or colour sits near
a range's edge: the closing fills those specks. It must not also weld two separate regions into one, for the
part step then judges the union by its priors (touches the outline, holds the key colour, the most opaque):
a seal whose nozzle ends a few pixels short of a chamber as opaque as itself takes the whole chamber with it
when the kernel spans the gap (make train's capture at 480 px: the 5 x 5 kernel spanned the 3 px between the
nozzle and the centre chamber, seal IoU 0.16 on that bag). The gap is the object's, in millimetres, and
grows with the object in pixels, the specks are the camera's, a pixel or two at any size: no kernel size
serves both at every image and object size, so the closing itself keeps regions apart.

Definition: let ``R_1 .. R_n`` be the 8-connected regions of the candidates ``X`` holding at least
``min_area`` pixels (smaller ones are specks). A region of ``close(X)`` that holds at most one ``R_i`` is
kept whole: the plain closing. One that holds two or more is shared out: each of its pixels goes to the
``R_i`` it reaches first by 8-connected steps within ``close(X)`` (a geodesic Voronoi partition grown one
ring per step; a pixel two regions reach in the same step, or that touches a pixel joining another in the
same step, goes to none), and each share keeps the closing of its own candidates (its ``R_i`` and the
specks it took), ``close(X ∩ V_i) ∩ V_i``. The shares never touch, so the regions stay apart, and the
gap between them stays as open as the candidates left it.
"""

from __future__ import annotations

import cv2
import numpy as np

_RING = np.ones((3, 3), np.uint8)


def close_regions_apart(hit: np.ndarray, kernel: np.ndarray | None, min_area: int) -> np.ndarray:
    """``hit`` (bool) closed by ``kernel`` (None: unchanged), its regions of ``min_area`` pixels or more
    kept apart (see the module's docstring)."""
    if kernel is None or not hit.any():
        return hit
    hit8 = hit.view(np.uint8) if hit.dtype == bool else hit.astype(np.uint8)
    closed = cv2.morphologyEx(hit8, cv2.MORPH_CLOSE, kernel).astype(bool)
    n, comp, stats, _ = cv2.connectedComponentsWithStats(hit8, connectivity=8)
    big = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= max(1, min_area)) + 1
    if len(big) < 2:
        return closed
    _, joined_comp = cv2.connectedComponents(closed.view(np.uint8), connectivity=8)
    # Each raw region lies in one closed region: the closed regions that hold two or more big ones.
    closed_of = np.zeros(n, np.int32)
    closed_of[comp[hit]] = joined_comp[hit]
    ids, counts = np.unique(closed_of[big], return_counts=True)
    welded = ids[counts >= 2]
    if not len(welded):
        return closed
    inside = np.isin(joined_comp, welded)
    x, y, w, h = cv2.boundingRect(inside.view(np.uint8))
    win = (slice(max(0, y - 1), y + h + 1), slice(max(0, x - 1), x + w + 1))
    is_big = np.zeros(n, bool)
    is_big[big] = True
    comp_w, inside_w, hit_w = comp[win], inside[win], hit[win]
    share = _shares(np.where(inside_w & is_big[comp_w], comp_w, 0).astype(np.float32), inside_w, n)
    out = closed.copy()
    out_w = out[win]
    out_w &= ~inside_w
    for i in np.unique(share[share > 0]):
        v = share == i
        out_w |= cv2.morphologyEx((hit_w & v).view(np.uint8), cv2.MORPH_CLOSE, kernel).view(bool) & v
    return out


def _shares(label: np.ndarray, inside: np.ndarray, n: int) -> np.ndarray:
    """The geodesic Voronoi partition of ``inside`` among the regions of ``label`` (float32 ids below ``n``,
    exact below 2**24; 0 elsewhere): each pixel's region id, 0 where two meet (see the module's docstring)."""
    none = np.float32(n)
    todo = inside & (label == 0)

    def spread() -> tuple[np.ndarray, np.ndarray]:  # highest and lowest label among each pixel's 3 x 3
        return cv2.dilate(label, _RING), cv2.erode(np.where(label > 0, label, none), _RING)

    while True:
        hi, lo = spread()
        front = todo & (hi > 0)
        if not front.any():
            return label
        one = front & (hi == lo)
        label[one] = hi[one]
        hi, lo = spread()
        label[one & (hi != lo)] = 0  # joined one region next to a pixel that joined another in this step
        todo &= ~front
