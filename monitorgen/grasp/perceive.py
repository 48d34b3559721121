"""Perception: what the flange camera sees (RGB with camera realism, the clean depth, the simulated RGB-D
sensor's depth, the simulator's ground truth), the label map of a perception (EfficientPPS with M_P fusion, or
the oracle: the ground truth itself), the target objects with their parts, and their points on the table.

Owns the camera's picture of the grasp cell and the conversion from a label map and a depth image to world
points. Must not move the arm or step the physics; the network is used through
:mod:`model.export.checkpoint` and :func:`model.export.predict.predict_image` only (a forward hook on its part
head reads the part logits of the same pass). Class and part ids come from the perception's taxonomy, by name.

What the network says of its own masks (:class:`Confidence`, for :mod:`.confidence`): each instance's detection
score (``scores[instance_index[k - 1]]`` for instance id ``k``) and the part head's probabilities
``softmax(part_logits)`` (channel ``j`` is part id ``j``), cropped to the resized input and resized bilinearly
to the image.

Back-projection (OpenCV camera convention, as the capture's manifest defines ``K`` and ``world_T_camera``):
pixel ``(u, v)`` (column, row) with depth ``z`` along the optical axis is the camera point
``X_c = z K^-1 (u, v, 1)^T`` and the world point ``X_w = R X_c + t`` with ``[R | t] = world_T_camera``.

Sensor depth (:mod:`monitorgen.depth_sensor`, a RealSense D435-like active-stereo model): the renderer gives
three depth layers (front surface; films hidden; every transparent geom hidden: the first opaque surface) and
the sensor returns one of them per pixel, or nothing: a clear bag is mostly seen through or missing. So the
bag's outline comes from its mask, and the depth is read where it can be trusted:

1. the support plane ``z = a x + b y + c`` fitted by RANSAC (:func:`fit_plane`: 3-point hypotheses, inliers
   within ``tol``, least squares on the best set) to the sensor's points of the pixels the perception calls
   the stuff class (the table) in a ring around the target (10-40 px outside its mask);
2. every mask pixel's ray ``X(s) = t + s R K^-1 (u, v, 1)`` cut with a plane: the horizontal one at a given
   height (:func:`ray_to_height`), which gives the bag's points on the table whatever depth the pixel has, or
   any plane ``z = a x + b y + c`` (:func:`ray_to_plane`: ``s = (a t_x + b t_y + c - t_z) / (d_z - a d_x - b
   d_y)``, ``d = R K^-1 (u, v, 1)``), which puts a tilted lug's outline on the plane its returns lie on
   (:mod:`.lug`).

With the clean depth the same steps run on the renderer's exact depth (the front surface of the bag).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import mujoco
import numpy as np

from .. import geometry
from ..capture import compose_ground_truth
from ..depth_sensor import REALSENSE_D435, DepthLayers, DepthSensorConfig, simulate_depth
from ..errors import MonitorgenError
from ..labels import VOID, LabelMap
from ..realism import RealismConfig, apply_camera, sample_camera_settings
from ..render import CameraRenderer, geom_alpha, intrinsics, transparent_hidden, world_T_camera
from ..scene.builder import ARM_GROUP, CELL_GROUP, FILM_GROUP, OBJECT_GROUP
from ..taxonomy import Taxonomy
from .scene import GraspScene

DRAWN_GROUPS = (CELL_GROUP, ARM_GROUP, OBJECT_GROUP, FILM_GROUP)


@dataclass
class View:
    """One look of the flange camera: the developed RGB, clean and sensor depth, ground truth, camera pose."""

    rgb: np.ndarray
    depth: np.ndarray
    """The renderer's exact depth (metres along the optical axis)."""
    ground_truth: LabelMap
    K: np.ndarray
    world_T_camera: np.ndarray
    sensor_depth: np.ndarray | None = None
    """The simulated RGB-D sensor's depth (0 where it returns nothing)."""


