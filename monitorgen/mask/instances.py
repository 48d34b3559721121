"""Step 4's instances: the object regions, the placed object each belongs to, and the pose's label maps.

Owns :class:`Regions` (the separate object regions on their bounding window and their owners),
:func:`assign_instances` (regions to placed objects, touching objects split), :class:`Instance` and the
pose's label maps and opacity matte (:func:`label_maps`, :func:`opacity_matte`). Pure numpy/OpenCV on
masks and the placed objects' footprints; never reads ground truth.

A region goes to the placed object whose dilated footprint it overlaps most (regions of one object merge;
one that overlaps none is dropped and counted). Two objects whose blurred outlines touch make one region:
one holding at least ``min_object_area`` pixels inside each of two or more placed objects' own (undilated)
boxes is split, each pixel to the box it lies deepest in, by the signed distance to the box's outline::

    depth_k(x) = dist(x, outside box k) - dist(x, inside box k)        owner(x) = argmax_k depth_k(x)

Where a pixel lies in two or more boxes and the objects' median opacities (each over the region's pixels
in its own box only) differ by at least ``split_opacity_gap``, it goes to the object whose opacity it is
nearest instead (a slanted bottle's box over a pouch's side).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .. import labels as L
from ..geometry import Camera
from . import steps
from .candidates import OpacityField
from .config import MaskConfig
from .placed import PlacedObject, footprint
from .windows import bounding_window, disc


@dataclass
class Instance:
    """One labelled object instance: its id in the label map, class, pixel count and the placed object."""

    instance: int
    class_id: int
    area: int
    placed_index: int


@dataclass
class Regions:
    """Step 4's object regions on their bounding ``window``: labels ``comp`` (1..``n``; 8-bit when
    n < 255), pixels per region, and the placed object each belongs to (``owner``, -1: none)."""

    window: tuple[slice, slice]
    shape: tuple[int, int]
    comp: np.ndarray
    n: int
    sizes: np.ndarray
    owner: np.ndarray
    dropped: int

    def owners(self, placed: list[PlacedObject]) -> list[int]:
        """The placed objects that got a region, by instance number."""
        return sorted({int(k) for k in self.owner[1:] if k >= 0}, key=lambda i: placed[i].instance)

    def instances(self, placed: list[PlacedObject]) -> list[Instance]:
        return [Instance(placed[k].instance, placed[k].class_id, int(self.sizes[self.owner == k].sum()), k)
                for k in self.owners(placed)]

    def per_region(self, values: np.ndarray, dtype=np.uint8) -> np.ndarray:
        """A per-region table (index 0: no region) looked up on the window."""
        return steps.relabel(self.comp, values.astype(dtype))


def assign_instances(objects: np.ndarray, feet: np.ndarray, placed: list[PlacedObject], cfg: MaskConfig,
                     camera: Camera | None = None, alpha: np.ndarray | None = None) -> Regions:
    """Step 4: one region per separate object; each goes to the placed object whose footprint it overlaps
    most (regions of one object merge; a region overlapping none is dropped and counted). Two objects
    whose outlines touch make one region: with ``camera``, a region that holds at least
    ``min_object_area`` pixels inside each of two or more placed objects' own (undilated) boxes is split
    between them (:func:`split_touching`). Every region lies inside the regions' bounding box: labelled,
    counted and looked up there only (a window's raster order is the frame's, so the same labels; outside
    it every table gives its entry 0)."""
    h, w = objects.shape
    win = bounding_window(objects, 0)
    if win[0].stop <= win[0].start or win[1].stop <= win[1].start:
        win = (slice(0, h), slice(0, w))
    comp, n = steps.object_masks(objects[win], cfg.min_object_area)
    if n < 255:  # 8-bit labels: every look-up is one cv2.LUT
        comp = comp.astype(np.uint8)
    # Row 0 (the pixels of no region) counts only the window's and is never used.
    overlap = overlaps(comp, n, feet[win], len(placed))
    sizes = overlap.sum(axis=1)  # pixels per region
    overlap[:, 0] = 0  # outside every footprint
    owner = np.where(overlap.max(axis=1) > 0, overlap.argmax(axis=1) - 1, -1)
    owner[0] = -1
    if camera is not None and len(placed) > 1:
        # Regions in two or more dilated footprints by min_object_area each: candidates for a split.
        shared = np.flatnonzero((overlap[:, 1:] >= cfg.min_object_area).sum(axis=1) >= 2)
        shared = shared[shared > 0]  # row 0: the window's pixels of no region
        if len(shared):
            split = split_touching(comp, n, shared, overlap, owner, placed, camera, win, cfg.min_object_area,
                                    None if alpha is None else alpha[win], cfg.split_opacity_gap)
            if split is not None:
                comp, n, sizes, owner = split
    return Regions(win, (h, w), comp, n, sizes, owner, int((owner[1:] < 0).sum()))


def overlaps(comp: np.ndarray, n: int, feet: np.ndarray, n_placed: int) -> np.ndarray:
    """(n + 1) x (n_placed + 1) int64 pixel counts of region r (0: none) in footprint i (0: none)."""
    cells = (n + 1) * (n_placed + 1)
    if cells <= 256 and feet.dtype == np.uint8:
        # Both label images fit 8 bits: the joint histogram of one 8-bit image (cv2.calcHist).
        scale = (np.arange(256) * (n_placed + 1)).clip(0, 255).astype(np.uint8)
        pair = cv2.add(cv2.LUT(comp if comp.dtype == np.uint8 else comp.astype(np.uint8), scale), feet)
        hist = cv2.calcHist([pair], [0], None, [256], [0, 256]).ravel()[:cells]
        return np.rint(hist).astype(np.int64).reshape(n + 1, n_placed + 1)
    pair = comp.astype(np.int64) * (n_placed + 1) + feet
    return np.bincount(pair.ravel(), minlength=cells).reshape(n + 1, n_placed + 1)


def split_touching(comp, n, shared, overlap, owner, placed, camera, win, min_area, alpha=None, opacity_gap=0.0):
    """Split the ``shared`` regions that hold at least ``min_area`` pixels inside each of two or more
    placed objects' undilated projected boxes (two objects whose outlines touch, merged by the blur of
    their edges): each of their pixels goes to the box it lies deepest in (signed distance to the box's
    outline: inside positive). Returns the new (comp, n, sizes, owner), or None when no region splits."""
    ys, xs = win
    shape = (ys.stop - ys.start, xs.stop - xs.start)
    hulls = {}

    def depth(k):  # signed distance to object k's undilated box, on the window
        if k not in hulls:
            full = footprint(placed[k], camera, 0).view(np.uint8)[ys, xs]
            inside = cv2.distanceTransform(np.ascontiguousarray(full), cv2.DIST_L2, 3)
            outside = cv2.distanceTransform(np.ascontiguousarray(1 - full), cv2.DIST_L2, 3)
            hulls[k] = (full.view(bool), inside - outside)
        return hulls[k]

    comp = comp.astype(np.int32)
    new_owner = {}
    nxt = n + 1
    changed = False
    for r in shared:
        m = comp == r
        cands = [k for k in np.flatnonzero(overlap[r, 1:] >= min_area)]
        inside = [k for k in cands if int(np.count_nonzero(m & depth(k)[0])) >= min_area]
        if len(inside) < 2:
            continue
        best = np.argmax(np.stack([depth(k)[1][m] for k in inside]), axis=0)
        if alpha is not None and opacity_gap > 0:
            best = split_by_opacity(best, m, alpha, [depth(k)[0] for k in inside], opacity_gap, min_area)
        ids = np.empty(len(inside), np.int32)
        for j, k in enumerate(inside):
            ids[j] = r if j == 0 else nxt
            new_owner[int(ids[j])] = int(k)
            if j:
                nxt += 1
        comp[m] = ids[best]
        changed = True
    if not changed:
        return None
    n_new = nxt - 1
    sizes = np.bincount(comp.ravel(), minlength=n_new + 1)
    owner = np.concatenate([owner, np.full(n_new - n, -1, owner.dtype)])
    for r, k in new_owner.items():
        owner[r] = k
    return (comp.astype(np.uint8) if n_new < 255 else comp), n_new, sizes, owner


def split_by_opacity(best, m, alpha, boxes, gap, min_area):
    """Where the region's pixels lie in two or more boxes (a tall object seen at a slant covers its
    neighbour's side with its box), give each to the object whose opacity it is nearest, when the objects'
    opacities differ by at least ``gap``: each object's median opacity over the region's pixels in its
    own box only (a bottle 0.95, a pouch 0.6). Pixels in one box only keep the depth rule's answer."""
    inb = np.stack([b[m] for b in boxes])  # (objects, pixels)
    alone = inb & (inb.sum(axis=0) == 1)
    med = []
    for j in range(len(boxes)):
        if int(alone[j].sum()) < min_area:
            return best
        med.append(float(np.median(alpha[m][alone[j]])))
    med = np.asarray(med)
    if med.max() - med.min() < gap:
        return best
    shared = inb.sum(axis=0) >= 2
    near = np.argmin(np.abs(alpha[m][None, :] - med[:, None]) + np.where(inb, 0.0, np.inf), axis=0)
    out = best.copy()
    out[shared] = near[shared]
    return out


