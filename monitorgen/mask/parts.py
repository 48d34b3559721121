"""Step 8: the parts of each object, by its class's part spec.

Owns :func:`object_parts` (every object of a class the spec lists, on its bounding box), the colour
planes its parts read, the placed-object priors (the disc of a ``near`` point, the ``end`` of the box,
projected with :mod:`monitorgen.geometry`'s camera) and the claiming itself (:func:`part_regions`, with
:func:`select_region`, :func:`grow_to_half_opacity`, :func:`geodesic_grow`). The spec's format is
:mod:`.spec`'s. Pure numpy/OpenCV; reads no files and no ground truth.

Colour planes: "own", the object's own colour ``F = (I_black - (1 - a) G) / a`` (:func:`.opacity.own_colour`),
"black" and "blue", the frames; each as OpenCV 8-bit HSV. Parts claim in priority order from the object
pixels no earlier part took: the colour and opacity ranges, a closing that never joins two regions
(:mod:`.closing`), the regions of at least ``min_part_area`` that meet the priors, the ``select``ed
one(s), holes filled, grown. The growth ends at the half-opacity line: a pixel joins when

    alpha >= (a_in + a_out) / 2

with ``a_in`` the region's mean opacity and ``a_out`` the lowest object opacity within 2 px (0, the
screen's, within 2 px of the object's outline). A millimetre growth is ``grow_mm`` times the image scale
at the object (:func:`.placed.pixels_per_mm`).
"""

from __future__ import annotations

import cv2
import numpy as np

from ..geometry import Camera
from ..taxonomy import Taxonomy, default_taxonomy
from .closing import close_regions_apart
from .config import MaskConfig
from .instances import Regions
from .opacity import own_colour
from .placed import PlacedObject, pixels_per_mm
from .steps import components, in_hsv_range, object_masks, outer_contours_filled, relabel
from .windows import bounding_window


def object_parts(regions: Regions, placed: list[PlacedObject], camera: Camera, blue, black, alpha, alpha_s,
                 light_level, cfg: MaskConfig, taxonomy: Taxonomy | None = None) -> np.ndarray:
    """Step 8 on each object's bounding box: its class's part spec (:mod:`.spec`) applied to its colour
    planes, opacity and placed-object priors. Classes without a spec keep part id 0."""
    part = np.zeros(regions.shape, np.uint8)
    owner_map = None
    tax = taxonomy or default_taxonomy()
    for k in regions.owners(placed):
        obj = placed[k]
        parts = cfg.parts.get(tax.semantic_classes[obj.class_id])
        if not parts:
            continue
        if owner_map is None:
            owner_map = np.zeros(regions.shape, np.int32)  # owner[0] + 1 = 0 outside the window
            owner_map[regions.window] = regions.per_region(regions.owner + 1, np.int32)
        ys, xs = bounding_window(owner_map == k + 1, 4)
        m = owner_map[ys, xs] == k + 1
        ppmm = pixels_per_mm(obj, camera)
        sub = part_labels(_planes(blue, black, alpha, light_level, (ys, xs), parts), alpha_s[ys, xs], m,
                          parts, cfg, ppmm, part_priors(obj, camera, parts, ppmm, (ys, xs)), tax)
        part[ys, xs][m] = sub[m]
    return part


def _planes(blue, black, alpha, light_level, crop, parts) -> dict[str, np.ndarray]:
    """The HSV colour planes of the object's window that its parts read (see :mod:`.spec`): "own" (the
    object's own colour from the black frame, background removed), "black", "blue" (the frames)."""
    ys, xs = crop
    need = set().union(*(p.spaces() for p in parts))
    out = {}
    if "own" in need:
        out["own"] = cv2.cvtColor(own_colour(black[ys, xs], alpha[ys, xs], light_level[ys, xs]),
                                  cv2.COLOR_RGB2HSV)
    for name, frame in (("black", black), ("blue", blue)):
        if name in need:
            out[name] = cv2.cvtColor(np.ascontiguousarray(frame[ys, xs]), cv2.COLOR_RGB2HSV)
    return out


def anchor_disc(obj: PlacedObject, camera: Camera, point_m, radius_px: float, crop) -> np.ndarray:
    """Bool mask (of the ``crop`` window) of a disc around an object-frame point, projected."""
    uv, front = camera.project(obj.to_world([point_m]))
    ys, xs = crop
    out = np.zeros((ys.stop - ys.start, xs.stop - xs.start), np.uint8)
    if front[0]:
        centre = (int(round(uv[0, 0] - xs.start)), int(round(uv[0, 1] - ys.start)))
        cv2.circle(out, centre, max(1, int(round(radius_px))), 1, -1)
    return out.astype(bool)