def depth_layers(scene: GraspScene, data: mujoco.MjData, renderer: CameraRenderer, front_depth: np.ndarray,
                 front_seg: np.ndarray, behind_depth: np.ndarray, behind_seg: np.ndarray) -> DepthLayers:
    """The sensor model's depth layers: front, films hidden, first opaque surface (every transparent geom's
    alpha set to 0, so MuJoCo draws it in no pass, then put back), with each layer's opacity per pixel."""
    alpha = geom_alpha(scene.model)
    with transparent_hidden(scene.model, alpha):
        renderer.update(data, scene.camera_id, hidden=(FILM_GROUP,))
        back = renderer.depth()
    return DepthLayers((front_depth, behind_depth, back),
                       (alpha[front_seg + 1], alpha[behind_seg + 1], np.ones_like(back, np.float64)))


def look(scene: GraspScene, data: mujoco.MjData, renderer: CameraRenderer, rng: np.random.Generator,
         realism: RealismConfig, sensor: DepthSensorConfig | None = REALSENSE_D435) -> View:
    """Render the flange camera now: RGB through the camera model (settings and noise from ``rng``), depth
    (clean, and the sensor's), and the ground truth composed as the capture does (a second segmentation with
    the bags' films hidden)."""
    renderer.update(data, scene.camera_id)
    clean = renderer.rgb()
    depth = renderer.depth()
    front = renderer.segmentation()
    renderer.update(data, scene.camera_id, hidden=(FILM_GROUP,))
    behind = renderer.segmentation()
    behind_depth = renderer.depth()
    gl = scene.labels
    slots = np.array([0 if scene.is_parked(data, k) else k + 1 for k in range(len(scene.assets))], np.int32)
    truth = compose_ground_truth(front, behind, gl.semantic, gl.slot, gl.part, gl.film, slots)
    settings_rng, noise_rng, sensor_rng = rng.spawn(3)
    rgb = apply_camera(clean, sample_camera_settings(realism, settings_rng), noise_rng)
    h, w = depth.shape
    K = intrinsics(scene.model, scene.camera_id, h, w)
    sensed = None
    if sensor is not None:
        layers = depth_layers(scene, data, renderer, depth, front, behind_depth, behind)
        sensed = simulate_depth(layers, K, sensor, sensor_rng, rgb=clean).depth
    return View(rgb, depth.astype(np.float32), truth, K, world_T_camera(data, scene.camera_id), sensed)


@dataclass(frozen=True)
class Detections:
    """The instance head's detections of one image: class ids (dataset semantic ids), scores, each one's mask
    probability pasted into the image (N, H, W), and which of them the fusion kept (``index[k - 1]`` is instance
    ``k``'s)."""

    labels: np.ndarray
    scores: np.ndarray
    masks: np.ndarray
    index: np.ndarray


@dataclass(frozen=True)
class SplitConfig:
    """Which dropped detections come back as instances and when a pixel changes hands (:func:`split_instances`)."""

    enabled: bool = True
    min_score: float = 0.3
    """A detection the fusion dropped (under its score threshold, or mostly under a higher one's mask) comes back
    from this score: its bag is then looked at, and its low score leaves it untrusted."""
    min_win: float = 0.5
    """...where it is the likeliest owner (by ``margin``) of at least this share of its own mask (``P >= 0.5``)
    against the detections already in (else it is a duplicate, or one mask over several objects)."""
    margin: float = 0.1
    """A pixel goes to the detection whose mask probability there is >= 0.5 and this much above its owner's."""


@dataclass
class Confidence:
    """The network's own confidence in a label map: instance id -> detection score, and per part its
    probability image (:meth:`part_probability`)."""

    scores: dict[int, float]
    part_probs: np.ndarray
    """(P, h, w) float32: the part head's softmax at the network's input resolution (the resized image)."""
    size: tuple[int, int]
    """The image's (H, W)."""
    detections: Detections | None = None
    """Every detection of the instance head, also those the panoptic fusion dropped (for :func:`split_instances`)."""
    _resized: dict[int, np.ndarray] = field(default_factory=dict, repr=False)

    def part_probability(self, part_id: int) -> np.ndarray:
        """(H, W) float32: the probability of part ``part_id`` at every image pixel (bilinear from the network's
        resolution; computed once a part)."""
        if part_id not in self._resized:
            p = np.ascontiguousarray(self.part_probs[part_id])
            H, W = self.size
            self._resized[part_id] = p if p.shape == (H, W) else cv2.resize(p, (W, H), interpolation=cv2.INTER_LINEAR)
        return self._resized[part_id]


