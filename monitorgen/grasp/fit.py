"""Whether a pinch fits where the bag lies: both pads' footprints and the fingers' path checked against the
sensor's depth, the candidate pinches a bag offers (turned about the vertical, further in along its lug), the
choice among them, what a failed pinch teaches the next trial, and where to push a bag that offers none.

Owns the geometry of the check only (pure numpy: a depth image, a label map and camera pose in, verdicts out).
Must not step the physics, render or move the arm (:mod:`.pinch` executes what is chosen here).

The height map. Every ``stride``-th pixel with a sensor return is back-projected (:func:`.perceive.back_project`)
to a world point ``X``; its height in the support frame of the target is ``h = X_z - (a X_x + b X_y + c)`` with
``(a, b, c)`` the target's support plane. A pixel without a return is put where its ray meets the support plane
(:func:`.perceive.ray_to_height`) with ``h = 0``. The sensor sees through the clear bags (it returns the surface
behind or nothing), so a pixel the perception gives to another object is also given that object's local
height: the ``fill_quantile`` quantile of the heights of that object's returns within ``fill_radius`` of the
region looked at (an object seen only through has no such returns and keeps its depth's height). A rigid
object (``rigid``: any class but the target's, a bottle or another medical bag, one stiff body whose edges
stand as high as its middle) is given its top instead: the ``rigid_quantile`` quantile of all its returns
in the map looked at; near its edge a clear pouch returns the table behind it, but a pad coming down there
lands on it.

The pinch frame. A pinch at ``g`` (the fingertips' point, world) closing along the unit horizontal ``n`` with
``a = (n_y, -n_x)`` along the bag: a point's coordinates are ``u = (X - g) . n`` (across, the closing
direction) and ``v = (X - g) . a`` (along the bag). With the fingers pre-opened to ``w`` between the pads' inner
faces, each finger's footprint (pad and finger body, which reach equally low) is ``w/2 - sweep <= |u| <=
w/2 + pad + finger`` (``sweep``: the pads close inwards to the lug's edge, ``lug_half_width``, so the strip they
close through counts too) and ``|v| <= pad_half_width``, each grown by ``margin``. The target's own points count
only where a pad comes down (``|u| >= w/2 - margin``, not the strip it closes through, where a tilted lug's
high end is what it pinches) and only above its lug's top (``h_lug + lug_thickness``: its chamber, a fold; its
welded rim is a thin film that folds under a pad), and are not filled. Right under a pad and its finger
(``w/2 <= |u| <= w/2 + pad + finger``, ``|v| <= pad_half_width``, no margin) any of the target's own pixels
(at least ``max(min_points, own_share * N)``, 15 %) block whatever their depth: on a flat bag seen well that strip
holds none (its rim strip starts 20-22 mm in from the far end), so they are its body or a fold where the bag
is draped over the pile, or a pinch that the perception put off the lug, and the sensor sees through them.

The rules. With ``h_lug`` the lug's underside in the support frame (the pinch height less the fingertips'
clearance), a finger's footprint is *blocked* when at least ``max(min_points, min_share * N)`` of its ``N``
points lie higher than ``h_lug + tolerance`` (a pad landing there stops above the lug's underside and closes
over it, or pushes the lug's neighbour into it). The *path* is blocked when, in the palm's footprint
(``|u| <= palm_half``, ``|v| <= palm_half_along``), points lie higher than ``h_lug + palm_height`` (the
descent would hit the pile with the palm). A pinch fits when neither finger nor the path is blocked.

The candidates of a bag (:func:`variants`), in the order of how much they change the pinch: the straight
pinch, then the approach turned about the vertical by ``+-turns_deg`` (the closing direction ``n`` rotated about the vertical through the lug's centre: the pads still
close on the lug's ends up to the tolerance of a 44 x 22 mm tab), then the pinch further in along the lug's
strip (``g`` moved by ``insets`` towards the seal, the pads further onto the supported side of the lug), then
both. The first that fits is the bag's pinch; :func:`rank` orders the bags (one that fits first, then a whole
bag, then the smaller change of pinch, then the fewer pixels of other objects in the footprint).

Memory (:class:`FailureMemory`): a pinch that failed (not held after the lift) is excluded for the pick's
later trials: a candidate within ``exclude_distance`` and ``exclude_turn_deg`` of it is not tried again; where
one pad slipped (only one pad touched the bag after the lift) the next pinch of that bag starts further in;
where a pad's descent stopped on an object above the lug (the force-controlled descent says which pad, and
at what height), a disc of ``landing_radius`` about that pad's centre at that height is added to the height
map of the later trials' checks (seen by touch where the sensor saw through), so the next pinch turns,
moves in or shifts sideways (``shifts``, along the closing direction) away from it.

No fit for any bag: the least blocked candidate is tried (the check errs on the safe side: about half of
such pinches held on the tuning seeds). It is *hopeless* (:meth:`Verdict.hopeless`) where even that one has a
finger with ``hopeless_share`` of its footprint too high (the lug lies under another object, or hangs off the
pile with the bag's fold where the pads come down): a bag whose pinch is not hopeless is taken first, and a
hopeless one is pushed before its pinch is tried; where a tried pinch that did not fit has failed in the pick
(the check was right), the next trial may push first too: :func:`push_plan` gives a slide of
``push_distance`` along ``d = (g - c_b) / |g - c_b|`` (``c_b`` the centroid of the blocking points: away from
what blocks the pads; never outwards from the work area's centre ``t``: ``d <- d - (d . t) t`` where
``d . t < 0``), pressed on the bag at ``push_in`` from its lug end along its axis.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .perceive import back_project, ray_to_height


@dataclass(frozen=True)
class FitConfig:
    """The gripper's footprint (pre-opened), the rules' tolerances, the candidates, the memory and the push."""

    opening: float = 0.068
    """Between the pads' inner faces as the fingers descend (the motion's pre-open set point), m."""
    pad: float = 0.008
    """Pad thickness across, m."""
    finger: float = 0.012
    """Finger body outside the pad, as low as the pad, m."""
    pad_half_width: float = 0.011
    """Half the pad's width along the bag (22 mm pads), m."""
    lug_half_width: float = 0.022
    """Half the widest lug across the bag (the pads close in to here), m."""
    lug_thickness: float = 0.006
    margin: float = 0.004
    """Every footprint grown by this (the arm's tracking, the depth's edges), m."""
    tolerance: float = 0.003
    """Height above the lug's underside a footprint point may have (sensor noise, 1 mm quantisation), m."""
    min_points: int = 3
    min_share: float = 0.02
    own_share: float = 0.15
    """Share of the points right under a pad that are the bag's own and block (a flat bag of design B seen
    well shows up to about 12 %: its rim strip starts 20 mm in, next to the pad's inner edge)."""
    """A footprint is blocked by at least this many (and this share) of its points too high: fewer are taken
    for the sensor's flying pixels."""
    palm_half: float = 0.0625
    palm_half_along: float = 0.02
    palm_height: float = 0.075
    """The palm's underside above the fingertips, m."""
    stride: int = 2
    fill_radius: float = 0.012
    fill_quantile: float = 0.75
    rigid_quantile: float = 0.9
    """A rigid object's pixels take this quantile of all its returns (its top, see the module docstring)."""
    own_reach: float = 0.027
    """How far in from the bag's far end the fingers may reach along its axis: the first chamber (18 mm tall,
    clear, so the sensor mostly sees through it) starts 28-30 mm in (lug 20-22 mm, rim strip 8 mm), m."""
    turns_deg: tuple[float, ...] = (4.0, -4.0, 8.0, -8.0)
    insets: tuple[float, ...] = (0.003, 0.006)
    """Further in along the lug than the perceived grasp point, m (the 22 mm pad stays on a 20-22 mm lug)."""
    shifts: tuple[float, ...] = (0.005, -0.005)
    """Sideways along the closing direction, m."""
    openings: tuple[float, ...] = (0.054,)
    """Narrower pre-openings tried (the 2F-85 opens to any width): 5 mm to spare each side of the widest lug, so
    each pad comes down nearer the lug's end, where what the lug lies on is no higher than its underside, m."""
    landing_radius: float = 0.008
    """A pad that landed above the lug marks a disc of this radius at its height as blocked for the pick's
    later trials, m."""
    hopeless_share: float = 0.4
    """A pinch none of whose candidates fits is hopeless where even the least blocked one has a finger with this
    share of its footprint too high (on the tuning seeds such pinches, 45-100 % blocked, all failed; those tried
    at up to 41 % held about half the time)."""
    clear_share: float = 0.08
    """A pinch that does not fit is still *clear* where its least blocked candidate has less than this share of a
    finger's footprint too high: on the tuning seeds (101-103, scenes 0-4, two runs) the network's such pinches
    held 15 times in 25, those more blocked 2 in 36, those that fitted 19 in 26 (:attr:`.candidate.Candidate.clear`)."""
    exclude_distance: float = 0.005
    exclude_turn_deg: float = 8.0
    push_distance: float = 0.03
    push_in: float = 0.07
    """Where the closed fingers press on the bag, from its lug end along its axis (its first chamber), m."""


