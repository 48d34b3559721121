"""The eight steps of the monitor pipeline (paper section 2.2.2, variant B) as pure numpy/OpenCV functions.

Owns one named function per step (closing, colour quantisation, HSV segmentation, outer contours filled,
object masks, apply mask, outline contours, parts) and the labelling helpers they share. Every function
takes arrays and plain parameters and returns arrays: no files, no manifest, no ground truth, no global
state (the quantisers take a seeded ``numpy.random.Generator``), so each is tested on synthetic images with
known answers. The opacity of a blue/black pair is :mod:`monitorgen.mask.opacity`'s;
:mod:`monitorgen.mask.pipeline` chains the steps.

Images are RGB uint8 H x W x 3; masks are bool H x W.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .closing import close_regions_apart
from .opacity import own_colour  # noqa: F401  (read as steps.own_colour by poseless.py; its home is .opacity)

# --- step 1 / 6: closing --------------------------------------------------------------------------------


def close_channels(image: np.ndarray, kernel_size: int = 3) -> np.ndarray:
    """Step 1 (and 6): morphological closing (dilate, then erode) of each colour channel separately.

    Removes dark specks narrower than the kernel in any one channel (sensor noise, a lost pixel) while
    leaving flat regions and edges wider than the kernel where they are. ``kernel_size`` 1 is the identity.
    """
    if kernel_size <= 1:
        return image.copy()
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (kernel_size, kernel_size))
    # OpenCV's morphology on a multi-channel image works on each channel independently.
    return cv2.morphologyEx(image, cv2.MORPH_CLOSE, kernel)


# --- step 2 / 6: colour quantisation --------------------------------------------------------------------


@dataclass(frozen=True)
class Quantised:
    """A colour-quantised image: ``labels`` (H x W int32 cluster ids) and ``centres`` (K x 3 float32 RGB)."""

    labels: np.ndarray
    centres: np.ndarray

    def image(self) -> np.ndarray:
        """The quantised RGB image (every pixel replaced by its cluster's centre)."""
        return np.clip(np.rint(self.centres), 0, 255).astype(np.uint8)[self.labels]


def kmeans_plus_plus(samples: np.ndarray, clusters: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++ seeding (Arthur and Vassilvitskii 2007): each new centre drawn with probability
    proportional to its squared distance from the centres chosen so far. ``samples``: N x 3 float."""
    samples = samples.astype(np.float64)
    # Channel-major copy: the squared distances as three whole-row operations (numpy's reductions over a
    # short last axis are slow); the same sums in the same order.
    columns = np.ascontiguousarray(samples.T)

    def sq_dist(centre: np.ndarray) -> np.ndarray:
        diff = columns - centre[:, None]
        diff *= diff
        return diff.sum(0)

    centres = [samples[rng.integers(len(samples))]]
    d2 = sq_dist(centres[0])
    for _ in range(1, clusters):
        total = d2.sum()
        if total <= 0:  # fewer distinct colours than clusters: repeat one (an empty cluster, harmless)
            centres.append(centres[-1])
            continue
        # ``rng.choice(len(samples), p=d2 / total)`` without its argument checks (most of its cost here):
        # the same inverse-CDF draw from one uniform, so the same index for the same generator state.
        cdf = (d2 / total).cumsum()
        cdf /= cdf[-1]
        centres.append(samples[int(cdf.searchsorted(rng.random(), side="right"))])
        np.minimum(d2, sq_dist(centres[-1]), out=d2)
    return np.asarray(centres)


def _initial_centres(pixels: np.ndarray, clusters: int, rng: np.random.Generator, sample: int = 4096):
    idx = rng.integers(0, len(pixels), size=min(sample, len(pixels)))
    return kmeans_plus_plus(pixels[idx].astype(np.float64), clusters, rng)


def _nearest(points: np.ndarray, centres: np.ndarray, points_sq: np.ndarray | None = None) -> np.ndarray:
    """Index of the nearest centre of each point (squared Euclidean distance; ties to the lower index).
    ``points_sq``: the points' squared norms, when the caller has them already."""
    if points_sq is None:
        points_sq = (points * points).sum(1)
    d = points_sq[:, None] - 2.0 * points @ centres.T + (centres * centres).sum(1)[None, :]
    return d.argmin(1).astype(np.int32)


def quantise_kmeans(
    image: np.ndarray, clusters: int, rng: np.random.Generator, iterations: int = 12, epsilon: float = 0.25
) -> Quantised:
    """Step 2, reference method: ``cv2.kmeans`` on every pixel, started from seeded k-means++ centres.

    OpenCV's own seeding uses its global RNG; passing initial labels (each pixel's nearest k-means++ centre)
    with ``KMEANS_USE_INITIAL_LABELS`` makes the result a function of ``rng`` alone.
    """
    pixels = image.reshape(-1, 3).astype(np.float32)
    init = _initial_centres(pixels, clusters, rng)
    labels0 = _nearest(pixels, init.astype(np.float32)).reshape(-1, 1)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, iterations, epsilon)
    _, labels, centres = cv2.kmeans(pixels, clusters, labels0, criteria, 1, cv2.KMEANS_USE_INITIAL_LABELS)
    return Quantised(labels.reshape(image.shape[:2]).astype(np.int32), centres.astype(np.float32))


def quantise_histogram(
    image: np.ndarray,
    clusters: int,
    rng: np.random.Generator,
    iterations: int = 12,
    epsilon: float = 0.25,
    bits: int = 6,
) -> Quantised:
    """Step 2, fast method: k-means on the colour histogram, pixels labelled through a look-up table.

    Pixels are binned by their top ``bits`` bits per channel; each occupied bin is one point at the mean
    colour of its pixels, weighted by its count. Lloyd's iterations on these weighted points minimise the
    same sum of squared distances as k-means on the pixels, up to the spread inside a bin (at most
    ``2**(8 - bits)`` levels), so the clusters and the labels agree with :func:`quantise_kmeans` except for
    pixels in the few bins a decision boundary cuts. Cost: one ``bincount`` and one table look-up per pixel
    instead of a K-way distance per pixel per iteration.
    """
    shift = 8 - bits
    flat = image.reshape(-1, 3)
    r, g, b = cv2.split(image >> shift if shift else image)
    code = ((r.astype(np.int32) << (2 * bits)) | (g.astype(np.int32) << bits) | b).ravel()
    counts = np.bincount(code, minlength=1 << (3 * bits))
    occupied = np.flatnonzero(counts > 0)  # (on the bool array: several times faster)
    w = counts[occupied].astype(np.float64)
    # Bin code -> index among the occupied bins, so the per-bin sums below are short.
    compact = np.zeros(counts.size, np.int32)
    compact[occupied] = np.arange(len(occupied), dtype=np.int32)
    # Mean colour of each bin from a 2 x 2-strided sample (a quarter of the pixels; bins it misses take
    # their centre): the statistics move by a fraction of a level, the labels still cover every pixel.
    sample = image[::2, ::2].reshape(-1, 3)
    scode = compact[code.reshape(image.shape[:2])[::2, ::2].ravel()]
    scount = np.bincount(scode, minlength=len(occupied))
    sums = np.stack([np.bincount(scode, weights=sample[:, c], minlength=len(occupied)) for c in range(3)], 1)
    centre = (np.stack([(occupied >> (2 * bits)) & ((1 << bits) - 1), (occupied >> bits) & ((1 << bits) - 1),
                        occupied & ((1 << bits) - 1)], 1) << shift) + (1 << shift) / 2.0
    points = np.where(scount[:, None] > 0, sums / np.maximum(scount, 1)[:, None], centre)
    points_sq = (points * points).sum(1)
    # Per iteration only the K-way scores and four weighted sums: the loop-invariant terms once. The
    # nearest centre maximises 2 p . c - |c|^2 (the squared distance less the point's own |p|^2, the same
    # for every centre): one (N x 4) @ (4 x K) product per iteration.
    augmented = np.concatenate([2.0 * points, -np.ones((len(points), 1))], axis=1)
    weighted = [w] + [w * points[:, c] for c in range(3)]
    # Same seeding as quantise_kmeans: the sample is drawn from the pixels, not from the bins.
    centres = _initial_centres(flat, clusters, rng)
    for _ in range(iterations):
        assign = (augmented @ np.concatenate([centres, (centres * centres).sum(1)[:, None]], axis=1).T).argmax(1)
        sums = [np.bincount(assign, weights=x, minlength=clusters) for x in weighted]
        mass = sums[0]
        new = centres.copy()
        full = mass > 0  # an empty cluster keeps its centre
        new[full] = np.stack(sums[1:], 1)[full] / mass[full, None]
        shift_max = np.abs(new - centres).max()
        centres = new
        if shift_max <= epsilon:
            break
    # Pixels take their bin's cluster: a look-up through the compact bin index.
    # (the compact index array, reused as the bin -> cluster table: one gather per pixel)
    compact[occupied] = _nearest(points, centres, points_sq)
    return Quantised(compact[code].reshape(image.shape[:2]), centres.astype(np.float32))


def quantise_colours(image: np.ndarray, clusters: int, rng: np.random.Generator, method: str = "histogram",
                     iterations: int = 12, epsilon: float = 0.25, bits: int = 6) -> Quantised:
    """Step 2 (and 6): colour quantisation into ``clusters`` colours by ``method`` ("histogram" or "kmeans")."""
    if method == "kmeans":
        return quantise_kmeans(image, clusters, rng, iterations, epsilon)
    if method == "histogram":
        return quantise_histogram(image, clusters, rng, iterations, epsilon, bits)
    raise ValueError(f"unknown quantiser {method!r}")


def match_clusters(a: Quantised, b: Quantised) -> np.ndarray:
    """For each cluster of ``a``, the nearest cluster of ``b`` (to compare two quantisations' labels)."""
    return _nearest(a.centres.astype(np.float64), b.centres.astype(np.float64))


def label_agreement(a: Quantised, b: Quantised) -> float:
    """Fraction of pixels whose ``a`` cluster maps (by nearest centre) to their ``b`` cluster."""
    return float((match_clusters(a, b)[a.labels] == b.labels).mean())


# --- step 3 / 6: HSV segmentation -----------------------------------------------------------------------


def in_hsv_range(hsv: np.ndarray, hue: tuple[int, int], saturation: tuple[int, int],
                 value: tuple[int, int]) -> np.ndarray:
    """Bool mask of HSV pixels (OpenCV 8-bit: hue 0..180) inside the ranges; a hue range with lo > hi wraps."""
    if hsv.dtype != np.uint8 or hsv.ndim != 3:
        h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
        lo, hi = hue
        hue_ok = (h >= lo) & (h <= hi) if lo <= hi else (h >= lo) | (h <= hi)
        return hue_ok & (s >= saturation[0]) & (s <= saturation[1]) & (v >= value[0]) & (v <= value[1])
    # cv2.inRange tests the three bounds in one pass (several times faster than six numpy comparisons).
    lo, hi = hue
    (s0, s1), (v0, v1) = saturation, value
    if lo <= hi:
        out = cv2.inRange(hsv, (lo, s0, v0), (hi, s1, v1))
    else:
        out = cv2.inRange(hsv, (lo, s0, v0), (255, s1, v1)) | cv2.inRange(hsv, (0, s0, v0), (hi, s1, v1))
    return out != 0  # inRange gives 0 / 255


def hsv_segment(image: np.ndarray | Quantised, hue: tuple[int, int], saturation: tuple[int, int],
                value: tuple[int, int]) -> np.ndarray:
    """Step 3 (and 6): pixels whose HSV colour lies in the given ranges.

    On a :class:`Quantised` image only the K cluster colours are converted and tested, and the answer is
    spread to the pixels by their labels: the point of quantising first.
    """
    if isinstance(image, Quantised):
        centres = np.clip(np.rint(image.centres), 0, 255).astype(np.uint8)[None]
        keep = in_hsv_range(cv2.cvtColor(centres, cv2.COLOR_RGB2HSV)[0], hue, saturation, value)
        return relabel(image.labels, keep.astype(np.uint8)).view(bool)  # keep[labels], by LUT
    return in_hsv_range(cv2.cvtColor(image, cv2.COLOR_RGB2HSV), hue, saturation, value)


def outer_contours_filled(mask: np.ndarray, min_area: int = 0) -> tuple[np.ndarray, list[np.ndarray]]:
    """Step 3: the outer contour of each region of ``mask``, filled, so holes inside an object close.

    Returns the filled mask and the kept outer contours (regions whose filled area is below ``min_area``
    pixels are dropped as noise).
    """
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    kept = _large_contours(contours, min_area) if min_area > 0 else list(contours)
    out = np.zeros(mask.shape, np.uint8)
    if kept:
        cv2.drawContours(out, kept, -1, 1, thickness=cv2.FILLED)
    return out.view(bool), kept


def _large_contours(contours, min_area: float) -> list[np.ndarray]:
    """The contours whose :func:`_filled_area` reaches ``min_area``.

    A noisy mask has hundreds of one- or two-pixel specks; measuring each costs two OpenCV calls from
    Python. A contour inside a w x h pixel box has polygon area at most w h and length at most 4 sqrt(2) w h
    (a tracing visits each pixel of the box at most four times, in steps of at most sqrt(2)), so its filled
    area is below 4 w h + 1: boxes too small for that to reach ``min_area`` are dropped unmeasured (the same
    answer), with the boxes of all contours found in three numpy calls."""
    contours = list(contours)
    if len(contours) <= 16:
        return [c for c in contours if _filled_area(c) >= min_area]
    lengths = np.fromiter((len(c) for c in contours), np.intp, len(contours))
    points = np.concatenate(contours).reshape(-1, 2)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    size = np.maximum.reduceat(points, starts, axis=0) - np.minimum.reduceat(points, starts, axis=0) + 1
    possible = 4.0 * size[:, 0] * size[:, 1] + 1.0 >= min_area
    return [c for c, ok in zip(contours, possible) if ok and _filled_area(c) >= min_area]


def _filled_area(contour: np.ndarray) -> float:
    # Polygon area misses the boundary pixels' outer halves; add half the perimeter (Pick-style) so a
    # thin or 1-pixel region is not rated at zero area.
    return cv2.contourArea(contour) + 0.5 * cv2.arcLength(contour, True) + 1.0


# --- step 4: object masks -------------------------------------------------------------------------------


def components(mask: np.ndarray, connectivity: int = 8):
    """``cv2.connectedComponentsWithStats`` of a mask (n, labels, stats), with the block-based labeller for
    8-connectivity (Grana et al. 2010: about twice as fast as the default one with statistics; the same
    labels, numbered in raster order of each region's first pixel)."""
    m = mask.view(np.uint8) if mask.dtype == bool else mask.astype(np.uint8)
    if connectivity == 8:
        n, comp, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(m, 8, cv2.CV_32S, cv2.CCL_BBDT)
    else:
        n, comp, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=connectivity)
    return n, comp, stats