def perceive(perception, view: View) -> tuple[LabelMap, Confidence | None]:
    """A perception's label map of ``view`` and its :class:`Confidence` (None for one without, the oracle)."""
    own = getattr(perception, "perceive", None)
    return own(view) if own is not None else (perception(view), None)


class OraclePerception:
    """The simulator's ground truth as the perception (separates perception errors from control); it has no
    confidence of its own (its labels are exact)."""

    name = "oracle"

    def __init__(self, taxonomy: Taxonomy | None = None) -> None:
        from ..taxonomy import default_taxonomy

        self.taxonomy = default_taxonomy() if taxonomy is None else taxonomy

    def __call__(self, view: View) -> LabelMap:
        return view.ground_truth


class NetworkPerception:
    """EfficientPPS from a checkpoint (``model.export.checkpoint.load``), M_P fusion by default; its label maps are in
    the checkpoint's taxonomy."""

    name = "network"

    def __init__(self, checkpoint: Path, fusion: str = "M_P") -> None:
        import torch

        from model.export import checkpoint as ckpt

        from ..taxonomy import default_taxonomy

        self.path = Path(checkpoint)
        self.net = ckpt.load(self.path, fold_batch_norm=True)
        self.taxonomy = getattr(self.net, "taxonomy", None) or default_taxonomy()
        extra = ckpt.read(self.path).get("extra", {})
        val = extra.get("val") if isinstance(extra.get("val"), dict) else {}
        self.info = {"epoch": extra.get("epoch"), "step": extra.get("step"), "metric": extra.get("metric"),
                     "val": {k: float(v) for k, v in val.items() if isinstance(v, (int, float))}}
        """Where the weights come from (the trainer's record in the checkpoint), for the report."""
        self.fusion = fusion

    def __call__(self, view: View) -> LabelMap:
        return self.perceive(view)[0]

    def perceive(self, view: View) -> tuple[LabelMap, Confidence]:
        """The label map and the network's confidence, from one forward pass (see the module docstring)."""
        import torch  # lazy: an oracle-only run never imports torch

        from model.export.predict import predict_image

        captured: list = []
        hook = self.net.part_head.register_forward_hook(lambda _m, _i, out: captured.append(out))
        try:
            label_map, output = predict_image(self.net, view.rgb, self.fusion)  # under inference_mode
        finally:
            hook.remove()
        H, W = view.rgb.shape[:2]
        s = 1.0 if self.net.config.input_size is None else self.net.config.input_size / max(H, W)
        h, w = max(1, round(H * s)), max(1, round(W * s))
        probs = torch.softmax(captured[-1][0, :, :h, :w].float(), dim=0).numpy()
        index = output["instance_index"].tolist()
        scores = {k + 1: float(output["scores"][i]) for k, i in enumerate(index)}
        detections = Detections(output["labels"].numpy(), output["scores"].float().numpy(),
                                output["masks"][:, 0].float().numpy(), output["instance_index"].numpy())
        return label_map, Confidence(scores, probs, (H, W), detections)