def label_maps(regions: Regions, placed: list[PlacedObject], op: OpacityField, part: np.ndarray,
               background: int = L.TABLE) -> L.LabelMap:
    """Semantic (``background``, the table, where no object, void on top), instance and part maps of the frame."""
    n, win = regions.n, regions.window
    sem_of = np.zeros(n + 1, np.uint8)
    inst_of = np.zeros(n + 1, np.uint8)
    for r in range(1, n + 1):
        if regions.owner[r] >= 0:
            sem_of[r] = placed[regions.owner[r]].class_id
            inst_of[r] = placed[regions.owner[r]].instance
    semantic = np.full(regions.shape, np.uint8(background))
    semantic[win] = regions.per_region(np.where(sem_of > 0, sem_of, background))
    if op.not_void is not None:  # regions never lie on void (outline_objects excludes it)
        np.copyto(semantic, np.uint8(L.VOID), where=op.void)
    instance = np.zeros(regions.shape, np.uint8)
    instance[win] = regions.per_region(inst_of)
    return L.LabelMap(semantic, instance, part)


def opacity_matte(alpha: np.ndarray, regions: Regions) -> np.ndarray:
    """The opacity on the objects and one pixel around them (their 3 x 3 dilation, computed on the
    regions' window grown by one pixel: it reaches no further), 0 elsewhere."""
    h, w = regions.shape
    win = regions.window
    ys1 = slice(max(0, win[0].start - 1), min(h, win[0].stop + 1))
    xs1 = slice(max(0, win[1].start - 1), min(w, win[1].stop + 1))
    objects1 = np.zeros((ys1.stop - ys1.start, xs1.stop - xs1.start), np.uint8)
    objects1[win[0].start - ys1.start : win[0].stop - ys1.start, win[1].start - xs1.start : win[1].stop - xs1.start] = \
        regions.per_region(regions.owner >= 0)
    near = cv2.dilate(objects1, disc(1))
    matte = np.zeros_like(alpha)
    matte[ys1, xs1] = cv2.copyTo(alpha[ys1, xs1], near, np.zeros(near.shape, alpha.dtype))
    return matte
