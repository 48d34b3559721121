"""A simulated RGB-D depth sensor: what an active-stereo camera returns where MuJoCo's depth pass is exact.

Owns the sensor model (pure numpy, every random draw from the ``numpy.random.Generator`` passed in) and its
typed config with the defaults of one real camera class, an Intel RealSense D435-like active-stereo camera.
Must not render (the depth layers come from :meth:`monitorgen.render.SceneRenderer.depth_layers`) and must not
know about labels. Output convention as the RealSense SDK's: depth in metres along the optical axis, ``0``
where the sensor returns nothing.

The model, in the order the effects arise (:func:`simulate_depth`):

1. **Which surface returns** (see-through, :func:`see_through_probability`). The renderer gives a stack of
   depth layers: the front surface (transparent geoms drawn solid), the view with films hidden, and the first
   opaque surface (every transparent geom hidden). On a transparent layer of opacity ``alpha``, seen at
   incidence angle ``theta`` (between the view ray and the surface normal, from depth normals), the projected
   pattern passes and the stereo matcher locks onto the layer behind with probability

       p = see_through_max * (1 - alpha) ** see_through_gamma * T(theta) / T(0),
       T(theta) = 1 - R(theta),  R(theta) = R0 + (1 - R0) (1 - cos theta) ** 5   (Schlick's Fresnel)

   so the clearer the material and the steeper the view (the closer to the surface normal), the more often
   the surface behind is returned. The draw is made per block of ``blob_px`` pixels (a stereo matcher's
   correlation window decides for a patch, not for a pixel), with the same marginal rate.
2. **Missing returns**: on a transparent surface that is not seen through, ``transparent_missing * (1 -
   alpha)`` (no texture for the matcher); ``missing_rate`` anywhere; no return beyond ``max_incidence_deg``
   (grazing), outside ``[min_depth, max_depth]``; holes at specular highlights (:func:`specular_mask`: the
   RGB frame saturated white, grown by ``specular_grow_px``) with probability ``specular_hole_rate``.
3. **Flying pixels** (:func:`flying_pixels`): at depth edges (:func:`depth_edges`: a second difference
   of disparity above ``edge_jump_px``) a share ``flying_rate`` of pixels returns a depth between the near
   and the far side, ``z_near + t (z_far - z_near)``, ``t ~ U(0, 1)`` (the correlation window straddles both).
4. **Range noise and quantisation** (:func:`disparity_noise`), in disparity space as stereo computes it:
   ``d = f B / z`` (pixels), ``d += N(0, subpixel_rms)``, ``d`` rounded to ``disparity_step`` (the D400's
   sub-pixel resolution), ``z = f B / d``, rounded to ``depth_unit`` (the z16 output's unit). To first order
   the RMS error is Intel's ``sigma_z = z^2 * subpixel_rms / (f * B)``: it grows with the square of range.

Figures of the default (:data:`REALSENSE_D435`), with sources:

* ``sigma_z = z^2 s / (f B)`` and ``depth resolution = z^2 / (f B) * disparity step`` with ``f = 0.5 X_res /
  tan(HFOV / 2)``: Grunnet-Jepsen, Sweetser, Woodfill, *Tuning depth cameras for best performance* (Intel
  RealSense white paper, rev. 2.0) and Grunnet-Jepsen et al., *Subpixel linearity improvement for Intel
  RealSense depth cameras* (rev. 1.3). D435: baseline 50 mm, 848 x 480 optimal depth resolution, HFOV about
  87-90 degrees -> ``f`` about 430-447 px (447 used); sub-pixel RMS about 0.08 px on a well-textured target
  (the tuning paper's typical figure); 1/32 px disparity steps (5 sub-pixel bits); 1 mm depth unit.
  At 0.35 m this gives sigma_z about 0.44 mm, at 1 m 3.6 mm, at 2 m 14 mm.
* For comparison (not the default): Khoshelham & Oude Elberink 2012 (Sensors 12(2):1437, Kinect v1
  structured light) measure a random error growing quadratically with range, from a few millimetres at
  close range to about 4 cm at 5 m; a ``kinect_v1``-like config is :data:`KINECT_V1`.
* The transparent-surface, specular and flying-pixel rates are not published figures of the D435: they are
  this model's assumptions (documented in docs/variants.md), chosen so a clear foil is mostly seen through
  head-on and the D435's usual holes on glossy plastic appear.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import MonitorgenError
from .geometry import back_project

NO_RETURN = 0.0
"""The depth written where the sensor returns nothing (RealSense convention)."""
MISSING_LAYER = 255
"""``SensorResult.layer`` value of a pixel without a return."""


@dataclass(frozen=True)
class DepthSensorConfig:
    """An active-stereo depth camera; defaults are the RealSense D435-like class (see the module docstring)."""

    name: str = "realsense_d435"
    baseline: float = 0.050
    """Stereo baseline B, metres (D435: 50 mm)."""
    focal_px: float = 447.0
    """The depth imager's focal length f in its own pixels (848 px wide, HFOV ~87-90 deg)."""
    subpixel_rms: float = 0.08
    """RMS disparity error, pixels (Intel's typical figure on a textured target)."""
    disparity_step: float = 1.0 / 32.0
    """Disparity quantisation, pixels (5 sub-pixel bits)."""
    depth_unit: float = 0.001
    """Output depth quantisation, metres (z16 with 1 mm units)."""
    min_depth: float = 0.17
    """No return closer than this, metres (the D435's minimum Z at 848 x 480 is about 0.17-0.2 m)."""
    max_depth: float = 6.0
    missing_rate: float = 0.002
    """Random dropouts on any surface."""
    max_incidence_deg: float = 80.0
    """No return at grazing incidence beyond this angle."""
    see_through_max: float = 0.9
    """See-through probability of a fully clear layer (alpha 0) seen head-on."""
    see_through_gamma: float = 1.0
    """Exponent on (1 - alpha): larger makes the see-through fall faster with opacity."""
    fresnel_r0: float = 0.04
    """Schlick's R0 of the transparent plastics (PVC / PP, n about 1.5)."""
    transparent_missing: float = 0.25
    """No-return probability on a transparent layer that is not seen through, times (1 - alpha)."""
    blob_px: int = 3
    """Side of the pixel blocks that share one see-through / missing draw (matcher window)."""
    specular_threshold: int = 245
    """A pixel whose smallest RGB channel reaches this is a specular highlight (saturated white)."""
    specular_grow_px: int = 1
    specular_hole_rate: float = 0.85
    edge_jump_px: float = 1.0
    """Second difference of disparity above which a pixel lies on a depth edge, pixels (1 px: about 6 mm of
    depth step at 0.35 m)."""
    flying_rate: float = 0.5
    """Share of depth-edge pixels that return a depth between the two sides."""

    def validate(self) -> None:
        for name in ("baseline", "focal_px", "disparity_step", "depth_unit", "min_depth", "max_depth", "edge_jump_px"):
            if not getattr(self, name) > 0:
                raise MonitorgenError(f"depth sensor {self.name}: {name} must be positive")
        for name in ("missing_rate", "see_through_max", "transparent_missing", "specular_hole_rate", "flying_rate",
                     "fresnel_r0"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise MonitorgenError(f"depth sensor {self.name}: {name} must lie in [0, 1]")
        if self.subpixel_rms < 0 or self.blob_px < 1 or self.specular_grow_px < 0:
            raise MonitorgenError(f"depth sensor {self.name}: subpixel_rms, blob_px, specular_grow_px out of range")
        if not 0 < self.max_incidence_deg <= 90:
            raise MonitorgenError(f"depth sensor {self.name}: max_incidence_deg must lie in (0, 90]")

    def sigma_z(self, z: np.ndarray | float) -> np.ndarray | float:
        """First-order RMS range error at range ``z`` (metres): ``z^2 * subpixel_rms / (f * B)``."""
        return np.asarray(z) ** 2 * self.subpixel_rms / (self.focal_px * self.baseline)

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


REALSENSE_D435 = DepthSensorConfig()
"""The default: a RealSense D435-like active-stereo camera at 848 x 480."""

KINECT_V1 = DepthSensorConfig(name="kinect_v1", baseline=0.075, focal_px=580.0, subpixel_rms=0.125,
                              disparity_step=1.0 / 8.0, min_depth=0.5, max_depth=5.0)
"""A Kinect v1-like structured-light camera (75 mm baseline, f ~ 580 px, 1/8 px disparity steps; with
0.125 px RMS this gives ~2.9 mm at 1 m and ~7 cm at 5 m, the order of Khoshelham & Oude Elberink's figures)."""

SENSOR_MODELS: dict[str, DepthSensorConfig] = {"realsense_d435": REALSENSE_D435, "kinect_v1": KINECT_V1}
MODEL_NAMES = ("none", "default", *SENSOR_MODELS)


def sensor_model(name: str) -> DepthSensorConfig | None:
    """The config of ``--depth-sensor NAME``: ``none`` (clean depth only), ``default`` (= realsense_d435)."""
    if name == "none":
        return None
    if name == "default":
        return REALSENSE_D435
    if name not in SENSOR_MODELS:
        raise MonitorgenError(f"--depth-sensor {name!r}: unknown model; known: {', '.join(MODEL_NAMES)}")
    return SENSOR_MODELS[name]


# --- geometry --------------------------------------------------------------------------------------------------


def depth_points(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """H x W x 3 camera-frame points (OpenCV axes) of a depth image (:func:`monitorgen.geometry.back_project`)."""
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    return back_project(u, v, depth.astype(np.float64), K)


def incidence_cos(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """|cos| of the angle between each pixel's view ray and the surface normal from depth (central differences).

    n = dP/du x dP/dv; the ray is P / |P|. Where the depth is 0 the result is 0 (no surface).
    """
    p = depth_points(depth, K)
    du = np.gradient(p, axis=1)
    dv = np.gradient(p, axis=0)
    # the cross product by components (np.cross on H x W x 3 arrays is several times slower)
    n = np.stack([du[..., 1] * dv[..., 2] - du[..., 2] * dv[..., 1],
                  du[..., 2] * dv[..., 0] - du[..., 0] * dv[..., 2],
                  du[..., 0] * dv[..., 1] - du[..., 1] * dv[..., 0]], axis=-1)
    norm = np.sqrt((n * n).sum(-1)) * np.sqrt((p * p).sum(-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.abs((n * p).sum(-1)) / norm
    return np.where((depth > 0) & (norm > 0), np.clip(np.nan_to_num(c), 0.0, 1.0), 0.0)


def _window(image: np.ndarray, fn) -> np.ndarray:
    """3 x 3 min or max filter (edge-replicated), pure numpy: the elementwise min or max of the nine shifted
    views (``fn`` is ``np.min`` or ``np.max``; much faster than reducing a sliding-window view)."""
    p = np.pad(image, 1, mode="edge")
    h, w = image.shape
    pick = np.minimum if fn is np.min else np.maximum
    out = p[1:h + 1, 1:w + 1].copy()
    for dy in range(3):
        for dx in range(3):
            if dy != 1 or dx != 1:
                pick(out, p[dy:dy + h, dx:dx + w], out=out)
    return out


def depth_edges(depth: np.ndarray, jump_px: float, fb: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(edge mask, 3 x 3 min, 3 x 3 max) of a depth image.

    An edge is a discontinuity, not a slope: the second difference of disparity ``fb / z`` along x or y,
    ``|d[i+1] - 2 d[i] + d[i-1]|``, exceeds ``jump_px``. Disparity is affine in the pixel coordinates on any
    plane, so a plane (however steep) has none, and a step has it on both sides.
    """
    z = depth.astype(np.float64)
    disparity = np.where(z > 0, fb / np.where(z > 0, z, 1.0), 0.0)
    p = np.pad(disparity, 1, mode="edge")
    d2x = np.abs(p[1:-1, 2:] - 2 * p[1:-1, 1:-1] + p[1:-1, :-2])
    d2y = np.abs(p[2:, 1:-1] - 2 * p[1:-1, 1:-1] + p[:-2, 1:-1])
    lo, hi = _window(depth, np.min), _window(depth, np.max)
    return np.maximum(d2x, d2y) > jump_px, lo, hi


# --- the effects (each testable alone) ------------------------------------------------------------------------


def see_through_probability(alpha: np.ndarray, cos_incidence: np.ndarray, cfg: DepthSensorConfig) -> np.ndarray:
    """Probability that the layer behind is returned through a layer of opacity ``alpha`` (0 where alpha = 1)."""
    r0 = cfg.fresnel_r0
    transmission = 1.0 - (r0 + (1.0 - r0) * (1.0 - np.clip(cos_incidence, 0.0, 1.0)) ** 5)
    clear = np.clip(1.0 - np.asarray(alpha, np.float64), 0.0, 1.0) ** cfg.see_through_gamma
    return cfg.see_through_max * clear * transmission / (1.0 - r0)


def block_uniform(shape: tuple[int, int], block: int, rng: np.random.Generator) -> np.ndarray:
    """U(0, 1) values shared by ``block`` x ``block`` pixel tiles (random tile phase); uniform marginals."""
    h, w = shape
    if block <= 1:
        return rng.random(shape)
    oy, ox = rng.integers(0, block, size=2)
    coarse = rng.random(((h + oy) // block + 1, (w + ox) // block + 1))
    ys = (np.arange(h) + oy) // block
    xs = (np.arange(w) + ox) // block
    return coarse[ys[:, None], xs[None, :]]


def specular_mask(rgb: np.ndarray, cfg: DepthSensorConfig) -> np.ndarray:
    """Saturated-white pixels of the RGB frame (min channel >= threshold), grown by ``specular_grow_px``."""
    m = rgb.min(axis=-1) >= cfg.specular_threshold
    for _ in range(cfg.specular_grow_px):
        m = _window(m, np.max)
    return m


def flying_pixels(depth: np.ndarray, valid: np.ndarray, cfg: DepthSensorConfig,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Mix near and far sides at depth edges; returns (depth, mask of flying pixels)."""
    edge, lo, hi = depth_edges(np.where(valid, depth, 0.0), cfg.edge_jump_px, cfg.focal_px * cfg.baseline)
    fly = edge & valid & (lo > 0) & (rng.random(depth.shape) < cfg.flying_rate)
    t = rng.random(depth.shape)
    out = depth.copy()
    out[fly] = (lo + t * (hi - lo))[fly]
    return out, fly


def disparity_noise(depth: np.ndarray, cfg: DepthSensorConfig, rng: np.random.Generator) -> np.ndarray:
    """Range noise and quantisation in disparity space (see the module docstring); 0 stays 0."""
    fb = cfg.focal_px * cfg.baseline
    valid = depth > 0
    d = np.where(valid, fb / np.where(valid, depth, 1.0), 0.0)
    d = d + rng.normal(0.0, cfg.subpixel_rms, size=depth.shape)
    d = np.round(d / cfg.disparity_step) * cfg.disparity_step
    ok = valid & (d > 0)
    z = np.where(ok, fb / np.where(ok, d, 1.0), 0.0)
    return np.round(z / cfg.depth_unit) * cfg.depth_unit


# --- the whole sensor ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DepthLayers:
    """Clean depth layers of one view, front first: ``depths[i]`` (metres, 0 = nothing) and ``alphas[i]``, the
    opacity of the surface seen in layer i (1 where opaque). The last layer must be opaque everywhere."""

    depths: tuple[np.ndarray, ...]
    alphas: tuple[np.ndarray, ...]

    def __post_init__(self) -> None:
        if not self.depths or len(self.depths) != len(self.alphas):
            raise ValueError("DepthLayers needs as many alpha maps as depth layers (at least one)")


@dataclass
class SensorResult:
    depth: np.ndarray
    """H x W float32 metres, 0 where nothing returns."""
    layer: np.ndarray
    """H x W uint8: the layer returned (0 front), :data:`MISSING_LAYER` where nothing returns."""
    flying: np.ndarray
    """H x W bool: flying pixels."""


def simulate_depth(layers: DepthLayers, K: np.ndarray, cfg: DepthSensorConfig, rng: np.random.Generator,
                   rgb: np.ndarray | None = None) -> SensorResult:
    """The sensor's depth image from clean depth layers (see the module docstring for the model)."""
    front = layers.depths[0]
    shape = front.shape
    n = len(layers.depths)
    layer = np.zeros(shape, np.uint8)
    # 1. see-through cascade: from a transparent layer, on to the next with probability p.
    cos = [incidence_cos(d, K) for d in layers.depths]
    alive = layers.alphas[0] < 1.0
    missing = np.zeros(shape, bool)
    for i in range(n - 1):
        p = see_through_probability(layers.alphas[i], cos[i], cfg)
        u = block_uniform(shape, cfg.blob_px, rng)
        go = alive & (u < p)
        # A transparent surface not seen through: no texture for the matcher, sometimes no return.
        stay = alive & ~go
        u2 = block_uniform(shape, cfg.blob_px, rng)
        missing |= stay & (u2 < cfg.transparent_missing * (1.0 - layers.alphas[i]))
        layer[go] = i + 1
        alive = go & (layers.alphas[i + 1] < 1.0)
    stack = np.stack(layers.depths)
    depth = np.take_along_axis(stack, layer[None].astype(np.intp), axis=0)[0].astype(np.float64)
    cos_sel = np.take_along_axis(np.stack(cos), layer[None].astype(np.intp), axis=0)[0]
    # 2. missing returns.
    edge, _, _ = depth_edges(front, cfg.edge_jump_px, cfg.focal_px * cfg.baseline)
    missing |= rng.random(shape) < cfg.missing_rate
    missing |= ~edge & (cos_sel < np.cos(np.deg2rad(cfg.max_incidence_deg)))
    missing |= (depth < cfg.min_depth) | (depth > cfg.max_depth)
    if rgb is not None:
        missing |= specular_mask(rgb, cfg) & (rng.random(shape) < cfg.specular_hole_rate)
    valid = ~missing & (depth > 0)
    # 3. flying pixels at depth edges of what is returned (after the see-through choice).
    depth, fly = flying_pixels(depth, valid, cfg, rng)
    # 4. range noise and quantisation.
    depth = disparity_noise(np.where(valid, depth, 0.0), cfg, rng)
    valid &= depth > 0
    layer[~valid] = MISSING_LAYER
    return SensorResult(np.where(valid, depth, NO_RETURN).astype(np.float32), layer, fly & valid)