@dataclass
class HeightMap:
    """The view's points in the world (N x 3), their heights above the target's support plane, their
    perceived instance ids (0: none), whether the sensor returned them, and the instance ids of rigid objects."""

    xy: np.ndarray
    h: np.ndarray
    instance: np.ndarray
    valid: np.ndarray
    rigid: frozenset[int] = frozenset()

    def relabelled(self, was: np.ndarray, now: np.ndarray, stride: int) -> "HeightMap":
        """The map with the points of image ``was & ~now`` (a mask's pixels cut off it: a neighbour) given an
        instance id of their own, another object's (the map's points are every ``stride``-th pixel)."""
        off = (was & ~now)[::stride, ::stride].ravel()
        ids = self.instance.copy()
        ids[off] = int(ids.max(initial=0)) + 1
        return HeightMap(self.xy, self.h, ids, self.valid, self.rigid)

    def near(self, point: np.ndarray, radius: float) -> "HeightMap":
        """The points within ``radius`` (x, y) of ``point``: what one bag's checks look at."""
        keep = np.abs(self.xy - np.asarray(point, float)[:2]).max(axis=1) <= radius
        return HeightMap(self.xy[keep], self.h[keep], self.instance[keep], self.valid[keep], self.rigid)


def height_map(depth: np.ndarray, instance: np.ndarray, K: np.ndarray, T: np.ndarray, plane: np.ndarray,
               stride: int = 2, rigid: frozenset[int] = frozenset()) -> HeightMap:
    """Back-project every ``stride``-th pixel (see the module docstring); ``rigid``: the instance ids of rigid
    objects (any class but the target's)."""
    rows, cols = np.mgrid[0:depth.shape[0]:stride, 0:depth.shape[1]:stride]
    px = np.stack([cols.ravel(), rows.ravel()], axis=1).astype(float)
    valid = depth[rows.ravel(), cols.ravel()] > 0
    world = np.empty((len(px), 3))
    world[valid] = back_project(px[valid], depth, K, T)
    world[~valid] = ray_to_height(px[~valid], K, T, float(plane[2])) if (~valid).any() else world[~valid]
    support = plane[0] * world[:, 0] + plane[1] * world[:, 1] + plane[2]
    h = np.where(valid, world[:, 2] - support, 0.0)
    return HeightMap(world[:, :2], h, instance[rows.ravel(), cols.ravel()].astype(np.int64), valid,
                     frozenset(int(i) for i in rigid))


