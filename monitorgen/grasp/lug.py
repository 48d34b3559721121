"""The lug in 3-D: its top plane from the depth's returns on its own pixels, its outline on that plane from the
mask's rays, its centre, axis, width direction and tilt, and the pinch's point and closing direction from them.

Owns the lug's pose as the sensor sees it (pure numpy: a mask's pixels, a depth image and camera pose in, a
:class:`Lug` out). The mask's outline on the table plane (:mod:`.grasp_point`) gives only the bag's axis and a
first guess; a lug that lies on the pile, or hangs tilted off it, is found here. Must not render, move the
arm or step the physics (:mod:`.candidate` calls this).

The maths. ``(a_s, b_s, c_s)`` is the support plane ``z = a_s x + b_s y + c_s`` under the bag, ``g`` and ``a``
the first guess's grasp point and axis (seal -> lug) on the table plane, ``T = [R | t]`` the camera's pose.

1. **The lug's pixels**: the mask's pixels whose rays, cut with the horizontal plane at the guess's height,
   fall within ``window`` of ``g`` (the whole tab, whatever the guess's error across).
2. **Its top plane**: those of them with a return are back-projected (``X = R z K^-1 (u, v, 1) + t``); a
   return less than ``above_table`` over the support plane is the table seen through the lug's clear film
   and is dropped; RANSAC (:func:`.perceive.fit_plane`: 3-point hypotheses, 2 mm inliers, least squares on
   the best set) fits ``z = a x + b y + c`` to the rest. The film's see-through returns onto an object
   beneath lie below and scatter over other surfaces, the sensor's returns of the tab's top (about half its
   pixels) lie on one plane. With fewer than ``min_points`` returns the plane is horizontal at their
   ``top_quantile`` (the lug's top), with fewer than 8 at the support plane + the lug's thickness (it lies
   on the table). The upward unit normal is ``N = (-a, -b, 1) / |(-a, -b, 1)|``; the tilt
   ``theta = acos(N_z)``.
3. **Its outline**: every lug pixel's ray ``X(s) = t + s d``, ``d = R K^-1 (u, v, 1)``, cut with the top
   plane (:func:`.perceive.ray_to_plane`), in the plane's frame ``e_1`` (the guess's axis lifted into the
   plane: ``(a_x, a_y, a . (a, b))`` normalised), ``e_2 = N x e_1``: 2-D points ``q_i``. The mask is exact
   where the depth is not, so the outline is the mask's and the depth only says which plane it lies on.
4. **Its orientation**: the tab (``2 h_w`` wide across the bag, longer than ``tip``) is matched: for each
   axis ``a(phi)`` at ``phi`` in ``+-search_deg`` (steps of ``search_step_deg``) about ``e_1``, with ``t_i =
   q_i . a``, the far end ``t_f`` (the ``end_quantile`` of ``t_i``) and the tip's centre across ``u_c`` (the
   mid-point of the 2 % and 98 % quantiles of ``u_i = q_i . n``, ``n`` = ``a`` turned a quarter turn, over
   ``t_i > t_f - tip``), the score is the number of the plane's inlier returns in the box ``t_f - tip < t <
   t_f + 2 mm``, ``|u - u_c| < h_w``: the returns of the tab's outer strip, the most where the box lies along
   the tab. The best axis is refined by the principal axis of the tip's points (its long axis is the width
   ``n``), at most ``refine_steps`` times, each turn under ``max_refine_deg``, until it turns less than 0.1
   degrees, never further than ``search_deg`` from ``e_1`` (the fingers turn no more from the mask's axis).
5. **The pinch**: the grasp point ``inset`` inside the far end on the tab's centre line, ``p = o + (t_f -
   inset) a + u_c n`` on the top plane, lowered half the lug's thickness along ``N`` onto its mid-plane:
   ``c = p - (h / 2) N``, the lug's centre as the pinch aims at it. The fingertips go to the lug's underside
   below ``c``, ``c_z - (h / 2) / cos(theta)``, plus the clearance. The fingers close horizontally along the
   horizontal part of the tab's width direction ``w = n_1 e_1 + n_2 e_2`` (``(w_x, w_y)`` normalised): a lug
   tilted about its width (hanging along the bag, the usual drape) keeps ``w`` level and its end faces square
   to the pads; one rolled about the bag's axis by ``rho = asin(w_z)`` presents its ends ``2 h_w sin(rho)``
   apart in height, within the 37.5 mm pads up to ``max_roll_deg``, beyond which the fingers keep the mask's
   closing direction (the lug's height still from its plane).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bag import LUG_HALF_THICKNESS
from .perceive import back_project, fit_plane, ray_to_height, ray_to_plane


@dataclass(frozen=True)
class LugConfig:
    """The tab's known size and the rules' thresholds (see the module docstring)."""

    thickness: float = 2 * LUG_HALF_THICKNESS
    half_width: float = 0.021
    """Half the tab's width across the bag (A 22 mm, B 20 mm), m."""
    tip: float = 0.013
    """The outer strip of the tab that is matched (the tab is 20-22 mm long; the rim's film starts past it), m."""
    window: float = 0.04
    """Mask pixels within this of the first guess are the lug's (its half-diagonal is 25 mm), m."""
    plane_reach: float = 0.015
    """Only the returns of pixels this far in from the guess's far end give the top plane: the first chamber
    (18 mm tall, sloping with a draped lug) starts 28-30 mm in, 21 mm in the table plane at 40 degrees, m."""
    above_table: float = 0.002
    """A return less than this over the support plane is the table seen through the lug's film, m."""
    min_points: int = 20
    top_quantile: float = 0.8
    """With too few returns for a plane: the lug's top at this quantile of their heights."""
    inlier_tol: float = 0.002
    search_deg: float = 45.0
    search_step_deg: float = 2.0
    refine_steps: int = 30
    max_refine_deg: float = 25.0
    end_quantile: float = 0.995
    max_roll_deg: float = 40.0


