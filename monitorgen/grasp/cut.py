"""A bag mask that bleeds onto a neighbour, cut back to one bag of a known design, anchored at its seal.

Owns the rectangle fit and the cut (pure numpy/OpenCV: a mask's points on the lug's plane in, which of them
are the bag's out). A network's bag mask often runs onto the object beside or under the bag (another bag of the
same class, a pouch): the mask is then wider or longer than any design, its principal axis and far end are the
pair's, and the grasp point lands between them. The bag itself is a rectangle of a known size (the object
models' bounds, :func:`.confidence.design_sizes`) with its seal (nozzle and cap) at one end, so the part of the
mask that is the bag is the design's rectangle, laid from the seal along the bag, that the mask fills best.
Must not render, move the arm or run the network (:mod:`.candidate` calls this).

The maths. ``x_i`` are the mask's points on the plane (m), rasterised into ``cell`` squares: the occupied cells'
centres ``c_k``. Each seal blob ``b`` (a connected component of the seal pixels in the mask, at least
``min_seal_px``, holding at least ``min_blob_share`` of the mask's seal mass ``sum p_i``) anchors rectangles: for
an axis ``a(theta) = (cos theta, sin theta)`` (from the seal towards the lug, ``theta`` in steps of
``step_deg`` over the full turn) and ``n`` a quarter turn from it, the blob's points ``s_j`` give the port end
``t_0 = q_{2 %}(s_j . a) - end_margin`` and its centre across ``u_0 = median(s_j . n)``; design ``(L, W)``
and an offset ``o`` across (``offsets`` points evenly within ``+-(W / 2 - seal_inset)``: the nozzle sits off the
centre line on design B) give the rectangle ``t_0 <= t <= t_0 + L``, ``|u - (u_0 + o)| <= W / 2``. Its score is
the cells it covers less the cells it leaves empty, ``2 n_in - L W / cell^2``: the rectangle along the bag (all
filled) beats one laid across the bleed (partly empty). The best rectangle over blobs, angles, designs and
offsets, grown by ``margin``, keeps the mask's points inside it; the cut is applied only where it drops at
least ``min_drop`` of them (a mask of one bag lies inside its rectangle and is left as it is), and the anchor
blob's seal pixels are the bag's seal (a second blob in the mask is the neighbour's seal, or a seal put on the
lug).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class CutConfig:
    """The rectangle fit's steps and the cut's thresholds (see the module docstring)."""

    enabled: bool = True
    cell: float = 0.003
    step_deg: float = 3.0
    offsets: int = 5
    seal_inset: float = 0.012
    """The seal's centre lies at least this far in from the bag's long edges, m."""
    end_margin: float = 0.004
    """The port's end lies this far beyond the seal blob's 2 % quantile along the axis, m."""
    elongation: float = 1.8
    """A seal blob this elongated (ratio of its principal axes' spreads) gives the bag's axis a prior."""
    prior_deg: float = 25.0
    band: float = 0.012
    side_weight: float = 2.0
    """The mask's cells in the ``band`` beyond the rectangle's cleaner long side count this much against it: a
    bled mask runs on over one side of the bag, the bag's other side is its own edge."""
    margin: float = 0.008
    """The kept rectangle grown by this on every side (the mask's edge, the bag's bend), m."""
    min_drop: float = 0.08
    min_seal_px: int = 8
    min_blob_share: float = 0.3


@dataclass(frozen=True)
class Cut:
    """The fit: which of the mask's points and seal pixels are the bag's, the rectangle, and how much it dropped."""

    keep: np.ndarray
    """Boolean over the mask's points: inside the grown rectangle."""
    seal: np.ndarray
    """Boolean over the mask's pixels: the anchor blob's seal pixels."""
    axis: np.ndarray
    design: tuple[float, float]
    score: float
    dropped: float
    """Share of the mask's points outside the rectangle."""

    def to_json(self) -> dict:
        return {"design_mm": [round(1000 * v, 1) for v in self.design], "dropped": round(self.dropped, 3),
                "axis": [round(float(v), 3) for v in self.axis]}


def seal_blobs(seal_mask: np.ndarray, min_px: int) -> list[np.ndarray]:
    """The seal's connected components (8-connected) of at least ``min_px`` pixels, as boolean images."""
    n, comp = cv2.connectedComponents(seal_mask.astype(np.uint8), connectivity=8)
    blobs = [comp == k for k in range(1, n)]
    return [b for b in blobs if int(b.sum()) >= min_px]


def _cells(xy: np.ndarray, cell: float) -> np.ndarray:
    """The occupied cells' centres of points ``xy`` (N x 2) on a ``cell`` grid."""
    return (np.unique(np.floor(xy / cell).astype(np.int64), axis=0) + 0.5) * cell


def angles(seal: np.ndarray, cfg: CutConfig) -> np.ndarray:
    """The axis angles tried for an anchor blob's points (M x 2): the full turn, or within ``prior_deg`` of the
    blob's own long axis (either way along it) where the blob is elongated (the nozzle and cap stand along the
    bag's axis)."""
    full = np.deg2rad(np.arange(0.0, 360.0, cfg.step_deg))
    if len(seal) < 3:
        return full
    w, v = np.linalg.eigh(np.cov((seal - seal.mean(axis=0)).T))
    if w[0] <= 0 or np.sqrt(w[1] / w[0]) < cfg.elongation:
        return full
    phi = float(np.arctan2(v[1, 1], v[0, 1]))
    off = (full - phi + np.pi / 2) % np.pi - np.pi / 2
    return full[np.abs(off) <= np.deg2rad(cfg.prior_deg)]


def fit_rectangle(xy: np.ndarray, anchors: list[np.ndarray], designs: tuple[tuple[float, float], ...],
                  cfg: CutConfig = CutConfig()) -> tuple[float, int, np.ndarray, float, float, tuple[float, float]]:
    """(score, anchor index, axis, t_0, u centre, design) of the best rectangle (module docstring) over the
    anchors' points (each M x 2, on the plane of ``xy``)."""
    cells = _cells(xy, cfg.cell)
    best = (-np.inf, -1, np.array([1.0, 0.0]), 0.0, 0.0, designs[0])
    area = {d: d[0] * d[1] / cfg.cell ** 2 for d in designs}
    for k, seal in enumerate(anchors):
        for theta in angles(seal, cfg):
            a = np.array([np.cos(theta), np.sin(theta)])
            n = np.array([-a[1], a[0]])
            t0 = float(np.quantile(seal @ a, 0.02)) - cfg.end_margin
            u0 = float(np.median(seal @ n))
            t, u = cells @ a - t0, cells @ n - u0
            for d in designs:
                length, width = d
                along = (t >= 0) & (t <= length)
                half = max(width / 2 - cfg.seal_inset, 0.0)
                for o in np.linspace(-half, half, cfg.offsets):
                    across = u - o
                    inside = float((along & (np.abs(across) <= width / 2)).sum())
                    beyond = along & (np.abs(across) > width / 2) & (np.abs(across) <= width / 2 + cfg.band)
                    sides = min(float((beyond & (across > 0)).sum()), float((beyond & (across < 0)).sum()))
                    score = 2.0 * inside - area[d] - cfg.side_weight * sides
                    if score > best[0]:
                        best = (score, k, a, t0, u0 + o, d)
    return best


def cut_to_design(xy: np.ndarray, mask_rc: np.ndarray, seal_mask: np.ndarray, seal_p: np.ndarray, to_plane,
                  designs: tuple[tuple[float, float], ...], cfg: CutConfig = CutConfig()) -> Cut | None:
    """The cut of one mask (module docstring): ``xy`` its points on the plane (N x 2, in the order of
    ``mask_rc``, their (row, column) pixels), ``seal_mask`` the seal pixels (boolean image), ``seal_p`` the seal
    probability at each point (N), ``to_plane`` maps (column, row) pixels (M x 2) to the plane. None where no
    blob anchors a rectangle or the cut would drop less than ``min_drop``."""
    if not cfg.enabled or len(xy) < 30:
        return None
    blobs = seal_blobs(seal_mask, cfg.min_seal_px)
    index = np.zeros(seal_mask.shape, np.int64) - 1
    index[mask_rc[:, 0], mask_rc[:, 1]] = np.arange(len(mask_rc))
    total = float(np.sum(seal_p))
    anchors, pixels = [], []
    for b in blobs:
        inside = index[b]
        mass = float(np.sum(seal_p[inside[inside >= 0]]))
        if total > 0 and mass < cfg.min_blob_share * total:
            continue
        rows, cols = np.nonzero(b)
        anchors.append(to_plane(np.stack([cols, rows], axis=1).astype(float)))
        pixels.append(b)
    if not anchors:
        return None
    score, k, a, t0, uc, design = fit_rectangle(xy, anchors, designs, cfg)
    n = np.array([-a[1], a[0]])
    t, u = xy @ a - t0, xy @ n - uc
    keep = (t >= -cfg.margin) & (t <= design[0] + cfg.margin) & (np.abs(u) <= design[1] / 2 + cfg.margin)
    dropped = 1.0 - float(keep.mean())
    if dropped < cfg.min_drop:
        return None
    return Cut(keep=keep, seal=pixels[k], axis=a, design=design, score=score, dropped=dropped)
