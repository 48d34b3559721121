"""The periodic texture families: stripes, checks, grids, lattices of dots, studs and holes, weaves and knits,
braids, pleats, scales, spirals and webs (the DTD categories whose pattern repeats), each made of
:mod:`monitorgen.textures.noise`'s coordinates and profiles and :mod:`monitorgen.textures.colour`'s colours.
Each family returns float32 RGB (size x size x 3, nominally in [0, 1]) before the finish.
"""

from __future__ import annotations

import cv2
import numpy as np

from .colour import by_lightness, fill, mix, palette, pick, ramp, tint
from .noise import (
    F32, TAU, draw_seed, frac, hash01, lattice, noise_field, parity, pixel, rotated, round_half_up, shade, smoothstep,
    uv_grid,
)
from .registry import FamilyTable

PERIODIC = FamilyTable()
"""The periodic families (:class:`~monitorgen.textures.registry.FamilyTable`)."""


@PERIODIC.add("banded", "periodic")
def _banded(size, rng):
    a, _ = rotated(size, rng.uniform(0, np.pi))
    n = rng.uniform(1.5, 5.0)
    pal = palette(rng, int(rng.integers(3, 6)))
    s = a * F32(n) + F32(0.15) * noise_field(rng, size, rng.uniform(1, 3), octaves=2)
    s = s + F32(rng.uniform(0, 10))
    order = rng.integers(0, len(pal), 64)
    rgb = pick(order[np.floor(s).astype(np.int64) % 64], pal)
    return tint(rgb, noise_field(rng, size, rng.uniform(6, 30), octaves=3, stretch=4, angle=0), 0.25)


