"""The textures' geometric building blocks (float32 numpy/OpenCV): pixel-centre and rotated coordinates,
noise fields, periodic profiles, lattices and relief shading. Every random draw comes from the caller's
``numpy.random.Generator`` (noise seeds included, :func:`draw_seed`).

* :func:`noise_field`: OpenSimplex2 / Perlin / value / cellular noise from ``pyfastnoiselite``, sampled on a
  coarse grid just fine enough for the field's highest frequency and resized up (a smooth field needs no more
  samples; this is what keeps a 512 x 512 texture at a few milliseconds), optionally rotated, stretched (fibres,
  smears) and domain-warped (``p + a * n(p)``: marble, cracks, folds);
* :func:`rotated` coordinates ``(a, b)`` along and across a direction, periodic profiles (:func:`frac`: stripes
  ``frac(a * n)``, :func:`parity`), square and offset lattices (:func:`lattice`) with a per-cell hash
  (:func:`hash01`);
* :func:`shade`: a height field lit by a directional light through its gradient, ``1 + k * g`` (bumps,
  grooves, pleats, waffles and studs).

Colours are :mod:`monitorgen.textures.colour`'s.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np
from pyfastnoiselite.pyfastnoiselite import (
    CellularDistanceFunction,
    CellularReturnType,
    FastNoiseLite,
    FractalType,
    NoiseType,
)

F32 = np.float32
"""The textures' dtype: every array and scalar of the package is float32."""
TAU = np.float32(2 * np.pi)
"""2 pi in float32 (angles of the periodic families)."""