@dataclass(frozen=True)
class Lug:
    """The lug as the depth shows it: its centre on the mid-plane (world, m), its axis (towards the far end) and
    width direction in its plane (3-D unit vectors), the upward normal, the tilt, and what it came from."""

    centre: np.ndarray
    axis: np.ndarray
    width: np.ndarray
    normal: np.ndarray
    far_end: np.ndarray
    """The far end's point on the tab's centre line, on the top plane (world, m)."""
    returns: int
    """Returns of the lug's pixels over the table (after the see-through ones were dropped)."""
    from_plane: bool
    """Whether the top plane was fitted (False: horizontal at the returns' quantile, or the table's + thickness)."""
    thickness: float

    @property
    def tilt(self) -> float:
        """The angle between the lug's normal and the vertical, rad."""
        return float(np.arccos(np.clip(self.normal[2], -1.0, 1.0)))

    @property
    def roll(self) -> float:
        """The width direction's angle to the horizontal, rad."""
        return float(np.arcsin(np.clip(abs(self.width[2]), 0.0, 1.0)))

    def fingertip_z(self, clearance: float) -> float:
        """The fingertips' height: the lug's underside below its centre, plus ``clearance``."""
        return float(self.centre[2] - self.thickness / 2 / max(self.normal[2], 0.1) + clearance)

    def closing(self, fallback: np.ndarray, max_roll_deg: float) -> np.ndarray:
        """The horizontal closing direction: the width's horizontal part, else (rolled too far) ``fallback``."""
        w = self.width[:2]
        if np.rad2deg(self.roll) > max_roll_deg or np.linalg.norm(w) < 1e-6:
            return np.asarray(fallback, float)
        w = w / np.linalg.norm(w)
        return w if w @ fallback >= 0 else -w


def top_plane(points: np.ndarray, support: np.ndarray, rng: np.random.Generator, cfg: LugConfig
              ) -> tuple[np.ndarray, np.ndarray, bool]:
    """(the lug's top plane ``(a, b, c)``, the returns kept, whether it was fitted) from the back-projected
    returns of its pixels (step 2 of the module docstring)."""
    over = points[:, 2] - (support[0] * points[:, 0] + support[1] * points[:, 1] + support[2])
    kept = points[over > cfg.above_table]
    coef = fit_plane(kept, rng, tol=cfg.inlier_tol) if len(kept) >= cfg.min_points else None
    if coef is not None:
        return np.asarray(coef, float), kept, True
    z = float(np.quantile(kept[:, 2], cfg.top_quantile)) if len(kept) >= 8 else float(support[2] + cfg.thickness)
    return np.array([0.0, 0.0, z]), kept, False