@PERIODIC.add("braided", "periodic")
def _braided(size, rng):
    a, b = rotated(size, rng.uniform(0, np.pi))
    n = rng.uniform(2.5, 6)
    pal = palette(rng, 3)
    col = a * F32(n)
    x = frac(col) - F32(0.5)  # across a braid, -0.5..0.5
    # a braid is a column of diagonal lobes leaning left on one half and right on the other, the halves
    # offset by half a lobe: the strands cross over the centre line alternately
    right = (x > 0).astype(F32)
    s = b * F32(2.2 * n) + np.abs(x) * F32(1.6) + F32(0.5) * right + F32(0.5) * parity(np.floor(col))
    t = frac(s)
    lobe = np.sqrt(np.clip(F32(1) - (F32(2) * t - F32(1)) ** 2, 0, 1))
    lobe = lobe * np.sqrt(np.clip(F32(1) - (F32(2) * np.abs(x)) ** 4, 0, 1))  # rounded braid sides
    strand = pick(np.floor(s) + right, pal[1:])
    fibre = noise_field(rng, size, n * 4, angle=np.pi / 4, stretch=4, res=size // 2)
    rgb = tint(strand, fibre, 0.3) * (F32(0.25) + F32(0.75) * lobe)[..., None]
    return mix(rgb, pal[0] * 0.3, smoothstep(0.2, 0.0, lobe))


@PERIODIC.add("chequered", "periodic")
def _chequered(size, rng):
    ang = rng.choice([0.0, np.pi / 4, rng.uniform(0, np.pi / 2)])
    a, b = rotated(size, ang)
    n = rng.uniform(3, 14)
    if rng.uniform() < 0.4:  # a cloth or floor is rarely perfectly flat
        w = noise_field(rng, size, 1.5, octaves=2) - F32(0.5)
        a, b = a + F32(0.03) * w, b - F32(0.03) * w
    square = parity(np.floor(a * F32(n)) + np.floor(b * F32(n)))
    pal = palette(rng, 2)
    return tint(pick(square, pal), noise_field(rng, size, 20, octaves=2), 0.15)


@PERIODIC.add("cobwebbed", "periodic")
def _cobwebbed(size, rng):
    pal = by_lightness(palette(rng, 3, min_contrast=0.3))
    u, v = uv_grid(size)
    cx, cy = rng.uniform(0.25, 0.75, 2)
    dx, dy = u - F32(cx), v - F32(cy)
    r = np.sqrt(dx * dx + dy * dy) + F32(1e-4)
    theta = np.arctan2(dy, dx)
    spokes = int(rng.integers(12, 28))
    wob = noise_field(rng, size, 3, octaves=2) - F32(0.5)
    sa = frac(theta * F32(spokes / (2 * np.pi)) + F32(0.15) * wob)
    d_spoke = np.abs(sa - F32(0.5)) * r * F32(2 * np.pi / spokes)
    ring_f = rng.uniform(14, 30)
    # the spiral thread sags between spokes: its radius bulges with the angular position
    sr = r * F32(ring_f) + F32(0.35) * np.abs(F32(2) * sa - F32(1)) + theta * F32(1 / (2 * np.pi))
    d_ring = np.abs(frac(sr) - F32(0.5)) / F32(ring_f)
    px = F32(1.6 * pixel(size))
    web = np.maximum(np.exp(-((d_spoke / px) ** 2)), np.exp(-((d_ring / px) ** 2)) * smoothstep(0.02, 0.06, r))
    web = web * smoothstep(0.65, 0.35, r) * F32(0.9)
    bg = ramp(noise_field(rng, size, 2, octaves=3), pal[:2] * 0.5)
    return mix(bg, pal[2] * 0.4 + 0.6, web)


@PERIODIC.add("crosshatched", "periodic")
def _crosshatched(size, rng):
    pal = by_lightness(palette(rng, 2, min_contrast=0.35))
    # the hand's shading technique: the darker a region, the more layers of hatching cross in it
    tone = noise_field(rng, size, rng.uniform(1.5, 3.5), octaves=3)
    ink = np.zeros((size, size), F32)
    n = rng.uniform(25, 60)
    base_ang = rng.uniform(0, np.pi)
    layers = int(rng.integers(2, 5))
    for k in range(layers):
        a, b = rotated(size, base_ang + k * np.pi / layers + rng.uniform(-0.15, 0.15))
        s = a * F32(n * rng.uniform(0.85, 1.2)) + F32(0.12) * noise_field(rng, size, 4)
        d = np.abs(frac(s) - F32(0.5)) / F32(n)
        line = np.exp(-((d / F32(rng.uniform(0.9, 1.8) * pixel(size))) ** 2))
        # strokes have ends: break each hatch line into dashes along its length
        dash = smoothstep(0.3, 0.45, noise_field(rng, size, 10, angle=base_ang + k * np.pi / layers, stretch=0.25))
        ink = np.maximum(ink, line * dash * smoothstep(k / layers - 0.05, k / layers + 0.05, tone))
    paper = tint(fill(size, pal[1]), noise_field(rng, size, 30, octaves=2), 0.1)
    return mix(paper, pal[0] * 0.5, ink * F32(0.9))


def _dots(size, rng, n, radius, row_offset, jitter):
    pal = palette(rng, int(rng.integers(2, 4)), min_contrast=0.3)
    a, b = rotated(size, rng.choice([0.0, np.pi / 4, rng.uniform(0, np.pi)]))
    i, j, x, y = lattice(a, b, n, row_offset)
    salt = draw_seed(rng)
    x = x + F32(jitter) * (hash01(i, j, salt) - F32(0.5))
    y = y + F32(jitter) * (hash01(i, j, salt + 1) - F32(0.5))
    r = F32(radius) * (F32(1) + F32(0.3 * jitter) * (hash01(i, j, salt + 2) - F32(0.5)))
    d = np.sqrt(x * x + y * y)
    aa = F32(n * pixel(size))
    dot = smoothstep(0.0, 1.0, (r - d) / aa + F32(0.5))
    colour = pick(np.floor(hash01(i, j, salt + 3) * (len(pal) - 1)) + 1, pal[1:]) if len(pal) > 2 \
        else pal[1]
    return mix(tint(fill(size, pal[0]), noise_field(rng, size, 12, octaves=2), 0.12), colour, dot)


@PERIODIC.add("dotted", "periodic")
def _dotted(size, rng):
    return _dots(size, rng, rng.uniform(12, 35), rng.uniform(0.1, 0.2), rng.choice([0.0, 0.5]),
                 rng.choice([0.0, 0.0, 0.4]))


@PERIODIC.add("polka-dotted", "periodic")
def _polka_dotted(size, rng):
    return _dots(size, rng, rng.uniform(3, 9), rng.uniform(0.22, 0.36), rng.choice([0.5, 0.5, 0.0]), 0.0)


@PERIODIC.add("frilly", "periodic")
def _frilly(size, rng):
    a, b = rotated(size, rng.uniform(-0.3, 0.3) + rng.choice([0, np.pi / 2]))
    pal = palette(rng, 3)
    rows = rng.uniform(2.5, 6)
    k = rng.uniform(6, 14)  # folds per unit width
    s = b * F32(rows)
    row = np.floor(s)
    t = s - row  # 0 at the top of a ruffle, 1 at its hem
    phase = TAU * (a * F32(k) + row * F32(0.37))
    # the hem is scalloped: it hangs lower on each fold's crest; below it, the shadow on the next ruffle
    hem = F32(0.8) + F32(0.16) * np.abs(np.sin(phase * F32(0.5)))
    folds = F32(0.65) + F32(0.35) * np.cos(phase) * (F32(0.3) + F32(0.7) * t)  # folds open toward the hem
    under = smoothstep(0.0, 0.06, t - hem)
    light = folds * (F32(1) - F32(0.65) * under) * (F32(0.6) + F32(0.4) * np.sqrt(np.minimum(t / hem, 1)))
    return pick(row, pal) * light[..., None]


@PERIODIC.add("gauzy", "periodic")
def _gauzy(size, rng):
    pal = palette(rng, 3, min_contrast=0.25)
    a, b = rotated(size, rng.uniform(0, np.pi))
    fold = noise_field(rng, size, rng.uniform(1, 2.5), octaves=2)
    a = a + F32(0.05) * fold
    b = b + F32(0.03) * noise_field(rng, size, 2, octaves=2)
    n = rng.uniform(30, 70)
    px = F32(1.6 * n / size)
    warp_t = np.exp(-(((frac(a * F32(n)) - F32(0.5)) / px) ** 2))
    weft_t = np.exp(-(((frac(b * F32(n)) - F32(0.5)) / px) ** 2))
    threads = np.maximum(warp_t, weft_t)
    behind = ramp(noise_field(rng, size, 2, octaves=2), pal[:2] * 0.7)
    # a sheer veil: the thin cloth lets what is behind show through, more so where it is stretched thin
    veil = F32(rng.uniform(0.15, 0.35)) + F32(0.35) * fold
    cloth = mix(behind, pal[2], veil)
    return mix(cloth, pal[2] * 0.6 + 0.4, threads * F32(rng.uniform(0.45, 0.75)) * (F32(0.5) + fold))


@PERIODIC.add("grid", "periodic")
def _grid(size, rng):
    pal = palette(rng, 3, min_contrast=0.3)
    a, b = rotated(size, rng.choice([0.0, rng.uniform(-0.3, 0.3), np.pi / 4]))
    n = rng.uniform(4, 16)
    w = F32(rng.uniform(0.8, 4.0) * n / size)
    da = np.abs(frac(a * F32(n)) - F32(0.5))
    db = np.abs(frac(b * F32(n)) - F32(0.5))
    line = smoothstep(0.5 - w, 0.5 - w + 1.5 * n / size, np.maximum(da, db))
    rgb = mix(tint(fill(size, pal[0]), noise_field(rng, size, 10, octaves=2), 0.15), pal[1], line)
    if rng.uniform() < 0.5:  # a finer sub-grid, as on graph paper
        m = n * int(rng.integers(4, 6))
        fine = smoothstep(0.5 - 0.9 * m / size, 0.5, np.maximum(np.abs(frac(a * F32(m)) - F32(0.5)),
                                                                np.abs(frac(b * F32(m)) - F32(0.5))))
        rgb = mix(rgb, pal[2], fine * F32(0.5))
    return rgb


@PERIODIC.add("grooved", "periodic")
def _grooved(size, rng):
    pal = by_lightness(palette(rng, 2))
    a, _ = rotated(size, rng.uniform(0, np.pi))
    n = rng.uniform(6, 25)
    s = a * F32(n) + F32(0.25) * noise_field(rng, size, 1.5, octaves=2)
    phase = TAU * s
    profile = np.abs(np.sin(phase * F32(0.5)))  # rounded ridges with sharp groove bottoms
    shade = F32(1) + F32(0.45) * np.cos(phase * F32(0.5)) * np.sign(np.sin(phase * F32(0.5)))
    rgb = ramp(profile, pal)
    return tint(rgb, noise_field(rng, size, 20, octaves=3), 0.2) * shade[..., None]


def _weave(size, rng, n, width, group, gap_colour_dark):
    pal = palette(rng, 3)
    a, b = rotated(size, rng.choice([0.0, np.pi / 4, rng.uniform(0, np.pi)]))
    sa, sb = a * F32(n), b * F32(n)
    ia, ib = np.floor(sa), np.floor(sb)
    xa, xb = sa - ia - F32(0.5), sb - ib - F32(0.5)  # position across a thread of each family
    on_a = np.abs(xa) < F32(width / 2)  # inside a vertical (warp) thread
    on_b = np.abs(xb) < F32(width / 2)
    warp_over = parity(np.floor(ia / group) + np.floor(ib / group)) == 0
    show_a = on_a & (warp_over | ~on_b)
    show_b = on_b & ~show_a
    # a thread is a cylinder: darker at its edges; dips where it passes under the other family
    cyl_a = np.sqrt(np.clip(F32(1) - (xa / F32(width / 2)) ** 2, 0, 1))
    cyl_b = np.sqrt(np.clip(F32(1) - (xb / F32(width / 2)) ** 2, 0, 1))
    dip_a = F32(0.75) + F32(0.25) * np.cos(TAU * (sb / F32(2 * group)))
    dip_b = F32(0.75) + F32(0.25) * np.cos(TAU * (sa / F32(2 * group)))
    fibre_a = noise_field(rng, size, n / 2, angle=np.pi / 2, stretch=8, res=size // 2)
    fibre_b = noise_field(rng, size, n / 2, angle=0.0, stretch=8, res=size // 2)
    # one colour index and one brightness per pixel: warp thread, weft thread or the gap between threads
    which = np.where(show_a, F32(0), np.where(show_b, F32(1), F32(2)))
    light_a = cyl_a * dip_a * (F32(0.825) + F32(0.35) * fibre_a)
    light_b = cyl_b * dip_b * (F32(0.825) + F32(0.35) * fibre_b)
    light = np.where(show_a, light_a, np.where(show_b, light_b, F32(1)))
    gap = pal[2] * (0.25 if gap_colour_dark else 1.0)
    return pick(which, np.stack([pal[0], pal[1], gap])) * light[..., None]


@PERIODIC.add("woven", "periodic")
def _woven(size, rng):
    return _weave(size, rng, rng.uniform(10, 40), rng.uniform(0.85, 1.0), int(rng.choice([1, 1, 2, 3])), True)


@PERIODIC.add("interlaced", "periodic")
def _interlaced(size, rng):
    return _weave(size, rng, rng.uniform(3, 9), rng.uniform(0.45, 0.75), 1, rng.uniform() < 0.5)


@PERIODIC.add("knitted", "periodic")
def _knitted(size, rng):
    pal = palette(rng, 2)
    a, b = rotated(size, rng.uniform(-0.3, 0.3) + rng.choice([0.0, np.pi]))
    n = rng.uniform(8, 20)
    x = frac(a * F32(n)) - F32(0.5)
    y0 = frac(b * F32(n * 1.3)) - F32(0.5)
    # stockinette: each stitch is a V of two slanted legs, each leg reaching into the row below
    tilt = np.deg2rad(rng.uniform(22, 32))
    e1 = (F32(np.sin(tilt)), F32(-np.cos(tilt)))  # along a leg, bottom to top (outward)
    px = np.abs(x) - F32(0.24)
    loop = np.zeros((size, size), F32)
    for off in (-1.0, 0.0, 1.0):
        yy = y0 + F32(off) - F32(0.25)
        along = px * e1[0] + yy * e1[1]
        across = px * -e1[1] + yy * e1[0]
        d = (across / F32(0.2)) ** 2 + (along / F32(0.62)) ** 2
        loop = np.maximum(loop, np.sqrt(np.clip(F32(1) - d, 0, 1)))
    fuzz = noise_field(rng, size, n * 3, octaves=2, res=size // 2)
    yarn = tint(fill(size, pal[0]), fuzz, 0.35) * (F32(0.2) + F32(0.8) * loop)[..., None]
    return mix(yarn, pal[1] * 0.2, smoothstep(0.12, 0.0, loop) * F32(0.5))


@PERIODIC.add("lined", "periodic")
def _lined(size, rng):
    pal = palette(rng, 2, min_contrast=0.3)
    a, _ = rotated(size, rng.choice([0.0, np.pi / 2, rng.uniform(0, np.pi)]))
    n = rng.uniform(8, 40)
    s = a * F32(n) + F32(rng.uniform(0, 0.6)) * noise_field(rng, size, 1.0)
    d = np.abs(frac(s) - F32(0.5)) / F32(n)
    w = F32(rng.uniform(0.5, 2.5) * pixel(size))
    line = smoothstep(w + pixel(size), w, d)
    paper = tint(fill(size, pal[0]), noise_field(rng, size, 16, octaves=3), 0.15)
    return mix(paper, pal[1], line * F32(rng.uniform(0.6, 1.0)))


@PERIODIC.add("meshed", "periodic")
def _meshed(size, rng):
    pal = palette(rng, 3)
    a, b = rotated(size, rng.uniform(0, np.pi))
    w = noise_field(rng, size, 1.5, octaves=2) - F32(0.5)
    a, b = a + F32(0.03) * w, b + F32(0.03) * w
    n = rng.uniform(5, 18)
    d = np.maximum(np.abs(frac(a * F32(n)) - F32(0.5)), np.abs(frac(b * F32(n)) - F32(0.5)))
    wire = F32(rng.uniform(0.06, 0.16))
    strand = np.clip((d - (F32(0.5) - wire)) / wire, 0, 1)
    behind = ramp(noise_field(rng, size, 3, octaves=2), pal[1:] * 0.6)
    net = fill(size, pal[0]) * (F32(0.5) + F32(0.5) * np.sin(strand * F32(np.pi)))[..., None]
    return mix(behind, net, smoothstep(0.0, 0.15, strand))


@PERIODIC.add("perforated", "periodic")
def _perforated(size, rng):
    pal = by_lightness(palette(rng, 3, min_contrast=0.3))
    a, b = rotated(size, rng.choice([0.0, np.pi / 4, rng.uniform(0, np.pi)]))
    n = rng.uniform(6, 22)
    i, j, x, y = lattice(a, b, n, rng.choice([0.5, 0.0]))
    r = np.sqrt(x * x + y * y)
    radius = F32(rng.uniform(0.18, 0.38))
    aa = F32(n * pixel(size))
    hole = smoothstep(-0.5, 0.5, (radius - r) / aa)
    light = rng.uniform(0, 2 * np.pi)
    bevel = (smoothstep(radius + 0.08, radius, r) * (x * F32(np.cos(light)) + y * F32(np.sin(light)))
             / (r + F32(1e-3)))
    plate = tint(fill(size, pal[1] * 0.7 + pal[2] * 0.3), noise_field(rng, size, 8, octaves=3), 0.2)
    plate = plate * (F32(1) + F32(0.3) * bevel)[..., None]
    return mix(plate, pal[0] * 0.3, hole)


@PERIODIC.add("pleated", "periodic")
def _pleated(size, rng):
    pal = palette(rng, 2)
    a, _ = rotated(size, rng.uniform(0, np.pi))
    n = rng.uniform(5, 16)
    s = a * F32(n) + F32(0.4) * noise_field(rng, size, 1.2, octaves=2)
    f = frac(s)
    cut = F32(rng.uniform(0.55, 0.8))
    # a sawtooth profile: a long lit face then a short face in shadow, with soft folds
    lit = np.where(f < cut, F32(1.0) - F32(0.25) * f / cut, F32(0.5) + F32(0.2) * (f - cut) / (F32(1) - cut))
    lit = cv2.GaussianBlur(lit, (0, 0), 1.2 * size / 512)
    fabric = ramp(noise_field(rng, size, 25, octaves=2, stretch=3, angle=0), pal)
    return fabric * lit[..., None]


@PERIODIC.add("scaly", "periodic")
def _scaly(size, rng):
    pal = palette(rng, 3)
    a, b = rotated(size, rng.uniform(0, 2 * np.pi))
    n = rng.uniform(5, 14)
    x, y = a * F32(n), b * F32(n)
    h, radius = F32(0.42), F32(0.62)  # row spacing and scale radius (in scale widths)
    j0 = np.floor(y / h)
    best_r = np.full((size, size), 2.0, F32)
    best_dy = np.zeros((size, size), F32)
    best_key = np.zeros((size, size), F32)  # i * 4096 + j of the scale on top
    for dj in (2, 1, 0, -1):  # upper rows overlap lower ones: the lower crescent of each scale shows
        j = j0 + F32(dj)
        off = F32(0.5) * parity(j)
        i = round_half_up(x - off)
        dx, dy = x - (i + off), y - j * h
        r = np.sqrt(dx * dx + dy * dy) / radius
        inside = r < 1
        best_r = np.where(inside, r, best_r)
        best_dy = np.where(inside, dy, best_dy)
        best_key = np.where(inside, i * F32(4096) + j, best_key)
    tone = hash01(best_key, best_key * 0, draw_seed(rng))
    light = (F32(0.6) + F32(0.4) * np.clip(best_dy / radius, 0, 1)) * (
        F32(1) - F32(0.6) * smoothstep(0.88, 1.0, best_r))
    return mix(fill(size, pal[1]), pal[2], tone) * light[..., None]


@PERIODIC.add("spiralled", "periodic")
def _spiralled(size, rng):
    pal = palette(rng, int(rng.integers(2, 4)))
    u, v = uv_grid(size)
    cx, cy = rng.uniform(0.3, 0.7, 2)
    dx, dy = u - F32(cx), v - F32(cy)
    r = np.sqrt(dx * dx + dy * dy) + F32(1e-4)
    theta = np.arctan2(dy, dx) * F32(1 / (2 * np.pi))
    arms = len(pal) * int(rng.integers(1, 3))  # a multiple of the colours: no seam where the angle wraps
    if rng.uniform() < 0.5:
        s = theta * F32(arms) + r * F32(rng.uniform(6, 20))  # Archimedean
    else:
        s = theta * F32(arms) + np.log(r) * F32(rng.uniform(1.5, 4))  # logarithmic
    stripe = np.floor(s)
    edge = F32(0.5) + F32(0.5) * np.cos(TAU * s)
    return pick(stripe, pal) * (F32(0.75) + F32(0.25) * edge)[..., None]


@PERIODIC.add("striped", "periodic")
def _striped(size, rng):
    a, _ = rotated(size, rng.uniform(0, np.pi))
    n = rng.uniform(4, 20)
    pal = palette(rng, int(rng.integers(2, 4)))
    s = a * F32(n) + F32(rng.uniform(0, 0.1)) * noise_field(rng, size, 1.5)
    if len(pal) == 2:
        stripe = (frac(s) < F32(rng.uniform(0.3, 0.7))).astype(F32)
    else:
        stripe = np.floor(s)
    return tint(pick(stripe, pal), noise_field(rng, size, 12, octaves=2), 0.12)


@PERIODIC.add("studded", "periodic")
def _studded(size, rng):
    pal = palette(rng, 3)
    a, b = rotated(size, rng.choice([0.0, np.pi / 4]))
    n = rng.uniform(4, 14)
    i, j, x, y = lattice(a, b, n, rng.choice([0.0, 0.5]))
    r = np.sqrt(x * x + y * y)
    radius = F32(rng.uniform(0.18, 0.34))
    z2 = np.clip(F32(1) - (r / radius) ** 2, 0, 1)
    stud = smoothstep(0.0, 0.08, z2)
    light = np.array([np.cos(rng.uniform(0, 2 * np.pi)), 0.0, 0.0], F32)
    light[1] = np.sqrt(1 - light[0] ** 2) * rng.choice([-1, 1])
    light = light * 0.6
    light[2] = 0.8
    nz = np.sqrt(z2)
    ndotl = (x / radius * light[0] + y / radius * light[1] + nz * light[2])
    spec = np.clip(ndotl, 0, 1) ** F32(24)
    metal = fill(size, pal[1] * 0.5 + 0.4) * np.clip(ndotl, 0.1, 1)[..., None] + spec[..., None]
    leather = tint(fill(size, pal[0]), noise_field(rng, size, 30, kind="cellular", cell="distance", res=size // 2), 0.3)
    return mix(leather, metal, stud)


@PERIODIC.add("waffled", "periodic")
def _waffled(size, rng):
    pal = palette(rng, 2)
    a, b = rotated(size, rng.choice([0.0, np.pi / 4, rng.uniform(0, np.pi / 2)]))
    n = rng.uniform(4, 12)
    x = np.abs(frac(a * F32(n)) - F32(0.5))
    y = np.abs(frac(b * F32(n)) - F32(0.5))
    wall = F32(rng.uniform(0.08, 0.15))
    h = smoothstep(0.5 - wall - 0.08, 0.5 - wall, np.maximum(x, y))
    h = cv2.GaussianBlur(h, (0, 0), 1.0)
    relief = shade(h, 0.55, rng.uniform(0, 2 * np.pi))
    return ramp(F32(0.35) + F32(0.65) * h, by_lightness(pal)) * relief[..., None]


@PERIODIC.add("zigzagged", "periodic")
def _zigzagged(size, rng):
    pal = palette(rng, int(rng.integers(2, 5)))
    a, b = rotated(size, rng.uniform(0, np.pi))
    k = rng.uniform(3, 10)
    tri = np.abs(frac(a * F32(k)) - F32(0.5)) * F32(2)
    s = b * F32(rng.uniform(5, 16)) + F32(rng.uniform(0.6, 2.0)) * tri
    return tint(pick(np.floor(s), pal), noise_field(rng, size, 10, octaves=2), 0.12)