def end_zone(obj: PlacedObject, camera: Camera, end: str, fraction: float, crop) -> np.ndarray:
    """Bool mask (of the ``crop`` window) of one end of the placed object's box: the last ``fraction`` of
    its length along its own ``end`` axis ("+x", "-x", "+y", "-y"), full width and height, projected."""
    axis = "xy".index(end[1])
    sign = 1.0 if end[0] == "+" else -1.0
    h = np.asarray(obj.half_extent, float)
    lo, hi = sign * h[axis], sign * h[axis] * (1.0 - 2.0 * fraction)
    corners = []
    for a in (lo, hi):
        for b in (-h[1 - axis], h[1 - axis]):
            for z in (0.0, 2.0 * h[2]):
                p = [0.0, 0.0, z]
                p[axis], p[1 - axis] = a, b
                corners.append(p)
    uv, front = camera.project(obj.to_world(corners))
    ys, xs = crop
    out = np.zeros((ys.stop - ys.start, xs.stop - xs.start), np.uint8)
    if front.sum() >= 3:
        pts = np.rint(uv[front] - np.array([xs.start, ys.start])).astype(np.int32)
        cv2.fillConvexPoly(out, cv2.convexHull(pts), 1)
    return out.astype(bool)


def part_priors(obj: PlacedObject, camera: Camera, parts, px_per_mm: float, crop) -> dict:
    """Per part name, the masks of its placed-object priors on the ``crop`` window: "near" (the disc of
    its ``near`` point) and "zone" (its ``end`` of the box). Parts without such priors are absent."""
    out = {}
    for p in parts:
        priors = {}
        if p.near is not None:
            priors["near"] = anchor_disc(obj, camera, p.near.point_m, p.near.radius_mm * px_per_mm, crop)
        if p.end is not None:
            priors["zone"] = end_zone(obj, camera, p.end, p.end_fraction, crop)
        if priors:
            out[p.part] = priors
    return out


def part_labels(planes, alpha: np.ndarray, mask: np.ndarray, parts, cfg: MaskConfig,
                px_per_mm: float = 0.0, priors: dict | None = None, taxonomy: Taxonomy | None = None) -> np.ndarray:
    """Step 8 for one object: part ids inside ``mask`` (see :func:`part_regions`), the
    global ids of ``taxonomy`` (default: the project's own)."""
    part_classes = (taxonomy or default_taxonomy()).part_classes
    ids = {p.part: part_classes.index(p.part) for p in parts}
    return part_regions(planes, alpha, mask, parts, ids, cfg.min_part_area, cfg.part_close_kernel, px_per_mm, priors)


def largest_region(mask: np.ndarray) -> np.ndarray:
    """The largest 8-connected region of ``mask`` (empty stays empty)."""
    n, comp, stats = components(mask)
    if n <= 1:
        return np.zeros(mask.shape, bool)
    return comp == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def select_region(candidates: np.ndarray, alpha: np.ndarray, object_mask: np.ndarray, select: str = "largest",
                  outline: str = "any", min_area: int = 0, reach: int = 3, key: np.ndarray | None = None,
                  key_min_pixels: int = 0, key_min_fraction: float = 0.0, near: np.ndarray | None = None,
                  zone: np.ndarray | None = None, frame_edge_outline: bool | None = None) -> np.ndarray:
    """Step 8's choice among the 8-connected regions of ``candidates`` (bool mask of the chosen pixels).

    A region qualifies when it holds at least ``min_area`` pixels and meets the priors: ``outline``
    ("touches": it comes within ``reach`` px of the object's outline, whose outermost pixels are partly
    covered; "inside": it does not; "any"); ``zone`` (a bool mask, the end of the placed object's box
    the part lies at): at least half of the region lies in it; ``key`` (a bool mask of a colour): it holds at least
    ``key_min_pixels`` and ``key_min_fraction`` of its area of it, or, when no region does and ``near``
    is given, it overlaps ``near`` (the key is out of frame: the region at the part's place); ``near``
    without a key: it overlaps it. Of the qualifying regions ``select`` keeps the one of highest mean
    opacity ("most_opaque"), the largest ("largest") or all ("all"). ``frame_edge_outline``: whether the
    frame's edge counts as outline; by default (None) only with a colour key (a seal cut by the frame
    still shows its cap, a chamber cut by it never does); an ``end`` prior makes it safe without one.
    """
    n, comp, stats = components(candidates)
    if n <= 1:
        return np.zeros(candidates.shape, bool)
    area = stats[1:, cv2.CC_STAT_AREA]
    pool = area >= min_area
    if outline != "any":
        o8 = object_mask.astype(np.uint8)
        # Eroding with the border replicated keeps pixels at the frame's edge inside, so only the
        # object's own outline remains (with a key the frame's edge counts, see above).
        edge = key is not None if frame_edge_outline is None else frame_edge_outline
        border = cv2.BORDER_CONSTANT if edge else cv2.BORDER_REPLICATE
        ring = o8 - cv2.erode(o8, np.ones((3, 3), np.uint8), borderType=border, borderValue=0)
        ring = cv2.dilate(ring, np.ones((2 * reach + 1, 2 * reach + 1), np.uint8)).astype(bool) & object_mask
        touches = np.bincount(comp[ring], minlength=n)[1:] > 0
        pool &= touches if outline == "touches" else ~touches
    if zone is not None:  # at least half of the region lies in the zone
        pool &= 2 * np.bincount(comp[zone], minlength=n)[1:] >= area
    if key is not None:
        k = np.bincount(comp[key], minlength=n)[1:]
        keyed = pool & (k >= max(1, key_min_pixels)) & (k >= key_min_fraction * area)
        if not keyed.any() and near is not None:  # no key in view: the region at the part's place
            keyed = pool & (np.bincount(comp[near], minlength=n)[1:] > 0)
        pool = keyed
    elif near is not None:
        pool &= np.bincount(comp[near], minlength=n)[1:] > 0
    if not pool.any():
        return np.zeros(candidates.shape, bool)
    ids = np.arange(1, n)
    if select == "all":
        return relabel(comp, np.concatenate([[0], pool]).astype(np.uint8)).view(bool) if n <= 256 \
            else np.concatenate([[False], pool])[comp]
    if select == "largest":
        return comp == int(ids[pool][np.argmax(area[pool])])
    # Mean opacity of the few regions left in the pool only (each region's own pixels, summed in order
    # as a per-label bincount does).
    best, best_mean = None, -np.inf
    for i in ids[pool]:
        m = comp == i
        mean = float(np.add.reduce(alpha[m], dtype=np.float64)) / max(int(area[i - 1]), 1)
        if mean > best_mean:
            best, best_mean = m, mean
    return best


