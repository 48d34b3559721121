"""Screen textures: an offline, seeded generator of DTD-like textures, and a folder of the user's images.

Owns: the 47 category names of the Describable Textures Dataset (DTD, Cimpoi et al. 2014), one procedural
family per category (:func:`generate_texture`), and the two texture sources the capture loop draws from
(:class:`GeneratedTextures`, the default, and :class:`FolderTextures` for ``--texture-dir``). Must not touch:
the scene, the renderer or the capture loop (they call :meth:`sample`), and camera realism
(:mod:`monitorgen.realism` is applied to the texture afterwards, by the capture loop).

DTD itself cannot be shipped or downloaded here, so each family imitates what its DTD name describes
(stripes for ``striped``, a hexagonal lattice for ``honeycombed``, Voronoi edges for ``cracked``, ...) from a
small set of shared building blocks:

- noise fields (:func:`_noise`): OpenSimplex2 / Perlin / value / cellular noise from ``pyfastnoiselite``
  sampled on a coarse grid just fine enough for the field's highest frequency and resized up (a smooth field
  needs no more samples; this is what keeps a 512 x 512 texture at a few milliseconds), optionally rotated,
  stretched (fibres, smears) and domain-warped (``p + a * n(p)``: marble, cracks, folds);
- periodic profiles (:func:`_rotated`, stripes ``frac(a * n)``), dot/cell lattices (:func:`_lattice`),
  hexagonal cells, polar coordinates (spirals, webs);
- relief shading (:func:`_shade`): a height field lit by a directional light through its gradient, for
  bumps, grooves, pleats, waffles and studs;
- random palettes (:func:`_palette`): harmonies, earth tones, greys, and on purpose many blue and dark
  palettes: a texture that is itself blue or black is the hard case for the blue/black segmentation;
- a photographic finish (:func:`_finish`): uneven illumination, luminance grain and slight blur, since DTD's
  images are photographs.

Everything is vectorised numpy/OpenCV in float32; the one ``numpy.random.Generator`` passed in is the only
source of randomness (noise seeds are drawn from it), so the same generator state gives the same bytes.

Run ``python -m monitorgen.textures --out textures_sheet.png`` for a contact sheet of all 47 families.
"""

from __future__ import annotations

import colorsys
import functools
from pathlib import Path
from typing import Callable

import cv2
import numpy as np
from pyfastnoiselite.pyfastnoiselite import (
    CellularDistanceFunction,
    CellularReturnType,
    FastNoiseLite,
    FractalType,
    NoiseType,
)

from .errors import MonitorgenError

DTD_CATEGORIES: tuple[str, ...] = (
    "banded", "blotchy", "braided", "bubbly", "bumpy", "chequered", "cobwebbed", "cracked", "crosshatched",
    "crystalline", "dotted", "fibrous", "flecked", "freckled", "frilly", "gauzy", "grid", "grooved",
    "honeycombed", "interlaced", "knitted", "lacelike", "lined", "marbled", "matted", "meshed", "paisley",
    "perforated", "pitted", "pleated", "polka-dotted", "porous", "potholed", "scaly", "smeared", "spiralled",
    "sprinkled", "stained", "stratified", "striped", "studded", "swirly", "veined", "waffled", "woven",
    "wrinkled", "zigzagged",
)  # fmt: skip

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff")

_F32 = np.float32
_TAU = np.float32(2 * np.pi)

# ------------------------------------------------------------------------------------------------------
# building blocks
# ------------------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=8)
def _uv(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel-centre coordinates ``u`` (column) and ``v`` (row), both in [0, 1), as read-only float32 grids."""
    t = (np.arange(size, dtype=_F32) + _F32(0.5)) / _F32(size)
    u, v = np.meshgrid(t, t)
    u.flags.writeable = False
    v.flags.writeable = False
    return u, v


def _rotated(size: int, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates rotated by ``angle`` about the image centre: ``a`` along, ``b`` across the direction."""
    u, v = _uv(size)
    c, s = _F32(np.cos(angle)), _F32(np.sin(angle))
    uc, vc = u - _F32(0.5), v - _F32(0.5)
    return uc * c + vc * s, vc * c - uc * s


def _seed(rng: np.random.Generator) -> int:
    return int(rng.integers(0, 2**31 - 1))


@functools.lru_cache(maxsize=16)
def _grid_coords(res: int) -> np.ndarray:
    t = (np.arange(res, dtype=_F32) + _F32(0.5)) / _F32(res)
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


def _noise(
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
    gen = FastNoiseLite(_seed(rng))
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
    xy = _grid_coords(res) - _F32(0.5)
    if warp:
        w = FastNoiseLite(_seed(rng))
        w.noise_type = NoiseType.NoiseType_OpenSimplex2
        w.frequency = 1.0
        wxy = xy * _F32(warp_freq)
        dx = w.gen_from_coords(wxy)
        dy = w.gen_from_coords(wxy + _F32(17.3))
        xy = xy + _F32(warp) * np.stack([dx, dy])
    c, s = np.cos(angle), np.sin(angle)
    # rotate into (along, across); scale across by stretch, both by freq
    along = (xy[0] * c + xy[1] * s) * freq
    across = (xy[1] * c - xy[0] * s) * (freq * stretch)
    field = gen.gen_from_coords(np.ascontiguousarray(np.stack([along, across]), dtype=_F32)).reshape(res, res)
    if res != size:
        interp = cv2.INTER_NEAREST if (kind == "cellular" and cell == "value") else cv2.INTER_CUBIC
        field = cv2.resize(field, (size, size), interpolation=interp)
    if normalise:
        lo, hi = float(field.min()), float(field.max())
        field = (field - _F32(lo)) * _F32(1.0 / max(hi - lo, 1e-6))
    return field


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - _F32(e0)) * _F32(1.0 / (e1 - e0)), 0.0, 1.0)
    return t * t * (_F32(3.0) - _F32(2.0) * t)


def _frac(x: np.ndarray) -> np.ndarray:
    return x - np.floor(x)


def _parity(x: np.ndarray) -> np.ndarray:
    """``x mod 2`` for integer-valued float arrays (numpy's float ``%`` is several times slower)."""
    return x - _F32(2) * np.floor(x * _F32(0.5))


def _round(x: np.ndarray) -> np.ndarray:
    return np.floor(x + _F32(0.5))


def _hash01(i: np.ndarray, j: np.ndarray, salt: int) -> np.ndarray:
    """A deterministic pseudo-random value in [0, 1) per integer cell (i, j): per-cell colour jitter."""
    h = (i.astype(np.int64) * 73856093) ^ (j.astype(np.int64) * 19349663) ^ np.int64(salt)
    h = (h ^ (h >> 13)) * 1274126177
    return ((h ^ (h >> 16)) & 0xFFFF).astype(_F32) * _F32(1.0 / 65536.0)


def _lattice(a: np.ndarray, b: np.ndarray, n: float, row_offset: float = 0.0):
    """Cell indices (i, j) and local coordinates in [-0.5, 0.5) of an n-per-unit square lattice.

    ``row_offset`` shifts every other row by that fraction of a cell (0.5: a hexagonal-like packing).
    """
    bn = b * _F32(n)
    j = np.floor(bn)
    an = a * _F32(n) + _F32(row_offset) * _parity(j)
    i = np.floor(an)
    return i, j, an - i - _F32(0.5), bn - j - _F32(0.5)


def _shade(height: np.ndarray, strength: float, light: float) -> np.ndarray:
    """Lambert-like relief shading ``1 + strength * g`` from a height field, where ``g`` is the slope along
    the light direction ``light`` (radians) normalised by its spread (so it is independent of scale)."""
    dx = cv2.Sobel(height, cv2.CV_32F, 1, 0, ksize=3)
    dy = cv2.Sobel(height, cv2.CV_32F, 0, 1, ksize=3)
    g = dx * _F32(np.cos(light)) + dy * _F32(np.sin(light))
    g *= _F32(1.0 / (float(g.std()) * 2.5 + 1e-6))
    return _F32(1.0) + _F32(strength) * np.clip(g, -1.0, 1.0)


def _hsv(h: float, s: float, v: float) -> np.ndarray:
    return np.array(colorsys.hsv_to_rgb(h % 1.0, float(np.clip(s, 0, 1)), float(np.clip(v, 0, 1))), _F32)