@dataclass(frozen=True)
class Pinch:
    """One candidate pinch: fingertip point (world, 3), closing direction (2), and how it differs from the
    perceived one (turn about the vertical, rad; inset further in along the lug, m)."""

    point: np.ndarray
    closing: np.ndarray
    turn: float = 0.0
    inset: float = 0.0
    reach: float = 0.0
    """How far in from the bag's far end along its axis the fingers reach (0: not known), m."""
    shift: float = 0.0
    """Sideways, along the closing direction (the lug stays between the pads: 12 mm to spare each side), m."""
    opening: float = 0.0
    """Between the pads' inner faces as the fingers descend (0: :attr:`FitConfig.opening`), m."""

    @property
    def change(self) -> float:
        """How far from the perceived pinch (1 = a 4 degree turn, a 3 mm inset, a 5 mm shift sideways or the
        fingers pre-opened narrower)."""
        return abs(np.rad2deg(self.turn)) / 4.0 + self.inset / 0.003 + abs(self.shift) / 0.005 + (self.opening > 0)

    def width(self, cfg: "FitConfig") -> float:
        """Between the pads' inner faces as the fingers descend, m."""
        return self.opening or cfg.opening


@dataclass
class Verdict:
    """The check of one pinch: fits, and per finger / the palm how many points lie too high, and why not."""

    fits: bool
    high: tuple[int, int, int]
    reason: str | None = None
    blocking: np.ndarray | None = None
    """The points (N x 2, world) that block it."""
    share: float = 0.0
    """The largest share, over the two fingers, of a footprint's points that lie too high."""

    def hopeless(self, cfg: "FitConfig") -> bool:
        """Whether a finger would come down well onto what blocks it (``hopeless_share`` of its footprint)."""
        return not self.fits and self.share >= cfg.hopeless_share