def grow_to_half_opacity(region: np.ndarray, alpha: np.ndarray, allowed: np.ndarray, steps_px: int,
                         outside_px: int = 2) -> np.ndarray:
    """Grow ``region`` by up to ``steps_px`` one-pixel steps into ``allowed`` pixels that lie on its side of
    the half-opacity line: ``alpha >= (a_in + a_out) / 2`` with ``a_in`` the region's mean opacity and
    ``a_out`` the local minimum opacity of the object within ``outside_px`` pixels (a square window) around
    the pixel, i.e. what lies beyond the edge (the film's level for a film; 0, the screen's, for the
    object's outermost pixels). Anti-aliased edges of an opaque part over a faint film or the
    screen so end where a rasteriser's pixel-centre rule puts them."""
    if not region.any() or steps_px <= 0:
        return region
    # Only pixels within steps_px of the region can join, and their test looks outside_px (+ 1) further:
    # work on the region's box with that margin (the same answer as on the whole image).
    x, y, bw, bh = cv2.boundingRect(region.view(np.uint8) if region.dtype == bool else region.astype(np.uint8))
    margin = steps_px + outside_px + 2
    h, w = region.shape
    ys = slice(max(0, y - margin), min(h, y + bh + margin))
    xs = slice(max(0, x - margin), min(w, x + bw + margin))
    if (ys.stop - ys.start) * (xs.stop - xs.start) < 0.8 * h * w:
        out = np.zeros_like(region, dtype=bool)
        out[ys, xs] = grow_to_half_opacity(region[ys, xs], alpha[ys, xs], allowed[ys, xs], steps_px, outside_px)
        return out
    a_in = float(alpha[region].mean())
    k = 2 * outside_px + 1
    # Beyond the edge: the lowest opacity of the object nearby; for the object's own outermost pixels
    # (next to the screen) the screen's 0.
    a_out = cv2.erode(np.where(allowed | region, alpha, 1.0).astype(np.float32), np.ones((k, k), np.uint8))
    # Within outside_px of the object's outline what lies beyond is the screen (0), not the object's own
    # blurred ramp that the window also sees: without this the ramp's inner pixels compare against the
    # ramp's outer ones, fail, and the geodesic growth never reaches the outline (seed 1's seal lost its
    # cap's outer ring, ~90 px, to "other").
    at_outline = cv2.dilate((~(allowed | region)).astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool)
    a_out[at_outline] = 0.0
    ok = (alpha >= 0.5 * (a_in + a_out)) & allowed
    return geodesic_grow(region, ok, steps_px)


