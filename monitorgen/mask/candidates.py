"""Steps 4-6's object candidates: the opacity field, the pixels above its threshold, and the black frame's
own light that confirms faint ones.

Owns :class:`OpacityField` (the smoothed opacity, the screen's noise, the object threshold and the void),
:func:`opacity_field`, :func:`opacity_candidates` and :func:`confirm_by_own_light`. Pure numpy/OpenCV on
the opacity, the closed black frame and the screen masks; reads no files.

The screen's opacity noise is robust, ``noise = 1.4826 MAD`` of the smoothed opacity over the background,
and the object threshold ``t = max(alpha_threshold, alpha_noise_factor noise)``. Candidates: smoothed
opacity ``>= t``, off the void (bezel, table: opaque regions at the frame's border outside every placed
footprint, of median opacity ``>= void_min_alpha``). Where the blue frame shows no screen (step 5), the
black frame's own light above the screen's light there, ``o = V(I_black) - G`` (``V`` the HSV value, the
channel maximum; ``G`` the black frame's light filled in under the objects), confirms a faint region at
half the threshold (step 6): ``blur(o) >= black_min_value`` and ``alpha >= t / 2``. Cast shadows then
leave (:func:`.shadows.cast_shadows`) and films recovered under glare join.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .config import MaskConfig
from .opacity import background_light, channel_max
from .shadows import cast_shadows


@dataclass
class OpacityField:
    """Step 3's opacity, ready for the object tests: ``smooth`` (Gaussian ``alpha_smooth_sigma``), the
    screen's robust opacity ``noise``, the object ``threshold`` ``max(alpha_threshold, k noise)``, and the
    ``void`` (bezel, table; ``not_void`` None when there is none, the usual view)."""

    smooth: np.ndarray
    background: np.ndarray
    noise: float
    threshold: float
    void: np.ndarray
    not_void: np.ndarray | None


def opacity_field(alpha: np.ndarray, background: np.ndarray, feet: np.ndarray, cfg: MaskConfig) -> OpacityField:
    """The smoothed opacity, the screen's noise (from every 3rd pixel in each direction: plenty for a
    median), the threshold and the void."""
    alpha_s = cv2.GaussianBlur(alpha, (0, 0), cfg.alpha_smooth_sigma) if cfg.alpha_smooth_sigma > 0 else alpha
    sub_bg = background[::3, ::3]
    noise = _robust_sd(alpha_s[::3, ::3][sub_bg]) if sub_bg.any() else 0.0
    threshold = max(cfg.alpha_threshold, cfg.alpha_noise_factor * noise)
    void = _void_region(alpha_s, feet, cfg)
    # Usually no void at all (the screen fills the frame): then every "& ~void" is skipped.
    return OpacityField(alpha_s, background, noise, threshold, void, ~void if void.any() else None)


def opacity_candidates(op: OpacityField) -> np.ndarray:
    """Step 4's candidates: smoothed opacity at or above the threshold, off the void."""
    candidate = op.smooth >= op.threshold
    if op.not_void is not None:
        candidate &= op.not_void
    return candidate


def confirm_by_own_light(candidate, black_c, screen, background, op: OpacityField, film, cfg: MaskConfig):
    """Steps 5-6: the black frame's own light above the screen's light there (black level, glare; its
    HSV value, the channel maximum) where the blue frame shows no screen confirms faint regions at half
    the threshold; faint regions darker than the screen's light are cast shadows and leave; the cores of
    films recovered under glare join. Returns the candidates and the black frame's light field."""
    black_value = channel_max(black_c)
    light_level = background_light(black_c, background, cfg.opacity_screen_sigma, light=black_value)
    own_light = cv2.subtract(black_value, light_level, dtype=cv2.CV_32F)
    # Step 5 (apply_mask, in one OpenCV copy): the own light where the blue frame shows no screen.
    not_screen = ~screen
    if op.not_void is not None:
        not_screen &= op.not_void
    masked = cv2.copyTo(own_light, not_screen.view(np.uint8), np.zeros_like(own_light))
    lit = cv2.GaussianBlur(masked, (0, 0), 1.0) >= cfg.black_min_value
    lit &= op.smooth >= 0.5 * op.threshold
    if op.not_void is not None:
        lit &= op.not_void
    candidate |= lit
    if cfg.shadow_max_alpha > 0:
        shadow = cast_shadows(candidate, op.smooth, own_light, cfg, light_level)
        if shadow.any():  # most poses have none
            candidate &= ~shadow
    if film is not None:
        # A film found under glare (recover_films: its rim dims the screen at the footprint's edge) covers
        # its core footprint, however faint parts of it read against a level filled in from around it.
        candidate |= film if op.not_void is None else film & op.not_void
    return candidate, light_level


def _void_region(alpha: np.ndarray, any_foot: np.ndarray, cfg: MaskConfig) -> np.ndarray:
    """What is not screen: the monitor's bezel and the table show the same in both frames (opacity 1)
    and lie outside every placed object's footprint (``any_foot``: non-zero inside one; bool or the
    footprint label image), reaching the image border."""
    # Void reaches the image border: none there, none at all (the usual view, screen filling the frame);
    # the border tested first, on its four lines only.
    if not any(((alpha[e] >= 0.5) & (any_foot[e] == 0)).any()
               for e in ((0, slice(None)), (-1, slice(None)), (slice(None), 0), (slice(None), -1))):
        return np.zeros(alpha.shape, bool)
    cand = (alpha >= 0.5) & (any_foot == 0)
    n, comp, stats, _ = cv2.connectedComponentsWithStats(cand.astype(np.uint8), connectivity=8)
    out = np.zeros(alpha.shape, bool)
    h, w = alpha.shape
    for i in range(1, n):
        x, y, bw, bh, area = stats[i]
        if area < cfg.min_object_area or not (x == 0 or y == 0 or x + bw == w or y + bh == h):
            continue
        m = comp == i
        if float(np.median(alpha[m])) >= cfg.void_min_alpha:
            out |= m
    return out


def _robust_sd(values: np.ndarray) -> float:
    """Standard deviation from the median absolute deviation (1.4826 MAD), robust to a few outliers."""
    if values.size == 0:
        return 0.0
    sample = values[:: max(1, values.size // 20000)]
    med = _median(np.partition(sample, _median_kth(sample.size)))
    dev = np.subtract(sample, med)
    np.abs(dev, out=dev)
    dev.partition(_median_kth(dev.size))  # in place: dev is our own
    return float(1.4826 * _median(dev))


def _median_kth(n: int) -> tuple[int, ...]:
    return (n // 2,) if n % 2 else (n // 2 - 1, n // 2)


def _median(part: np.ndarray):
    """``np.median`` of an array already partitioned at :func:`_median_kth` (the middle element, or the
    mean of the middle two in the array's own dtype, as ``np.median`` takes it; without its NaN check's
    extra partition point and copy: the values are opacities, never NaN)."""
    n = part.size
    return part[n // 2] if n % 2 else np.mean(part[n // 2 - 1 : n // 2 + 1])
