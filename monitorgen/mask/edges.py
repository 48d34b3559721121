"""Step 7 and the holes of step 3's fill: object outlines moved to the half-opacity line, see-through holes.

Owns :func:`refine_edges` and :func:`reopen_see_through_holes`. Pure numpy/OpenCV on a filled object mask
and the smoothed opacity; reads no files and no placed objects.

An anti-aliased (or blurred) edge of an object of opacity ``a`` ramps from 0 to ``a``; a rasteriser counts
a pixel as covered when its centre is, at coverage 1/2, opacity ``a / 2``. With ``P`` the local mean
opacity of the object's ring ``edge_ring_start`` .. ``edge_ring_start + edge_band`` px inside its outline
(a normalised convolution, Gaussian of ``edge_band`` px, at half resolution), an edge pixel stays object
when

    alpha >= edge_fraction * P        and P > 0

(``edge_fraction`` 0.55 rather than 0.5: that ring still holds partly covered pixels and reads low).

Filling the outer contour closes every hole; a hole where the screen shows with no opacity opens again
when its lower quartile of opacity lies below ``max(2 noise, 0.005)`` (``noise`` the screen's robust
opacity noise): a lug's hole, never a clear film's.
"""

from __future__ import annotations

import cv2
import numpy as np

from . import steps
from .config import MaskConfig
from .windows import bounding_window, disc, even_window


def refine_edges(filled: np.ndarray, alpha: np.ndarray, cfg: MaskConfig) -> np.ndarray:
    """Move each outline to where the opacity crosses ``edge_fraction`` of the object's opacity just inside.

    An anti-aliased (or blurred) edge of an object of opacity ``a`` ramps from 0 to ``a``; a rasteriser
    counts a pixel as covered when its centre is, i.e. at coverage 1/2, opacity ``a / 2``. The level ``a``
    near each edge pixel is the mean opacity of the object's pixels ``edge_ring_start`` ..
    ``edge_ring_start + band`` px inside its outline, nearby (normalised convolution with a Gaussian of
    ``band`` px), so a bright chamber further in does not raise the threshold for a faint rim. That ring
    still holds some partly covered pixels and reads low, hence ``edge_fraction`` 0.55 rather than 0.5
    (measured on captures against ground truth, see docs/mask.md).
    """
    band = cfg.edge_band
    if band <= 0 or not filled.any():
        return filled
    # Work on the objects' bounding box (plus the reach of the kernels and blurs below).
    ys, xs = bounding_window(filled, cfg.edge_ring_start + 4 * band + 2)
    # Even sides (one more row or column of margin where needed) keep the half-resolution plateau on
    # OpenCV's fast 2 x 2 path without padding copies.
    ys, xs = even_window(ys, filled.shape[0]), even_window(xs, filled.shape[1])
    out = np.zeros_like(filled)
    out[ys, xs] = _refine_edges_window(filled[ys, xs], alpha[ys, xs], cfg)
    return out


def _refine_edges_window(filled: np.ndarray, alpha: np.ndarray, cfg: MaskConfig) -> np.ndarray:
    band = cfg.edge_band
    f8 = filled.view(np.uint8)
    start = cfg.edge_ring_start
    inner = cv2.erode(f8, disc(start))
    ring_in = cv2.subtract(inner, cv2.erode(f8, disc(start + band)))  # 0 / 1
    # alpha * ring as a masked copy (the same values), the ring's weights kept 8-bit (see _ring_mean).
    plateau = _ring_mean(cv2.copyTo(alpha, ring_in, np.zeros_like(alpha)), ring_in, band)
    outer = cv2.dilate(f8, disc(band)).view(bool)
    core = inner if start == 2 else cv2.erode(f8, disc(2))
    edge = outer & ~core.view(bool)
    keep = (alpha >= cfg.edge_fraction * plateau) & (plateau > 0)
    out = (filled & ~edge) | (edge & keep)
    out, _ = steps.outer_contours_filled(out, cfg.min_object_area)
    return out