def geodesic_grow(region: np.ndarray, allowed: np.ndarray, steps_px: int) -> np.ndarray:
    """``region`` dilated by up to ``steps_px`` 3 x 3 steps, never leaving ``allowed`` (a geodesic dilation)."""
    if steps_px > 0 and region.any():
        # It never reaches beyond steps_px of the region: work on the region's box with that margin.
        x, y, bw, bh = cv2.boundingRect(region.view(np.uint8) if region.dtype == bool else region.astype(np.uint8))
        h, w = region.shape
        ys = slice(max(0, y - steps_px - 1), min(h, y + bh + steps_px + 1))
        xs = slice(max(0, x - steps_px - 1), min(w, x + bw + steps_px + 1))
        if (ys.stop - ys.start) * (xs.stop - xs.start) < 0.8 * h * w:
            out = region.astype(bool, copy=True)
            out[ys, xs] = geodesic_grow(np.ascontiguousarray(region[ys, xs]), np.ascontiguousarray(allowed[ys, xs]),
                                        steps_px)
            return out
    out = region.astype(np.uint8)
    ok = (allowed | region).astype(np.uint8)
    kernel = np.ones((3, 3), np.uint8)
    for _ in range(steps_px):
        nxt = cv2.dilate(out, kernel) & ok
        if np.array_equal(nxt, out):
            break
        out = nxt
    return out.astype(bool)


def part_regions(
    planes,
    alpha: np.ndarray,
    object_mask: np.ndarray,
    parts,
    part_ids: dict[str, int],
    min_area: int = 0,
    close_kernel: int = 1,
    px_per_mm: float = 0.0,
    priors: dict[str, dict[str, np.ndarray]] | None = None,
) -> np.ndarray:
    """Step 8: the part id of each pixel of one object, by its class's part spec.

    ``planes``: per colour plane ("own": the object's own colour, background removed; "black", "blue":
    the frames), an HSV uint8 image of the object's window (a dict, or a function of the plane's name;
    an HSV image alone stands for "own"). ``alpha`` its opacity, ``parts`` the class's
    :class:`~monitorgen.mask.spec.PartSpec` tuple in claiming order: each part's region is taken from
    the pixels no earlier part took (colour and opacity ranges, a closing of ``close_kernel``, the
    selection and priors of :func:`select_region`, holes filled, the growth); a ``rest`` part takes what
    is left. ``priors``: per part name, the bool masks of its placed-object priors ("near": the disc of
    its ``near`` point, "zone": its ``end`` of the box). Returns an H x W uint8 part-id map (0 outside
    the object, and where no part claimed a pixel).
    """
    if isinstance(planes, np.ndarray):
        planes = {"own": planes}
    plane = planes.get if isinstance(planes, dict) else planes
    out = np.zeros(object_mask.shape, np.uint8)
    free = object_mask.copy()
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (close_kernel, close_kernel)) if close_kernel > 1 else None
    for r in parts:
        pid = part_ids[r.part]
        if r.rest:
            out[free] = pid
            break
        c = r.colour
        hit = (alpha >= r.alpha[0]) & (alpha <= r.alpha[1]) & free
        if not c.is_full:
            hit &= in_hsv_range(plane(c.space), c.hue, c.saturation, c.value)
        p = (priors or {}).get(r.part, {})
        key = None
        if r.key is not None:
            k = r.key.colour
            key = in_hsv_range(plane(k.space), k.hue, k.saturation, k.value) & object_mask
        by_size = r.select in ("largest", "all") and r.outline == "any" and key is None and not p
        if kernel is not None and by_size:  # a part taken by size: its colour's fragments join
            hit = cv2.morphologyEx(hit.astype(np.uint8), cv2.MORPH_CLOSE, kernel).astype(bool) & free
        elif kernel is not None:  # a region its priors judge must not borrow another's (.closing)
            hit = close_regions_apart(hit, kernel, min_area) & free
        if by_size and r.select == "largest":
            hit = largest_region(hit)
            if hit.sum() < min_area:
                hit[:] = False
        elif by_size:
            if min_area > 0 and hit.any():
                comp, _ = object_masks(hit, min_area)
                hit = comp > 0
        else:
            hit = select_region(hit, alpha, object_mask, r.select, r.outline, min_area, key=key,
                                key_min_pixels=r.key.min_pixels if r.key else 0,
                                key_min_fraction=r.key.min_fraction if r.key else 0.0,
                                near=p.get("near"), zone=p.get("zone"), frame_edge_outline=r.frame_edge_outline)
        if hit.any() and r.fill_holes:
            hit = outer_contours_filled(hit)[0] & free
        grow = r.grow_px + int(round(r.grow_mm * px_per_mm))
        if hit.any() and grow > 0:
            if r.grow_alpha is None:
                hit = grow_to_half_opacity(hit, alpha, free, grow)
            else:
                hit = geodesic_grow(hit, free & (alpha >= r.grow_alpha), grow)
        out[hit] = pid
        free &= ~hit
    return out
