"""The mask pipeline of one pose: a blue/black pair and what the robot placed -> labels and opacity matte.

Owns :func:`mask_pose` (chains the steps of :mod:`monitorgen.mask.steps`), the placed-object footprints
(projected with the pose's camera) and the instance/class assignment. Must not read files, the manifest
as a whole, or any ground truth: its inputs are two frames, the camera and the placed-object list.

Per pose (paper section 2.2.2, variant B, steps 1..8):

1. close each channel of the blue frame (and of the black frame, step 6);
2. quantise the blue frame's colours; 3. the clusters in the screen's HSV range are screen, the rest
   object candidates; the screen's own level gives the opacity ``alpha`` of every pixel (see steps);
   object = opacity above a threshold, or a non-screen colour with light in the black frame; the outer
   contours are filled (holes closed, except see-through holes such as a hanging lug's, where the screen
   shows with no opacity);
4. the object masks of the blue frame, one per separate region;
5. applied to the black frame; 6. closed, quantised and segmented in HSV: object light above the black
   level confirms a faint region;
7. the outline contours, refined to the half-opacity line (anti-aliased and blurred edges);
8. parts, inside each object, by the class's colour/opacity ranges (the seal as the most opaque part).

Instances are the separate regions; each takes the class of the placed object whose projected footprint
it overlaps most (regions that overlap no footprint are dropped, regions of one object merged).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .. import labels as L
from . import steps
from .config import MaskConfig


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics ``K`` (3 x 3) and pose ``world_T_camera`` (4 x 4, OpenCV axes: x right, y down, z fwd)."""

    K: np.ndarray
    world_T_camera: np.ndarray
    width: int
    height: int

    @classmethod
    def from_manifest(cls, record: dict) -> "Camera":
        return cls(np.asarray(record["K"], float), np.asarray(record["world_T_camera"], float),
                   int(record["width"]), int(record["height"]))

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N x 2) of world points (N x 3), and which lie in front of the camera."""
        camera_T_world = np.linalg.inv(self.world_T_camera)
        p = points_world @ camera_T_world[:3, :3].T + camera_T_world[:3, 3]
        z = p[:, 2]
        uv = (p @ self.K.T)[:, :2] / np.where(np.abs(z) > 1e-9, z, 1e-9)[:, None]
        return uv, z > 1e-6


@dataclass(frozen=True)
class PlacedObject:
    """One object the robot cell placed: class, instance number and its pose (no image information)."""

    class_id: int
    instance: int
    position: np.ndarray
    quat_wxyz: np.ndarray
    half_extent: np.ndarray

    @classmethod
    def from_manifest(cls, record: dict) -> "PlacedObject":
        return cls(int(record["class_id"]), int(record["instance"]), np.asarray(record["position"], float),
                   np.asarray(record["quat_wxyz"], float), np.asarray(record["half_extent"], float))

    def corners(self) -> np.ndarray:
        """The 8 world corners of its bounding box: x, y symmetric about the origin, z from 0 to 2 hz."""
        hx, hy, hz = self.half_extent
        local = np.array([[sx * hx, sy * hy, z] for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, 2 * hz)])
        w, x, y, z = self.quat_wxyz / np.linalg.norm(self.quat_wxyz)
        rot = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ])
        return local @ rot.T + self.position


def footprint(obj: PlacedObject, camera: Camera, margin: int) -> np.ndarray:
    """Bool mask of the object's projected bounding box (convex hull of its corners), dilated by ``margin``."""
    out = np.zeros((camera.height, camera.width), np.uint8)
    uv, front = camera.project(obj.corners())
    if front.sum() < 3:
        return out.astype(bool)
    hull = cv2.convexHull(np.rint(uv[front]).astype(np.int32))
    cv2.fillConvexPoly(out, hull, 1)
    if margin > 0:
        out = cv2.dilate(out, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin + 1, 2 * margin + 1)))
    return out.astype(bool)


@dataclass
class Instance:
    """One labelled object instance: its id in the label map, class, pixel count and the placed object."""

    instance: int
    class_id: int
    area: int
    placed_index: int


@dataclass
class PoseMasks:
    """The pipeline's output for one pose: labels (for every frame of the pose), opacity matte, instances."""

    labels: L.LabelMap
    alpha: np.ndarray
    instances: list[Instance] = field(default_factory=list)
    dropped_regions: int = 0


