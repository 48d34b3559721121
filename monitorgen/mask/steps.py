"""Steps 1-7 of the monitor pipeline (paper section 2.2.2, variant B) as pure numpy/OpenCV functions.

Owns one named function per step (closing, colour quantisation, HSV segmentation, outer contours filled,
object masks, apply mask, outline contours) and the labelling helpers they share. Every function
takes arrays and plain parameters and returns arrays: no files, no manifest, no ground truth, no global
state (the quantisers take a seeded ``numpy.random.Generator``), so each is tested on synthetic images with
known answers. The opacity of a blue/black pair is :mod:`monitorgen.mask.opacity`'s, step 8 (parts)
:mod:`monitorgen.mask.parts`'s; :mod:`monitorgen.mask.pipeline` chains the steps.

Images are RGB uint8 H x W x 3; masks are bool H x W.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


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
