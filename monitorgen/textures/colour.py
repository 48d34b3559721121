"""The textures' colours (float32 RGB in [0, 1], numpy/OpenCV): random palettes, ramps and lookups, mixing,
tinting, and the photographic finish that turns a family's float image into uint8.

* :func:`palette`: harmonies, earth tones, greys, and on purpose many blue and dark palettes: a texture that
  is itself blue or black is the hard case for the blue/black segmentation;
* :func:`ramp` (a field through a colour ramp), :func:`pick` (a colour per integer index), :func:`mix`,
  :func:`fill`, :func:`tint`;
* :func:`finish`: uneven illumination, luminance grain and slight blur, since DTD's images are photographs.
"""

from __future__ import annotations

import colorsys

import cv2
import numpy as np

from .noise import F32, noise_field


def hsv(h: float, s: float, v: float) -> np.ndarray:
    """An RGB triple (float32 in [0, 1]) of hue ``h`` (taken modulo 1), saturation and value (clipped)."""
    return np.array(colorsys.hsv_to_rgb(h % 1.0, float(np.clip(s, 0, 1)), float(np.clip(v, 0, 1))), F32)


_LIGHTNESS = np.array([0.3, 0.6, 0.1], F32)


PALETTE_SCHEMES = ("blue", "dark", "blue_dark", "analogous", "complementary", "earth", "grey", "vivid")


_SCHEME_WEIGHTS = np.array([0.15, 0.12, 0.08, 0.2, 0.15, 0.14, 0.07, 0.09])


def palette(rng: np.random.Generator, n: int, min_contrast: float = 0.2) -> np.ndarray:
    """``n`` random colours (n x 3 float32 RGB in [0, 1]) from a randomly chosen colour scheme, with a
    lightness spread of at least ``min_contrast`` (fine patterns ask for more, or they vanish).

    The blue, dark and blue-dark schemes (35 % together) are on purpose: a background that is itself blue or
    nearly black is where the blue/black screen segmentation must not be fooled.
    """
    scheme = PALETTE_SCHEMES[int(rng.choice(len(PALETTE_SCHEMES), p=_SCHEME_WEIGHTS))]
    base = rng.uniform()
    cols = []
    for k in range(n):
        if scheme == "blue":
            c = hsv(rng.uniform(0.55, 0.70), rng.uniform(0.4, 1.0), rng.uniform(0.25, 1.0))
        elif scheme == "dark":
            c = hsv(rng.uniform(), rng.uniform(0.0, 0.9), rng.uniform(0.0, 0.3))
        elif scheme == "blue_dark":
            c = (hsv(rng.uniform(0.56, 0.68), rng.uniform(0.6, 1.0), rng.uniform(0.5, 1.0)) if k % 2 == 0
                 else hsv(rng.uniform(), rng.uniform(0.0, 0.6), rng.uniform(0.0, 0.15)))
        elif scheme == "analogous":
            c = hsv(base + rng.uniform(-0.08, 0.08), rng.uniform(0.25, 0.9), rng.uniform(0.25, 1.0))
        elif scheme == "complementary":
            c = hsv(base + 0.5 * (k % 2) + rng.uniform(-0.03, 0.03), rng.uniform(0.3, 1.0), rng.uniform(0.2, 1.0))
        elif scheme == "earth":
            c = hsv(rng.uniform(0.03, 0.14), rng.uniform(0.15, 0.65), rng.uniform(0.15, 0.9))
        elif scheme == "grey":
            c = hsv(rng.uniform(), rng.uniform(0.0, 0.1), rng.uniform(0.05, 0.95))
        else:  # vivid
            c = hsv(rng.uniform(), rng.uniform(0.7, 1.0), rng.uniform(0.6, 1.0))
        cols.append(c)
    pal = np.stack(cols)
    lum = pal @ _LIGHTNESS
    if n >= 2 and np.ptp(lum) < min_contrast:
        # keep the pattern visible: spread the lightness of a flat palette around its mean (dark stays dark)
        half = min_contrast / 2
        centre = float(np.clip(lum.mean(), half + 0.02, 0.98 - half))
        targets = np.empty(n, F32)
        targets[np.argsort(lum)] = np.linspace(centre - half, centre + half, n)
        pal = np.clip(pal + (targets - lum)[:, None], 0.0, 1.0)
    return pal.astype(F32)


