"""The irregular texture families: noise fields (blotches, fibres, marble, smears, stains, strata, swirls,
veins, wrinkles), cellular ones (cracks, crystals, freckles, honeycomb, pits, pores) and drawn shapes
(bubbles, paisley, sprinkles), each made of :mod:`monitorgen.textures.noise`'s fields and
:mod:`monitorgen.textures.colour`'s colours. Each family returns float32 RGB (size x size x 3, nominally in
[0, 1]) before the finish.
"""

from __future__ import annotations

import cv2
import numpy as np

from .colour import by_lightness, fill, mix, palette, pick, ramp, tint
from .noise import (
    F32, TAU, draw_seed, frac, hash01, lattice, noise_field, rotated, round_half_up, shade, smoothstep, uv_grid,
)
from .registry import FamilyTable

IRREGULAR = FamilyTable()
"""The noise, cellular and drawn families (:class:`~monitorgen.textures.registry.FamilyTable`)."""


@IRREGULAR.add("blotchy", "noise")
def _blotchy(size, rng):
    pal = palette(rng, 4)
    rgb = tint(fill(size, pal[0]), noise_field(rng, size, 8, octaves=3), 0.2)
    for k in range(1, int(rng.integers(2, 4))):
        n = noise_field(rng, size, rng.uniform(2.5, 7), octaves=4)
        th = rng.uniform(0.52, 0.66)
        rgb = mix(rgb, pal[k], smoothstep(th - 0.015, th + 0.015, n) * F32(rng.uniform(0.7, 1.0)))
    return rgb


@IRREGULAR.add("bubbly", "drawn")
def _bubbly(size, rng):
    pal = palette(rng, 3)
    bg = ramp(noise_field(rng, size, rng.uniform(1, 3), octaves=2), pal[:2])
    inner = np.zeros((size, size), F32)
    rim = np.zeros((size, size), F32)
    spec = np.zeros((size, size), F32)
    count = int(rng.integers(40, 220))
    radii = np.exp(rng.uniform(np.log(0.012), np.log(0.09), count)) * size
    centres = rng.uniform(0, size, (count, 2))
    for (x, y), r in zip(centres, np.sort(radii)[::-1]):
        c = (int(x * 16), int(y * 16))
        cv2.circle(inner, c, int(r * 16), 0.25 + 0.25 * rng.uniform(), -1, cv2.LINE_AA, 4)
        cv2.circle(rim, c, int(r * 16), 1.0, max(1, int(r * 0.12)), cv2.LINE_AA, 4)
        hc = (int((x - 0.4 * r) * 16), int((y - 0.4 * r) * 16))
        cv2.circle(spec, hc, max(16, int(r * 0.18 * 16)), 1.0, -1, cv2.LINE_AA, 4)
    rgb = mix(bg, pal[2], inner)
    rgb = mix(rgb, pal[2] * 1.2, rim * F32(0.8))
    return mix(rgb, np.ones(3, F32), spec * F32(0.85))


