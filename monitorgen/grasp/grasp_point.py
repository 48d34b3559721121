"""Where to pinch a transfusion bag: on its lug, at the end of the bag opposite the seal (the nozzle).

Owns the geometry only (pure numpy, no renderer, no network, no physics): point sets in, a grasp point and a
closing direction out. It works on any 2-D points in one unit: pixel coordinates of masks (the tests), or
the table-plane (x, y) in metres of the mask pixels back-projected with the depth (the skill).

The maths. Let ``p_i`` be the bag's points (its instance mask) and ``s_j`` the seal's points.

1. Centroid and principal axis: ``c = mean(p_i)``; ``a`` is the unit eigenvector of the largest eigenvalue of
   the covariance ``C = mean((p_i - c)(p_i - c)^T)``: the bag's long axis (a 0.19 m x 0.105 m bag has
   eigenvalues in the ratio of about (19 / 10.5)^2 = 3.3, so the axis is well defined).
2. Orientation: the lug lies opposite the seal, so ``a`` is flipped to point away from the seal's centroid:
   ``a <- -a`` when ``a . (mean(s_j) - c) > 0``. The seal must lie towards an end: if
   ``|a . (mean(s_j) - c)| < seal_end_fraction * L / 2`` (``L`` the bag's length along ``a``) the result is
   "seal not at an end" (a retry), since the far end would be a guess.
   2b. Where each bag point has a seal probability ``w_i`` (``seal_mass``: the network's part head, which also
   puts some seal on a lug or on a neighbour's port that a mask bled onto), the seal's masses at the two ends
   decide instead: ``m_- = sum w_i`` over ``t_i < t_near + z L`` and ``m_+`` over ``t_i > t_far - z L``
   (``z = end_zone``, the outer 30 %); the seal's end is the heavier one (``a <- -a`` when ``m_+ > m_-``) and
   the seal is not at an end where the heavier holds less than ``min_end_share`` of ``m_- + m_+``. A seal seen
   only in the middle third (no mass at either end) falls back to the centroid's rule.
3. The far end: ``t_i = (p_i - c) . a``; ``t_far`` is the ``end_quantile`` quantile of ``t_i`` (robust to a few
   stray mask pixels). The grasp point lies ``inset`` inside it: ``t_g = t_far - inset`` (0.011 m: the centre
   of the 22 mm lug).
4. Across the axis, with ``n = (-a_y, a_x)``: the grasp point is centred on the points within
   ``band`` of ``t_g``: ``u_g`` is the midpoint of the 2 % and 98 % quantiles of ``(p_i - c) . n`` over those
   points (the middle of the lug's width, not of the whole bag's: a lug off the bag's centre line, or a
   mask widened on one side by a shadow, still gets a centred pinch). ``g = c + t_g a + u_g n``.
5. The gripper closes along ``n`` (across the bag's axis, pads on the lug's two long edges); its yaw is
   ``atan2(n_y, n_x)`` wrapped to (-pi/2, pi/2] (a parallel gripper is symmetric under a half turn).

Fewer than ``min_seal_points`` seal points is the clear result "no seal seen" (a retry from a new view),
as is an empty bag mask ("no bag seen").
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

NO_BAG = "no bag seen"
NO_SEAL = "no seal seen"
SEAL_NOT_AT_END = "seal not at an end"


@dataclass(frozen=True)
class GraspPoint:
    """A grasp point (2-D, the input's unit), the bag's axis towards the lug, the closing direction."""

    point: np.ndarray
    axis: np.ndarray
    """Unit vector along the bag from the seal side to the lug side."""
    closing: np.ndarray
    """Unit vector the fingers close along: across the axis (or across the lug, where it was found in 3-D)."""
    yaw: float
    """atan2 of ``closing``, wrapped to (-pi/2, pi/2]."""
    length: float
    """Bag length along the axis (between the quantile ends)."""
    far_end: np.ndarray
    centroid: np.ndarray
    seal_centroid: np.ndarray


@dataclass(frozen=True)
class NoGrasp:
    """No grasp point: ``reason`` is one of :data:`NO_BAG`, :data:`NO_SEAL`, :data:`SEAL_NOT_AT_END`."""

    reason: str


def _wrap_half_turn(angle: float) -> float:
    a = (angle + np.pi / 2) % np.pi - np.pi / 2
    return float(np.pi / 2 if np.isclose(a, -np.pi / 2) else a)


def grasp_from_points(bag: np.ndarray, seal: np.ndarray, inset: float, band: float | None = None,
                      min_bag_points: int = 30, min_seal_points: int = 8, end_quantile: float = 0.995,
                      seal_end_fraction: float = 0.3, lug_length: float | None = None,
                      max_refine_deg: float = 20.0, seal_mass: np.ndarray | None = None, end_zone: float = 0.3,
                      min_end_share: float = 0.6) -> GraspPoint | NoGrasp:
    """The grasp point from the bag's points (N x 2) and the seal's points (M x 2); see the module docstring.

    ``band`` (default ``inset``) is the half-width, along the axis, of the strip whose points centre the
    grasp point across the axis. ``lug_length``: the closing direction is refined to the principal axis of
    the points within that distance of the far end (the lug, a tab wider than long: its long axis is across
    the bag) where it lies within ``max_refine_deg`` of ``n``; the axis and far end follow it.
    """
    bag = np.asarray(bag, float).reshape(-1, 2)
    seal = np.asarray(seal, float).reshape(-1, 2)
    if len(bag) < min_bag_points:
        return NoGrasp(NO_BAG)
    if len(seal) < min_seal_points:
        return NoGrasp(NO_SEAL)
    band = inset if band is None else band
    c = bag.mean(axis=0)
    d = bag - c
    eigenvalues, eigenvectors = np.linalg.eigh(d.T @ d / len(d))
    a = eigenvectors[:, int(np.argmax(eigenvalues))]
    s = seal.mean(axis=0)
    ends = _end_masses(d @ a, seal_mass, end_zone, end_quantile)
    if ends is not None:  # the seal's probability mass at each end decides (step 2b)
        if ends[1] > ends[0]:
            a = -a
        if max(ends) < min_end_share * sum(ends):
            return NoGrasp(SEAL_NOT_AT_END)
    along = float(a @ (s - c))
    if ends is None and along > 0:
        a = -a
        along = -along
    t = d @ a
    t_far, t_near = np.quantile(t, end_quantile), np.quantile(t, 1 - end_quantile)
    length = float(t_far - t_near)
    if ends is None and abs(along) < seal_end_fraction * length / 2:
        return NoGrasp(SEAL_NOT_AT_END)
    n = np.array([-a[1], a[0]])
    if lug_length:  # the lug's own long axis (a tab wider than long) is the closing direction, where it agrees
        tip = d[t > t_far - lug_length]
        if len(tip) >= 10:
            w, v = np.linalg.eigh(np.cov((tip - tip.mean(axis=0)).T))
            m = v[:, int(np.argmax(w))]
            if abs(float(m @ n)) > np.cos(np.deg2rad(max_refine_deg)):
                n = m if m @ n > 0 else -m
                a = np.array([n[1], -n[0]])
                t = d @ a
                t_far = np.quantile(t, end_quantile)
    t_g = t_far - inset
    strip = np.abs(t - t_g) <= band
    u = d[strip] @ n if strip.any() else d @ n
    u_g = float(np.quantile(u, 0.02) + np.quantile(u, 0.98)) / 2
    point = c + t_g * a + u_g * n
    return GraspPoint(point=point, axis=a, closing=n, yaw=_wrap_half_turn(float(np.arctan2(n[1], n[0]))),
                      length=length, far_end=c + t_far * a, centroid=c, seal_centroid=s)


def _end_masses(t: np.ndarray, mass: np.ndarray | None, zone: float, end_quantile: float
                ) -> tuple[float, float] | None:
    """(seal mass at the ``t < t_near + zone L`` end, at the ``t > t_far - zone L`` end) of the bag's points
    with seal probability ``mass``; None without mass in either end zone (or without ``mass``)."""
    if mass is None:
        return None
    mass = np.asarray(mass, float)
    t_far, t_near = np.quantile(t, end_quantile), np.quantile(t, 1 - end_quantile)
    span = zone * (t_far - t_near)
    near, far = float(mass[t < t_near + span].sum()), float(mass[t > t_far - span].sum())
    return None if near + far <= 0 else (near, far)


def aimed(g: GraspPoint, point: np.ndarray, closing: np.ndarray) -> GraspPoint:
    """``g`` aimed at ``point`` with the fingers closing along the unit ``closing`` (a pinch found on the lug
    itself, whose width may lie a little off the bag's axis); the bag's axis, length and ends stay the mask's."""
    n = np.asarray(closing, float)
    return replace(g, point=np.asarray(point, float), closing=n, yaw=_wrap_half_turn(float(np.arctan2(n[1], n[0]))))


def mask_points(mask: np.ndarray) -> np.ndarray:
    """(x, y) = (column, row) of a boolean mask's pixels, as floats."""
    rows, cols = np.nonzero(mask)
    return np.stack([cols, rows], axis=1).astype(float)


def grasp_from_masks(bag_mask: np.ndarray, seal_mask: np.ndarray, inset_px: float, **kwargs) -> GraspPoint | NoGrasp:
    """:func:`grasp_from_points` on two boolean masks, in pixels (x = column, y = row)."""
    return grasp_from_points(mask_points(bag_mask), mask_points(seal_mask & bag_mask), inset_px, **kwargs)