def _frame(axis_xy: np.ndarray, plane: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(e_1, e_2, N): the plane's frame with e_1 over ``axis_xy`` (step 3)."""
    a = np.asarray(axis_xy, float) / np.linalg.norm(axis_xy)
    e1 = np.array([a[0], a[1], plane[0] * a[0] + plane[1] * a[1]])
    e1 /= np.linalg.norm(e1)
    normal = np.array([-plane[0], -plane[1], 1.0]) / np.linalg.norm([-plane[0], -plane[1], 1.0])
    return e1, np.cross(normal, e1), normal


def _tip(q: np.ndarray, a: np.ndarray, cfg: LugConfig) -> tuple[float, np.ndarray, np.ndarray]:
    """(far end ``t_f``, the tip's mask, ``n``) of the outline ``q`` along the unit axis ``a``."""
    t = q @ a
    t_far = float(np.quantile(t, cfg.end_quantile))
    return t_far, t > t_far - cfg.tip, np.array([-a[1], a[0]])


def _centre_across(q: np.ndarray, tip: np.ndarray, n: np.ndarray) -> float:
    u = q[tip] @ n
    return float(np.quantile(u, 0.02) + np.quantile(u, 0.98)) / 2


def orient(q: np.ndarray, inliers: np.ndarray, cfg: LugConfig) -> np.ndarray:
    """The tab's unit axis in the plane's 2-D frame (step 4): the best-scoring box over ``+-search_deg`` about
    (1, 0), refined by the tip's principal axis."""
    best, a = -1, np.array([1.0, 0.0])
    if len(inliers) >= cfg.min_points:
        for phi in np.deg2rad(np.arange(-cfg.search_deg, cfg.search_deg + 1e-9, cfg.search_step_deg)):
            cand = np.array([np.cos(phi), np.sin(phi)])
            t_far, tip, n = _tip(q, cand, cfg)
            u_c = _centre_across(q, tip, n)
            ti, ui = inliers @ cand, inliers @ n
            score = int(((ti > t_far - cfg.tip) & (ti < t_far + 0.002) & (np.abs(ui - u_c) < cfg.half_width)).sum())
            if score > best:
                best, a = score, cand
    for _ in range(cfg.refine_steps):
        _, tip, n = _tip(q, a, cfg)
        if tip.sum() < 10:
            break
        w, v = np.linalg.eigh(np.cov((q[tip] - q[tip].mean(axis=0)).T))
        m = v[:, int(np.argmax(w))]
        cos = abs(float(m @ n))
        if cos < np.cos(np.deg2rad(cfg.max_refine_deg)):
            break
        m = m if m @ n > 0 else -m
        if m[1] < np.cos(np.deg2rad(cfg.search_deg)):  # no further than the search from the mask's axis
            break
        a = np.array([m[1], -m[0]])
        if cos > np.cos(np.deg2rad(0.1)):
            break
    return a


def locate_lug(pixels: np.ndarray, depth: np.ndarray, K: np.ndarray, T: np.ndarray, support: np.ndarray,
               guess: np.ndarray, far_end: np.ndarray, axis: np.ndarray, guess_z: float, inset: float,
               rng: np.random.Generator, cfg: LugConfig = LugConfig()) -> Lug | None:
    """The lug of a bag whose mask has ``pixels`` (column, row), from ``depth`` (0: no return), near the first
    guess ``guess`` (x, y on the horizontal plane ``z = guess_z``) with the bag's axis ``axis`` (seal -> lug):
    the module docstring's steps; None where too few of the mask's pixels lie near the guess."""
    flat = ray_to_height(pixels, K, T, guess_z)[:, :2]
    near = np.linalg.norm(flat - guess[:2], axis=1) < cfg.window
    px = pixels[near]
    if len(px) < cfg.min_points:
        return None
    outer = (flat[near] - far_end[:2]) @ (axis / np.linalg.norm(axis)) > -cfg.plane_reach
    valid = (depth[px[:, 1].astype(int), px[:, 0].astype(int)] > 0) & outer
    points = back_project(px[valid], depth, K, T) if valid.any() else np.zeros((0, 3))
    plane, kept, fitted = top_plane(points, support, rng, cfg)
    e1, e2, normal = _frame(axis, plane)
    outline = ray_to_plane(px, K, T, plane)
    o = outline.mean(axis=0)
    q = np.stack([(outline - o) @ e1, (outline - o) @ e2], axis=1)
    on = np.abs(kept[:, 2] - (plane[0] * kept[:, 0] + plane[1] * kept[:, 1] + plane[2])) < cfg.inlier_tol
    inliers = np.stack([(kept[on] - o) @ e1, (kept[on] - o) @ e2], axis=1) if fitted else np.zeros((0, 2))
    a = orient(q, inliers, cfg)
    t_far, tip, n = _tip(q, a, cfg)
    u_c = _centre_across(q, tip, n)
    axis3, width3 = a[0] * e1 + a[1] * e2, n[0] * e1 + n[1] * e2
    top = o + (t_far - inset) * axis3 + u_c * width3
    return Lug(centre=top - cfg.thickness / 2 * normal, axis=axis3, width=width3, normal=normal,
               far_end=o + t_far * axis3 + u_c * width3, returns=len(kept), from_plane=fitted,
               thickness=cfg.thickness)