@functools.lru_cache(maxsize=8)
def uv_grid(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel-centre coordinates ``u`` (column) and ``v`` (row), both in [0, 1), as read-only float32 grids."""
    t = (np.arange(size, dtype=F32) + F32(0.5)) / F32(size)
    u, v = np.meshgrid(t, t)
    u.flags.writeable = False
    v.flags.writeable = False
    return u, v


def rotated(size: int, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates rotated by ``angle`` about the image centre: ``a`` along, ``b`` across the direction."""
    u, v = uv_grid(size)
    c, s = F32(np.cos(angle)), F32(np.sin(angle))
    uc, vc = u - F32(0.5), v - F32(0.5)
    return uc * c + vc * s, vc * c - uc * s


def draw_seed(rng: np.random.Generator) -> int:
    """A noise generator's seed drawn from ``rng`` (the one source of randomness)."""
    return int(rng.integers(0, 2**31 - 1))


@functools.lru_cache(maxsize=16)
def _grid_coords(res: int) -> np.ndarray:
    t = (np.arange(res, dtype=F32) + F32(0.5)) / F32(res)
    x, y = np.meshgrid(t, t)
    return np.stack([x.ravel(), y.ravel()])


_NOISE_TYPES = {
    "simplex": NoiseType.NoiseType_OpenSimplex2,
    "perlin": NoiseType.NoiseType_Perlin,
    "value": NoiseType.NoiseType_Value,
    "cellular": NoiseType.NoiseType_Cellular,
}


_CELL_RETURNS = {
    "value": CellularReturnType.CellularReturnType_CellValue,
    "distance": CellularReturnType.CellularReturnType_Distance,
    "edge": CellularReturnType.CellularReturnType_Distance2Sub,
}


def noise_field(
    rng: np.random.Generator,
    size: int,
    freq: float,
    octaves: int = 1,
    kind: str = "simplex",
    fractal: str = "fbm",
    angle: float = 0.0,
    stretch: float = 1.0,
    warp: float = 0.0,
    warp_freq: float = 2.0,
    cell: str = "distance",
    jitter: float = 1.0,
    res: int | None = None,
    normalise: bool = True,
) -> np.ndarray:
    """A size x size float32 noise field, min-max normalised to [0, 1].

    ``freq`` is in cycles per image width; ``stretch`` > 1 squeezes the field across ``angle`` (features
    ``stretch`` times longer along ``angle`` than across it); ``warp`` displaces the sampling points by a
    second noise field of frequency ``warp_freq`` (in image widths). The field is sampled on a ``res`` x
    ``res`` grid (by default about 6 samples per cycle of its finest octave, at most ``size / 2``) and resized
    to ``size``.
    """
    finest = freq * stretch * (2.0 ** (octaves - 1))
    if res is None:  # 6 samples per finest cycle, at most half the texture's resolution (cubic upsampling)
        res = int(np.clip(6 * finest, 24, max(24, size // 2)))
    res = min(res, size)
    gen = FastNoiseLite(draw_seed(rng))
    gen.noise_type = _NOISE_TYPES[kind]
    gen.frequency = 1.0
    gen.fractal_type = {
        "fbm": FractalType.FractalType_FBm,
        "ridged": FractalType.FractalType_Ridged,
        "pingpong": FractalType.FractalType_PingPong,
    }[fractal] if octaves > 1 else FractalType.FractalType_None
    gen.fractal_octaves = octaves
    if kind == "cellular":
        gen.cellular_return_type = _CELL_RETURNS[cell]
        gen.cellular_distance_function = CellularDistanceFunction.CellularDistanceFunction_Euclidean
        gen.cellular_jitter = jitter
    xy = _grid_coords(res) - F32(0.5)
    if warp:
        w = FastNoiseLite(draw_seed(rng))
        w.noise_type = NoiseType.NoiseType_OpenSimplex2
        w.frequency = 1.0
        wxy = xy * F32(warp_freq)
        dx = w.gen_from_coords(wxy)
        dy = w.gen_from_coords(wxy + F32(17.3))
        xy = xy + F32(warp) * np.stack([dx, dy])
    c, s = np.cos(angle), np.sin(angle)
    # rotate into (along, across); scale across by stretch, both by freq
    along = (xy[0] * c + xy[1] * s) * freq
    across = (xy[1] * c - xy[0] * s) * (freq * stretch)
    field = gen.gen_from_coords(np.ascontiguousarray(np.stack([along, across]), dtype=F32)).reshape(res, res)
    if res != size:
        interp = cv2.INTER_NEAREST if (kind == "cellular" and cell == "value") else cv2.INTER_CUBIC
        field = cv2.resize(field, (size, size), interpolation=interp)
    if normalise:
        lo, hi = float(field.min()), float(field.max())
        field = (field - F32(lo)) * F32(1.0 / max(hi - lo, 1e-6))
    return field


def smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    """Hermite step ``3t^2 - 2t^3`` of ``t = clip((x - e0) / (e1 - e0), 0, 1)`` (``e1 < e0`` steps down)."""
    t = np.clip((x - F32(e0)) * F32(1.0 / (e1 - e0)), 0.0, 1.0)
    return t * t * (F32(3.0) - F32(2.0) * t)


def frac(x: np.ndarray) -> np.ndarray:
    """``x - floor(x)``, in [0, 1): the phase of a periodic profile."""
    return x - np.floor(x)


def parity(x: np.ndarray) -> np.ndarray:
    """``x mod 2`` for integer-valued float arrays (numpy's float ``%`` is several times slower)."""
    return x - F32(2) * np.floor(x * F32(0.5))


def round_half_up(x: np.ndarray) -> np.ndarray:
    """``floor(x + 1/2)``: the nearest integer, halves rounded up (nearest lattice centre)."""
    return np.floor(x + F32(0.5))


def hash01(i: np.ndarray, j: np.ndarray, salt: int) -> np.ndarray:
    """A deterministic pseudo-random value in [0, 1) per integer cell (i, j): per-cell colour jitter."""
    h = (i.astype(np.int64) * 73856093) ^ (j.astype(np.int64) * 19349663) ^ np.int64(salt)
    h = (h ^ (h >> 13)) * 1274126177
    return ((h ^ (h >> 16)) & 0xFFFF).astype(F32) * F32(1.0 / 65536.0)


def lattice(a: np.ndarray, b: np.ndarray, n: float, row_offset: float = 0.0):
    """Cell indices (i, j) and local coordinates in [-0.5, 0.5) of an n-per-unit square lattice.

    ``row_offset`` shifts every other row by that fraction of a cell (0.5: a hexagonal-like packing).
    """
    bn = b * F32(n)
    j = np.floor(bn)
    an = a * F32(n) + F32(row_offset) * parity(j)
    i = np.floor(an)
    return i, j, an - i - F32(0.5), bn - j - F32(0.5)


def shade(height: np.ndarray, strength: float, light: float) -> np.ndarray:
    """Lambert-like relief shading ``1 + strength * g`` from a height field, where ``g`` is the slope along
    the light direction ``light`` (radians) normalised by its spread (so it is independent of scale)."""
    dx = cv2.Sobel(height, cv2.CV_32F, 1, 0, ksize=3)
    dy = cv2.Sobel(height, cv2.CV_32F, 0, 1, ksize=3)
    g = dx * F32(np.cos(light)) + dy * F32(np.sin(light))
    g *= F32(1.0 / (float(g.std()) * 2.5 + 1e-6))
    return F32(1.0) + F32(strength) * np.clip(g, -1.0, 1.0)


def pixel(size: int) -> float:
    """One pixel in [0, 1) image units (for anti-aliased edges)."""
    return 1.0 / size
