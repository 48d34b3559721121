"""The opacity of a blue/black pair and the object's own colour: the compositing model the pipeline inverts.

Owns the per-pixel formulas (:func:`pair_difference`, :func:`opacity`, :func:`own_colour`), the black
frame's light behind the objects (:func:`background_light`, :func:`channel_max`) and the normalised
convolution, block means and medians they and the screen's level fit (:mod:`.screen`) are computed with.
Pure numpy/OpenCV on arrays; no files, no placed objects.

A pixel covered by a (possibly transparent) object of opacity ``a`` and own colour ``F`` over a screen of
colour ``S`` shows ``I = a F + (1 - a) S + G``, where ``G`` is light that does not pass the object (glare on
the screen's glass, the camera's black level). Rendering the same view over a blue screen ``S_blue`` and a
black one ``S_black`` and subtracting cancels ``a F`` and ``G``::

    I_blue - I_black = (1 - a) (S_blue - S_black)   =>   a = 1 - (I_blue - I_black)_B / (S_blue - S_black)_B

with ``(S_blue - S_black)_B`` = 255 on an ideal monitor, or the screen's own level estimated from its
background pixels on a real one (brightness gradient, exposure, glare: :func:`.screen.screen_level`).
The black frame alone, ``I_black = a F + (1 - a) G`` (``G`` its screen light, dimmed by the object in front
of it), gives the object's own colour ``F = (I_black - (1 - a) G) / a``.

Normalised convolution (Knutsson and Westin 1993) fills a field under the objects from the pixels of weight
``m`` around them: ``blur(v m) / blur(m)``, with a Gaussian of ``sigma`` px, computed at 1/``downsample``
resolution (the fields are smooth) and resized back.
"""

from __future__ import annotations

import cv2
import numpy as np


def pair_difference(blue: np.ndarray, black: np.ndarray) -> np.ndarray:
    """``blue_B - black_B`` as float32 (blue channel of RGB frames), in one OpenCV pass."""
    return cv2.subtract(cv2.extractChannel(blue, 2), cv2.extractChannel(black, 2), dtype=cv2.CV_32F)


def opacity(blue: np.ndarray, black: np.ndarray, level: np.ndarray | float = 255.0) -> np.ndarray:
    """Per-pixel opacity ``alpha = 1 - (blue_B - black_B) / level`` in [0, 1] (float32; see module doc)."""
    d = pair_difference(blue, black)
    a = d / np.float32(level) if np.ndim(level) == 0 else cv2.divide(d, np.asarray(level, np.float32))
    np.subtract(np.float32(1.0), a, out=a)
    return np.clip(a, 0.0, 1.0, out=a)


def own_colour(black: np.ndarray, alpha: np.ndarray, black_level: np.ndarray | float = 0.0,
               min_alpha: float = 0.05) -> np.ndarray:
    """The object's own colour ``F = (I_black - (1 - a) G) / a`` (RGB uint8), from ``I_black = a F + (1 - a) G``:
    the screen's own light ``G`` in the black frame (black level, glare: both lie behind the object, so it
    dims them by ``1 - a``) removed and the rest un-premultiplied by the opacity, so that a pale and a deep
    layer of the same fluid get the same hue and value."""
    g = np.asarray(black_level, np.float32)
    a = np.maximum(alpha, np.float32(min_alpha))
    if g.ndim == 2 and black.dtype == np.uint8:
        # Plane by plane: numpy's broadcasting over a trailing axis of 3 runs an inner loop per pixel; the
        # same float32 operations on whole planes are several times faster.
        dimmed = (1.0 - a) * g
        planes = []
        for plane in cv2.split(black):
            f = (plane.astype(np.float32) - dimmed) / a
            planes.append(np.clip(f, 0, 255, out=f).astype(np.uint8))
        return cv2.merge(planes)
    if g.ndim == 2:  # one level per pixel, the same for the three channels
        g = g[..., None]
    a = a[..., None]
    f = (black.astype(np.float32) - (1.0 - a) * g) / a
    return np.clip(f, 0, 255).astype(np.uint8)


_ROW3 = np.ones((1, 3), np.uint8)


def channel_max(image: np.ndarray) -> np.ndarray:
    """Per-pixel maximum over the colour channels (uint8 H x W from H x W x 3).

    The interleaved image seen as one H x 3W plane: a 1 x 3 dilation there gives, at each pixel's middle
    (green) byte, the maximum of its own R, G and B (the neighbours 3k and 3k + 2 are always inside the
    row, so no border value enters), and every third byte is the answer. Exactly ``max(R, G, B)``, some
    four times faster than the V plane of an HSV conversion (which computes hue and saturation too);
    numpy's ``max(axis=2)`` over an interleaved array is some thirty times slower."""
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        return image.max(axis=2)
    plane = np.ascontiguousarray(image).reshape(image.shape[0], -1)
    return np.ascontiguousarray(cv2.dilate(plane, _ROW3)[:, 1::3])