def by_lightness(pal: np.ndarray) -> np.ndarray:
    """The palette's colours from darkest to lightest."""
    return pal[np.argsort(pal @ _LIGHTNESS)]


def ramp(t: np.ndarray, pal: np.ndarray) -> np.ndarray:
    """Map a [0, 1] field through a piecewise-linear colour ramp of the palette (a 256-entry LUT)."""
    x = np.linspace(0.0, 1.0, 256)
    stops = np.linspace(0.0, 1.0, len(pal))
    lut = np.stack([np.interp(x, stops, pal[:, c]) for c in range(3)], axis=1).astype(F32)
    return apply_lut(t, lut)


def to_u8(x: np.ndarray) -> np.ndarray:
    """[0, 1] float -> uint8, rounded and saturated (convertScaleAbs takes |x|, so clamp negatives first)."""
    return cv2.convertScaleAbs(cv2.max(x, (0.0, 0.0, 0.0, 0.0)), alpha=255.0)


def apply_lut(t: np.ndarray, lut: np.ndarray) -> np.ndarray:
    """A [0, 1] field through a 256-entry RGB table (``lut``: 256 x 3 float32)."""
    idx = to_u8(t)
    return cv2.LUT(cv2.merge([idx, idx, idx]), lut.reshape(1, 256, 3))


def pick(index: np.ndarray, colours: np.ndarray) -> np.ndarray:
    """Colour per integer index (taken modulo the number of colours)."""
    lut = np.zeros((256, 3), F32)
    lut[:] = colours[np.arange(256) % len(colours)]
    idx = (np.asarray(index).astype(np.int32) % len(colours)).astype(np.uint8)
    return cv2.LUT(cv2.merge([idx, idx, idx]), lut.reshape(1, 256, 3))


def mix(a, b, m: np.ndarray) -> np.ndarray:
    """``a`` where m = 0, ``b`` where m = 1 (a and b: H x W x 3 images or RGB triples)."""
    shape = m.shape + (3,)
    a = np.asarray(a, F32)
    b = np.asarray(b, F32)
    a = a if a.shape == shape else fill(m.shape[0], a)
    b = b if b.shape == shape else fill(m.shape[0], b)
    m = np.ascontiguousarray(m, dtype=F32)
    return cv2.blendLinear(np.ascontiguousarray(a), np.ascontiguousarray(b), F32(1.0) - m, m)


def fill(size: int, colour: np.ndarray) -> np.ndarray:
    """A ``size`` x ``size`` x 3 float32 image of one colour."""
    out = np.empty((size, size, 3), F32)
    out[:] = np.asarray(colour, F32)
    return out


def tint(rgb: np.ndarray, field: np.ndarray, amount: float) -> np.ndarray:
    """Multiply by ``1 + amount * (field - 0.5)``: gentle per-pixel variation of a flat colour."""
    return rgb * (F32(1.0 - 0.5 * amount) + F32(amount) * field)[..., None]


def finish(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Photographic finish: uneven illumination, luminance grain, slight blur; float RGB -> uint8."""
    size = rgb.shape[0]
    light = noise_field(rng, size, rng.uniform(0.6, 1.6), res=16)
    light *= F32(rng.uniform(0.0, 0.24))
    light += F32(1.0 - rng.uniform(0.0, 0.12))
    # uniform grain; after the blur below it is close to Gaussian, at a fraction of the cost of normals
    grain = rng.random((size, size), dtype=F32)
    grain -= F32(0.5)
    grain *= F32(rng.uniform(0.01, 0.08))
    rgb = cv2.multiply(rgb, cv2.merge([light, light, light]))
    rgb = cv2.add(rgb, cv2.merge([grain, grain, grain]))
    rgb = cv2.GaussianBlur(rgb, (0, 0), rng.uniform(0.45, 0.9) * size / 512)
    return to_u8(rgb)
