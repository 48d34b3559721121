"""A perceived target as a candidate for the pick: its grasp point and 3-D pinch point on its lug as the depth shows
it, how blocked its fingers' footprint looks, its cues (:mod:`.confidence`), its rank among the others, and
which of two looks' candidates of one bag is kept.

Owns the per-candidate computations and the ranking rule; pure numpy/OpenCV on a view, its label map and its
depth. Must not move the arm, step the physics or render (:mod:`.trial` does, and calls these).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from . import confidence as C
from . import cut as X
from . import fit as F
from . import grasp_point as G
from . import lug as L
from .perceive import View, project, ray_to_height, support_plane

if TYPE_CHECKING:  # the trial's config is only a type here (trial imports this module)
    from .trial import TrialConfig


@dataclass
class Candidate:
    """A perceived target with its grasp point (or why none), how free and whole it looks, and the pinch
    chosen for it (:func:`.fit.choose`: the first candidate pinch that fits, None where none does)."""

    target: object
    result: G.GraspPoint | G.NoGrasp
    point: np.ndarray | None = None
    blocked: float = 1.0
    whole: bool = False
    pinch: F.Pinch | None = None
    verdict: F.Verdict | None = None
    checked: int = 0
    fallback: F.Pinch | None = None
    support_z: float = 0.0
    cues: C.Cues | None = None
    seen: G.GraspPoint | None = None
    """The grasp point as computed, also where the cues then rejected the bag."""
    centre: np.ndarray | None = None
    """The mask's centroid on the table (its pixels' rays at 5 mm), m."""
    lug: L.Lug | None = None
    """The lug as the depth shows it (:mod:`.lug`), where found."""
    cut: X.Cut | None = None
    """Where the mask bled onto a neighbour: its cut back to one bag (:mod:`.cut`); ``target`` is then the cut one."""

    clear: bool = False
    """Its pinch fits, or the least blocked one has less than :attr:`.fit.FitConfig.clear_share` of a finger's
    footprint too high (set by the trial's check)."""
    hm: F.HeightMap | None = None
    """The height map its pinches were checked in (the view's, its cut-off pixels another object's)."""
    lug_under: float = 0.0
    """The lug's underside over the support plane, the check's reference height, m."""

    @property
    def fits(self) -> bool:
        return self.pinch is not None

    @property
    def trust(self) -> float:
        return 0.0 if self.cues is None else self.cues.trust

    def key(self) -> tuple:
        """The ranking: a grasp point first, then a clear pinch (one that fits, or nearly: :attr:`clear`), a
        trusted bag (:mod:`.confidence`), a pinch that fits, a whole bag, a free footprint, the smaller change of
        pinch, the less blocked, the more trusted, the longer."""
        ok = isinstance(self.result, G.GraspPoint)
        length = self.result.length if ok else 0.0
        change = self.pinch.change if self.pinch is not None else 99.0
        trusted = self.cues is not None and self.cues.trusted
        return (not ok, not self.clear, not trusted, not self.fits, not self.whole, self.blocked > 0.05,
                round(change, 2), round(self.blocked, 3), -round(self.trust, 2), -length)

    def choice(self) -> dict:
        """What the report records of the pinch chosen for this target (or why none fits)."""
        v = self.verdict
        out = {"fits": self.fits, "checked": self.checked, "why_not": None if v is None else v.reason,
               "too_high_points": None if v is None else list(v.high)}
        p = self.pinch or self.fallback
        if p is not None:
            out.update(turn_deg=float(np.rad2deg(p.turn)), inset_mm=float(1000 * p.inset),
                       shift_mm=float(1000 * p.shift), opening_mm=float(1000 * p.opening))
        return out


def choose_pinch(cand: Candidate, memory: F.FailureMemory, fit: F.FitConfig, inset: float) -> None:
    """The candidate's pinch checked in its height map (:func:`.fit.choose`), the failure memory's exclusions and
    landings applied: sets ``pinch``, ``verdict``, ``checked``, ``fallback`` and ``clear``."""
    result, point = cand.result, cand.point
    cand.pinch, cand.verdict, cand.checked, cand.fallback = F.choose(
        point, result.closing, result.axis, cand.hm, cand.target.instance, cand.lug_under, memory, fit, inset)
    cand.clear = cand.fits or (cand.checked > 0 and cand.verdict.share < fit.clear_share)


def rank(cands: list[Candidate], fit: F.FitConfig) -> list[Candidate]:
    """The candidates in the order they are tried: :meth:`Candidate.key`, then (stable) a hopeless pinch after
    any other as clear and as trusted."""
    def hopeless(k: Candidate) -> bool:
        return k.verdict is not None and k.pinch is None and k.verdict.hopeless(fit)

    out = sorted(cands, key=Candidate.key)
    out.sort(key=lambda k: (not isinstance(k.result, G.GraspPoint), not k.clear,
                            not (k.cues is not None and k.cues.trusted), hopeless(k)))
    return out


def _outline(bag_px: np.ndarray, seal_px: np.ndarray, view: View, height: float, cfg: TrialConfig,
             seal_mass: np.ndarray | None = None) -> G.GraspPoint | G.NoGrasp:
    """The mask's grasp geometry (:mod:`.grasp_point`) with its pixels' rays cut at ``height`` (the bag's own
    depth is not used for its outline: the sensor mostly sees through it); ``seal_mass``: the seal probability of
    each bag pixel (the seal's end from its mass at each end)."""
    K, T = view.K, view.world_T_camera
    bag_w = ray_to_height(bag_px, K, T, height)
    seal_w = ray_to_height(seal_px, K, T, height) if len(seal_px) else np.zeros((0, 3))
    return G.grasp_from_points(bag_w[:, :2], seal_w[:, :2], cfg.inset, lug_length=cfg.lug_length,
                               seal_mass=seal_mass)


def cut_target(target, labels, view: View, depth: np.ndarray, stuff_ids: tuple[int, ...], seal_p: np.ndarray,
               designs: tuple[tuple[float, float], ...], cfg: TrialConfig, rng: np.random.Generator
               ) -> tuple[object, X.Cut | None]:
    """The target cut back to one bag of a known design where its mask bleeds onto a neighbour (:mod:`.cut`:
    the mask's rays at the lug's mid-height over the support plane, the seal probability ``seal_p`` image):
    (a target with the cut mask and the anchor blob's seal, the cut), or (``target``, None) where no cut is due."""
    K, T = view.K, view.world_T_camera
    plane = support_plane(target.mask, labels, depth, K, T, stuff_ids, rng)
    height = float(plane[2]) + cfg.lug.thickness / 2
    rows, cols = np.nonzero(target.mask)
    xy = ray_to_height(np.stack([cols, rows], axis=1).astype(float), K, T, height)[:, :2]
    cut = X.cut_to_design(xy, np.stack([rows, cols], axis=1), target.part, seal_p[rows, cols],
                          lambda px: ray_to_height(px, K, T, height)[:, :2], designs, cfg.cut)
    if cut is None:
        return target, None
    mask = np.zeros_like(target.mask)
    mask[rows[cut.keep], cols[cut.keep]] = True
    return type(target)(target.instance, mask, cut.seal & mask), cut


def locate(target, labels, view: View, depth: np.ndarray, stuff_ids: tuple[int, ...], cfg: TrialConfig,
           clearance: float, rng: np.random.Generator, seal_p: np.ndarray | None = None
           ) -> tuple[G.GraspPoint | G.NoGrasp, np.ndarray | None, L.Lug | None]:
    """A target's grasp point, its 3-D pinch point (the fingertips' point) and its lug from the depth.

    The support plane (:func:`.perceive.support_plane`); the mask's outline on the horizontal plane at the
    lug's mid-height over it gives the bag's axis, its seal's end (from the seal probability ``seal_p``'s mass
    at each end where given) and a first guess (:mod:`.grasp_point`); the
    lug itself is then found in 3-D on its own pixels (:func:`.lug.locate_lug`: its top plane from their
    returns, its outline on that plane from their rays): the grasp point is the lug's centre line ``inset``
    inside its far end, the fingertips at its underside there plus ``clearance``, the fingers closing along the
    lug's width. The outline is then cut once more at the lug's height (the bag's length and ends for its
    cues). Without enough of the mask near the guess, the guess stands, on the support plane.
    """
    K, T = view.K, view.world_T_camera
    plane = support_plane(target.mask, labels, depth, K, T, stuff_ids, rng)
    bag_px, seal_px = G.mask_points(target.mask), G.mask_points(target.part)
    mass = None if seal_p is None else seal_p[bag_px[:, 1].astype(int), bag_px[:, 0].astype(int)]
    height = float(plane[2]) + cfg.lug.thickness / 2
    result = _outline(bag_px, seal_px, view, height, cfg, mass)
    if not isinstance(result, G.GraspPoint):
        return result, None, None
    lug = L.locate_lug(bag_px, depth, K, T, plane, result.point, result.far_end, result.axis, height, cfg.inset,
                       rng, cfg.lug)
    if lug is None:
        return result, np.array([*result.point, height - cfg.lug.thickness / 2 + clearance]), None
    again = _outline(bag_px, seal_px, view, float(lug.centre[2]), cfg, mass)
    result = again if isinstance(again, G.GraspPoint) else result
    closing = lug.closing(result.closing, cfg.lug.max_roll_deg)
    result = G.aimed(result, lug.centre[:2], closing)
    return result, np.array([*lug.centre[:2], lug.fingertip_z(clearance)]), lug


def footprint_blocked(target, labels, result: G.GraspPoint, point: np.ndarray, view: View, cfg: TrialConfig
                      ) -> float:
    """Share of the fingers' footprint (a rectangle about the grasp point, across x along the bag's axis)
    whose pixels show another object (any thing instance other than the target)."""
    a, n = np.r_[result.axis, 0.0], np.r_[result.closing, 0.0]
    across, along = cfg.footprint
    corners = [point + sx * across * n + sy * along * a for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    px = project(np.array(corners), view.K, view.world_T_camera)
    poly = np.zeros(labels.semantic.shape, np.uint8)
    cv2.fillConvexPoly(poly, np.round(px).astype(np.int32), 1)
    inside = poly > 0
    total = int(inside.sum())
    if total == 0:
        return 1.0
    other = (labels.instance > 0) & ~target.mask
    return float((other & inside).sum() / total)


def same_bag(first: Candidate, others: list[Candidate], match_distance: float) -> Candidate | None:
    """Of ``others`` (another look's candidates), the one whose mask's centroid lies nearest the first's, within
    ``match_distance``; None where none does."""
    near = [(float(np.linalg.norm(o.centre - first.centre)), k) for k, o in enumerate(others) if o.centre is not None]
    near = [(dist, k) for dist, k in near if dist <= match_distance]
    return others[min(near)[1]] if near else None


def second_choice(first: Candidate, others: list[Candidate], match_distance: float) -> Candidate | None:
    """The second look's candidate that replaces ``first``, or None (keep the first). Only a candidate with a grasp
    point whose cues all agree (trusted and whole: not doubtful) replaces: the other view of the same bag
    (:func:`same_bag`) where the first has no grasp point, is not trusted, or is less trusted by its cues' trust;
    where the first has no grasp point and its bag is not found again, the second look's best. Where the first's
    pinch is not clear (:attr:`Candidate.clear`: it does not fit, and the least blocked one, which would be tried,
    comes down well onto something), a trusted candidate of the second look whose pinch is clear replaces it (the
    same bag's where it is one of them, else the best ranked). A second look that is no surer than the
    first changes nothing (its grasp point would be a guess, and a pinch at a guess disturbs the pile)."""
    def sure(c: Candidate | None) -> bool:
        return c is not None and isinstance(c.result, G.GraspPoint) and c.cues is not None and not c.cues.doubtful

    same = same_bag(first, others, match_distance)
    first_ok = isinstance(first.result, G.GraspPoint) and first.cues is not None
    if sure(same):
        return same if not first_ok or not first.cues.trusted or same.trust > first.trust else None
    if not first_ok and same is None and others and sure(others[0]):
        return others[0]
    if first_ok and not first.clear:  # a clear pinch of a trusted bag beats one that is not
        fitting = [o for o in others if isinstance(o.result, G.GraspPoint) and o.clear and o.cues is not None
                   and o.cues.trusted and o.cues.rejected is None]
        if fitting:
            return same if any(o is same for o in fitting) else fitting[0]
    return None


def touches_border(mask: np.ndarray, b: int) -> bool:
    return bool(mask[:b].any() or mask[-b:].any() or mask[:, :b].any() or mask[:, -b:].any())


def lug_at_border(bag: np.ndarray, result: G.GraspPoint, view, c: TrialConfig) -> bool:
    """Whether the bag's mask touches the image border within 3 insets of its far (lug) end."""
    b = c.border_px
    edge = np.zeros_like(bag)
    edge[:b], edge[-b:], edge[:, :b], edge[:, -b:] = True, True, True, True
    rows, cols = np.nonzero(bag & edge)
    if len(rows) == 0:
        return False
    world = ray_to_height(np.stack([cols, rows], axis=1), view.K, view.world_T_camera, 0.003)[:, :2]
    t = (world - result.far_end) @ result.axis
    return bool(np.any(t > -3 * c.inset))