def split_instances(label_map: LabelMap, conf: Confidence, class_id: int, cfg: SplitConfig = SplitConfig()
                    ) -> tuple[LabelMap, Confidence]:
    """The label map with class ``class_id``'s pixels shared out by the detections' own mask probabilities.

    The panoptic fusion keeps a detection only where most of its mask is free and gives a pixel to an instance
    where its mask and the semantic head agree, so one bag's instance often runs over a neighbour of the same
    class whose own detection was dropped. Here every dropped detection of the class with a score of at least
    ``min_score`` (the highest first) that is the likeliest owner of at least ``min_win`` of its own mask
    (``P_d >= 0.5`` and ``P_d > max_o P_o + margin`` over the kept and already restored detections ``o``) is an
    instance too (a new id, its score in ``scores``), and a pixel of the class's instances (or a void one under
    a restored mask) goes to the detection whose mask probability ``P_d`` there is at least 0.5 and ``margin``
    above its present owner's. Other classes' instances and the part map are left as they are.
    """
    det = conf.detections
    if not cfg.enabled or det is None or len(det.scores) == 0:
        return label_map, conf
    kept = {int(d): k + 1 for k, d in enumerate(det.index.tolist())}
    ours = [d for d in range(len(det.scores)) if int(det.labels[d]) == class_id]
    fg = {d: det.masks[d] >= 0.5 for d in ours}
    owners = [d for d in ours if d in kept]
    for d in sorted((d for d in ours if d not in kept and det.scores[d] >= cfg.min_score), key=lambda d: -det.scores[d]):
        rival = np.max([det.masks[o] for o in owners], axis=0) if owners else np.zeros_like(det.masks[d])
        wins = fg[d] & (det.masks[d] > rival + cfg.margin)
        if fg[d].any() and wins.sum() >= cfg.min_win * fg[d].sum():
            owners.append(d)
    if not owners:
        return label_map, conf
    instance, semantic = label_map.instance.astype(np.int64), label_map.semantic.copy()
    scores, ids = dict(conf.scores), {}
    for d in owners:
        ids[d] = kept[d] if d in kept else max(int(instance.max(initial=0)), max(scores, default=0)) + 1
        scores[ids[d]] = float(det.scores[d])
    stack = np.stack([det.masks[d] for d in owners])
    slot = np.full(max(ids.values()) + 1, -1, np.int64)
    for j, d in enumerate(owners):
        slot[ids[d]] = j
    own = np.where(instance < len(slot), slot[np.clip(instance, 0, len(slot) - 1)], -1)
    own[instance == 0] = -1
    restored = [fg[d] for d in owners if d not in kept]
    unclaimed = (instance == 0) & (semantic == VOID) & np.logical_or.reduce(restored) if restored else np.zeros_like(own, bool)
    eligible = ((semantic == class_id) & (own >= 0)) | unclaimed
    best = np.argmax(stack, axis=0)
    p_best = np.take_along_axis(stack, best[None], axis=0)[0]
    p_own = np.where(own >= 0, np.take_along_axis(stack, np.clip(own, 0, None)[None], axis=0)[0], 0.0)
    move = eligible & (p_best >= 0.5) & (p_best > p_own + cfg.margin)
    instance[move] = np.array([ids[d] for d in owners])[best[move]]
    semantic[move] = class_id
    out = LabelMap(semantic.astype(label_map.semantic.dtype), instance.astype(label_map.instance.dtype), label_map.part)
    return out, Confidence(scores, conf.part_probs, conf.size, det)


def load_network(checkpoint: Path, fusion: str = "M_P") -> NetworkPerception:
    """:class:`NetworkPerception`, with a one-line error for a missing or foreign checkpoint."""
    try:
        return NetworkPerception(checkpoint, fusion)
    except MonitorgenError:
        raise
    except (KeyError, TypeError, AttributeError) as e:
        raise MonitorgenError(f"{checkpoint}: not a usable EfficientPPS checkpoint ({type(e).__name__}: {e})") from None


@dataclass
class Target:
    """One perceived object of the target class: its mask (instance and connected parts), its part's mask."""

    instance: int
    mask: np.ndarray
    part: np.ndarray