def _rotate(v: np.ndarray, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def check(pinch: Pinch, hm: HeightMap, target_instance: int, lug_under: float, cfg: FitConfig = FitConfig()
          ) -> Verdict:
    """Both fingers' footprints and the palm's path against the height map (rules: the module docstring);
    ``lug_under``: the lug's underside in the support frame."""
    n = pinch.closing / np.linalg.norm(pinch.closing)
    a = np.array([n[1], -n[0]])
    d = hm.xy - pinch.point[:2]
    u, v = d @ n, d @ a
    near = (np.abs(u) < cfg.palm_half + cfg.margin + cfg.fill_radius) & (np.abs(v) < cfg.palm_half_along + 0.02)
    own = hm.instance == target_instance
    inner = cfg.lug_half_width - cfg.margin
    w = pinch.width(cfg)
    outer = w / 2 + cfg.pad + cfg.finger + cfg.margin
    along = cfg.pad_half_width + cfg.margin
    high, blocking, own_blocked, share = [], [], [], 0.0
    for side in (-1.0, 1.0):
        us = side * u
        core = near & (us >= inner) & (us <= outer) & (np.abs(v) <= along)
        grown = near & ~own & (us >= inner - cfg.fill_radius) & (us <= outer + cfg.fill_radius) & (
            np.abs(v) <= along + cfg.fill_radius)
        h = _filled(hm, core, grown, cfg)
        # the target's own points block only where a pad comes down (not in the strip it closes through, where
        # a tilted lug's high end is what it pinches) and above the lug's top (its chamber, a fold)
        own_core = own[core]
        landing = us[core] >= w / 2 - cfg.margin
        too = (h > lug_under + cfg.tolerance + np.where(own_core, cfg.lug_thickness, 0.0)) & (~own_core | landing)
        # where the pad itself comes down (no margin) the bag's own pixels mean its body or a fold lies there
        # (a flat, well-seen bag has none: its rim strip starts further in): seen through, it still blocks
        under = (us >= w / 2) & (us <= w / 2 + cfg.pad + cfg.finger) & (
            np.abs(v) <= cfg.pad_half_width) & near
        on_own = int((under & own).sum())
        if on_own >= max(cfg.min_points, int(np.ceil(cfg.own_share * under.sum()))):
            own_blocked.append(hm.xy[under & own])
        need = max(cfg.min_points, int(np.ceil(cfg.min_share * core.sum())))
        high.append(int(too.sum()) + on_own)
        share = max(share, float(too.sum()) / max(int(core.sum()), 1))
        if too.sum() >= need:
            blocking.append(hm.xy[core][too])
    palm = near & (hm.instance != target_instance) & (np.abs(u) <= cfg.palm_half + cfg.margin) & (
        np.abs(v) <= cfg.palm_half_along + cfg.margin) & hm.valid
    palm_high = int((hm.h[palm] > lug_under + cfg.palm_height).sum())
    high.append(palm_high)
    reason = None
    if blocking:
        reason = "pad on another object"
    elif own_blocked:
        reason, blocking = "pad on the bag itself", own_blocked
    elif palm_high >= cfg.min_points:
        reason = "descent hits the pile"
        blocking.append(hm.xy[palm][hm.h[palm] > lug_under + cfg.palm_height])
    pts = np.concatenate(blocking) if blocking else None
    return Verdict(reason is None, (high[0], high[1], high[2]), reason, pts, share)


def _filled(hm: HeightMap, core: np.ndarray, grown: np.ndarray, cfg: FitConfig) -> np.ndarray:
    """Heights of the ``core`` points, each other object's pixels raised to that object's local height (the
    quantile of its returns in ``grown``), a rigid object's to its top (the quantile of all its returns in the
    map): what a see-through return hides."""
    h = np.where(hm.valid[core], hm.h[core], 0.0)
    ids = hm.instance[core]
    for i in np.unique(ids[ids > 0]):
        rigid = int(i) in hm.rigid
        returns = hm.h[(hm.valid if rigid else grown & hm.valid) & (hm.instance == i)]
        if len(returns) >= 5:
            q = cfg.rigid_quantile if rigid else cfg.fill_quantile
            h = np.where(ids == i, np.maximum(h, np.quantile(returns, q)), h)
    return h


def variants(point: np.ndarray, closing: np.ndarray, axis: np.ndarray, cfg: FitConfig = FitConfig(),
             first_inset: float = 0.0, base_inset: float = 0.0) -> list[Pinch]:
    """The candidates of one bag, in the order they are tried (module docstring); ``axis`` points from the
    seal to the lug, ``first_inset``: start this much further in (after a pad slipped); ``base_inset``: the
    perceived point's distance in from the far end (for each candidate's ``reach``)."""
    out = []
    lug_axis = np.asarray(axis, float)[:2] / np.linalg.norm(axis[:2])
    n = np.asarray(closing, float)[:2] / np.linalg.norm(closing[:2])
    for opening in (0.0, *cfg.openings):
        outer = (opening or cfg.opening) / 2 + cfg.pad + cfg.finger
        for inset in (0.0, *cfg.insets):
            inset = inset + first_inset
            for shift in (0.0, *cfg.shifts):
                g = np.r_[point[:2] - inset * lug_axis + shift * n, point[2]]
                for turn in (0.0, *np.deg2rad(cfg.turns_deg)):
                    # the fingers' corner deepest into the bag: t_g + outer |sin(turn)| + half-width cos(turn)
                    reach = base_inset + inset + outer * abs(np.sin(turn)) + cfg.pad_half_width * np.cos(turn)
                    out.append(Pinch(g, _rotate(n, turn), float(turn), float(inset), float(reach), float(shift),
                                     float(opening)))
    # at a tie: further in before shifted before turned before pre-opened narrower
    out.sort(key=lambda p: (round(p.change, 6), p.opening > 0, p.turn != 0.0, p.shift != 0.0))
    return out


@dataclass
class FailureMemory:
    """The pinches that failed in this pick, and which bags slipped out of one pad."""

    failed: list[Pinch] = field(default_factory=list)
    slipped_near: list[np.ndarray] = field(default_factory=list)
    unfit_failures: int = 0
    """Failed pinches that were tried though none fitted (the check was right): a push may follow."""
    landings: list[tuple[np.ndarray, float]] = field(default_factory=list)
    """Where a pad came down on something above the lug: (world x, y of the pad's centre, the height above
    the support where it stopped)."""

    def landed(self, pinch: Pinch, closing_used: np.ndarray, touched: list, height: float,
               cfg: FitConfig = FitConfig()) -> None:
        """Pads that stopped on an object above the lug (left pad on ``-closing_used``, right on ``+``)."""
        n = np.asarray(closing_used, float)[:2] / np.linalg.norm(closing_used[:2])
        for side, what in zip((-1.0, 1.0), touched):
            if what is not None and what != "table":
                self.landings.append((pinch.point[:2] + side * (pinch.width(cfg) / 2 + cfg.pad / 2) * n,
                                      float(height)))

    def with_landings(self, hm: HeightMap, cfg: FitConfig = FitConfig()) -> HeightMap:
        """The height map with each landing's disc added (instance -1: another object, seen by touch)."""
        if not self.landings:
            return hm
        ring = np.stack(np.meshgrid(np.linspace(-1, 1, 7), np.linspace(-1, 1, 7)), -1).reshape(-1, 2)
        disc = ring[np.hypot(ring[:, 0], ring[:, 1]) <= 1.0] * cfg.landing_radius
        xy = np.concatenate([hm.xy] + [c + disc for c, _ in self.landings])
        h = np.concatenate([hm.h] + [np.full(len(disc), z) for _, z in self.landings])
        extra = len(xy) - len(hm.xy)
        return HeightMap(xy, h, np.r_[hm.instance, np.full(extra, -1)], np.r_[hm.valid, np.ones(extra, bool)],
                         hm.rigid)

    def excluded(self, pinch: Pinch, cfg: FitConfig = FitConfig()) -> bool:
        for f in self.failed:
            turn = abs(np.arctan2(f.closing[0] * pinch.closing[1] - f.closing[1] * pinch.closing[0],
                                  float(f.closing @ pinch.closing)))
            turn = min(turn, np.pi - turn)  # a half turn is the same pinch
            if np.linalg.norm(f.point[:2] - pinch.point[:2]) < cfg.exclude_distance and \
                    np.rad2deg(turn) < cfg.exclude_turn_deg:
                return True
        return False

    def first_inset(self, point: np.ndarray, cfg: FitConfig = FitConfig()) -> float:
        """Further in for a bag whose lug slipped out of a pad near ``point``."""
        near = any(np.linalg.norm(p[:2] - point[:2]) < 0.03 for p in self.slipped_near)
        return cfg.insets[0] if near else 0.0

    def learn(self, pinch: Pinch, contacts: list[bool] | None, fitted: bool = True) -> None:
        self.failed.append(pinch)
        self.unfit_failures += 0 if fitted else 1
        if contacts is not None and sum(bool(c) for c in contacts) == 1:
            self.slipped_near.append(pinch.point)


def choose(point: np.ndarray, closing: np.ndarray, axis: np.ndarray, hm: HeightMap, target_instance: int,
           lug_under: float, memory: FailureMemory, cfg: FitConfig = FitConfig(), base_inset: float = 0.0
           ) -> tuple[Pinch | None, Verdict, int, Pinch]:
    """The bag's first candidate that fits and was not excluded (or None), the verdict of the one returned
    (where none fits: the least blocked one's, with the straight one's reason), how many were checked, and the
    least blocked candidate."""
    first = memory.first_inset(point, cfg)
    reach = cfg.palm_half + cfg.margin + cfg.fill_radius + max(cfg.insets) + max(map(abs, cfg.shifts)) + 0.03
    hm = memory.with_landings(hm.near(point, reach), cfg)
    tried, best, best_v, straight_v = 0, None, None, None
    for p in variants(point, closing, axis, cfg, first, base_inset):
        if memory.excluded(p, cfg) or p.reach > cfg.own_reach:
            continue
        tried += 1
        v = check(p, hm, target_instance, lug_under, cfg)
        straight_v = v if straight_v is None else straight_v
        if v.fits:
            return p, v, tried, p
        score = sum(v.high)
        if best is None or score < best[0]:
            best, best_v = (score, p), v
    fallback = best[1] if best else Pinch(np.asarray(point, float), np.asarray(closing, float))
    if straight_v is None:
        return None, Verdict(False, (0, 0, 0), "every pinch excluded"), tried, fallback
    return None, Verdict(False, best_v.high, straight_v.reason, best_v.blocking, best_v.share), tried, fallback


def push_plan(point: np.ndarray, axis: np.ndarray, blocking: np.ndarray | None, cfg: FitConfig = FitConfig(),
              centre: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(where the closed fingers press: world x, y; the unit slide direction) for a bag whose pinch at
    ``point`` (its lug's far end) is blocked by ``blocking`` points: away from their centroid; with none
    known, along the bag's axis away from its lug (towards the seal: off whatever the lug overhangs). A slide
    that would carry the bag away from the work area's ``centre`` slides along it instead (the component
    pointing outwards removed: a bag pushed towards the image border is no longer seen whole)."""
    a = np.asarray(axis, float)[:2] / np.linalg.norm(axis[:2])
    press = point[:2] - cfg.push_in * a
    d = -a
    if blocking is not None and len(blocking) and np.linalg.norm(point[:2] - blocking.mean(axis=0)) > 1e-3:
        d = point[:2] - blocking.mean(axis=0)
    d = d / np.linalg.norm(d)
    if centre is not None and np.linalg.norm(np.asarray(centre[:2]) - press) > 1e-3:
        t = (np.asarray(centre[:2], float) - press) / np.linalg.norm(np.asarray(centre[:2]) - press)
        if d @ t < 0:
            d = d - (d @ t) * t
            d = d / np.linalg.norm(d) if np.linalg.norm(d) > 1e-6 else t
    return press, d