def background_light(black: np.ndarray, background: np.ndarray, sigma: float = 16.0,
                     downsample: int = 4, light: np.ndarray | None = None) -> np.ndarray:
    """The black frame's own light (black level, glare) at every pixel (max over channels), filled in
    under the objects from the ``background`` pixels around them (normalised convolution). ``light``:
    ``channel_max(black)``, when the caller has it."""
    light = channel_max(black) if light is None else light
    # light * background (0 / 1) as the 8-bit light copied under the mask, then made float: the same
    # values as the float product, one full-frame float pass fewer.
    weighted = cv2.copyTo(light, background.view(np.uint8), np.zeros_like(light)).astype(np.float32)
    return _normalised_blur(light, background.astype(np.float32), sigma, downsample, weighted=weighted,
                            median=lambda: masked_median_u8(light, background))


def _normalised_blur(values: np.ndarray, weights: np.ndarray, sigma: float, downsample: int,
                     median=None, weighted: np.ndarray | None = None) -> np.ndarray:
    """``blur(v * w) / blur(w)`` at 1/``downsample`` resolution, resized back (NaN-free: unweighted areas
    take the weighted median; ``median``: a function giving it faster, called only when needed;
    ``weighted``: ``v * w``, when the caller has it)."""
    h, w = values.shape
    small = (max(1, w // downsample), max(1, h // downsample))
    vw = cv2.multiply(values, weights) if weighted is None else weighted
    if small == (w // downsample, h // downsample) and w % downsample == 0 and h % downsample == 0:
        vs, ws = area_mean(vw, downsample), area_mean(weights, downsample)
    else:
        vs = cv2.resize(vw, small, interpolation=cv2.INTER_AREA)
        ws = cv2.resize(weights, small, interpolation=cv2.INTER_AREA)
    s = max(1.0, sigma / downsample)
    num = cv2.GaussianBlur(vs, (0, 0), s, borderType=cv2.BORDER_REFLECT)
    den = cv2.GaussianBlur(ws, (0, 0), s, borderType=cv2.BORDER_REFLECT)
    out = (num / np.maximum(den, 1e-6)).astype(np.float32)
    empty = den <= 1e-4
    if empty.any():  # the fallback (a median over the frame) only where no weight reaches
        if median is None:
            out[empty] = float(np.median(values[weights > 0])) if (weights > 0).any() else 0.0
        else:
            out[empty] = median()
    return cv2.resize(out, (w, h), interpolation=cv2.INTER_LINEAR)


def area_mean(image: np.ndarray, factor: int) -> np.ndarray:
    """Means of ``factor`` x ``factor`` blocks (``cv2.INTER_AREA``). For a power-of-two factor on a size it
    divides, as repeated halvings with ``INTER_LINEAR`` (at scale 1/2 exactly the 2 x 2 mean, on OpenCV's
    fast path: some three times faster for float images; bit-identical on integer-valued images)."""
    if factor <= 1:
        return image
    h, w = image.shape[:2]
    if factor & (factor - 1) == 0 and h % factor == 0 and w % factor == 0:
        out = image
        while factor > 1:
            h, w, factor = h // 2, w // 2, factor // 2
            out = cv2.resize(out, (w, h), interpolation=cv2.INTER_LINEAR)
        return out
    return cv2.resize(image, (max(1, w // factor), max(1, h // factor)), interpolation=cv2.INTER_AREA)


def masked_median_u8(values: np.ndarray, mask: np.ndarray) -> float:
    """``np.median(values[mask])`` of uint8 ``values``, from their 256-bin histogram (no sort, no copy)."""
    hist = cv2.calcHist([values], [0], mask.view(np.uint8), [256], [0, 256]).ravel()
    cum = np.cumsum(hist)
    n = int(round(cum[-1]))
    if n == 0:
        return 0.0
    # The sorted sample's elements (n - 1) // 2 and n // 2 (the same one when n is odd), averaged.
    lo, hi = np.searchsorted(cum, [(n - 1) // 2 + 1, n // 2 + 1])
    return (float(lo) + float(hi)) / 2.0


def median_unchecked(values: np.ndarray):
    """``np.median`` of a 1-D array without NaNs: the same value and dtype (the middle element, or the
    mean of the middle two in the array's own dtype), from one partition of a copy, without the extra
    partition point and pass of ``np.median``'s NaN check."""
    n = values.size
    if n % 2:
        return np.partition(values, n // 2)[n // 2]
    part = np.partition(values, (n // 2 - 1, n // 2))
    return np.mean(part[n // 2 - 1 : n // 2 + 1])


def _masked_median_levels(values: np.ndarray, mask: np.ndarray) -> float:
    """``np.median(values[mask])`` of integer-valued float ``values`` in [-255, 255] (a pair difference),
    from their histogram: no gather, no sort."""
    hist = cv2.calcHist([values], [0], mask.view(np.uint8), [511], [-255.0, 256.0]).ravel()
    cum = np.cumsum(hist)
    n = int(round(cum[-1]))
    if n == 0:
        return 0.0
    lo, hi = np.searchsorted(cum, [(n - 1) // 2 + 1, n // 2 + 1])
    return (float(lo) + float(hi)) / 2.0 - 255.0