def target_masks(label_map: LabelMap, class_id: int, part_id: int, touch_px: int = 1, reach_px: int = 12
                 ) -> list[Target]:
    """Every instance of class ``class_id`` with its mask and its ``part_id`` pixels, largest first.

    An instance's mask is the instance together with the connected regions of its class's part pixels that
    touch it, within ``reach_px`` of it and not on another instance of the class: the part head labels every
    pixel, while an instance mask can stop short of the object's end, and the nozzle and cap stick out of the
    bag's outline, where the fused semantic may be void but the part map still says seal. ``touch_px``
    closes hairline gaps between the instance and its parts.
    """
    sem = label_map.semantic == class_id
    ids = [int(i) for i in np.unique(label_map.instance[sem]) if i > 0]
    of_class = ((label_map.part > 0) | sem).astype(np.uint8)
    _, regions = cv2.connectedComponents(of_class, connectivity=8)
    kernel = np.ones((2 * touch_px + 1, 2 * touch_px + 1), np.uint8)
    reach = np.ones((2 * reach_px + 1, 2 * reach_px + 1), np.uint8)
    others_all = sem & (label_map.instance > 0)
    out = []
    for i in ids:
        instance = sem & (label_map.instance == i)
        near = cv2.dilate(instance.astype(np.uint8), kernel) > 0
        touching = np.unique(regions[near & (of_class > 0)])
        within = cv2.dilate(instance.astype(np.uint8), reach) > 0
        mask = instance | (np.isin(regions, touching[touching > 0]) & within & ~(others_all & ~instance))
        out.append(Target(i, mask, (label_map.part == part_id) & mask))
    out.sort(key=lambda t: (-int(t.part.sum() > 0), -int(t.mask.sum())))
    return out


def bag_masks(label_map: LabelMap, class_id: int | None = None, part_id: int | None = None
              ) -> tuple[np.ndarray, np.ndarray] | None:
    """The single-bag scene's bag: of the target instances, the one with the most seal, then the largest
    (ids default to the default taxonomy's ``transfusion_bag`` and its ``seal``); None where none is seen."""
    from ..taxonomy import default_taxonomy

    tax = default_taxonomy()
    class_id = tax.class_id("transfusion_bag") if class_id is None else class_id
    part_id = tax.part_id("transfusion_bag", "seal") if part_id is None else part_id
    targets = target_masks(label_map, class_id, part_id)
    if not targets:
        return None
    best = max(targets, key=lambda t: (int(t.part.sum()), int((label_map.instance == t.instance).sum())))
    return best.mask, best.part


def back_project(pixels: np.ndarray, depth: np.ndarray, K: np.ndarray, T: np.ndarray) -> np.ndarray:
    """World points (N x 3) of pixels given as (column, row) rows (N x 2), see the module docstring."""
    u, v = pixels[:, 0], pixels[:, 1]
    z = depth[v.astype(int), u.astype(int)].astype(float)
    return geometry.transform(geometry.back_project(u, v, z, K), T)


def ray_to_height(pixels: np.ndarray, K: np.ndarray, T: np.ndarray, height: float) -> np.ndarray:
    """World points (N x 3) where the rays of pixels (column, row) cross the horizontal plane z = ``height``:
    ``X = t + s d`` with ``d = R K^-1 (u, v, 1)`` and ``s = (height - t_z) / d_z``."""
    u, v = np.asarray(pixels, float)[:, 0], np.asarray(pixels, float)[:, 1]
    d = geometry.back_project(u, v, np.ones_like(u), K) @ T[:3, :3].T
    s = (height - T[2, 3]) / d[:, 2]
    return T[:3, 3] + s[:, None] * d