def relabel(comp: np.ndarray, table: np.ndarray) -> np.ndarray:
    """``table[comp]`` (a per-label look-up), through ``cv2.LUT`` on 8-bit labels when there are at most
    256 of them (several times faster than numpy's gather of int32 labels)."""
    if len(table) <= 256 and table.min() >= 0 and table.max() <= 255:
        lut = np.zeros(256, np.uint8)
        lut[: len(table)] = table
        labels = comp if comp.dtype == np.uint8 else comp.astype(np.uint8)
        return cv2.LUT(labels, lut).astype(table.dtype, copy=False)
    return table[comp]


def object_masks(filled: np.ndarray, min_area: int = 0) -> tuple[np.ndarray, int]:
    """Step 4: one region per separate object (8-connected), as a label image 0 (none), 1..N, and N.

    Regions below ``min_area`` pixels are dropped; labels are renumbered 1..N in raster order of first pixel.
    """
    n, comp, stats = components(filled)
    big = stats[1:, cv2.CC_STAT_AREA] >= min_area
    if big.all():  # nothing dropped: the labels are already 1..N
        return comp, n - 1
    keep = np.zeros(n, np.int32)
    keep[1:][big] = np.arange(1, int(big.sum()) + 1, dtype=np.int32)
    return relabel(comp, keep), int(big.sum())


