"""A clear film under glare, taken for screen by the level's growth, found again at its footprint's edge.

Owns :func:`recover_films`. Glare washes the screen out of its HSV range and the level fit grows into it
ring by ring (:func:`.screen.screen_level`); a nearly clear film under the glare has no step there and is
taken for screen with it. A box corner the object does not fill is screen under the same glare and must be
grown into, so the test is local, at the edge of the placed object's projected box
(:class:`.placed.FilmFootprint`). Pure numpy/OpenCV; reads no files.

The edge test: with ``d`` the pair difference, ``D`` its local mean over the screen pixels 2-6 px outside
the hull (a normalised convolution, Gaussian of 4 px: the glare is smooth over 10 px) and the faint pixels
3-8 px inside it, the film's step is

    s = 1 - d / max(D, 1)         (per inner pixel; a film dims the screen by its opacity, bare screen not)

and the film is found when ``mean(s) >= film_min_step`` and ``mean(s) >= 4 sd(s) / sqrt(n)`` over the
``n >= film_min_band`` inner pixels. The level is then fitted again with the growth kept out of the found
films' cores, and their dilated footprints take its opacity and background.
"""

from __future__ import annotations

import cv2
import numpy as np

from .opacity import opacity, pair_difference
from .screen import ShadowStep, screen_level


def film_areas(films, shape: tuple[int, int]) -> np.ndarray:
    """Where the film objects may lie (bool, the frame's shape): their dilated footprints."""
    out = np.zeros(shape, bool)
    for film in films or ():
        out[film.ys, film.xs] |= film.near
    return out


def recover_films(blue, black, blue_c, black_c, seed, screen, alpha, background, films, config, d_c=None,
                  clipped=None):
    """Undo the level's growth over a nearly clear film under glare (``alpha`` and ``background`` in place).

    Glare washes the screen out of its HSV range and the level fit grows into it ring by ring (cells of
    opacity below ``opacity_reject``). A clear film under the glare has no step there: its faintest cells
    join, the refitted level sinks towards the film's own, the next ring joins, and the film is taken for
    screen. A box corner that the object does not fill (a drainage bag's outlet, a tab) is screen under
    the same glare and must be grown into, so the test is local, at the edge of the object's projected
    footprint (``films``: its core, undilated hull and dilated footprint): just inside the hull (3-8 px)
    a film dims the screen's pair difference by its opacity against the same difference just outside
    (2-6 px, screen pixels, a local normalised mean: the glare is smooth over 10 px), bare screen does
    not. Where the growth took at least ``min_object_area`` pixels of a film object's core and that
    region-level step over the inner band's faint pixels (opacity below ``alpha_threshold``) is at least
    ``film_min_step`` and four standard errors, the level is fitted again with the growth kept out of
    those objects' cores, and their dilated footprints take its opacity and background.
    """
    films_found, as_screen = [], []
    for film in films:
        ys, xs = film.ys, film.xs
        grown = background[ys, xs] & ~screen[ys, xs] & film.core
        # A film fainter than the screen test's margin (1 - envelope_fraction) is screen to step 3 itself:
        # where the screen mask holds most of the core, the same edge test decides.
        screened = cv2.countNonZero((screen[ys, xs] & film.core).view(np.uint8))
        taken_as_screen = screened >= config.film_screen_fraction * cv2.countNonZero(film.core.view(np.uint8))
        if cv2.countNonZero(grown.view(np.uint8)) < config.min_object_area and not taken_as_screen:
            continue
        hull_w = film.hull.view(np.uint8)
        inside = cv2.distanceTransform(hull_w, cv2.DIST_L2, 3)
        outside = cv2.distanceTransform(1 - hull_w, cv2.DIST_L2, 3)
        band_in = (inside >= 3) & (inside <= 8) & (alpha[ys, xs] < config.alpha_threshold)
        band_out = ((outside >= 2) & (outside <= 6) & background[ys, xs]).astype(np.float32)
        d = pair_difference(blue_c[ys, xs], black_c[ys, xs]) if d_c is None else d_c[ys, xs]
        num = cv2.GaussianBlur(d * band_out, (0, 0), 4.0)
        den = cv2.GaussianBlur(band_out, (0, 0), 4.0)
        ok = band_in & (den > 0.02)
        n = int(np.count_nonzero(ok))
        if n < config.film_min_band:
            continue
        step = 1.0 - d[ok] / np.maximum(num[ok] / den[ok], 1.0)
        mean, sd = float(step.mean()), float(step.std())
        if mean >= config.film_min_step and mean >= 4.0 * sd / np.sqrt(n):
            films_found.append(film)
            as_screen.append(taken_as_screen)
    if not films_found:
        return None
    keep_out = np.zeros(alpha.shape, bool)
    for film in films_found:
        keep_out[film.ys, film.xs] |= film.core
    if any(as_screen):  # those films no longer seed the level either
        seed = seed.copy()
        for film, screened in zip(films_found, as_screen):
            if screened:
                seed[film.ys, film.xs] &= ~film.core
    level2, background2 = screen_level(blue_c, black_c, seed, config.opacity_screen_sigma,
                                       iterations=config.opacity_iterations, reject=config.opacity_reject,
                                       return_background=True, keep_out=keep_out, difference=d_c, clipped=clipped,
                                       shadow=ShadowStep.from_config(config),
                                       shadow_keep_out=film_areas(films, alpha.shape))
    for film in films_found:
        ys, xs, m = film.ys, film.xs, film.near
        alpha2 = opacity(blue[ys, xs], black[ys, xs], level2[ys, xs])
        alpha[ys, xs][m] = alpha2[m]
        background[ys, xs][m] = background2[ys, xs][m]
    return keep_out
