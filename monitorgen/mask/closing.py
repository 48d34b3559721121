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
``R_i`` nearest it (a distance transform's labels), and a pixel of no ``R_i`` is dropped where one of its 8
neighbours in that region lies in another share. No kept pixel then touches a kept pixel of another share
(two ``R_i`` never touch), so the regions stay apart, each with the specks and the half of the gap
nearest it. Step 8 uses it for the parts its priors judge; a part taken by size alone (the largest
region of its colour, or all of them) keeps the plain closing, which joins its colour's fragments.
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
    closed = cv2.morphologyEx(hit8, cv2.MORPH_CLOSE, kernel).view(bool)
    # Labels without statistics (several times faster than with them on these masks), areas counted.
    n, comp = cv2.connectedComponentsWithAlgorithm(hit8, 8, cv2.CV_32S, cv2.CCL_BBDT)
    m, joined_comp = cv2.connectedComponentsWithAlgorithm(closed.view(np.uint8), 8, cv2.CV_32S, cv2.CCL_BBDT)
    if m == n:  # every closed region holds one of the candidates' (the kernel is symmetric): none joined
        return closed
    big = np.flatnonzero(np.bincount(comp.ravel(), minlength=n)[1:] >= max(1, min_area)) + 1
    if len(big) < 2:
        return closed
    # Each candidate region lies in one closed region: the closed regions that hold two big ones.
    closed_of = np.zeros(n, np.int32)
    closed_of[comp.ravel()] = joined_comp.ravel()
    closed_of = closed_of[big]
    ids, counts = np.unique(closed_of, return_counts=True)
    welded = ids[counts >= 2]
    if not len(welded):
        return closed
    table = np.zeros(m, bool)
    table[welded] = True
    inside = table[joined_comp]
    x, y, w, h = cv2.boundingRect(inside.view(np.uint8))
    win = (slice(max(0, y - 1), y + h + 1), slice(max(0, x - 1), x + w + 1))
    is_big = np.zeros(n, bool)
    is_big[big] = True
    out = closed.copy()
    out[win] &= ~_borders(comp[win], is_big, inside[win], n)
    return out


def _borders(comp: np.ndarray, is_big: np.ndarray, inside: np.ndarray, n: int) -> np.ndarray:
    """The pixels of ``inside`` on the borders of its partition among the big regions (``is_big[comp]``):
    each pixel's share is the region nearest it (a distance transform's labels); a pixel none of them
    holds is dropped when a neighbour inside lies in another share (see the module's docstring)."""
    seeds = inside & is_big[comp]
    # DIST_LABEL_CCOMP labels the seeds' connected pieces; each piece lies in one region (read at its pixels).
    _, piece = cv2.distanceTransformWithLabels((~seeds).view(np.uint8), cv2.DIST_L2, 5,
                                               labelType=cv2.DIST_LABEL_CCOMP)
    region = np.zeros(int(piece.max()) + 1, np.float32)  # region ids < n: exact in float32 below 2**24
    region[piece[seeds]] = comp[seeds]
    share = np.where(inside, region[piece], np.float32(0))
    hi = cv2.dilate(share, _RING)
    lo = cv2.erode(np.where(inside, share, np.float32(n)), _RING)
    return inside & ~seeds & ((hi != share) | (lo != share))