def ray_to_plane(pixels: np.ndarray, K: np.ndarray, T: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """World points (N x 3) where the rays of pixels (column, row) cross the plane ``z = a x + b y + c``
    (``plane = (a, b, c)``): ``X = t + s d`` with ``s = (a t_x + b t_y + c - t_z) / (d_z - a d_x - b d_y)``
    (:func:`ray_to_height` is the horizontal case)."""
    u, v = np.asarray(pixels, float)[:, 0], np.asarray(pixels, float)[:, 1]
    d = geometry.back_project(u, v, np.ones_like(u), K) @ T[:3, :3].T
    a, b, c = (float(x) for x in plane)
    t = T[:3, 3]
    s = (a * t[0] + b * t[1] + c - t[2]) / (d[:, 2] - a * d[:, 0] - b * d[:, 1])
    return t + s[:, None] * d


def project(points: np.ndarray, K: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Pixels (column, row) of world points (N x 3) (:func:`monitorgen.geometry.project`)."""
    return geometry.project(np.asarray(points, float), K, T)[0]


def ring(mask: np.ndarray, inner_px: int = 10, outer_px: int = 40) -> np.ndarray:
    """Pixels between ``inner_px`` and ``outer_px`` outside ``mask`` (boolean image)."""
    m = mask.astype(np.uint8)
    outer = cv2.dilate(m, np.ones((2 * outer_px + 1, 2 * outer_px + 1), np.uint8)) > 0
    inner = cv2.dilate(m, np.ones((2 * inner_px + 1, 2 * inner_px + 1), np.uint8)) > 0
    return outer & ~inner


def fit_plane(points: np.ndarray, rng: np.random.Generator, iterations: int = 60, tol: float = 0.002
              ) -> np.ndarray | None:
    """RANSAC plane ``z = a x + b y + c`` through world points (N x 3): ``(a, b, c)``, or None (< 10 points).

    Each hypothesis is the plane through 3 random points; the one with most points within ``tol`` (vertical
    distance) wins and is refitted by least squares on its inliers.
    """
    p = np.asarray(points, float)
    if len(p) < 10:
        return None
    A = np.column_stack([p[:, 0], p[:, 1], np.ones(len(p))])
    best, best_n = None, -1
    for _ in range(iterations):
        idx = rng.choice(len(p), 3, replace=False)
        try:
            coef = np.linalg.solve(A[idx], p[idx, 2])
        except np.linalg.LinAlgError:
            continue
        n = int((np.abs(A @ coef - p[:, 2]) < tol).sum())
        if n > best_n:
            best, best_n = coef, n
    if best is None:
        return None
    inliers = np.abs(A @ best - p[:, 2]) < tol
    coef, *_ = np.linalg.lstsq(A[inliers], p[inliers, 2], rcond=None)
    return coef


def support_plane(mask: np.ndarray, labels: LabelMap, depth: np.ndarray, K: np.ndarray, T: np.ndarray,
                  stuff_ids: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    """The support plane ``(a, b, c)`` under a target: RANSAC on the depth's points of the stuff-class pixels
    (what the perception calls the table) with a return, in a ring around the target's mask; the whole image's
    such pixels where the ring has too few; the plane z = 0 ... never: a horizontal plane at the ring's median
    height where there are none at all."""
    opaque = np.isin(labels.semantic, stuff_ids) & (depth > 0)
    for region in (ring(mask) & opaque, opaque):
        rows, cols = np.nonzero(region)
        if len(rows) >= 30:
            if len(rows) > 4000:
                keep = rng.choice(len(rows), 4000, replace=False)
                rows, cols = rows[keep], cols[keep]
            world = back_project(np.stack([cols, rows], axis=1), depth, K, T)
            coef = fit_plane(world, rng)
            if coef is not None:
                return coef
    rows, cols = np.nonzero(ring(mask) & (depth > 0))
    if len(rows) == 0:
        return np.zeros(3)
    return np.array([0.0, 0.0, float(np.median(back_project(np.stack([cols, rows], axis=1), depth, K, T)[:, 2]))])


def part_iou(predicted: LabelMap, truth: LabelMap, predicted_part: int, true_part: int) -> float | None:
    """IoU of one part's pixels (whole image; ids of each map's own taxonomy); None where neither has any."""
    p, t = predicted.part == predicted_part, truth.part == true_part
    union = int((p | t).sum())
    return None if union == 0 else float((p & t).sum() / union)


def seal_iou(predicted: LabelMap, truth: LabelMap) -> float | None:
    """IoU of the default taxonomy's ``transfusion_bag_seal`` pixels (whole image)."""
    from ..taxonomy import default_taxonomy

    seal = default_taxonomy().part_id("transfusion_bag", "seal")
    return part_iou(predicted, truth, seal, seal)
