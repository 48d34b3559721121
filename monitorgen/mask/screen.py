"""Steps 2-3 of the pipeline: which pixels are screen, and the screen's own level behind the objects.

Owns the screen mask (:func:`screen_mask`: the paper's HSV segmentation of the quantised blue frame, checked
against the pair), the seed of the level fit (:func:`level_seed`, :func:`seed_from_half`), the level fit
itself (:func:`screen_level`) and glare past the blue frame's clip (:func:`clipped_screen`). Pure
numpy/OpenCV on the frames; no placed objects, no files. The opacity against the level is
:mod:`.opacity`'s.

Screen: the blue-hue clusters of the quantised blue frame whose saturation is at least
``screen_saturation_fraction`` x the screen's own (pixel-weighted) median, if the pair agrees: the pair
difference ``d = (I_blue - I_black)_B`` is at least ``envelope_fraction`` x its local upper envelope (a
smooth maximum over a window wider than any object), so a faint film in a screen cluster is not screen.

Level ``L = (S_blue - S_black)_B``: the normalised convolution ``blur(d m) / blur(m)`` over the seed
pixels ``m`` (Gaussian of ``sigma`` px at 1/4 resolution), grown for a few rounds by the cells whose
opacity against the current level, ``1 - d / L``, is below ``reject``: glare falls smoothly and joins ring
by ring, an object's edge is a step and never does.

Glare past the clip: glare adds the same light to both frames, so ``d`` cancels it until the blue frame's
blue channel reaches its clip ``C``; past it ``d = C - I_black``, which reads as opacity. Such pixels join
the seed (:func:`clipped_screen` says when a pixel is clipped screen and not an object's own light).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from . import steps
from .config import MaskConfig
from .opacity import _masked_median_levels, area_mean, median_unchecked, pair_difference
from .windows import disc


def screen_mask(blue_c: np.ndarray, black_b: np.ndarray, config: MaskConfig,
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Steps 2-3 on the closed blue frame ``blue_c`` and the closed black frame's blue channel ``black_b``:
    the screen mask at the segmentation's resolution (1/``screen_scale``) and at the frame's.

    Steps 2-3 run at 1/``screen_scale`` resolution: the screen mask only seeds the level fit (itself at
    1/4) and marks the non-screen pixels for step 5, so a quarter of the pixels give the same answer faster.
    """
    h, w = blue_c.shape[:2]
    f = max(1, config.screen_scale)
    blue_q = cv2.resize(blue_c, (w // f, h // f), interpolation=cv2.INTER_AREA) if f > 1 else blue_c
    black_q = cv2.resize(black_b, (w // f, h // f), interpolation=cv2.INTER_AREA) if f > 1 else black_b
    q = steps.quantise_colours(blue_q, config.clusters, rng, config.quantiser, config.kmeans_iterations,
                               config.kmeans_epsilon, config.histogram_bits)
    # HSV of the K cluster colours only (the point of quantising): the screen's own median saturation and
    # value are the pixel-weighted medians over the blue-hue clusters.
    hsv_c = cv2.cvtColor(np.clip(np.rint(q.centres), 0, 255).astype(np.uint8)[None], cv2.COLOR_RGB2HSV)[0]
    if len(q.centres) <= 256:  # pixels per cluster, as the histogram of 8-bit labels
        hist = cv2.calcHist([q.labels.astype(np.uint8)], [0], None, [256], [0, 256]).ravel()
        weight = np.rint(hist[: len(q.centres)]).astype(np.int64)
    else:
        weight = np.bincount(q.labels.ravel(), minlength=len(q.centres))
    lo, hi = config.screen_hue
    blue_hue = (hsv_c[:, 0] >= lo) & (hsv_c[:, 0] <= hi) & (weight > 0)
    d = cv2.subtract(cv2.extractChannel(blue_q, 2), black_q, dtype=cv2.CV_32F)
    if blue_hue.any():
        sat = _weighted_median(hsv_c[blue_hue, 1], weight[blue_hue])
        val = _weighted_median(hsv_c[blue_hue, 2], weight[blue_hue])
        screen = steps.hsv_segment(q, config.screen_hue, (int(config.screen_saturation_fraction * sat), 255),
                                   (int(config.screen_min_value_fraction * val), 255))
        # The pair must agree: a screen pixel's blue-minus-black is near the screen's own level around it
        # (the upper envelope of the difference over a window wider than any object), so a faint film
        # whose colour fell into a screen cluster is not taken for screen.
        screen &= d >= config.envelope_fraction * _upper_envelope(d, max(16, config.envelope_window // f))
    else:
        screen = np.zeros(d.shape, bool)
    screen_q = screen
    if f > 1:
        screen = cv2.resize(screen.view(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).view(bool)
    return screen_q, screen


def level_seed(screen_q: np.ndarray, screen: np.ndarray, blue_c: np.ndarray, black_b: np.ndarray,
               config: MaskConfig) -> tuple[np.ndarray, np.ndarray | None]:
    """The level fit's seed (full resolution) and the glare past the blue frame's clip in it (None when
    ``clip_glare`` is off): only large screen regions seed the level, a speck of "screen" inside an object
    (one cluster's stray pixels) would pull the level down to the object's and let the growth eat it."""
    h, w = screen.shape
    f = max(1, config.screen_scale)
    if f == 2 and screen_q.shape == (h // 2, w // 2) and h % 2 == 0 and w % 2 == 0:
        seed = seed_from_half(screen_q, config.min_seed_area)
    else:
        seed = cv2.erode(screen.view(np.uint8), disc(1)).view(bool)
        seed = steps.drop_small(seed, config.min_seed_area)
    clipped = None  # glare past the blue frame's clip, in the seed: its difference is no level
    if config.clip_glare:
        # Glare past the blue frame's clip reads as opacity (clipped_screen): screen, and a seed.
        clipped = steps.drop_small(clipped_screen(cv2.extractChannel(blue_c, 2), black_b, seed,
                                                  min_region=4 * config.min_seed_area), config.min_seed_area)
        seed = seed | clipped if clipped.any() else seed
    return seed, clipped


def seed_from_half(screen_q: np.ndarray, min_area: int) -> np.ndarray:
    """The level fit's seed from a half-resolution screen mask: the full-resolution mask (each pixel a
    2 x 2 block) eroded by the 3 x 3 cross, without its regions under ``min_area`` pixels.

    The erosion is exact and never leaves half resolution: of a block's four pixels, the top-left one
    survives when the block and its upper and left neighbours are screen, and so on (outside the frame
    counts as screen, as for ``cv2.erode``). Regions are the blocks' 8-connected components, sized by the
    pixels that survive in them (a full-resolution labelling's regions, up to two blocks that touch only
    at a corner whose facing pixels did not survive)."""
    s = screen_q.view(np.uint8)
    pad = cv2.copyMakeBorder(s, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=1)
    up, down, left, right = pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]
    su, sd = s & up, s & down
    quads = (su & left, su & right, sd & left, sd & right)
    h2, w2 = s.shape
    eroded = np.empty((2 * h2, 2 * w2), np.uint8)
    eroded[0::2, 0::2], eroded[0::2, 1::2], eroded[1::2, 0::2], eroded[1::2, 1::2] = quads
    alive = quads[0] | quads[1] | quads[2] | quads[3]
    n, comp, stats = steps.components(alive)
    blocks = stats[:, cv2.CC_STAT_AREA]
    keep = blocks >= min_area  # surviving pixels are between 1 and 4 per block
    unsure = ~keep & (4 * blocks >= min_area)
    unsure[0] = False
    if unsure.any():  # count the surviving pixels of these few regions, each in its own box
        count = quads[0] + quads[1] + quads[2] + quads[3]
        for i in np.flatnonzero(unsure):
            x, y, bw, bh = stats[i, :4]
            box = (slice(y, y + bh), slice(x, x + bw))
            keep[i] = int(count[box][comp[box] == i].sum()) >= min_area
    keep[0] = False
    if keep[1:].all():
        return eroded.view(bool)
    kept = steps.relabel(comp, keep.astype(np.uint8))
    kept = cv2.resize(kept, (2 * w2, 2 * h2), interpolation=cv2.INTER_NEAREST)
    return (eroded & kept).view(bool)


def _upper_envelope(d: np.ndarray, window: int, downsample: int = 8) -> np.ndarray:
    """A smooth local maximum of ``d``: max filter of ``window`` px at 1/``downsample`` resolution, then a
    Gaussian of half the window, resized back."""
    h, w = d.shape
    small = cv2.resize(d, (max(1, w // downsample), max(1, h // downsample)), interpolation=cv2.INTER_AREA)
    k = max(3, (window // downsample) | 1)
    env = cv2.dilate(small, np.ones((k, k), np.uint8))
    env = cv2.GaussianBlur(env, (0, 0), max(1.0, k / 4), borderType=cv2.BORDER_REFLECT)
    return cv2.resize(env, (w, h), interpolation=cv2.INTER_LINEAR)


def _weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    order = np.argsort(values)
    cum = np.cumsum(weights[order])
    return float(values[order][np.searchsorted(cum, 0.5 * cum[-1])])


def screen_level(blue: np.ndarray, black: np.ndarray, background: np.ndarray, sigma: float = 16.0,
                 downsample: int = 4, iterations: int = 0, reject: float = 0.05,
                 return_background: bool = False, keep_out: np.ndarray | None = None,
                 difference: np.ndarray | None = None, clipped: np.ndarray | None = None,
                 shadow: ShadowStep | None = None, shadow_keep_out: np.ndarray | None = None):
    """The screen's own ``(S_blue - S_black)_B`` at every pixel, from the pixels marked ``background``.

    Normalised convolution (Knutsson and Westin 1993): ``blur(d * m) / blur(m)`` with a Gaussian of ``sigma``
    pixels fills the object regions from the screen around them and follows a smooth brightness gradient
    or glare. Computed at 1/``downsample`` resolution (the field is smooth), then resized back.
    ``background`` may be given at 1/k of the frames' resolution (k dividing ``downsample``: the screen
    mask of a half-resolution HSV segmentation), each of its pixels standing for a k x k block.

    ``iterations`` > 0 grows the background: cells whose opacity against the current level is below
    ``reject`` join it and the level is fitted again. A glare spot washes the blue frame's colour out of
    the screen's HSV range, but its level falls smoothly, so it joins ring by ring; an object's edge is a
    step in opacity and never does. With ``return_background`` also returns the grown background mask
    (full resolution). ``keep_out`` (full resolution) marks where the growth may not go: the placed
    objects' projected footprints. A nearly clear film under a glare spot is no step: its opacity at its
    rim is below ``reject``, the refitted level sinks to the film's, and ring by ring the growth would
    take the whole film for screen; the level there is filled in from around it instead. ``difference``:
    ``pair_difference(blue, black)``, when the caller has it (not modified). ``clipped`` (the shape of
    ``background``): background pixels whose pair difference is the blue frame's clip less the black frame,
    not the screen's level (glare past the clip, :func:`clipped_screen`): they weight the fit around them,
    but a cell with no background within reach takes the median of the other background pixels.
    ``shadow``: the growth also crosses a shadow's edge on the screen (:func:`shadow_step_cells`), but
    not into ``shadow_keep_out`` (full resolution: the film objects' footprints; a clear film darker than
    the glare behind it dims both frames by one ratio as a shadow does, and its own test is
    :func:`.films.recover_films`'s).
    """
    d = pair_difference(blue, black) if difference is None else difference
    h, w = d.shape
    k = max(1, h // background.shape[0])
    if k > 1 and (background.shape[0] * k != h or background.shape[1] * k != w or downsample % k):
        raise ValueError(f"background {background.shape} is no 1/k subsampling of {d.shape} dividing {downsample}")

    def full(mask: np.ndarray) -> np.ndarray:
        return cv2.resize(mask.view(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).view(bool) if k > 1 else mask

    count = cv2.countNonZero(background.view(np.uint8)) * k * k
    if count < 16:  # no screen visible: the ideal monitor
        level = np.full(d.shape, 255.0, np.float32)
        return (level, full(background).copy()) if return_background else level
    small = (max(1, w // downsample), max(1, h // downsample))
    m = background.astype(np.float32)
    d_k = area_mean(d, k)
    # d * m block-averaged: m is constant on each k x k block, so it is the block mean times m.
    d_s = area_mean(d_k, downsample // k)
    # (d * m as a masked copy: the same values, but for the sign of some zeros, which the sums drop)
    dm_s = area_mean(cv2.copyTo(d_k, background.view(np.uint8), np.zeros_like(d_k)), downsample // k)
    m_s = area_mean(m, downsample // k)
    s = max(1.0, sigma / downsample)
    fallback = []  # computed once, and only if some cell has no background within reach

    def fit() -> np.ndarray:
        num = cv2.GaussianBlur(dm_s, (0, 0), s, borderType=cv2.BORDER_REFLECT)
        den = cv2.GaussianBlur(m_s, (0, 0), s, borderType=cv2.BORDER_REFLECT)
        level = cv2.divide(num, np.maximum(den, np.float32(1e-6)))
        if den.min() <= 1e-4:
            if not fallback:
                fallback.append(_fallback_level(d, background, clipped, k, full))
            level[den <= 1e-4] = fallback[0]
        return np.maximum(level, np.float32(1.0), out=level)

    level_s = fit()
    grown = np.zeros(d_s.shape, bool)
    # Cells not wholly background yet; a grown cell becomes wholly background (weight 1) and leaves.
    open_cells = m_s < 0.999
    if keep_out is not None and iterations > 0:
        open_cells &= area_mean(keep_out.view(np.uint8).astype(np.float32), downsample) <= 0.0
    k_s = None  # the black frame's blue channel on the cells' grid, for the shadow's edge
    if shadow is not None and shadow.tolerance > 0 and iterations > 0:
        k_s = area_mean(area_mean(cv2.extractChannel(black, 2).astype(np.float32), k), downsample // k)
        shadow_open = open_cells
        if shadow_keep_out is not None:
            shadow_open = open_cells & (area_mean(shadow_keep_out.view(np.uint8).astype(np.float32),
                                                  downsample) <= 0.0)
    for _ in range(iterations):
        new = (1.0 - d_s / level_s < reject) & open_cells
        if k_s is not None:
            new |= shadow_step_cells(d_s, k_s, m_s >= 0.999, open_cells & shadow_open, level_s, shadow, reject)
        if not new.any():
            break
        grown |= new
        open_cells &= ~new
        np.copyto(dm_s, d_s, where=new)
        m_s[new] = 1.0
        level_s = fit()
    level = cv2.resize(level_s, (w, h), interpolation=cv2.INTER_LINEAR)
    if not return_background:
        return level
    up = cv2.resize(grown.view(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).view(bool)
    return level, full(background) | up


@dataclass(frozen=True)
class ShadowStep:
    """When the level's growth crosses a shadow's edge (:func:`shadow_step_cells`): ``tolerance`` on
    ``|ln(d_c / d_n) - ln(b_c / b_n)|`` (0: never), the step ``d_c / d_n`` at least ``min_ratio`` (a shadow
    on an emitting screen is shallow), the neighbour's black frame at least ``min_light`` x the level
    (glare: a dark black frame's ratio is noise)."""

    tolerance: float = 0.0
    min_ratio: float = 0.7
    min_light: float = 0.25

    @classmethod
    def from_config(cls, config: MaskConfig) -> "ShadowStep":
        return cls(config.shadow_step_tolerance, config.shadow_step_min_ratio, config.shadow_step_min_light)


def shadow_step_cells(d_s: np.ndarray, k_s: np.ndarray, settled: np.ndarray, open_cells: np.ndarray,
                      level_s: np.ndarray, shadow: ShadowStep, reject: float) -> np.ndarray:
    """Open cells across a shadow's edge from a settled background cell (bool, on the cells' grid).

    A shadow cast on the screen (the arm's, under the key light) dims all of the screen's light by one
    factor ``f``, its picture and the glare on its glass alike (``monitorgen.render``: the screen's
    brightness is ``e + (1 - e) L(x)``), so from a background cell ``n`` to its neighbour ``c`` across the
    edge the pair difference and the black frame step by the same ratio, ``d_c / d_n = b_c / b_n = f``.
    An object's edge does not: ``d`` steps by ``1 - a``, ``b`` by ``1 - a + a F / b_n`` (its own light
    ``F`` on top; a clear film under glare, ``F`` about ``b_n``, barely steps ``b``). Where glare
    desaturates the blue frame out of step 3's screen, a shadowed patch of it is walled off by that step
    (the growth takes it for an object's edge, and no screen pixel inside seeds the fit): it reads as an
    opacity of 0.3-0.45 and joins the object beside it. Tested only where the black frame is bright
    enough for its ratio to tell (``b_n >= min_light L``: glare; elsewhere a shadowed screen keeps its
    colour and is step 3's screen anyway) and the step is shallow but a step (``min_ratio <= d_c / d_n <= 1 - reject``: a smaller one is the plain
    growth's, against the level fitted around; taken cell by cell, small steps would follow a film's
    faint rim inward)."""
    h, w = d_s.shape
    out = np.zeros((h, w), bool)
    dp = cv2.copyMakeBorder(np.maximum(d_s, np.float32(1.0)), 1, 1, 1, 1, cv2.BORDER_REPLICATE)
    kp = cv2.copyMakeBorder(np.maximum(k_s, np.float32(1.0)), 1, 1, 1, 1, cv2.BORDER_REPLICATE)
    lp = cv2.copyMakeBorder(level_s, 1, 1, 1, 1, cv2.BORDER_REPLICATE)
    sp = cv2.copyMakeBorder(settled.view(np.uint8), 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0).view(bool)
    d_c, k_c = dp[1:-1, 1:-1], kp[1:-1, 1:-1]
    max_ratio = 1.0 - reject  # a smaller step is the plain growth's (against the level fitted around)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy == 0 and dx == 0:
                continue
            win = (slice(1 + dy, 1 + dy + h), slice(1 + dx, 1 + dx + w))
            ratio = d_c / dp[win]
            ok = sp[win] & (kp[win] >= shadow.min_light * lp[win]) & (ratio >= shadow.min_ratio) & (ratio <= max_ratio)
            ok &= np.abs(np.log(ratio) - np.log(k_c / kp[win])) <= shadow.tolerance
            out |= ok
    return out & open_cells


def _fallback_level(d: np.ndarray, background: np.ndarray, clipped: np.ndarray | None, k: int, full) -> float:
    """The level of a cell that no background reaches: the median pair difference of the background (at
    1/``k`` of ``d``'s resolution; ``full`` resizes it to ``d``'s), from every 4th pixel, without the
    ``clipped`` pixels (whose difference is no level) while others remain."""
    src = background if clipped is None or not clipped.any() else background & ~clipped
    if not src.any():
        src = background
    grid = src[:: 4 // k, :: 4 // k] if 4 % k == 0 else full(src)[::4, ::4]
    return float(median_unchecked(d[::4, ::4][grid])) if grid.any() else _masked_median_levels(d, full(src))


def clipped_screen(blue_b: np.ndarray, black_b: np.ndarray, seed: np.ndarray, min_share: float = 0.25,
                   clip_sd: float = 2.0, top_percentile: float = 99.5, max_step: float = 0.02,
                   min_region: int = 64) -> np.ndarray:
    """Screen light that the blue frame clips (bool H x W): glare pixels that are screen, however opaque
    the pair reads them.

    Glare is light on the screen's glass: it adds ``G`` to both frames alike, so ``I_blue - I_black``
    cancels it, until the blue frame's blue channel reaches its clip ``C`` (the panel's or the sensor's
    full scale, times the exposure). Past it the pair difference is ``C - I_black``, not the screen's
    level, and a glare patch reads as an opacity of 0.3-0.6 (a corner walled off by an object, where no
    screen pixel is near to fit the level from, then joins the object). An object of opacity ``a`` in front
    dims the clipped screen, ``I_blue = (1 - a) C + a F`` with ``F < C`` (its own light, which the black
    frame shows as well), so a pixel whose blue channel is still at the clip is screen, unless the object's
    own light is itself at the clip (a white cap in strong light: then ``I_black`` is near ``C`` too).

    ``blue_b``, ``black_b``: the blue channels of the (closed) frames; ``seed``: pixels known to be screen
    (their median pair difference is the screen's level ``L``). ``C`` is the ``top_percentile`` of the
    smoothed blue channel over the screen-like pixels (pair difference >= ``min_share`` L) less
    ``2.6 sd`` (the percentile of a clipped plateau's noise; ``sd`` the smoothed channel's robust noise on
    the seed); a pixel is clipped screen when its smoothed blue channel lies within ``clip_sd`` sd of
    ``C`` or above, its pair difference is screen-like, and the black frame leaves headroom
    ``C - I_black >= min_share L`` (not an object's light at the clip) and the glare raises the black
    frame by ``min_share L`` over the seed's median (without glare nothing reaches the clip, and a pixel at
    the blue channel's top is an object's own light over the screen: per pixel the two read alike).

    Regions of such pixels (at least ``min_region``) are kept when a path of screen-like pixels whose
    black frame changes by at most ``max_step`` L per pixel (Sobel of the smoothed frame) links them to
    ``min_region`` pixels of the seed (glare runs on smoothly from the screen; an object's own light steps
    up at its outline), and in them the pixels whose black frame lies at most ``10 max_step`` L above the
    region's median. The same holds however bright the screen: on one whose own blue lies at the clip
    everywhere (a high exposure; ``sd`` is then about 0 and ``C`` the screen's median), glare past it is
    found alike, and a faint film near the clip there only where its own blue is at the clip too (the lug
    strip of a transfusion bag beside glare lies a level below it: a tolerance of one level took it).
    """
    out = np.zeros(blue_b.shape, bool)
    if cv2.countNonZero(seed.view(np.uint8)) < 16:
        return out
    b = cv2.GaussianBlur(blue_b.astype(np.float32), (0, 0), 1.0)
    k = cv2.GaussianBlur(black_b.astype(np.float32), (0, 0), 1.0)
    d = b - k
    level = float(np.median(d[seed]))
    if level <= 1.0:
        return out
    residual = (b - cv2.GaussianBlur(b, (0, 0), 4.0))[seed]
    sd = float(1.4826 * np.median(np.abs(residual - np.median(residual))))
    screenlike = d >= min_share * level
    if not screenlike.any():
        return out
    clip = float(np.percentile(b[screenlike], top_percentile)) - 2.6 * sd
    # Glare raises the black frame: without it the screen does not reach the clip, and what reads at the
    # top of the blue channel is an object's own light over an unclipped screen (the same two values).
    glare = k >= float(np.median(k[seed])) + min_share * level
    cand = screenlike & glare & (b >= clip - clip_sd * sd) & (k <= clip - min_share * level)
    # Glare is a smooth field: from the screen it rises into the clipped region without a step in the black
    # frame, while an object's own light at the clip sits behind its outline, where the black frame steps
    # from the screen's light to the object's. A region is clipped screen when a path of screen-like pixels
    # whose black frame changes by at most max_step L per pixel links it to the seed; in it, pixels whose
    # black frame stands out of the region's own (an object's light joined to the glare) are left out (the
    # level fit fills such holes from around them).
    n, comp, stats = steps.components(cand)
    big = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] >= min_region)
    big = big[big > 0]
    if not len(big):
        return out
    gx = cv2.Sobel(k, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(k, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    smooth = cv2.magnitude(gx, gy) <= max_step * level
    n2, comp2, _ = steps.components(screenlike & smooth)
    seeded = np.bincount(comp2[seed & screenlike & smooth], minlength=n2) >= min_region
    seeded[0] = False
    for i in big:
        m = comp == i
        linked = np.bincount(comp2[m], minlength=n2)
        if not (linked[seeded] > 0).any():
            continue
        km = k[m]
        out |= m & (k <= float(np.median(km)) + 10.0 * max_step * level)
    return out
