"""How far to trust a perceived bag: its cues from the masks' own confidence, the rule that ranks or rejects it,
and whether a second look is due.

Owns the cues of one candidate bag and the verdicts drawn from them; pure numpy on the perception's masks and
probabilities and the grasp's geometry. Must not render, move the arm or run the network (:mod:`.perceive`
supplies the probabilities, :mod:`.trial` acts on the verdicts).

The cues of a candidate. ``M`` is its mask, ``p`` the seal-probability image (the network's part head, softmax,
at the seal's channel; for a perception without probabilities, the oracle, its seal mask as 0 / 1), ``x_i``
the mask's pixels on the lug's height plane (metres), ``a`` the grasp's axis (from the seal towards the lug),
``n`` across it, ``f`` the far (lug) end, ``t_i = (x_i - f) . a`` (from ``-L`` at the seal's end to 0):

- score ``s``: the instance's detection score (without one: 1);
- seal mass ``m = sum_{i in M} p_i`` (pixels);
- seal end share ``e = sum_{i in M, t_i < -L/2} p_i / m``: the share of the seal's mass in the half the grasp
  takes for the seal's (1: all of it at that end; 0.5: split between both ends, as a mask that bleeds onto a
  neighbour's seal, or a seal put on the lug, shows);
- length ``L`` (the grasp's, end quantile to end quantile along ``a``) and width ``W`` (the 2-98 % spread of
  ``(x_i - f) . n``) against the known designs' ``(L_d, W_d)`` (the object models' bounds, :func:`design_sizes`).

The verdicts:

- rejected where ``L > max L_d + long_tol`` ("mask longer than any bag design") or ``W > max W_d + wide_tol``
  ("mask wider than any bag design"): such a mask spans more than one object; or where ``m < min_seal_mass``
  ("seal too faint");
- whole: ``L`` within ``length_tol`` of the nearest design's ``L_d*`` and ``W`` at most ``width_tol`` over its
  ``W_d*`` (narrower is allowed: a bent or partly hidden bag; wider is a mask bled sideways onto a neighbour,
  which puts the grasp point off the lug's middle);
- trust ``= s e f_L`` with ``f_L = 1`` for a whole bag, else ``min(1, L / L_d*)`` (a bag partly hidden looks
  short);
- trusted: ``s >= min_score`` and ``e >= min_end_share`` (the trusted candidates rank first);
- doubtful (a second look from another view is due): rejected, not trusted or not whole.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .clutter import object_models

LONGER = "mask longer than any bag design"
WIDER = "mask wider than any bag design"
FAINT = "seal too faint"
REJECTIONS = (LONGER, WIDER, FAINT)


@dataclass(frozen=True)
class ConfidenceConfig:
    """The cues' thresholds (see the module docstring)."""

    min_score: float = 0.7
    min_end_share: float = 0.8
    min_seal_mass: float = 6.0
    """Seal probability summed over the mask, pixels (``grasp_point``'s "no seal seen" needs 8 seal pixels)."""
    length_tol: float = 0.02
    """A bag within this of a design's length (and not too wide) is whole, m."""
    width_tol: float = 0.02
    """Wider than the nearest design by more than this: not whole, m (on seed 101's first scene the network's
    masks that failed measured 125-144 mm across against design A's 105, those held 90-112 mm)."""
    long_tol: float = 0.04
    """Longer than the longest design by more than this: not one bag, m (a bag on a 5 cm pile seen from 0.42 m
    projects up to 13 % longer onto the lug's plane)."""
    wide_tol: float = 0.04


@dataclass(frozen=True)
class Cues:
    """One candidate's cues and verdicts (see the module docstring)."""

    score: float
    seal_mass: float
    end_share: float
    length: float
    width: float
    whole: bool
    trust: float
    trusted: bool
    rejected: str | None

    @property
    def doubtful(self) -> bool:
        """The cues disagree: an implausible mask, a weak instance, a seal not at one end, or a length off every
        design."""
        return self.rejected is not None or not (self.trusted and self.whole)

    def to_json(self) -> dict:
        return {"score": round(self.score, 3), "seal_mass_px": round(self.seal_mass, 1),
                "end_share": round(self.end_share, 3), "length_mm": round(1000 * self.length, 1),
                "width_mm": round(1000 * self.width, 1), "whole": self.whole, "trust": round(self.trust, 3),
                "trusted": self.trusted, "rejected": self.rejected}


@lru_cache(maxsize=4)
def design_sizes(target_class: str = "transfusion_bag") -> tuple[tuple[float, float], ...]:
    """(length, width) of every design of the target class in the object-set files: its model's bounds in x (lug
    to cap) and y (:func:`.clutter.object_models`)."""
    bags, _ = object_models(target_class)
    sizes = []
    for asset in bags:
        lo, hi = asset.bounds()
        sizes.append((float(hi[0] - lo[0]), float(hi[1] - lo[1])))
    return tuple(sizes)


def end_share(t: np.ndarray, p: np.ndarray, length: float) -> float:
    """Share of the seal's probability mass ``p`` in the seal's half (``t < -length / 2``); 0 without mass."""
    m = float(p.sum())
    return 0.0 if m <= 0 else float(p[t < -length / 2].sum() / m)


def size_fit(length: float, width: float, designs: tuple[tuple[float, float], ...], cfg: ConfidenceConfig
             ) -> tuple[bool, float]:
    """(whole, f_L): whole where ``length`` lies within ``length_tol`` of the nearest design's and ``width`` at
    most ``width_tol`` over that design's; ``f_L`` 1 for a whole bag, else ``min(1, L / L_d*)``."""
    near_l, near_w = min(designs, key=lambda d: abs(length - d[0]))
    whole = abs(length - near_l) < cfg.length_tol and width <= near_w + cfg.width_tol
    return whole, 1.0 if whole else min(1.0, length / near_l)


def rejection(length: float, width: float, mass: float, designs: tuple[tuple[float, float], ...],
              cfg: ConfidenceConfig) -> str | None:
    """Why the candidate is not one plausible bag: longer or wider than every design by the tolerance, or a seal
    too faint; None where it is plausible."""
    if length > max(d[0] for d in designs) + cfg.long_tol:
        return LONGER
    if width > max(d[1] for d in designs) + cfg.wide_tol:
        return WIDER
    if mass < cfg.min_seal_mass:
        return FAINT
    return None


def cues(points: np.ndarray, seal_p: np.ndarray, score: float, far_end: np.ndarray, axis: np.ndarray,
         length: float, designs: tuple[tuple[float, float], ...], cfg: ConfidenceConfig = ConfidenceConfig()
         ) -> Cues:
    """A candidate's cues from its mask's points (N x 2, m, on the lug's plane), their seal probabilities (N),
    its detection score and its grasp's far end, axis and length; the verdicts as the module docstring says."""
    d = np.asarray(points, float) - far_end
    t = d @ axis
    u = d @ np.array([-axis[1], axis[0]])
    width = float(np.quantile(u, 0.98) - np.quantile(u, 0.02)) if len(u) else 0.0
    mass = float(np.sum(seal_p))
    share = end_share(t, np.asarray(seal_p, float), length)
    whole, f_len = size_fit(length, width, designs, cfg)
    trusted = score >= cfg.min_score and share >= cfg.min_end_share
    return Cues(score=float(score), seal_mass=mass, end_share=share, length=float(length), width=width,
                whole=whole, trust=float(score * share * f_len), trusted=trusted,
                rejected=rejection(length, width, mass, designs, cfg))