def drop_small(mask: np.ndarray, min_area: int) -> np.ndarray:
    """``mask`` without its 8-connected regions smaller than ``min_area`` pixels (bool)."""
    n, comp, stats = components(mask)
    keep = (stats[:, cv2.CC_STAT_AREA] >= min_area).astype(np.uint8)
    keep[0] = 0
    if keep[1:].all():
        return mask.astype(bool, copy=True)
    return relabel(comp, keep).view(bool)


# --- step 5: apply the mask -----------------------------------------------------------------------------


def apply_mask(image: np.ndarray, mask: np.ndarray, fill: int = 0) -> np.ndarray:
    """Step 5: the image with every pixel outside ``mask`` set to ``fill`` (the blue frame's masks applied
    to the black frame, so only the objects' own light remains)."""
    out = np.full_like(image, fill)
    out[mask] = image[mask]
    return out


# --- step 7: outline contours ---------------------------------------------------------------------------


def outline_contours(mask: np.ndarray, min_area: int = 0) -> list[np.ndarray]:
    """Step 7: the outline (every boundary pixel, ``CHAIN_APPROX_NONE``) of each region of ``mask``."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return [c for c in contours if _filled_area(c) >= min_area]


def fill_contours(shape: tuple[int, int], contours: list[np.ndarray]) -> np.ndarray:
    """Bool mask of the filled ``contours`` (the inverse of :func:`outline_contours` for hole-free regions)."""
    out = np.zeros(shape, np.uint8)
    if contours:
        cv2.drawContours(out, contours, -1, 1, thickness=cv2.FILLED)
    return out.astype(bool)


# --- step 8: parts --------------------------------------------------------------------------------------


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
