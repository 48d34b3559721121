"""Steps 5-6's shadow test: faint candidate regions that are an object's cast shadow on the screen.

Owns :func:`cast_shadows`. Pure numpy/OpenCV on the opacity and the black frame's own light; reads no
files and no placed objects.

The screen reflects some room light, so a shadow dims the blue frame's screen more than the black one's
and the pair difference reads as a faint opacity ``a``. In the black frame (``G`` its screen light there,
``F`` an object's own colour) a shadow dims all of the screen's light, a film in front adds its own::

    shadow:  b = (1 - a) G            film:  b = (1 - a) G + a F

so with the own light ``o = b - G`` a region of faint candidates (``a < shadow_max_alpha``, at least
``min_object_area`` px) is a shadow when at least half its pixels have ``o <= -shadow_min_darkening`` and
``o <= -shadow_min_ratio a G``. Regions, not pixels: per pixel the two overlap in the noise.
"""

from __future__ import annotations

import cv2
import numpy as np

from . import steps
from .config import MaskConfig
from .windows import bounding_window, even_window


def cast_shadows(candidate: np.ndarray, alpha: np.ndarray, own_light: np.ndarray, cfg: MaskConfig,
                 light_level: np.ndarray | None = None) -> np.ndarray:
    """The faint candidate regions that are an object's shadow on the screen, not an object.

    The screen reflects some room light (``monitorgen.render``: its brightness is ``e + (1 - e) L(x)``),
    so an object's cast shadow dims the blue frame's screen more than the black one's, and the pair
    difference reads as a faint opacity (0.07-0.19 on seed 5's drainage bag). It dims the black frame's
    screen light as well, while a film in front of the screen adds its own light to it: a region of
    faint candidates (smoothed opacity below ``shadow_max_alpha``, at least ``min_object_area`` pixels)
    whose median own light in the black frame lies ``shadow_min_darkening`` levels or more below the
    screen's light there is a shadow. Regions, not pixels: per pixel the two overlap in the noise.

    With ``light_level`` (the screen's light ``G`` in the black frame) the darkening must also reach
    ``shadow_min_ratio`` of what the opacity ``a`` predicts for a shadow, ``a G``: a shadow dims all the
    screen's light (``b = (1 - a) G``, measured ratio 0.49 on seed 5's), a film in front of it adds its
    own ``a F`` (``b = (1 - a) G + a F``), so under glare, where ``G`` is large and a clear film's ``F``
    nearly as large, a film reads a few levels darker than the glare around it (2.5 levels at opacity
    0.2 under a glare of 158: ratio 0.08, make train's capture, pose 38) and is no shadow."""
    out = np.zeros(candidate.shape, bool)
    faint = candidate & (alpha < cfg.shadow_max_alpha)
    # The median lies at or below -t exactly when at least half the region's pixels do: a shadow region
    # holds at least min_object_area / 2 dark pixels, and most poses hold none (the labelling skipped).
    dark = faint & (own_light <= -cfg.shadow_min_darkening)
    if light_level is not None and cfg.shadow_min_ratio > 0:
        dark &= own_light <= -cfg.shadow_min_ratio * alpha * light_level
    if 2 * cv2.countNonZero(dark.view(np.uint8)) < cfg.min_object_area:
        return out
    ys, xs = bounding_window(faint, 0)
    ys, xs = even_window(ys, faint.shape[0]), even_window(xs, faint.shape[1])
    # Regions labelled at half resolution (a 2 x 2 block belongs when any of its pixels is faint; the
    # labelling of a mostly empty frame-sized window is the cost), their faint and dark pixels counted
    # at full resolution: 2 x 2 means of 0/64 planes are the counts times 16, exactly.
    f_w, d_w = faint[ys, xs], dark[ys, xs]
    hh, ww = f_w.shape[0] // 2, f_w.shape[1] // 2
    f_count = cv2.resize(f_w.view(np.uint8) * np.uint8(64), (ww, hh), interpolation=cv2.INTER_AREA)
    d_count = cv2.resize(d_w.view(np.uint8) * np.uint8(64), (ww, hh), interpolation=cv2.INTER_AREA)
    n, comp, _ = steps.components(f_count > 0)
    if n <= 1:
        return out
    # Counted over the labelled blocks only (comp is 0 exactly where f_count is, and d_count is 0 there
    # too): integer sums, exact in any order, so the same figures from a fraction of the window.
    labelled = comp > 0
    comp_l = comp[labelled]
    area = np.bincount(comp_l, weights=f_count[labelled], minlength=n) / 16.0
    n_dark = np.bincount(comp_l, weights=d_count[labelled], minlength=n) / 16.0
    shadow = ((area >= cfg.min_object_area) & (2 * n_dark >= area)).astype(np.uint8)
    shadow[0] = 0
    if shadow.any():
        half = steps.relabel(comp, shadow) if n <= 256 else shadow[comp]
        full = cv2.resize(half, (2 * ww, 2 * hh), interpolation=cv2.INTER_NEAREST)
        out[ys, xs][: 2 * hh, : 2 * ww] = full.view(bool) & f_w[: 2 * hh, : 2 * ww]
    return out