@IRREGULAR.add("bumpy", "noise")
def _bumpy(size, rng):
    pal = by_lightness(palette(rng, 3))
    if rng.uniform() < 0.5:
        d = noise_field(rng, size, rng.uniform(6, 18), kind="cellular", cell="distance", res=size // 2)
        h = np.sqrt(np.clip(F32(1) - d * d, 0, 1))  # rounded domes over the Voronoi cells
        h = cv2.GaussianBlur(h, (0, 0), 1.5 * size / 512)
    else:
        h = noise_field(rng, size, rng.uniform(6, 16), octaves=3)
    return ramp(h, pal) * shade(h, rng.uniform(0.4, 0.7), rng.uniform(0, 2 * np.pi))[..., None]


@IRREGULAR.add("cracked", "cellular")
def _cracked(size, rng):
    pal = by_lightness(palette(rng, 3))
    base = ramp(noise_field(rng, size, 6, octaves=4), pal[1:])
    edge = noise_field(rng, size, rng.uniform(4, 9), kind="cellular", cell="edge", warp=0.04, warp_freq=5,
                  res=size // 2, octaves=1)
    fine = noise_field(rng, size, rng.uniform(14, 24), kind="cellular", cell="edge", warp=0.02, warp_freq=12,
                  res=size // 2)
    crack = np.maximum(smoothstep(0.07, 0.01, edge), F32(0.7) * smoothstep(0.05, 0.0, fine))
    return mix(base, pal[0] * 0.25, crack)


@IRREGULAR.add("crystalline", "cellular")
def _crystalline(size, rng):
    pal = palette(rng, 4)
    seed_state = draw_seed(rng)
    freq = rng.uniform(4, 10)
    facets = noise_field(np.random.default_rng(seed_state), size, freq, kind="cellular", cell="value", res=size // 2)
    dist = noise_field(np.random.default_rng(seed_state), size, freq, kind="cellular", cell="distance", res=size // 2)
    edge = noise_field(np.random.default_rng(seed_state), size, freq, kind="cellular", cell="edge", res=size // 2)
    rgb = ramp(facets, pal) * (F32(0.65) + F32(0.5) * (F32(1) - dist))[..., None]
    return mix(rgb, np.ones(3, F32), smoothstep(0.05, 0.0, edge) * F32(0.6))


@IRREGULAR.add("fibrous", "noise")
def _fibrous(size, rng):
    pal = by_lightness(palette(rng, 3))
    ang = rng.uniform(0, np.pi)
    t = np.zeros((size, size), F32)
    for k in range(3):
        f = noise_field(rng, size, rng.uniform(3, 6), angle=ang + rng.uniform(-0.25, 0.25), stretch=rng.uniform(12, 25),
                   warp=0.05, warp_freq=2.0, res=size // 2)
        t = np.maximum(t, np.abs(f - F32(0.5)) * F32(2)) if k else f
    return ramp(t, pal)


@IRREGULAR.add("flecked", "noise")
def _flecked(size, rng):
    pal = palette(rng, 4)
    rgb = ramp(noise_field(rng, size, 3, octaves=3), pal[:2])
    for k in (2, 3):
        n = noise_field(rng, size, rng.uniform(40, 90), kind="simplex", res=size)
        th = rng.uniform(0.78, 0.9)
        rgb = mix(rgb, pal[k], smoothstep(th, th + 0.03, n))
    return rgb


@IRREGULAR.add("freckled", "cellular")
def _freckled(size, rng):
    pal = by_lightness(palette(rng, 3))
    skin = pal[2] * 0.5 + 0.45
    rgb = tint(fill(size, skin), noise_field(rng, size, 4, octaves=3), 0.15)
    s = draw_seed(rng)
    freq = rng.uniform(18, 35)
    d = noise_field(np.random.default_rng(s), size, freq, kind="cellular", cell="distance", normalise=False,
                    res=size // 2)
    cv = noise_field(np.random.default_rng(s), size, freq, kind="cellular", cell="value", normalise=False,
                     res=size // 2)
    d = (d + F32(1)) + F32(0.15) * (noise_field(rng, size, freq * 3) - F32(0.5))
    radius = np.clip((cv + F32(1)) * F32(0.5) - F32(0.35), 0, 1) * F32(0.5)
    spot = smoothstep(0.0, 0.04, radius - d) * F32(rng.uniform(0.5, 0.85))
    return mix(rgb, skin * np.array([0.62, 0.42, 0.3], F32) + pal[0] * 0.1, spot)


@IRREGULAR.add("honeycombed", "cellular")
def _honeycombed(size, rng):
    pal = by_lightness(palette(rng, 3))
    a, b = rotated(size, rng.uniform(0, np.pi / 3))
    n = F32(rng.uniform(4, 12))
    x, y = a * n, b * n
    sq3 = F32(np.sqrt(3.0))
    # nearest centre of two rectangular lattices (1 x sqrt3, the second offset by half) = hexagonal lattice
    ax, ay = x - round_half_up(x), y - sq3 * round_half_up(y / sq3)
    bx, by = x - F32(0.5) - round_half_up(x - F32(0.5)), y - sq3 / 2 - sq3 * round_half_up((y - sq3 / 2) / sq3)
    use_a = ax * ax + ay * ay < bx * bx + by * by
    qx, qy = np.where(use_a, ax, bx), np.where(use_a, ay, by)
    cx, cy = x - qx, y - qy
    qx, qy = np.abs(qx), np.abs(qy)
    hexd = np.maximum(qx, qx * F32(0.5) + qy * (sq3 / 2)) * F32(2)  # 1 on the cell wall
    wall = smoothstep(0.82, 0.9, hexd)
    cell = hash01(round_half_up(cx * 2), round_half_up(cy * 4), draw_seed(rng))
    cells = mix(fill(size, pal[1]), pal[2], cell * F32(0.5)) * (F32(0.55) + F32(0.45) * hexd)[..., None]
    return mix(cells, pal[0] * 0.5 + 0.5 * pal[2], wall)


@IRREGULAR.add("lacelike", "noise")
def _lacelike(size, rng):
    pal = by_lightness(palette(rng, 2))
    bg = tint(fill(size, pal[0] * 0.6), noise_field(rng, size, 3, octaves=2), 0.2)
    lace_col = pal[1] * 0.3 + 0.7
    ridge = np.abs(noise_field(rng, size, rng.uniform(5, 10), octaves=2, warp=0.03, warp_freq=4) - F32(0.5))
    lines = smoothstep(0.035, 0.012, ridge)
    a, b = rotated(size, rng.uniform(0, np.pi))
    i, j, x, y = lattice(a, b, rng.uniform(4, 8), 0.5)
    r = np.sqrt(x * x + y * y)
    petals = F32(0.28) + F32(0.06) * np.cos(np.arctan2(y, x) * F32(int(rng.integers(5, 9))))
    rings = smoothstep(0.05, 0.02, np.abs(r - petals)) + smoothstep(0.08, 0.05, r)
    mesh_n = rng.uniform(40, 70)
    mesh = smoothstep(0.36, 0.44, np.maximum(np.abs(frac(a * F32(mesh_n)) - F32(0.5)),
                                              np.abs(frac(b * F32(mesh_n)) - F32(0.5))))
    lace = np.clip(lines + rings + F32(0.7) * mesh, 0, 1)
    return mix(bg, lace_col, lace * F32(0.92))


@IRREGULAR.add("marbled", "noise")
def _marbled(size, rng):
    pal = by_lightness(palette(rng, 3))
    a, _ = rotated(size, rng.uniform(0, np.pi))
    turb = noise_field(rng, size, rng.uniform(2, 4), octaves=5, warp=0.3, warp_freq=1.5)
    t = F32(0.5) + F32(0.5) * np.sin(TAU * (a * F32(rng.uniform(1, 4)) + F32(rng.uniform(1.5, 3.5)) * turb))
    t = t ** F32(rng.uniform(0.3, 0.7))  # wide light stone, thin dark veins
    return ramp(t, pal)


@IRREGULAR.add("matted", "noise")
def _matted(size, rng):
    pal = by_lightness(palette(rng, 3))
    t = np.zeros((size, size), F32)
    for _ in range(4):
        f = noise_field(rng, size, rng.uniform(4, 8), angle=rng.uniform(0, np.pi), stretch=rng.uniform(5, 10),
                   warp=0.12, warp_freq=3, res=size // 2)
        t = np.maximum(t, smoothstep(0.1, 0.0, np.abs(f - F32(0.5))) * F32(rng.uniform(0.5, 1.0)))
    base = noise_field(rng, size, 6, octaves=3)
    return ramp(np.clip(F32(0.6) * base + F32(0.5) * t, 0, 1), pal)


@IRREGULAR.add("paisley", "drawn")
def _paisley(size, rng):
    pal = palette(rng, 5)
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
    return canvas.astype(F32) * F32(1 / 255)


@IRREGULAR.add("pitted", "cellular")
def _pitted(size, rng):
    pal = by_lightness(palette(rng, 2))
    s = draw_seed(rng)
    freq = rng.uniform(8, 22)
    d = noise_field(np.random.default_rng(s), size, freq, kind="cellular", cell="distance", normalise=False,
                    res=size // 2)
    cv = noise_field(np.random.default_rng(s), size, freq, kind="cellular", cell="value", normalise=False,
                     res=size // 2)
    d = d + F32(1) + F32(0.12) * noise_field(rng, size, freq * 2.5)
    radius = np.clip(cv * F32(0.5) + F32(0.1), 0, 1) * F32(0.6)  # pits of varied size, some cells none
    depth = np.clip(F32(1) - d / (radius + F32(1e-3)), 0, 1) * (radius > 0.02)
    h = -depth * depth
    surface = tint(fill(size, pal[1]), noise_field(rng, size, 8, octaves=4), 0.3)
    relief = shade(h, 0.6, rng.uniform(0, 2 * np.pi))
    return mix(surface, pal[0] * 0.5, depth * F32(0.6)) * relief[..., None]


@IRREGULAR.add("porous", "cellular")
def _porous(size, rng):
    pal = by_lightness(palette(rng, 3))
    rgb = ramp(noise_field(rng, size, 8, octaves=4), pal[1:])
    for freq, th in ((rng.uniform(8, 16), rng.uniform(0.22, 0.35)), (rng.uniform(25, 50), rng.uniform(0.2, 0.3))):
        d = noise_field(rng, size, freq, kind="cellular", cell="distance", jitter=1.0, res=size // 2, warp=0.01,
                   warp_freq=freq)
        pore = smoothstep(th, th * 0.6, d)
        rgb = mix(rgb, pal[0] * 0.35, pore * (F32(0.6) + F32(0.4) * (F32(1) - d / F32(th)).clip(0, 1)))
    return rgb


@IRREGULAR.add("potholed", "noise")
def _potholed(size, rng):
    pal = by_lightness(palette(rng, 3))
    grey = np.full(3, rng.uniform(0.3, 0.6), F32) * 0.7 + pal[1] * 0.3
    asphalt = tint(fill(size, grey), noise_field(rng, size, 120, kind="value", res=size // 2), 0.5)
    asphalt = tint(asphalt, noise_field(rng, size, 5, octaves=3), 0.3)
    n = noise_field(rng, size, rng.uniform(1.5, 3.5), octaves=4, warp=0.05, warp_freq=6)
    th = F32(rng.uniform(0.62, 0.75))
    hole = smoothstep(th, th + 0.02, n)
    rim = np.exp(-(((n - th) / F32(0.02)) ** 2))
    inside = tint(fill(size, pal[0] * 0.45), noise_field(rng, size, 30, octaves=2), 0.4)
    rgb = mix(asphalt, inside, hole)
    return mix(rgb, grey * 1.3, rim * F32(0.5))


@IRREGULAR.add("smeared", "noise")
def _smeared(size, rng):
    pal = palette(rng, 4)
    ang = rng.uniform(0, np.pi)
    t = noise_field(rng, size, rng.uniform(1.5, 3), octaves=3, angle=ang, stretch=rng.uniform(3, 8), warp=0.15,
               warp_freq=1.5)
    streak = noise_field(rng, size, 2, angle=ang, stretch=30, res=size // 2)
    return ramp(np.clip(t + F32(0.15) * (streak - F32(0.5)), 0, 1), pal)


@IRREGULAR.add("sprinkled", "drawn")
def _sprinkled(size, rng):
    pal = palette(rng, 6)
    canvas = np.clip(tint(fill(size, pal[0]), noise_field(rng, size, 6, octaves=2), 0.2) * 255, 0, 255).astype(np.uint8)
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
    return canvas.astype(F32) * F32(1 / 255)


@IRREGULAR.add("stained", "noise")
def _stained(size, rng):
    pal = palette(rng, 4)
    rgb = tint(fill(size, pal[0] * 0.4 + 0.55), noise_field(rng, size, 20, octaves=3), 0.12)
    for k in range(1, int(rng.integers(2, 5))):
        n = noise_field(rng, size, rng.uniform(1.5, 4), octaves=4, warp=0.05, warp_freq=4)
        th = F32(rng.uniform(0.6, 0.75))
        inside = smoothstep(th, th + 0.01, n) * F32(rng.uniform(0.2, 0.5))
        ring = np.exp(-(((n - th) / F32(0.012)) ** 2)) * F32(0.6)  # coffee-ring rim where the stain dried
        rgb = mix(rgb, pal[k] * 0.7, np.clip(inside + ring, 0, 1))
    return rgb


@IRREGULAR.add("stratified", "noise")
def _stratified(size, rng):
    pal = palette(rng, 5)
    a, b = rotated(size, rng.uniform(-0.35, 0.35) + rng.choice([0, np.pi / 2]))
    b = b + F32(rng.uniform(0.03, 0.12)) * noise_field(rng, size, rng.uniform(0.8, 2), octaves=3)
    edges = np.cumsum(rng.exponential(0.05, 80)) - 1.0  # layer boundaries of random thickness
    layer = np.searchsorted(edges, b.ravel()).reshape(size, size)
    order = rng.integers(0, len(pal), 81)
    rgb = pick(order[layer], pal)
    streak = noise_field(rng, size, 4, angle=0.0, stretch=12, res=size // 2)
    return tint(rgb, streak, 0.35)


@IRREGULAR.add("swirly", "noise")
def _swirly(size, rng):
    pal = palette(rng, 4)
    u, v = uv_grid(size)
    x, y = u - F32(0.5), v - F32(0.5)
    for _ in range(int(rng.integers(2, 6))):  # twist the plane around a few vortices
        cx, cy = rng.uniform(-0.4, 0.4, 2)
        dx, dy = x - F32(cx), y - F32(cy)
        sigma = rng.uniform(0.1, 0.3)
        turn = F32(rng.uniform(2, 6) * rng.choice([-1, 1])) * np.exp(-(dx * dx + dy * dy) / F32(sigma * sigma))
        c, s = np.cos(turn), np.sin(turn)
        x, y = F32(cx) + dx * c - dy * s, F32(cy) + dx * s + dy * c
    t = F32(0.5) + F32(0.5) * np.sin(TAU * (x * F32(rng.uniform(3, 8))))
    return ramp(t, pal)


@IRREGULAR.add("veined", "noise")
def _veined(size, rng):
    pal = by_lightness(palette(rng, 3))
    base = ramp(noise_field(rng, size, 4, octaves=3), pal[1:])
    veins = np.zeros((size, size), F32)
    for freq, width in ((rng.uniform(2, 4), 0.03), (rng.uniform(6, 10), 0.015)):
        r = np.abs(noise_field(rng, size, freq, octaves=3, warp=0.08, warp_freq=3) - F32(0.5))
        veins = np.maximum(veins, smoothstep(width, width * 0.2, r))
    return mix(base, pal[0] * 0.6, veins * F32(0.85))


@IRREGULAR.add("wrinkled", "noise")
def _wrinkled(size, rng):
    pal = by_lightness(palette(rng, 2))
    ang = rng.uniform(0, np.pi)
    h = np.zeros((size, size), F32)
    for k in range(3):
        f = noise_field(rng, size, rng.uniform(3, 8), octaves=2, fractal="ridged", angle=ang + rng.uniform(-0.6, 0.6),
                   stretch=rng.uniform(1.5, 4), warp=0.05, warp_freq=2)
        h += f * F32(0.5**k)
    h *= F32(1 / 1.75)
    return ramp(F32(0.3) + F32(0.5) * h, pal) * shade(h, 0.7, rng.uniform(0, 2 * np.pi))[..., None]