_LIGHTNESS = np.array([0.3, 0.6, 0.1], _F32)
PALETTE_SCHEMES = ("blue", "dark", "blue_dark", "analogous", "complementary", "earth", "grey", "vivid")
_SCHEME_WEIGHTS = np.array([0.15, 0.12, 0.08, 0.2, 0.15, 0.14, 0.07, 0.09])


def _palette(rng: np.random.Generator, n: int, min_contrast: float = 0.2) -> np.ndarray:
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
            c = _hsv(rng.uniform(0.55, 0.70), rng.uniform(0.4, 1.0), rng.uniform(0.25, 1.0))
        elif scheme == "dark":
            c = _hsv(rng.uniform(), rng.uniform(0.0, 0.9), rng.uniform(0.0, 0.3))
        elif scheme == "blue_dark":
            c = (_hsv(rng.uniform(0.56, 0.68), rng.uniform(0.6, 1.0), rng.uniform(0.5, 1.0)) if k % 2 == 0
                 else _hsv(rng.uniform(), rng.uniform(0.0, 0.6), rng.uniform(0.0, 0.15)))
        elif scheme == "analogous":
            c = _hsv(base + rng.uniform(-0.08, 0.08), rng.uniform(0.25, 0.9), rng.uniform(0.25, 1.0))
        elif scheme == "complementary":
            c = _hsv(base + 0.5 * (k % 2) + rng.uniform(-0.03, 0.03), rng.uniform(0.3, 1.0), rng.uniform(0.2, 1.0))
        elif scheme == "earth":
            c = _hsv(rng.uniform(0.03, 0.14), rng.uniform(0.15, 0.65), rng.uniform(0.15, 0.9))
        elif scheme == "grey":
            c = _hsv(rng.uniform(), rng.uniform(0.0, 0.1), rng.uniform(0.05, 0.95))
        else:  # vivid
            c = _hsv(rng.uniform(), rng.uniform(0.7, 1.0), rng.uniform(0.6, 1.0))
        cols.append(c)
    pal = np.stack(cols)
    lum = pal @ _LIGHTNESS
    if n >= 2 and np.ptp(lum) < min_contrast:
        # keep the pattern visible: spread the lightness of a flat palette around its mean (dark stays dark)
        half = min_contrast / 2
        centre = float(np.clip(lum.mean(), half + 0.02, 0.98 - half))
        targets = np.empty(n, _F32)
        targets[np.argsort(lum)] = np.linspace(centre - half, centre + half, n)
        pal = np.clip(pal + (targets - lum)[:, None], 0.0, 1.0)
    return pal.astype(_F32)


def _by_lightness(pal: np.ndarray) -> np.ndarray:
    return pal[np.argsort(pal @ _LIGHTNESS)]


def _ramp(t: np.ndarray, pal: np.ndarray) -> np.ndarray:
    """Map a [0, 1] field through a piecewise-linear colour ramp of the palette (a 256-entry LUT)."""
    x = np.linspace(0.0, 1.0, 256)
    stops = np.linspace(0.0, 1.0, len(pal))
    lut = np.stack([np.interp(x, stops, pal[:, c]) for c in range(3)], axis=1).astype(_F32)
    return _lut(t, lut)


def _to_u8(x: np.ndarray) -> np.ndarray:
    """[0, 1] float -> uint8, rounded and saturated (convertScaleAbs takes |x|, so clamp negatives first)."""
    return cv2.convertScaleAbs(cv2.max(x, (0.0, 0.0, 0.0, 0.0)), alpha=255.0)


def _lut(t: np.ndarray, lut: np.ndarray) -> np.ndarray:
    idx = _to_u8(t)
    return cv2.LUT(cv2.merge([idx, idx, idx]), lut.reshape(1, 256, 3))


def _pick(index: np.ndarray, colours: np.ndarray) -> np.ndarray:
    """Colour per integer index (taken modulo the number of colours)."""
    lut = np.zeros((256, 3), _F32)
    lut[:] = colours[np.arange(256) % len(colours)]
    idx = (np.asarray(index).astype(np.int32) % len(colours)).astype(np.uint8)
    return cv2.LUT(cv2.merge([idx, idx, idx]), lut.reshape(1, 256, 3))


def _mix(a, b, m: np.ndarray) -> np.ndarray:
    """``a`` where m = 0, ``b`` where m = 1 (a and b: H x W x 3 images or RGB triples)."""
    shape = m.shape + (3,)
    a = np.asarray(a, _F32)
    b = np.asarray(b, _F32)
    a = a if a.shape == shape else _fill(m.shape[0], a)
    b = b if b.shape == shape else _fill(m.shape[0], b)
    m = np.ascontiguousarray(m, dtype=_F32)
    return cv2.blendLinear(np.ascontiguousarray(a), np.ascontiguousarray(b), _F32(1.0) - m, m)


def _fill(size: int, colour: np.ndarray) -> np.ndarray:
    out = np.empty((size, size, 3), _F32)
    out[:] = np.asarray(colour, _F32)
    return out


def _tint(rgb: np.ndarray, field: np.ndarray, amount: float) -> np.ndarray:
    """Multiply by ``1 + amount * (field - 0.5)``: gentle per-pixel variation of a flat colour."""
    return rgb * (_F32(1.0 - 0.5 * amount) + _F32(amount) * field)[..., None]