def _ring_mean(num: np.ndarray, den: np.ndarray, sigma: float, min_weight: float = 1e-3) -> np.ndarray:
    """The normalised convolution ``blur(num) / blur(den)`` (``den`` float, or a uint8 0 / 1 mask;
    Gaussian of ``sigma`` px; 0 where the
    blurred weight is below ``min_weight``), computed at half resolution (2 x 2 means, a Gaussian of
    sigma / 2) and resized back bilinearly: a local mean over a window several pixels wide, which
    sampling every other pixel changes by a small fraction of its range (measured: the labels of the
    four captures of docs/mask.md move by under 0.05 % of their pixels, quality unchanged)."""
    h, w = num.shape
    if sigma < 2 or min(h, w) < 8:
        if den.dtype == np.uint8:
            den = den.astype(np.float32)
        n, d = cv2.GaussianBlur(num, (0, 0), sigma), cv2.GaussianBlur(den, (0, 0), sigma)
        return np.where(d > min_weight, n / np.maximum(d, 1e-6), 0.0).astype(np.float32)
    ph, pw = h % 2, w % 2  # an even size keeps the 2 x 2 means on OpenCV's fast integer-factor path
    small = []
    for x in (num, den):
        if ph or pw:
            x = cv2.copyMakeBorder(x, 0, ph, 0, pw, cv2.BORDER_REPLICATE)
        if x.dtype == np.uint8:
            # A 0 / 1 weight mask: its 2 x 2 means are the counts / 4. At 0 / 4 the 8-bit means,
            # (sum + 2) >> 2, are the counts exactly, and a quarter of them is what the float path gives
            # (a quarter of the memory to read).
            x = cv2.resize(x * np.uint8(4), (x.shape[1] // 2, x.shape[0] // 2), interpolation=cv2.INTER_AREA)
            x = cv2.multiply(x, 0.25, dtype=cv2.CV_32F)
        else:
            x = cv2.resize(x, (x.shape[1] // 2, x.shape[0] // 2), interpolation=cv2.INTER_AREA)
        small.append(cv2.GaussianBlur(x, (0, 0), sigma / 2))
    n, d = small
    ratio = cv2.divide(n, np.maximum(d, np.float32(1e-6)))
    ratio[d <= min_weight] = 0.0
    return cv2.resize(ratio, (w + pw, h + ph), interpolation=cv2.INTER_LINEAR)[:h, :w]


def reopen_see_through_holes(filled: np.ndarray, candidate: np.ndarray, alpha: np.ndarray, noise: float,
                              cfg: MaskConfig,
                              keep_closed: np.ndarray | None = None) -> np.ndarray:
    """Filling the outer contour closes every hole; a hole where the screen shows with no opacity at all
    (a hanging lug's hole) is real and opens again: its lower quartile of opacity is within twice the
    screen's noise of zero. Holes with opacity (a clear film, however faint) stay closed, and so does any
    hole in ``keep_closed`` (the cores of the films that :func:`.films.recover_films` found: a pouch's faintest
    film, its level filled in from around it, can read as clear)."""
    holes = filled & ~candidate
    if keep_closed is not None:
        holes &= ~keep_closed
    # A hole whose lower quartile lies below twice the noise holds pixels below it: holes without any
    # such pixel cannot open, and usually no hole has one (the test is then one comparison). Twice: the
    # level inside a small hole is filled in from around it and can be off by about one noise (a lug's
    # hole on seed 1's capture kept a lower quartile of 1.6 noise and stayed closed at one noise).
    tau = max(2.0 * noise, 0.005)
    low = holes & (alpha < tau)
    if not low.any():
        return filled
    # Every hole lies inside the holes' bounding box: label there only.
    x, y, bw, bh = cv2.boundingRect(holes.view(np.uint8))
    win = (slice(y, y + bh), slice(x, x + bw))
    _, comp = cv2.connectedComponents(holes[win].view(np.uint8), connectivity=4)
    out = filled.copy()
    alpha_w, out_w = alpha[win], out[win]
    for i in np.unique(comp[low[win]]):
        m = comp == i
        if int(np.count_nonzero(m)) < cfg.min_part_area:
            continue
        if float(np.percentile(alpha_w[m], 25)) < tau:
            out_w[m] = False
    return out
