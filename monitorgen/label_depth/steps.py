"""The three steps of variant A (paper, section 2.2.1) as pure functions on point clouds and label images.

Owns the maths of each step; the pipeline (:mod:`.pipeline`) chains them for one pose. Must not read files,
render, or look at ground truth. Libraries: SciPy's grey opening (the morphological filter), scikit-learn's
``RANSACRegressor`` (plane), ``DBSCAN`` and ``NearestNeighbors`` (Euclidean clusters) and
``KNeighborsClassifier`` (the k-NN projection), OpenCV for the pixel-space finish. Open3D was the first
choice for the plane and the clusters (``segment_plane``, ``cluster_dbscan``), but its 0.20.0 wheel (900 MB)
needs the system library libusb-1.0, absent here and on a bare ``make setup`` machine; scikit-learn does the
same two jobs (see docs/variants.md).

1. Object labelling:
   * :func:`progressive_morphological_filter` (Zhang et al. 2003, IEEE TGRS 41(4)): the lowest z per cell of
     a grid of ``cell`` metres in the world xy plane; grey openings with growing windows ``w_k = 2 b^k + 1``
     cells remove objects narrower than the window; a point is non-ground when it stands more than
     ``dh_k = min(dh_0 + s (w_k - w_{k-1}) cell, dh_max)`` above the opened surface at any k.
   * :func:`fit_table_plane` (RANSAC, Fischler & Bolles 1981): ``z = a x + b y + c`` fitted to the ground
     points; :func:`height_above_plane`; points the filter called object but lying within ``threshold`` of
     the plane are taken back as table.
   * :func:`euclidean_clusters`: object points higher than ``core_height`` are clustered (DBSCAN with
     ``min_samples = 1`` is exactly PCL's Euclidean cluster extraction: connected components of the
     ``tolerance``-neighbour graph); clusters smaller than ``min_points`` are noise (table); the ambiguous
     low object points join the cluster of the nearest core point within ``tolerance``, else the table.
2. Part labelling by colour thresholds: :func:`hsv_in_range` (OpenCV HSV, hue 0..180).
3. Mapping into pixel space: :func:`knn_pixel_labels`: the projected points are k-NN training examples,
   each pixel takes the majority label of its ``k`` nearest projected points.

Two finishes of ours in pixel space (not in the paper; see docs/variants.md): :func:`fill_outline` closes a
region and fills its holes (the see-through returns of a clear bag lie on the table, inside the outline), and
:func:`grow_thin_parts` gives a bag its welded rim and lug, 0.6-1.2 mm thin, within the sensor's 1 mm depth
step: their returns are ambiguous points one by one, but the height averaged over a window
(:func:`smoothed_height_image`; the range noise dithers the quantised depth) stands above the table's, and
those pixels connected to the bag join it.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage
from sklearn.cluster import DBSCAN
from sklearn.linear_model import LinearRegression, RANSACRegressor
from sklearn.neighbors import KNeighborsClassifier, NearestNeighbors

TABLE_CLUSTER = -1


# --- 1. object labelling ----------------------------------------------------------------------------------


def _grid_minimum(xy: np.ndarray, z: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """(surface, cell index per point): the lowest z per cell, empty cells filled from the nearest filled one."""
    ij = np.floor((xy - xy.min(axis=0)) / cell).astype(np.int64)
    shape = tuple(ij.max(axis=0) + 1)
    flat = ij[:, 0] * shape[1] + ij[:, 1]
    surface = np.full(shape[0] * shape[1], np.inf)
    np.minimum.at(surface, flat, z)
    surface = surface.reshape(shape)
    empty = ~np.isfinite(surface)
    if empty.any():
        _, (ii, jj) = ndimage.distance_transform_edt(empty, return_indices=True)
        surface = surface[ii, jj]
    return surface, flat


def progressive_morphological_filter(points: np.ndarray, cell: float = 0.004, max_window: float = 0.14,
                                     base: float = 2.0, slope: float = 0.05, initial_threshold: float = 0.003,
                                     max_threshold: float = 0.010) -> np.ndarray:
    """Ground mask (True = table) of world points by Zhang et al.'s progressive morphological filter.

    Windows grow exponentially, ``w_k = 2 base^k + 1`` cells (k = 1, 2, ...), up to ``max_window`` metres
    (wider than the widest object, so every object is opened away at some k). ``slope`` is the terrain slope
    the threshold allows (a table is flat: small).
    """
    if len(points) == 0:
        return np.zeros(0, bool)
    surface, flat = _grid_minimum(points[:, :2], points[:, 2], cell)
    z = points[:, 2]
    ground = np.ones(len(points), bool)
    previous = 1
    k = 1
    while True:
        window = int(2 * base ** k + 1)
        if window * cell > max_window and k > 1:
            break
        opened = ndimage.grey_opening(surface, size=(window, window), mode="nearest")
        dh = initial_threshold if window <= 3 else initial_threshold + slope * (window - previous) * cell
        dh = min(dh, max_threshold)
        ground &= (z - opened.ravel()[flat]) <= dh
        surface = opened
        previous = window
        k += 1
    return ground


def fit_table_plane(points: np.ndarray, threshold: float = 0.002, max_points: int = 20000,
                    rng: np.random.Generator | None = None) -> np.ndarray:
    """RANSAC fit of ``z = a x + b y + c`` to ``points`` (scikit-learn); returns ``(a, b, c)``."""
    rng = rng if rng is not None else np.random.default_rng(0)
    if len(points) < 3:
        raise ValueError("a plane needs at least three points")
    if len(points) > max_points:
        points = points[rng.choice(len(points), max_points, replace=False)]
    model = RANSACRegressor(LinearRegression(), residual_threshold=threshold, max_trials=200,
                            random_state=int(rng.integers(2**31 - 1)))
    model.fit(points[:, :2], points[:, 2])
    est = model.estimator_
    return np.array([est.coef_[0], est.coef_[1], est.intercept_], float)


def height_above_plane(points: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """Signed distance of points from the plane ``z = a x + b y + c`` (positive above)."""
    a, b, c = plane
    return (points[:, 2] - (a * points[:, 0] + b * points[:, 1] + c)) / np.sqrt(1.0 + a * a + b * b)


def euclidean_clusters(points: np.ndarray, objects: np.ndarray, height: np.ndarray, tolerance: float = 0.006,
                       min_points: int = 30, core_height: float = 0.005) -> np.ndarray:
    """Cluster id per point (0, 1, ...; :data:`TABLE_CLUSTER` for table and noise), see the module docstring."""
    out = np.full(len(points), TABLE_CLUSTER, np.int64)
    core = objects & (height > core_height)
    idx = np.nonzero(core)[0]
    if len(idx) == 0:
        return out
    labels = DBSCAN(eps=tolerance, min_samples=1).fit(points[idx]).labels_
    counts = np.bincount(labels)
    keep = counts >= min_points
    renumber = np.full(len(counts), TABLE_CLUSTER, np.int64)
    renumber[keep] = np.arange(int(keep.sum()))
    out[idx] = renumber[labels]
    ambiguous = np.nonzero(objects & ~core)[0]
    kept = idx[out[idx] >= 0]
    if len(ambiguous) and len(kept):
        nn = NearestNeighbors(n_neighbors=1).fit(points[kept])
        dist, j = nn.kneighbors(points[ambiguous])
        near = dist[:, 0] <= tolerance
        out[ambiguous[near]] = out[kept[j[near, 0]]]
    return out


# --- 2. part labelling ---------------------------------------------------------------------------------


def hsv_in_range(colours: np.ndarray, hue: tuple[int, int], saturation: tuple[int, int] = (0, 255),
                 value: tuple[int, int] = (0, 255)) -> np.ndarray:
    """Which RGB colours (N x 3 uint8) fall in an OpenCV HSV range (hue 0..180, wrapping when lo > hi)."""
    if len(colours) == 0:
        return np.zeros(0, bool)
    hsv = cv2.cvtColor(np.ascontiguousarray(colours, np.uint8).reshape(-1, 1, 3), cv2.COLOR_RGB2HSV).reshape(-1, 3)
    h, s, v = (hsv[:, i].astype(int) for i in range(3))
    lo, hi = hue
    in_hue = (h >= lo) & (h <= hi) if lo <= hi else (h >= lo) | (h <= hi - 180)
    return in_hue & (s >= saturation[0]) & (s <= saturation[1]) & (v >= value[0]) & (v <= value[1])


# --- 3. mapping into pixel space -----------------------------------------------------------------------


def knn_pixel_labels(uv: np.ndarray, labels: np.ndarray, shape: tuple[int, int], k: int = 5,
                     query: np.ndarray | None = None) -> np.ndarray:
    """Label image from projected points by a k-NN vote (scikit-learn ``KNeighborsClassifier``).

    ``uv`` N x 2 projected pixel coordinates (u right, v down), ``labels`` N ints. Each pixel centre (every
    pixel, or the ``True`` pixels of ``query``; the others are 0) takes the majority label of its ``k``
    nearest projected points (ties: the smallest label). Returns an int64 H x W image.
    """
    h, w = shape
    out = np.zeros(shape, np.int64)
    if len(uv) == 0:
        return out
    if query is None:
        query = np.ones(shape, bool)
    vs, us = np.nonzero(query)
    if len(vs) == 0:
        return out
    classes = np.unique(labels)
    if len(classes) == 1:
        out[vs, us] = classes[0]
        return out
    clf = KNeighborsClassifier(n_neighbors=min(k, len(uv)), algorithm="kd_tree").fit(uv, labels)
    out[vs, us] = clf.predict(np.stack([us, vs], axis=1).astype(np.float64))
    return out


def fill_outline(mask: np.ndarray, close_px: int, hull: bool = False) -> np.ndarray:
    """An object's region from its pixels: a closing with a disc of radius ``close_px``, then every hole
    inside its outer contours filled (the see-through holes a transparent object leaves in depth); with
    ``hull``, the convex hull of all its pixels instead of the contours."""
    m = mask.astype(np.uint8)
    if close_px > 0:
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * close_px + 1, 2 * close_px + 1))
        pad = close_px + 1  # closing near the border must not glue the object to the frame edge
        m = cv2.copyMakeBorder(m, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, disc)[pad:-pad, pad:-pad].copy()
    filled = np.zeros_like(m)
    if hull:
        pts = cv2.findNonZero(m)
        if pts is not None:
            cv2.fillConvexPoly(filled, cv2.convexHull(pts), 1)
        return filled.astype(bool)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    return filled.astype(bool)


def smoothed_height_image(pixels: np.ndarray, height: np.ndarray, shape: tuple[int, int], window: int,
                          clip: float = 0.005) -> np.ndarray:
    """Mean height above the table plane over a ``window`` x ``window`` box of each pixel, from the points'
    heights (clipped to +-``clip`` so an object's top does not lift its neighbours); 0 where no point is near."""
    h = np.zeros(shape)
    n = np.zeros(shape)
    h[pixels[:, 1], pixels[:, 0]] = np.clip(height, -clip, clip)
    n[pixels[:, 1], pixels[:, 0]] = 1.0
    total = cv2.boxFilter(h, -1, (window, window), normalize=False, borderType=cv2.BORDER_CONSTANT)
    count = cv2.boxFilter(n, -1, (window, window), normalize=False, borderType=cv2.BORDER_CONSTANT)
    return np.where(count > 0, total / np.maximum(count, 1e-9), 0.0)


def grow_thin_parts(region: np.ndarray, candidates: np.ndarray, grow_px: int) -> np.ndarray:
    """The ``candidates`` pixels within ``grow_px`` of ``region`` that connect to it (4-connected) through
    candidates, i.e. what a geodesic growth of the region inside the candidates reaches."""
    reg = region.astype(np.uint8)
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow_px + 1, 2 * grow_px + 1))
    near = cv2.dilate(reg, disc).astype(bool)
    cand = candidates & near & ~region
    _, cc = cv2.connectedComponents((cand | region).astype(np.uint8), connectivity=4)
    keep = np.unique(cc[region])
    keep = keep[keep > 0]
    return np.isin(cc, keep) & cand