def _finish(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Photographic finish: uneven illumination, luminance grain, slight blur; float RGB -> uint8."""
    size = rgb.shape[0]
    light = _noise(rng, size, rng.uniform(0.6, 1.6), res=16)
    light *= _F32(rng.uniform(0.0, 0.24))
    light += _F32(1.0 - rng.uniform(0.0, 0.12))
    # uniform grain; after the blur below it is close to Gaussian, at a fraction of the cost of normals
    grain = rng.random((size, size), dtype=_F32)
    grain -= _F32(0.5)
    grain *= _F32(rng.uniform(0.01, 0.08))
    rgb = cv2.multiply(rgb, cv2.merge([light, light, light]))
    rgb = cv2.add(rgb, cv2.merge([grain, grain, grain]))
    rgb = cv2.GaussianBlur(rgb, (0, 0), rng.uniform(0.45, 0.9) * size / 512)
    return _to_u8(rgb)


# ------------------------------------------------------------------------------------------------------
# families: each returns float32 RGB (size x size x 3, nominally in [0, 1]) before the finish
# ------------------------------------------------------------------------------------------------------

Family = Callable[[int, np.random.Generator], np.ndarray]
_FAMILIES: dict[str, Family] = {}
FAMILY_GROUPS: dict[str, str] = {}  # category -> building block it is made of (for the benchmark)


def _family(name: str, group: str):
    def register(fn: Family) -> Family:
        _FAMILIES[name] = fn
        FAMILY_GROUPS[name] = group
        return fn

    return register


def _pixel(size: int) -> float:
    """One pixel in [0, 1) image units (for anti-aliased edges)."""
    return 1.0 / size


@_family("banded", "periodic")
def _banded(size, rng):
    a, _ = _rotated(size, rng.uniform(0, np.pi))
    n = rng.uniform(1.5, 5.0)
    pal = _palette(rng, int(rng.integers(3, 6)))
    s = a * _F32(n) + _F32(0.15) * _noise(rng, size, rng.uniform(1, 3), octaves=2)
    s = s + _F32(rng.uniform(0, 10))
    order = rng.integers(0, len(pal), 64)
    rgb = _pick(order[np.floor(s).astype(np.int64) % 64], pal)
    return _tint(rgb, _noise(rng, size, rng.uniform(6, 30), octaves=3, stretch=4, angle=0), 0.25)


@_family("blotchy", "noise")
def _blotchy(size, rng):
    pal = _palette(rng, 4)
    rgb = _tint(_fill(size, pal[0]), _noise(rng, size, 8, octaves=3), 0.2)
    for k in range(1, int(rng.integers(2, 4))):
        n = _noise(rng, size, rng.uniform(2.5, 7), octaves=4)
        th = rng.uniform(0.52, 0.66)
        rgb = _mix(rgb, pal[k], _smoothstep(th - 0.015, th + 0.015, n) * _F32(rng.uniform(0.7, 1.0)))
    return rgb


@_family("braided", "periodic")
def _braided(size, rng):
    a, b = _rotated(size, rng.uniform(0, np.pi))
    n = rng.uniform(2.5, 6)
    pal = _palette(rng, 3)
    col = a * _F32(n)
    x = _frac(col) - _F32(0.5)  # across a braid, -0.5..0.5
    # a braid is a column of diagonal lobes leaning left on one half and right on the other, the halves
    # offset by half a lobe: the strands cross over the centre line alternately
    right = (x > 0).astype(_F32)
    s = b * _F32(2.2 * n) + np.abs(x) * _F32(1.6) + _F32(0.5) * right + _F32(0.5) * _parity(np.floor(col))
    t = _frac(s)
    lobe = np.sqrt(np.clip(_F32(1) - (_F32(2) * t - _F32(1)) ** 2, 0, 1))
    lobe = lobe * np.sqrt(np.clip(_F32(1) - (_F32(2) * np.abs(x)) ** 4, 0, 1))  # rounded braid sides
    strand = _pick(np.floor(s) + right, pal[1:])
    fibre = _noise(rng, size, n * 4, angle=np.pi / 4, stretch=4, res=size // 2)
    rgb = _tint(strand, fibre, 0.3) * (_F32(0.25) + _F32(0.75) * lobe)[..., None]
    return _mix(rgb, pal[0] * 0.3, _smoothstep(0.2, 0.0, lobe))


@_family("bubbly", "drawn")
def _bubbly(size, rng):
    pal = _palette(rng, 3)
    bg = _ramp(_noise(rng, size, rng.uniform(1, 3), octaves=2), pal[:2])
    inner = np.zeros((size, size), _F32)
    rim = np.zeros((size, size), _F32)
    spec = np.zeros((size, size), _F32)
    count = int(rng.integers(40, 220))
    radii = np.exp(rng.uniform(np.log(0.012), np.log(0.09), count)) * size
    centres = rng.uniform(0, size, (count, 2))
    for (x, y), r in zip(centres, np.sort(radii)[::-1]):
        c = (int(x * 16), int(y * 16))
        cv2.circle(inner, c, int(r * 16), 0.25 + 0.25 * rng.uniform(), -1, cv2.LINE_AA, 4)
        cv2.circle(rim, c, int(r * 16), 1.0, max(1, int(r * 0.12)), cv2.LINE_AA, 4)
        hc = (int((x - 0.4 * r) * 16), int((y - 0.4 * r) * 16))
        cv2.circle(spec, hc, max(16, int(r * 0.18 * 16)), 1.0, -1, cv2.LINE_AA, 4)
    rgb = _mix(bg, pal[2], inner)
    rgb = _mix(rgb, pal[2] * 1.2, rim * _F32(0.8))
    return _mix(rgb, np.ones(3, _F32), spec * _F32(0.85))


@_family("bumpy", "noise")
def _bumpy(size, rng):
    pal = _by_lightness(_palette(rng, 3))
    if rng.uniform() < 0.5:
        d = _noise(rng, size, rng.uniform(6, 18), kind="cellular", cell="distance", res=size // 2)
        h = np.sqrt(np.clip(_F32(1) - d * d, 0, 1))  # rounded domes over the Voronoi cells
        h = cv2.GaussianBlur(h, (0, 0), 1.5 * size / 512)
    else:
        h = _noise(rng, size, rng.uniform(6, 16), octaves=3)
    return _ramp(h, pal) * _shade(h, rng.uniform(0.4, 0.7), rng.uniform(0, 2 * np.pi))[..., None]


@_family("chequered", "periodic")
def _chequered(size, rng):
    ang = rng.choice([0.0, np.pi / 4, rng.uniform(0, np.pi / 2)])
    a, b = _rotated(size, ang)
    n = rng.uniform(3, 14)
    if rng.uniform() < 0.4:  # a cloth or floor is rarely perfectly flat
        w = _noise(rng, size, 1.5, octaves=2) - _F32(0.5)
        a, b = a + _F32(0.03) * w, b - _F32(0.03) * w
    parity = _parity(np.floor(a * _F32(n)) + np.floor(b * _F32(n)))
    pal = _palette(rng, 2)
    return _tint(_pick(parity, pal), _noise(rng, size, 20, octaves=2), 0.15)


@_family("cobwebbed", "periodic")
def _cobwebbed(size, rng):
    pal = _by_lightness(_palette(rng, 3, min_contrast=0.3))
    u, v = _uv(size)
    cx, cy = rng.uniform(0.25, 0.75, 2)
    dx, dy = u - _F32(cx), v - _F32(cy)
    r = np.sqrt(dx * dx + dy * dy) + _F32(1e-4)
    theta = np.arctan2(dy, dx)
    spokes = int(rng.integers(12, 28))
    wob = _noise(rng, size, 3, octaves=2) - _F32(0.5)
    sa = _frac(theta * _F32(spokes / (2 * np.pi)) + _F32(0.15) * wob)
    d_spoke = np.abs(sa - _F32(0.5)) * r * _F32(2 * np.pi / spokes)
    ring_f = rng.uniform(14, 30)
    # the spiral thread sags between spokes: its radius bulges with the angular position
    sr = r * _F32(ring_f) + _F32(0.35) * np.abs(_F32(2) * sa - _F32(1)) + theta * _F32(1 / (2 * np.pi))
    d_ring = np.abs(_frac(sr) - _F32(0.5)) / _F32(ring_f)
    px = _F32(1.6 * _pixel(size))
    web = np.maximum(np.exp(-((d_spoke / px) ** 2)), np.exp(-((d_ring / px) ** 2)) * _smoothstep(0.02, 0.06, r))
    web = web * _smoothstep(0.65, 0.35, r) * _F32(0.9)
    bg = _ramp(_noise(rng, size, 2, octaves=3), pal[:2] * 0.5)
    return _mix(bg, pal[2] * 0.4 + 0.6, web)


@_family("cracked", "cellular")
def _cracked(size, rng):
    pal = _by_lightness(_palette(rng, 3))
    base = _ramp(_noise(rng, size, 6, octaves=4), pal[1:])
    edge = _noise(rng, size, rng.uniform(4, 9), kind="cellular", cell="edge", warp=0.04, warp_freq=5,
                  res=size // 2, octaves=1)
    fine = _noise(rng, size, rng.uniform(14, 24), kind="cellular", cell="edge", warp=0.02, warp_freq=12,
                  res=size // 2)
    crack = np.maximum(_smoothstep(0.07, 0.01, edge), _F32(0.7) * _smoothstep(0.05, 0.0, fine))
    return _mix(base, pal[0] * 0.25, crack)


@_family("crosshatched", "periodic")
def _crosshatched(size, rng):
    pal = _by_lightness(_palette(rng, 2, min_contrast=0.35))
    # the hand's shading technique: the darker a region, the more layers of hatching cross in it
    tone = _noise(rng, size, rng.uniform(1.5, 3.5), octaves=3)
    ink = np.zeros((size, size), _F32)
    n = rng.uniform(25, 60)
    base_ang = rng.uniform(0, np.pi)
    layers = int(rng.integers(2, 5))
    for k in range(layers):
        a, b = _rotated(size, base_ang + k * np.pi / layers + rng.uniform(-0.15, 0.15))
        s = a * _F32(n * rng.uniform(0.85, 1.2)) + _F32(0.12) * _noise(rng, size, 4)
        d = np.abs(_frac(s) - _F32(0.5)) / _F32(n)
        line = np.exp(-((d / _F32(rng.uniform(0.9, 1.8) * _pixel(size))) ** 2))
        # strokes have ends: break each hatch line into dashes along its length
        dash = _smoothstep(0.3, 0.45, _noise(rng, size, 10, angle=base_ang + k * np.pi / layers, stretch=0.25))
        ink = np.maximum(ink, line * dash * _smoothstep(k / layers - 0.05, k / layers + 0.05, tone))
    paper = _tint(_fill(size, pal[1]), _noise(rng, size, 30, octaves=2), 0.1)
    return _mix(paper, pal[0] * 0.5, ink * _F32(0.9))


@_family("crystalline", "cellular")
def _crystalline(size, rng):
    pal = _palette(rng, 4)
    seed_state = _seed(rng)
    freq = rng.uniform(4, 10)
    facets = _noise(np.random.default_rng(seed_state), size, freq, kind="cellular", cell="value", res=size // 2)
    dist = _noise(np.random.default_rng(seed_state), size, freq, kind="cellular", cell="distance", res=size // 2)
    edge = _noise(np.random.default_rng(seed_state), size, freq, kind="cellular", cell="edge", res=size // 2)
    rgb = _ramp(facets, pal) * (_F32(0.65) + _F32(0.5) * (_F32(1) - dist))[..., None]
    return _mix(rgb, np.ones(3, _F32), _smoothstep(0.05, 0.0, edge) * _F32(0.6))


def _dots(size, rng, n, radius, row_offset, jitter):
    pal = _palette(rng, int(rng.integers(2, 4)), min_contrast=0.3)
    a, b = _rotated(size, rng.choice([0.0, np.pi / 4, rng.uniform(0, np.pi)]))
    i, j, x, y = _lattice(a, b, n, row_offset)
    salt = _seed(rng)
    x = x + _F32(jitter) * (_hash01(i, j, salt) - _F32(0.5))
    y = y + _F32(jitter) * (_hash01(i, j, salt + 1) - _F32(0.5))
    r = _F32(radius) * (_F32(1) + _F32(0.3 * jitter) * (_hash01(i, j, salt + 2) - _F32(0.5)))
    d = np.sqrt(x * x + y * y)
    aa = _F32(n * _pixel(size))
    dot = _smoothstep(0.0, 1.0, (r - d) / aa + _F32(0.5))
    colour = _pick(np.floor(_hash01(i, j, salt + 3) * (len(pal) - 1)) + 1, pal[1:]) if len(pal) > 2 \
        else pal[1]
    return _mix(_tint(_fill(size, pal[0]), _noise(rng, size, 12, octaves=2), 0.12), colour, dot)


@_family("dotted", "periodic")
def _dotted(size, rng):
    return _dots(size, rng, rng.uniform(12, 35), rng.uniform(0.1, 0.2), rng.choice([0.0, 0.5]),
                 rng.choice([0.0, 0.0, 0.4]))


@_family("polka-dotted", "periodic")
def _polka_dotted(size, rng):
    return _dots(size, rng, rng.uniform(3, 9), rng.uniform(0.22, 0.36), rng.choice([0.5, 0.5, 0.0]), 0.0)


@_family("fibrous", "noise")
def _fibrous(size, rng):
    pal = _by_lightness(_palette(rng, 3))
    ang = rng.uniform(0, np.pi)
    t = np.zeros((size, size), _F32)
    for k in range(3):
        f = _noise(rng, size, rng.uniform(3, 6), angle=ang + rng.uniform(-0.25, 0.25), stretch=rng.uniform(12, 25),
                   warp=0.05, warp_freq=2.0, res=size // 2)
        t = np.maximum(t, np.abs(f - _F32(0.5)) * _F32(2)) if k else f
    return _ramp(t, pal)


@_family("flecked", "noise")
def _flecked(size, rng):
    pal = _palette(rng, 4)
    rgb = _ramp(_noise(rng, size, 3, octaves=3), pal[:2])
    for k in (2, 3):
        n = _noise(rng, size, rng.uniform(40, 90), kind="simplex", res=size)
        th = rng.uniform(0.78, 0.9)
        rgb = _mix(rgb, pal[k], _smoothstep(th, th + 0.03, n))
    return rgb


@_family("freckled", "cellular")
def _freckled(size, rng):
    pal = _by_lightness(_palette(rng, 3))
    skin = pal[2] * 0.5 + 0.45
    rgb = _tint(_fill(size, skin), _noise(rng, size, 4, octaves=3), 0.15)
    s = _seed(rng)
    freq = rng.uniform(18, 35)
    d = _noise(np.random.default_rng(s), size, freq, kind="cellular", cell="distance", normalise=False, res=size // 2)
    cv = _noise(np.random.default_rng(s), size, freq, kind="cellular", cell="value", normalise=False, res=size // 2)
    d = (d + _F32(1)) + _F32(0.15) * (_noise(rng, size, freq * 3) - _F32(0.5))
    radius = np.clip((cv + _F32(1)) * _F32(0.5) - _F32(0.35), 0, 1) * _F32(0.5)
    spot = _smoothstep(0.0, 0.04, radius - d) * _F32(rng.uniform(0.5, 0.85))
    return _mix(rgb, skin * np.array([0.62, 0.42, 0.3], _F32) + pal[0] * 0.1, spot)


@_family("frilly", "periodic")
def _frilly(size, rng):
    a, b = _rotated(size, rng.uniform(-0.3, 0.3) + rng.choice([0, np.pi / 2]))
    pal = _palette(rng, 3)
    rows = rng.uniform(2.5, 6)
    k = rng.uniform(6, 14)  # folds per unit width
    s = b * _F32(rows)
    row = np.floor(s)
    t = s - row  # 0 at the top of a ruffle, 1 at its hem
    phase = _TAU * (a * _F32(k) + row * _F32(0.37))
    # the hem is scalloped: it hangs lower on each fold's crest; below it, the shadow on the next ruffle
    hem = _F32(0.8) + _F32(0.16) * np.abs(np.sin(phase * _F32(0.5)))
    folds = _F32(0.65) + _F32(0.35) * np.cos(phase) * (_F32(0.3) + _F32(0.7) * t)  # folds open toward the hem
    under = _smoothstep(0.0, 0.06, t - hem)
    light = folds * (_F32(1) - _F32(0.65) * under) * (_F32(0.6) + _F32(0.4) * np.sqrt(np.minimum(t / hem, 1)))
    return _pick(row, pal) * light[..., None]


@_family("gauzy", "periodic")
def _gauzy(size, rng):
    pal = _palette(rng, 3, min_contrast=0.25)
    a, b = _rotated(size, rng.uniform(0, np.pi))
    fold = _noise(rng, size, rng.uniform(1, 2.5), octaves=2)
    a = a + _F32(0.05) * fold
    b = b + _F32(0.03) * _noise(rng, size, 2, octaves=2)
    n = rng.uniform(30, 70)
    px = _F32(1.6 * n / size)
    warp_t = np.exp(-(((_frac(a * _F32(n)) - _F32(0.5)) / px) ** 2))
    weft_t = np.exp(-(((_frac(b * _F32(n)) - _F32(0.5)) / px) ** 2))
    threads = np.maximum(warp_t, weft_t)
    behind = _ramp(_noise(rng, size, 2, octaves=2), pal[:2] * 0.7)
    # a sheer veil: the thin cloth lets what is behind show through, more so where it is stretched thin
    veil = _F32(rng.uniform(0.15, 0.35)) + _F32(0.35) * fold
    cloth = _mix(behind, pal[2], veil)
    return _mix(cloth, pal[2] * 0.6 + 0.4, threads * _F32(rng.uniform(0.45, 0.75)) * (_F32(0.5) + fold))


@_family("grid", "periodic")
def _grid(size, rng):
    pal = _palette(rng, 3, min_contrast=0.3)
    a, b = _rotated(size, rng.choice([0.0, rng.uniform(-0.3, 0.3), np.pi / 4]))
    n = rng.uniform(4, 16)
    w = _F32(rng.uniform(0.8, 4.0) * n / size)
    da = np.abs(_frac(a * _F32(n)) - _F32(0.5))
    db = np.abs(_frac(b * _F32(n)) - _F32(0.5))
    line = _smoothstep(0.5 - w, 0.5 - w + 1.5 * n / size, np.maximum(da, db))
    rgb = _mix(_tint(_fill(size, pal[0]), _noise(rng, size, 10, octaves=2), 0.15), pal[1], line)
    if rng.uniform() < 0.5:  # a finer sub-grid, as on graph paper
        m = n * int(rng.integers(4, 6))
        fine = _smoothstep(0.5 - 0.9 * m / size, 0.5, np.maximum(np.abs(_frac(a * _F32(m)) - _F32(0.5)),
                                                                np.abs(_frac(b * _F32(m)) - _F32(0.5))))
        rgb = _mix(rgb, pal[2], fine * _F32(0.5))
    return rgb


@_family("grooved", "periodic")
def _grooved(size, rng):
    pal = _by_lightness(_palette(rng, 2))
    a, _ = _rotated(size, rng.uniform(0, np.pi))
    n = rng.uniform(6, 25)
    s = a * _F32(n) + _F32(0.25) * _noise(rng, size, 1.5, octaves=2)
    phase = _TAU * s
    profile = np.abs(np.sin(phase * _F32(0.5)))  # rounded ridges with sharp groove bottoms
    shade = _F32(1) + _F32(0.45) * np.cos(phase * _F32(0.5)) * np.sign(np.sin(phase * _F32(0.5)))
    rgb = _ramp(profile, pal)
    return _tint(rgb, _noise(rng, size, 20, octaves=3), 0.2) * shade[..., None]


@_family("honeycombed", "cellular")
def _honeycombed(size, rng):
    pal = _by_lightness(_palette(rng, 3))
    a, b = _rotated(size, rng.uniform(0, np.pi / 3))
    n = _F32(rng.uniform(4, 12))
    x, y = a * n, b * n
    sq3 = _F32(np.sqrt(3.0))
    # nearest centre of two rectangular lattices (1 x sqrt3, the second offset by half) = hexagonal lattice
    ax, ay = x - _round(x), y - sq3 * _round(y / sq3)
    bx, by = x - _F32(0.5) - _round(x - _F32(0.5)), y - sq3 / 2 - sq3 * _round((y - sq3 / 2) / sq3)
    use_a = ax * ax + ay * ay < bx * bx + by * by
    qx, qy = np.where(use_a, ax, bx), np.where(use_a, ay, by)
    cx, cy = x - qx, y - qy
    qx, qy = np.abs(qx), np.abs(qy)
    hexd = np.maximum(qx, qx * _F32(0.5) + qy * (sq3 / 2)) * _F32(2)  # 1 on the cell wall
    wall = _smoothstep(0.82, 0.9, hexd)
    cell = _hash01(_round(cx * 2), _round(cy * 4), _seed(rng))
    fill = _mix(_fill(size, pal[1]), pal[2], cell * _F32(0.5)) * (_F32(0.55) + _F32(0.45) * hexd)[..., None]
    return _mix(fill, pal[0] * 0.5 + 0.5 * pal[2], wall)


def _weave(size, rng, n, width, group, gap_colour_dark):
    pal = _palette(rng, 3)
    a, b = _rotated(size, rng.choice([0.0, np.pi / 4, rng.uniform(0, np.pi)]))
    sa, sb = a * _F32(n), b * _F32(n)
    ia, ib = np.floor(sa), np.floor(sb)
    xa, xb = sa - ia - _F32(0.5), sb - ib - _F32(0.5)  # position across a thread of each family
    on_a = np.abs(xa) < _F32(width / 2)  # inside a vertical (warp) thread
    on_b = np.abs(xb) < _F32(width / 2)
    warp_over = _parity(np.floor(ia / group) + np.floor(ib / group)) == 0
    show_a = on_a & (warp_over | ~on_b)
    show_b = on_b & ~show_a
    # a thread is a cylinder: darker at its edges; dips where it passes under the other family
    cyl_a = np.sqrt(np.clip(_F32(1) - (xa / _F32(width / 2)) ** 2, 0, 1))
    cyl_b = np.sqrt(np.clip(_F32(1) - (xb / _F32(width / 2)) ** 2, 0, 1))
    dip_a = _F32(0.75) + _F32(0.25) * np.cos(_TAU * (sb / _F32(2 * group)))
    dip_b = _F32(0.75) + _F32(0.25) * np.cos(_TAU * (sa / _F32(2 * group)))
    fibre_a = _noise(rng, size, n / 2, angle=np.pi / 2, stretch=8, res=size // 2)
    fibre_b = _noise(rng, size, n / 2, angle=0.0, stretch=8, res=size // 2)
    # one colour index and one brightness per pixel: warp thread, weft thread or the gap between threads
    which = np.where(show_a, _F32(0), np.where(show_b, _F32(1), _F32(2)))
    light_a = cyl_a * dip_a * (_F32(0.825) + _F32(0.35) * fibre_a)
    light_b = cyl_b * dip_b * (_F32(0.825) + _F32(0.35) * fibre_b)
    light = np.where(show_a, light_a, np.where(show_b, light_b, _F32(1)))
    gap = pal[2] * (0.25 if gap_colour_dark else 1.0)
    return _pick(which, np.stack([pal[0], pal[1], gap])) * light[..., None]


@_family("woven", "periodic")
def _woven(size, rng):
    return _weave(size, rng, rng.uniform(10, 40), rng.uniform(0.85, 1.0), int(rng.choice([1, 1, 2, 3])), True)


@_family("interlaced", "periodic")
def _interlaced(size, rng):
    return _weave(size, rng, rng.uniform(3, 9), rng.uniform(0.45, 0.75), 1, rng.uniform() < 0.5)


@_family("knitted", "periodic")
def _knitted(size, rng):
    pal = _palette(rng, 2)
    a, b = _rotated(size, rng.uniform(-0.3, 0.3) + rng.choice([0.0, np.pi]))
    n = rng.uniform(8, 20)
    x = _frac(a * _F32(n)) - _F32(0.5)
    y0 = _frac(b * _F32(n * 1.3)) - _F32(0.5)
    # stockinette: each stitch is a V of two slanted legs, each leg reaching into the row below
    tilt = np.deg2rad(rng.uniform(22, 32))
    e1 = (_F32(np.sin(tilt)), _F32(-np.cos(tilt)))  # along a leg, bottom to top (outward)
    px = np.abs(x) - _F32(0.24)
    loop = np.zeros((size, size), _F32)
    for off in (-1.0, 0.0, 1.0):
        yy = y0 + _F32(off) - _F32(0.25)
        along = px * e1[0] + yy * e1[1]
        across = px * -e1[1] + yy * e1[0]
        d = (across / _F32(0.2)) ** 2 + (along / _F32(0.62)) ** 2
        loop = np.maximum(loop, np.sqrt(np.clip(_F32(1) - d, 0, 1)))
    fuzz = _noise(rng, size, n * 3, octaves=2, res=size // 2)
    yarn = _tint(_fill(size, pal[0]), fuzz, 0.35) * (_F32(0.2) + _F32(0.8) * loop)[..., None]
    return _mix(yarn, pal[1] * 0.2, _smoothstep(0.12, 0.0, loop) * _F32(0.5))


@_family("lacelike", "noise")
def _lacelike(size, rng):
    pal = _by_lightness(_palette(rng, 2))
    bg = _tint(_fill(size, pal[0] * 0.6), _noise(rng, size, 3, octaves=2), 0.2)
    lace_col = pal[1] * 0.3 + 0.7
    ridge = np.abs(_noise(rng, size, rng.uniform(5, 10), octaves=2, warp=0.03, warp_freq=4) - _F32(0.5))
    lines = _smoothstep(0.035, 0.012, ridge)
    a, b = _rotated(size, rng.uniform(0, np.pi))
    i, j, x, y = _lattice(a, b, rng.uniform(4, 8), 0.5)
    r = np.sqrt(x * x + y * y)
    petals = _F32(0.28) + _F32(0.06) * np.cos(np.arctan2(y, x) * _F32(int(rng.integers(5, 9))))
    rings = _smoothstep(0.05, 0.02, np.abs(r - petals)) + _smoothstep(0.08, 0.05, r)
    mesh_n = rng.uniform(40, 70)
    mesh = _smoothstep(0.36, 0.44, np.maximum(np.abs(_frac(a * _F32(mesh_n)) - _F32(0.5)),
                                              np.abs(_frac(b * _F32(mesh_n)) - _F32(0.5))))
    lace = np.clip(lines + rings + _F32(0.7) * mesh, 0, 1)
    return _mix(bg, lace_col, lace * _F32(0.92))


@_family("lined", "periodic")
def _lined(size, rng):
    pal = _palette(rng, 2, min_contrast=0.3)
    a, _ = _rotated(size, rng.choice([0.0, np.pi / 2, rng.uniform(0, np.pi)]))
    n = rng.uniform(8, 40)
    s = a * _F32(n) + _F32(rng.uniform(0, 0.6)) * _noise(rng, size, 1.0)
    d = np.abs(_frac(s) - _F32(0.5)) / _F32(n)
    w = _F32(rng.uniform(0.5, 2.5) * _pixel(size))
    line = _smoothstep(w + _pixel(size), w, d)
    paper = _tint(_fill(size, pal[0]), _noise(rng, size, 16, octaves=3), 0.15)
    return _mix(paper, pal[1], line * _F32(rng.uniform(0.6, 1.0)))


@_family("marbled", "noise")
def _marbled(size, rng):
    pal = _by_lightness(_palette(rng, 3))
    a, _ = _rotated(size, rng.uniform(0, np.pi))
    turb = _noise(rng, size, rng.uniform(2, 4), octaves=5, warp=0.3, warp_freq=1.5)
    t = _F32(0.5) + _F32(0.5) * np.sin(_TAU * (a * _F32(rng.uniform(1, 4)) + _F32(rng.uniform(1.5, 3.5)) * turb))
    t = t ** _F32(rng.uniform(0.3, 0.7))  # wide light stone, thin dark veins
    return _ramp(t, pal)


@_family("matted", "noise")
def _matted(size, rng):
    pal = _by_lightness(_palette(rng, 3))
    t = np.zeros((size, size), _F32)
    for _ in range(4):
        f = _noise(rng, size, rng.uniform(4, 8), angle=rng.uniform(0, np.pi), stretch=rng.uniform(5, 10),
                   warp=0.12, warp_freq=3, res=size // 2)
        t = np.maximum(t, _smoothstep(0.1, 0.0, np.abs(f - _F32(0.5))) * _F32(rng.uniform(0.5, 1.0)))
    base = _noise(rng, size, 6, octaves=3)
    return _ramp(np.clip(_F32(0.6) * base + _F32(0.5) * t, 0, 1), pal)


@_family("meshed", "periodic")
def _meshed(size, rng):
    pal = _palette(rng, 3)
    a, b = _rotated(size, rng.uniform(0, np.pi))
    w = _noise(rng, size, 1.5, octaves=2) - _F32(0.5)
    a, b = a + _F32(0.03) * w, b + _F32(0.03) * w
    n = rng.uniform(5, 18)
    d = np.maximum(np.abs(_frac(a * _F32(n)) - _F32(0.5)), np.abs(_frac(b * _F32(n)) - _F32(0.5)))
    wire = _F32(rng.uniform(0.06, 0.16))
    strand = np.clip((d - (_F32(0.5) - wire)) / wire, 0, 1)
    behind = _ramp(_noise(rng, size, 3, octaves=2), pal[1:] * 0.6)
    net = _fill(size, pal[0]) * (_F32(0.5) + _F32(0.5) * np.sin(strand * _F32(np.pi)))[..., None]
    return _mix(behind, net, _smoothstep(0.0, 0.15, strand))


@_family("paisley", "drawn")
def _paisley(size, rng):
    pal = _palette(rng, 5)
    canvas = np.empty((size, size, 3), np.uint8)
    canvas[:] = np.clip(pal[0] * 255, 0, 255).astype(np.uint8)
    t = np.linspace(0, 2 * np.pi, 80, endpoint=False)
    # a teardrop x = sin t * sin^m(t/2), y = cos t, with its tail curled sideways
    tx, ty = np.sin(t) * np.sin(t / 2) ** 1.6 * 0.8, -np.cos(t)
    tx = tx + 0.45 * np.clip(-ty, 0, None) ** 2
    count = int(rng.integers(6, 22))
    scale = size / np.sqrt(count) * 0.3
    for k in range(count):
        cx, cy = rng.uniform(0, size, 2)
        ang = rng.uniform(0, 2 * np.pi)
        s = scale * rng.uniform(0.7, 1.3)
        c, sn = np.cos(ang), np.sin(ang)
        for level, f in enumerate((1.0, 0.78, 0.56, 0.34)):
            x, y = tx * f * s, (ty * f + (1 - f) * 0.4) * s
            pts = np.stack([cx + c * x - sn * y, cy + sn * x + c * y], 1)
            colour = np.clip(pal[1 + (level + k) % 4] * 255, 0, 255).tolist()
            cv2.fillPoly(canvas, [np.round(pts * 16).astype(np.int32)], colour, cv2.LINE_AA, 4)
        for d in range(int(rng.integers(5, 10))):  # a ring of dots around the motif
            a = d / 8 * 2 * np.pi
            p = (int((cx + np.cos(a) * s * 1.3) * 16), int((cy + np.sin(a) * s * 1.3) * 16))
            cv2.circle(canvas, p, int(s * 0.08 * 16), np.clip(pal[2] * 255, 0, 255).tolist(), -1, cv2.LINE_AA, 4)
    return canvas.astype(_F32) * _F32(1 / 255)


@_family("perforated", "periodic")
def _perforated(size, rng):
    pal = _by_lightness(_palette(rng, 3, min_contrast=0.3))
    a, b = _rotated(size, rng.choice([0.0, np.pi / 4, rng.uniform(0, np.pi)]))
    n = rng.uniform(6, 22)
    i, j, x, y = _lattice(a, b, n, rng.choice([0.5, 0.0]))
    r = np.sqrt(x * x + y * y)
    radius = _F32(rng.uniform(0.18, 0.38))
    aa = _F32(n * _pixel(size))
    hole = _smoothstep(-0.5, 0.5, (radius - r) / aa)
    light = rng.uniform(0, 2 * np.pi)
    bevel = _smoothstep(radius + 0.08, radius, r) * (x * _F32(np.cos(light)) + y * _F32(np.sin(light))) / (r + _F32(1e-3))
    plate = _tint(_fill(size, pal[1] * 0.7 + pal[2] * 0.3), _noise(rng, size, 8, octaves=3), 0.2)
    plate = plate * (_F32(1) + _F32(0.3) * bevel)[..., None]
    return _mix(plate, pal[0] * 0.3, hole)


@_family("pitted", "cellular")
def _pitted(size, rng):
    pal = _by_lightness(_palette(rng, 2))
    s = _seed(rng)
    freq = rng.uniform(8, 22)
    d = _noise(np.random.default_rng(s), size, freq, kind="cellular", cell="distance", normalise=False, res=size // 2)
    cv = _noise(np.random.default_rng(s), size, freq, kind="cellular", cell="value", normalise=False, res=size // 2)
    d = d + _F32(1) + _F32(0.12) * _noise(rng, size, freq * 2.5)
    radius = np.clip(cv * _F32(0.5) + _F32(0.1), 0, 1) * _F32(0.6)  # pits of varied size, some cells none
    depth = np.clip(_F32(1) - d / (radius + _F32(1e-3)), 0, 1) * (radius > 0.02)
    h = -depth * depth
    surface = _tint(_fill(size, pal[1]), _noise(rng, size, 8, octaves=4), 0.3)
    shade = _shade(h, 0.6, rng.uniform(0, 2 * np.pi))
    return _mix(surface, pal[0] * 0.5, depth * _F32(0.6)) * shade[..., None]


@_family("pleated", "periodic")
def _pleated(size, rng):
    pal = _palette(rng, 2)
    a, _ = _rotated(size, rng.uniform(0, np.pi))
    n = rng.uniform(5, 16)
    s = a * _F32(n) + _F32(0.4) * _noise(rng, size, 1.2, octaves=2)
    f = _frac(s)
    cut = _F32(rng.uniform(0.55, 0.8))
    # a sawtooth profile: a long lit face then a short face in shadow, with soft folds
    lit = np.where(f < cut, _F32(1.0) - _F32(0.25) * f / cut, _F32(0.5) + _F32(0.2) * (f - cut) / (_F32(1) - cut))
    lit = cv2.GaussianBlur(lit, (0, 0), 1.2 * size / 512)
    fabric = _ramp(_noise(rng, size, 25, octaves=2, stretch=3, angle=0), pal)
    return fabric * lit[..., None]


@_family("porous", "cellular")
def _porous(size, rng):
    pal = _by_lightness(_palette(rng, 3))
    rgb = _ramp(_noise(rng, size, 8, octaves=4), pal[1:])
    for freq, th in ((rng.uniform(8, 16), rng.uniform(0.22, 0.35)), (rng.uniform(25, 50), rng.uniform(0.2, 0.3))):
        d = _noise(rng, size, freq, kind="cellular", cell="distance", jitter=1.0, res=size // 2, warp=0.01,
                   warp_freq=freq)
        pore = _smoothstep(th, th * 0.6, d)
        rgb = _mix(rgb, pal[0] * 0.35, pore * (_F32(0.6) + _F32(0.4) * (_F32(1) - d / _F32(th)).clip(0, 1)))
    return rgb


@_family("potholed", "noise")
def _potholed(size, rng):
    pal = _by_lightness(_palette(rng, 3))
    grey = np.full(3, rng.uniform(0.3, 0.6), _F32) * 0.7 + pal[1] * 0.3
    asphalt = _tint(_fill(size, grey), _noise(rng, size, 120, kind="value", res=size // 2), 0.5)
    asphalt = _tint(asphalt, _noise(rng, size, 5, octaves=3), 0.3)
    n = _noise(rng, size, rng.uniform(1.5, 3.5), octaves=4, warp=0.05, warp_freq=6)
    th = _F32(rng.uniform(0.62, 0.75))
    hole = _smoothstep(th, th + 0.02, n)
    rim = np.exp(-(((n - th) / _F32(0.02)) ** 2))
    inside = _tint(_fill(size, pal[0] * 0.45), _noise(rng, size, 30, octaves=2), 0.4)
    rgb = _mix(asphalt, inside, hole)
    return _mix(rgb, grey * 1.3, rim * _F32(0.5))


@_family("scaly", "periodic")
def _scaly(size, rng):
    pal = _palette(rng, 3)
    a, b = _rotated(size, rng.uniform(0, 2 * np.pi))
    n = rng.uniform(5, 14)
    x, y = a * _F32(n), b * _F32(n)
    h, radius = _F32(0.42), _F32(0.62)  # row spacing and scale radius (in scale widths)
    j0 = np.floor(y / h)
    best_r = np.full((size, size), 2.0, _F32)
    best_dy = np.zeros((size, size), _F32)
    best_key = np.zeros((size, size), _F32)  # i * 4096 + j of the scale on top
    for dj in (2, 1, 0, -1):  # upper rows overlap lower ones: the lower crescent of each scale shows
        j = j0 + _F32(dj)
        off = _F32(0.5) * _parity(j)
        i = _round(x - off)
        dx, dy = x - (i + off), y - j * h
        r = np.sqrt(dx * dx + dy * dy) / radius
        inside = r < 1
        best_r = np.where(inside, r, best_r)
        best_dy = np.where(inside, dy, best_dy)
        best_key = np.where(inside, i * _F32(4096) + j, best_key)
    tone = _hash01(best_key, best_key * 0, _seed(rng))
    light = (_F32(0.6) + _F32(0.4) * np.clip(best_dy / radius, 0, 1)) * (
        _F32(1) - _F32(0.6) * _smoothstep(0.88, 1.0, best_r))
    return _mix(_fill(size, pal[1]), pal[2], tone) * light[..., None]


@_family("smeared", "noise")
def _smeared(size, rng):
    pal = _palette(rng, 4)
    ang = rng.uniform(0, np.pi)
    t = _noise(rng, size, rng.uniform(1.5, 3), octaves=3, angle=ang, stretch=rng.uniform(3, 8), warp=0.15,
               warp_freq=1.5)
    streak = _noise(rng, size, 2, angle=ang, stretch=30, res=size // 2)
    return _ramp(np.clip(t + _F32(0.15) * (streak - _F32(0.5)), 0, 1), pal)


@_family("spiralled", "periodic")
def _spiralled(size, rng):
    pal = _palette(rng, int(rng.integers(2, 4)))
    u, v = _uv(size)
    cx, cy = rng.uniform(0.3, 0.7, 2)
    dx, dy = u - _F32(cx), v - _F32(cy)
    r = np.sqrt(dx * dx + dy * dy) + _F32(1e-4)
    theta = np.arctan2(dy, dx) * _F32(1 / (2 * np.pi))
    arms = len(pal) * int(rng.integers(1, 3))  # a multiple of the colours: no seam where the angle wraps
    if rng.uniform() < 0.5:
        s = theta * _F32(arms) + r * _F32(rng.uniform(6, 20))  # Archimedean
    else:
        s = theta * _F32(arms) + np.log(r) * _F32(rng.uniform(1.5, 4))  # logarithmic
    stripe = np.floor(s)
    edge = _F32(0.5) + _F32(0.5) * np.cos(_TAU * s)
    return _pick(stripe, pal) * (_F32(0.75) + _F32(0.25) * edge)[..., None]


@_family("sprinkled", "drawn")
def _sprinkled(size, rng):
    pal = _palette(rng, 6)
    canvas = np.clip(_tint(_fill(size, pal[0]), _noise(rng, size, 6, octaves=2), 0.2) * 255, 0, 255).astype(np.uint8)
    count = int(rng.integers(150, 700))
    thick = max(2, int(size * rng.uniform(0.006, 0.014)))
    length = thick * rng.uniform(1.5, 3.5)
    xs, ys = rng.uniform(0, size, (2, count))
    angs = rng.uniform(0, np.pi, count)
    colours = rng.integers(1, len(pal), count)
    for x, y, ang, c in zip(xs, ys, angs, colours):
        dx, dy = np.cos(ang) * length / 2, np.sin(ang) * length / 2
        p0 = (int((x - dx) * 16), int((y - dy) * 16))
        p1 = (int((x + dx) * 16), int((y + dy) * 16))
        cv2.line(canvas, p0, p1, np.clip(pal[c] * 255, 0, 255).tolist(), thick, cv2.LINE_AA, 4)
    return canvas.astype(_F32) * _F32(1 / 255)


@_family("stained", "noise")
def _stained(size, rng):
    pal = _palette(rng, 4)
    rgb = _tint(_fill(size, pal[0] * 0.4 + 0.55), _noise(rng, size, 20, octaves=3), 0.12)
    for k in range(1, int(rng.integers(2, 5))):
        n = _noise(rng, size, rng.uniform(1.5, 4), octaves=4, warp=0.05, warp_freq=4)
        th = _F32(rng.uniform(0.6, 0.75))
        inside = _smoothstep(th, th + 0.01, n) * _F32(rng.uniform(0.2, 0.5))
        ring = np.exp(-(((n - th) / _F32(0.012)) ** 2)) * _F32(0.6)  # coffee-ring rim where the stain dried
        rgb = _mix(rgb, pal[k] * 0.7, np.clip(inside + ring, 0, 1))
    return rgb


@_family("stratified", "noise")
def _stratified(size, rng):
    pal = _palette(rng, 5)
    a, b = _rotated(size, rng.uniform(-0.35, 0.35) + rng.choice([0, np.pi / 2]))
    b = b + _F32(rng.uniform(0.03, 0.12)) * _noise(rng, size, rng.uniform(0.8, 2), octaves=3)
    edges = np.cumsum(rng.exponential(0.05, 80)) - 1.0  # layer boundaries of random thickness
    layer = np.searchsorted(edges, b.ravel()).reshape(size, size)
    order = rng.integers(0, len(pal), 81)
    rgb = _pick(order[layer], pal)
    streak = _noise(rng, size, 4, angle=0.0, stretch=12, res=size // 2)
    return _tint(rgb, streak, 0.35)


@_family("striped", "periodic")
def _striped(size, rng):
    a, _ = _rotated(size, rng.uniform(0, np.pi))
    n = rng.uniform(4, 20)
    pal = _palette(rng, int(rng.integers(2, 4)))
    s = a * _F32(n) + _F32(rng.uniform(0, 0.1)) * _noise(rng, size, 1.5)
    if len(pal) == 2:
        stripe = (_frac(s) < _F32(rng.uniform(0.3, 0.7))).astype(_F32)
    else:
        stripe = np.floor(s)
    return _tint(_pick(stripe, pal), _noise(rng, size, 12, octaves=2), 0.12)


@_family("studded", "periodic")
def _studded(size, rng):
    pal = _palette(rng, 3)
    a, b = _rotated(size, rng.choice([0.0, np.pi / 4]))
    n = rng.uniform(4, 14)
    i, j, x, y = _lattice(a, b, n, rng.choice([0.0, 0.5]))
    r = np.sqrt(x * x + y * y)
    radius = _F32(rng.uniform(0.18, 0.34))
    z2 = np.clip(_F32(1) - (r / radius) ** 2, 0, 1)
    stud = _smoothstep(0.0, 0.08, z2)
    light = np.array([np.cos(rng.uniform(0, 2 * np.pi)), 0.0, 0.0], _F32)
    light[1] = np.sqrt(1 - light[0] ** 2) * rng.choice([-1, 1])
    light = light * 0.6
    light[2] = 0.8
    nz = np.sqrt(z2)
    ndotl = (x / radius * light[0] + y / radius * light[1] + nz * light[2])
    spec = np.clip(ndotl, 0, 1) ** _F32(24)
    metal = _fill(size, pal[1] * 0.5 + 0.4) * np.clip(ndotl, 0.1, 1)[..., None] + spec[..., None]
    leather = _tint(_fill(size, pal[0]), _noise(rng, size, 30, kind="cellular", cell="distance", res=size // 2), 0.3)
    return _mix(leather, metal, stud)


@_family("swirly", "noise")
def _swirly(size, rng):
    pal = _palette(rng, 4)
    u, v = _uv(size)
    x, y = u - _F32(0.5), v - _F32(0.5)
    for _ in range(int(rng.integers(2, 6))):  # twist the plane around a few vortices
        cx, cy = rng.uniform(-0.4, 0.4, 2)
        dx, dy = x - _F32(cx), y - _F32(cy)
        sigma = rng.uniform(0.1, 0.3)
        turn = _F32(rng.uniform(2, 6) * rng.choice([-1, 1])) * np.exp(-(dx * dx + dy * dy) / _F32(sigma * sigma))
        c, s = np.cos(turn), np.sin(turn)
        x, y = _F32(cx) + dx * c - dy * s, _F32(cy) + dx * s + dy * c
    t = _F32(0.5) + _F32(0.5) * np.sin(_TAU * (x * _F32(rng.uniform(3, 8))))
    return _ramp(t, pal)


@_family("veined", "noise")
def _veined(size, rng):
    pal = _by_lightness(_palette(rng, 3))
    base = _ramp(_noise(rng, size, 4, octaves=3), pal[1:])
    veins = np.zeros((size, size), _F32)
    for freq, width in ((rng.uniform(2, 4), 0.03), (rng.uniform(6, 10), 0.015)):
        r = np.abs(_noise(rng, size, freq, octaves=3, warp=0.08, warp_freq=3) - _F32(0.5))
        veins = np.maximum(veins, _smoothstep(width, width * 0.2, r))
    return _mix(base, pal[0] * 0.6, veins * _F32(0.85))


@_family("waffled", "periodic")
def _waffled(size, rng):
    pal = _palette(rng, 2)
    a, b = _rotated(size, rng.choice([0.0, np.pi / 4, rng.uniform(0, np.pi / 2)]))
    n = rng.uniform(4, 12)
    x = np.abs(_frac(a * _F32(n)) - _F32(0.5))
    y = np.abs(_frac(b * _F32(n)) - _F32(0.5))
    wall = _F32(rng.uniform(0.08, 0.15))
    h = _smoothstep(0.5 - wall - 0.08, 0.5 - wall, np.maximum(x, y))
    h = cv2.GaussianBlur(h, (0, 0), 1.0)
    shade = _shade(h, 0.55, rng.uniform(0, 2 * np.pi))
    return _ramp(_F32(0.35) + _F32(0.65) * h, _by_lightness(pal)) * shade[..., None]


@_family("wrinkled", "noise")
def _wrinkled(size, rng):
    pal = _by_lightness(_palette(rng, 2))
    ang = rng.uniform(0, np.pi)
    h = np.zeros((size, size), _F32)
    for k in range(3):
        f = _noise(rng, size, rng.uniform(3, 8), octaves=2, fractal="ridged", angle=ang + rng.uniform(-0.6, 0.6),
                   stretch=rng.uniform(1.5, 4), warp=0.05, warp_freq=2)
        h += f * _F32(0.5**k)
    h *= _F32(1 / 1.75)
    return _ramp(_F32(0.3) + _F32(0.5) * h, pal) * _shade(h, 0.7, rng.uniform(0, 2 * np.pi))[..., None]


@_family("zigzagged", "periodic")
def _zigzagged(size, rng):
    pal = _palette(rng, int(rng.integers(2, 5)))
    a, b = _rotated(size, rng.uniform(0, np.pi))
    k = rng.uniform(3, 10)
    tri = np.abs(_frac(a * _F32(k)) - _F32(0.5)) * _F32(2)
    s = b * _F32(rng.uniform(5, 16)) + _F32(rng.uniform(0.6, 2.0)) * tri
    return _tint(_pick(np.floor(s), pal), _noise(rng, size, 10, octaves=2), 0.12)


assert set(_FAMILIES) == set(DTD_CATEGORIES), set(DTD_CATEGORIES) ^ set(_FAMILIES)


def generate_texture(category: str, size: int, rng: np.random.Generator) -> np.ndarray:
    """A ``size`` x ``size`` x 3 RGB uint8 texture of the DTD ``category``, drawn with ``rng``.

    The same generator state gives the same pixels. Raises ``ValueError`` for an unknown category.
    """
    family = _FAMILIES.get(category)
    if family is None:
        raise ValueError(f"unknown texture category {category!r}; expected one of the 47 DTD categories")
    if size < 8:
        raise ValueError(f"texture size must be at least 8 pixels, got {size}")
    rgb = family(size, rng)
    return _finish(np.ascontiguousarray(rgb, dtype=_F32), rng)


# ------------------------------------------------------------------------------------------------------
# texture sources
# ------------------------------------------------------------------------------------------------------


def fit_texture(image: np.ndarray, size: int) -> np.ndarray:
    """Centre-crop an RGB image to a square, then resize it to ``size`` x ``size`` (area interpolation)."""
    h, w = image.shape[:2]
    side = min(h, w)
    y, x = (h - side) // 2, (w - side) // 2
    square = image[y : y + side, x : x + side]
    if side == size:
        return np.ascontiguousarray(square)
    interp = cv2.INTER_AREA if side > size else cv2.INTER_CUBIC
    return cv2.resize(square, (size, size), interpolation=interp)


class GeneratedTextures:
    """The default source: a random DTD category, then a texture of it, both drawn from the caller's rng.

    The manifest name ``generated:<category>:seed=<s>`` is enough to regenerate the texture:
    ``generate_texture(category, size, np.random.default_rng(s))``.
    """

    def __init__(self, size: int = 512):
        self.size = size

    def sample(self, rng: np.random.Generator) -> tuple[str, np.ndarray]:
        category = DTD_CATEGORIES[int(rng.integers(len(DTD_CATEGORIES)))]
        seed = int(rng.integers(0, 2**31 - 1))
        return f"generated:{category}:seed={seed}", generate_texture(category, self.size, np.random.default_rng(seed))


_MAGIC = (b"\xff\xd8\xff", b"\x89PNG\r\n\x1a\n", b"BM", b"II*\x00", b"MM\x00*")


class FolderTextures:
    """Textures from a folder of the user's images (searched recursively), e.g. a DTD copy's ``dtd/images``.

    Validation happens at construction so that a capture fails before it writes anything: the folder must
    exist, be a folder, and hold at least one ``.jpg/.jpeg/.png/.bmp/.tif(f)`` file (hidden files and folders,
    whose names start with a dot, are ignored), and every such file must
    start with its format's signature (a cheap header check: reading a few bytes of each of DTD's 5,640
    files takes well under a second, where decoding them all would take a minute). A file that passes the
    check but still fails to decode when drawn raises :class:`MonitorgenError` naming it then.
    Files are sorted, so the same seed draws the same files.
    """

    def __init__(self, root: str | Path, size: int = 512):
        root = Path(root)
        if not root.exists():
            raise MonitorgenError(f"texture dir {root}: does not exist")
        if not root.is_dir():
            raise MonitorgenError(f"texture dir {root}: is not a directory")
        files = sorted(
            p for p in root.rglob("*")
            if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()
            # hidden entries (macOS "._x.jpg" resource forks, ".thumbnails/") are not the user's images
            and not any(part.startswith(".") for part in p.relative_to(root).parts)
        )
        if not files:
            raise MonitorgenError(f"texture dir {root}: holds no images ({', '.join(IMAGE_SUFFIXES)})")
        for path in files:
            try:
                with open(path, "rb") as f:
                    head = f.read(8)
            except OSError as e:
                raise MonitorgenError(f"texture {path}: cannot be read ({e.strerror})") from None
            if not head.startswith(_MAGIC):
                raise MonitorgenError(f"texture {path}: not a readable image (no JPEG/PNG/BMP/TIFF header)")
        self.root = root
        self.files = files
        self.size = size

    def __len__(self) -> int:
        return len(self.files)

    def sample(self, rng: np.random.Generator) -> tuple[str, np.ndarray]:
        path = self.files[int(rng.integers(len(self.files)))]
        data = np.fromfile(str(path), dtype=np.uint8)
        image = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
        if image is None:
            raise MonitorgenError(f"texture {path}: not a readable image")
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
        return f"dir:{path.relative_to(self.root).as_posix()}", fit_texture(image, self.size)


def texture_source(texture_dir: Path | None, size: int) -> GeneratedTextures | FolderTextures:
    """The generator when ``texture_dir`` is None, else the (validated) folder."""
    return GeneratedTextures(size) if texture_dir is None else FolderTextures(texture_dir, size)


def _main(argv: list[str] | None = None) -> int:
    import argparse

    from .io import write_image
    from .sheet import contact_sheet

    parser = argparse.ArgumentParser(description="Contact sheet of all 47 generated texture families.")
    parser.add_argument("--out", type=Path, default=Path("textures_sheet.png"))
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--per-family", type=int, default=1, help="textures per family")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    tiles = [(name, generate_texture(name, args.size, rng)) for name in DTD_CATEGORIES for _ in range(args.per_family)]
    sheet = contact_sheet(tiles, columns=8, tile=200)
    write_image(args.out, sheet, jpeg_quality=85)  # (used when --out ends in .jpg)
    print(f"wrote {args.out} ({len(tiles)} textures)")
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