def _disc(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


def screen_and_opacity(blue: np.ndarray, black: np.ndarray, config: MaskConfig, rng: np.random.Generator):
    """Steps 1-3 on the blue frame and the pair: (closed blue, closed black, screen mask, alpha, background).

    ``screen`` is the paper's HSV segmentation of the quantised blue frame (saturated blue clusters);
    ``background`` is it grown into the glare by the level fit (see :func:`steps.screen_level`).
    """
    blue_c = steps.close_channels(blue, config.close_kernel)
    black_c = steps.close_channels(black, config.close_kernel)
    q = steps.quantise_colours(blue_c, config.clusters, rng, config.quantiser, config.kmeans_iterations,
                               config.kmeans_epsilon, config.histogram_bits)
    hue = steps.hsv_segment(q, config.screen_hue, (0, 255), (0, 255))
    d = blue_c[..., 2].astype(np.float32) - black_c[..., 2].astype(np.float32)
    if hue.any():
        hsv_c = cv2.cvtColor(np.clip(np.rint(q.centres), 0, 255).astype(np.uint8)[None], cv2.COLOR_RGB2HSV)[0]
        sat = np.median(hsv_c[:, 1][q.labels][hue])
        val = np.median(hsv_c[:, 2][q.labels][hue])
        screen = steps.hsv_segment(q, config.screen_hue, (int(config.screen_saturation_fraction * sat), 255),
                                   (int(config.screen_min_value_fraction * val), 255))
        if screen.any():
            screen &= d >= 0.5 * float(np.median(d[screen]))
    else:
        screen = hue
    if config.opacity_screen == "estimated":
        background = cv2.erode(screen.astype(np.uint8), _disc(1)).astype(bool)
        level = steps.screen_level(blue_c, black_c, background, config.opacity_screen_sigma,
                                   iterations=config.opacity_iterations, reject=config.opacity_reject)
    else:
        background, level = screen, 255.0
    alpha = steps.opacity(blue, black, level)
    grown = cv2.GaussianBlur(steps.opacity(blue_c, black_c, level), (0, 0), 1.0) < config.opacity_reject
    return blue_c, black_c, screen, alpha, grown | background


def mask_pose(
    blue: np.ndarray,
    black: np.ndarray,
    placed: list[PlacedObject],
    camera: Camera,
    config: MaskConfig,
    rng: np.random.Generator,
) -> PoseMasks:
    """Labels and opacity matte of one pose (see the module docstring for the steps)."""
    if blue.shape != black.shape or blue.ndim != 3:
        raise ValueError(f"blue {blue.shape} and black {black.shape} frames must be equal RGB images")
    h, w = blue.shape[:2]
    cfg = config.scaled(h, w)

    # Steps 1-3: screen and opacity from the blue frame and the pair.
    blue_c, black_c, screen, alpha, background = screen_and_opacity(blue, black, cfg, rng)
    alpha_s = cv2.GaussianBlur(alpha, (0, 0), cfg.alpha_smooth_sigma) if cfg.alpha_smooth_sigma > 0 else alpha
    noise = _robust_sd(alpha_s[background]) if background.any() else 0.0
    threshold = max(cfg.alpha_threshold, cfg.alpha_noise_factor * noise)
    feet = [footprint(o, camera, cfg.footprint_margin) for o in placed]
    any_foot = np.logical_or.reduce(feet) if feet else np.zeros((h, w), bool)
    void = _void_region(alpha_s, any_foot, cfg)

    # Steps 3-4: object candidates by opacity; steps 5-6: the black frame inside the non-screen pixels:
    # the object's own light above the screen's (black level, glare) confirms a faint region.
    candidate = (alpha_s >= threshold) & ~void
    own_light = black_c.max(axis=2).astype(np.float32) - steps.background_light(black_c, background,
                                                                                 cfg.opacity_screen_sigma)
    masked = steps.apply_mask(own_light, ~screen & ~void)
    lit = cv2.GaussianBlur(masked, (0, 0), 1.0) >= cfg.black_min_value
    candidate |= lit & (alpha_s >= 0.5 * threshold) & ~void
    filled, _ = steps.outer_contours_filled(candidate, cfg.min_object_area)

    # Step 7: outlines refined to the half-opacity line; then see-through holes open again.
    refined = _refine_edges(filled, alpha_s, cfg) & ~void
    refined = _reopen_see_through_holes(refined, candidate, alpha_s, noise, cfg)
    comp, n = steps.object_masks(refined, cfg.min_object_area)

    # Instances and classes from the placed objects.
    semantic = np.zeros((h, w), np.uint8)
    instance = np.zeros((h, w), np.uint8)
    part = np.zeros((h, w), np.uint8)
    semantic[~void] = L.TABLE
    owner: dict[int, np.ndarray] = {}
    dropped = 0
    for region in range(1, n + 1):
        m = comp == region
        overlaps = [int((m & f).sum()) for f in feet]
        if not overlaps or max(overlaps) == 0:
            dropped += 1
            continue
        k = int(np.argmax(overlaps))
        owner[k] = owner.get(k, np.zeros((h, w), bool)) | m
    instances = []
    light_level = steps.background_light(black_c, background, cfg.opacity_screen_sigma)
    hsv_own = cv2.cvtColor(steps.own_colour(black, alpha, light_level), cv2.COLOR_RGB2HSV)
    for k in sorted(owner, key=lambda i: placed[i].instance):
        m = owner[k]
        obj = placed[k]
        semantic[m] = obj.class_id
        instance[m] = obj.instance
        ranges = cfg.parts.get(L.SEMANTIC_CLASSES[obj.class_id])
        if ranges:
            part[m] = part_labels(hsv_own, alpha_s, m, ranges, cfg, pixels_per_mm(obj, camera))[m]
        instances.append(Instance(obj.instance, obj.class_id, int(m.sum()), k))

    objects = semantic >= L.THING_IDS[0]
    near = cv2.dilate(objects.astype(np.uint8), _disc(1)).astype(bool)
    matte = np.where(near, alpha, 0.0).astype(np.float32)
    return PoseMasks(L.LabelMap(semantic, instance, part), matte, instances, dropped)


def _robust_sd(values: np.ndarray) -> float:
    """Standard deviation from the median absolute deviation (1.4826 MAD), robust to a few outliers."""
    if values.size == 0:
        return 0.0
    sample = values[:: max(1, values.size // 20000)]
    return float(1.4826 * np.median(np.abs(sample - np.median(sample))))


def _void_region(alpha: np.ndarray, any_foot: np.ndarray, cfg: MaskConfig) -> np.ndarray:
    """What is not screen: the monitor's bezel and the table show the same in both frames (opacity 1)
    and lie outside every placed object's footprint, reaching the image border."""
    cand = (alpha >= 0.5) & ~any_foot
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


def pixels_per_mm(obj: PlacedObject, camera: Camera) -> float:
    """Image scale at the object: focal length (px) over its depth in the camera (mm)."""
    p = np.linalg.inv(camera.world_T_camera) @ np.append(obj.position, 1.0)
    return float(camera.K[0, 0] / (1000.0 * p[2])) if p[2] > 1e-6 else 0.0


def part_labels(hsv_own: np.ndarray, alpha: np.ndarray, mask: np.ndarray, ranges, cfg: MaskConfig,
                px_per_mm: float = 0.0) -> np.ndarray:
    """Step 8 for one object: part ids inside ``mask`` (see :func:`monitorgen.mask.steps.part_regions`)."""
    ids = {r.part: L.part_id(r.part) for r in ranges}
    return steps.part_regions(hsv_own, alpha, mask, ranges, ids, cfg.min_part_area, cfg.part_close_kernel,
                              px_per_mm)


def _convex_region(mask: np.ndarray) -> np.ndarray:
    out = np.zeros(mask.shape, np.uint8)
    pts = cv2.findNonZero(mask.astype(np.uint8))
    if pts is not None and len(pts) >= 3:
        cv2.fillConvexPoly(out, cv2.convexHull(pts), 1)
    return out.astype(bool)


def _reopen_see_through_holes(filled: np.ndarray, candidate: np.ndarray, alpha: np.ndarray, noise: float,
                              cfg: MaskConfig) -> np.ndarray:
    """Filling the outer contour closes every hole; a hole where the screen shows with no opacity at all
    (a hanging lug's hole) is real and opens again: its lower quartile of opacity is within the screen's
    noise of zero. Holes with opacity (a clear film, however faint) stay closed."""
    holes = filled & ~candidate
    if not holes.any():
        return filled
    n, comp, stats, _ = cv2.connectedComponentsWithStats(holes.astype(np.uint8), connectivity=4)
    out = filled.copy()
    for i in range(1, n):
        if stats[i, cv2.CC_STAT_AREA] < cfg.min_part_area:
            continue
        m = comp == i
        if float(np.percentile(alpha[m], 25)) < max(noise, 0.005):
            out[m] = False
    return out


def _refine_edges(filled: np.ndarray, alpha: np.ndarray, cfg: MaskConfig) -> np.ndarray:
    """Move each outline to where the opacity crosses ``edge_fraction`` of the object's opacity just inside.

    An anti-aliased (or blurred) edge of an object of opacity ``a`` ramps from 0 to ``a``; a rasteriser
    counts a pixel as covered when its centre is, i.e. at coverage 1/2, opacity ``a / 2``. The level ``a``
    near each edge pixel is the mean opacity of the object's pixels 2..band+1 px inside its outline, nearby
    (normalised convolution with a Gaussian of ``band`` px), so a bright chamber further in does not
    raise the threshold for a faint rim.
    """
    band = cfg.edge_band
    if band <= 0:
        return filled
    f8 = filled.astype(np.uint8)
    start = cfg.edge_ring_start
    ring_in = (cv2.erode(f8, _disc(start)).astype(bool) & ~cv2.erode(f8, _disc(start + band)).astype(bool))
    ring_in = ring_in.astype(np.float32)
    num = cv2.GaussianBlur(alpha * ring_in, (0, 0), band)
    den = cv2.GaussianBlur(ring_in, (0, 0), band)
    plateau = np.where(den > 1e-3, num / np.maximum(den, 1e-6), 0.0)
    outer = cv2.dilate(f8, _disc(band)).astype(bool)
    edge = outer & ~cv2.erode(f8, _disc(2)).astype(bool)
    keep = alpha >= cfg.edge_fraction * plateau
    out = (filled & ~edge) | (edge & keep & (plateau > 0))
    out, _ = steps.outer_contours_filled(out, cfg.min_object_area)
    return out
