"""Variant A, one pose and a whole capture: ``monitorgen label-depth CAPTURE --out DATASET``.

Owns :class:`LabelDepthConfig` (every threshold, documented), :func:`label_pose` (depth image + RGB frame +
camera + placed objects -> :class:`~monitorgen.labels.LabelMap`) and :func:`build_label_dataset` (every pose
of a tabletop capture with sensor depth into the dataset format of :mod:`monitorgen.formats.dataset`, whose
writers it uses, so ``quality``, ``preview`` and ``train`` read it unchanged). Reads the capture's manifest,
frames and ``depth_sensor.npy``, never its ground truth; class and part ids are the capture's taxonomy's.

One pose (:func:`label_pose`), the paper's three steps plus two of ours, marked *:

1. the sensor depth is back-projected into a world point cloud, coloured by the RGB frame;
   the progressive morphological filter splits table from objects, a RANSAC plane takes back the table points
   the filter missed, Euclidean clusters assign the ambiguous low points and drop small noise clusters;
   * each cluster takes the class and instance of the placed object whose projected footprint holds most of
   its points (as variant B: the class comes from what the robot placed); clusters outside every footprint
   are dropped (table);
2. the parts of each object by the colour cues of the part spec (:func:`part_rules`);
3. the labelled points are projected into the image and each pixel takes the k-NN vote of the projected
   points (k = :attr:`LabelDepthConfig.k`);
   * each instance's region is closed and its holes filled (:func:`~.steps.fill_outline`): a clear bag's
   see-through returns lie on the table, inside the object's outline.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from sklearn.cluster import DBSCAN
from tqdm import tqdm

from .. import labels as L
from ..errors import MonitorgenError
from ..formats import dataset as D
from ..formats.manifest import manifest_taxonomy, read_manifest, too_many_instances
from ..geometry import project, unit_quat_matrix
from ..io import read_json, write_json
from ..mask.placed import PlacedObject
from ..mask.spec import check_spec, default_spec
from ..taxonomy import Taxonomy, default_taxonomy
from . import steps as S
from .pointcloud import from_depth


@dataclass(frozen=True)
class PartRule:
    """How the parts of one class are found on its points (from a part spec, see :func:`part_rules`)."""

    part: int
    rest: bool = False
    hue: tuple[int, int] | None = None
    saturation: tuple[int, int] = (0, 255)
    value: tuple[int, int] = (0, 255)
    largest: bool = True
    key_hue: tuple[int, int] | None = None
    key_saturation: tuple[int, int] = (0, 255)
    near_m: tuple[float, float, float] | None = None
    near_radius: float = 0.0
    grow_m: float = 0.0
    """The spec's ``grow_mm`` (metres): the part's pixels grow by that much into the rest part."""
    fill_holes: bool = False
    opaque: bool = False
    """The spec's opacity cue says the part is opaque (alpha >= 0.9): in the near disc only opaque-looking
    (bright, unsaturated) points are taken (see :class:`LabelDepthConfig.opaque_saturation`)."""


FALLBACK_RULES: dict[int, tuple[PartRule, ...]] = {
    L.TRANSFUSION_BAG: (
        PartRule(L.SEAL, key_hue=(100, 130), key_saturation=(90, 255), near_m=(0.085, 0.0, 0.006), near_radius=0.018,
                 opaque=True, fill_holes=True),
        PartRule(L.CENTER, hue=(4, 30), saturation=(60, 255), value=(40, 255), grow_m=0.00225, fill_holes=True),
        PartRule(L.OTHER, rest=True),
    )
}
"""Our own colour thresholds, used when the part spec (monitorgen.mask.spec) cannot be read; the same values
as its default spec's transfusion_bag entry."""


def part_rules(taxonomy: Taxonomy | None = None, spec=None) -> tuple[dict[int, tuple[PartRule, ...]], str]:
    """The part rules from a part spec (``spec``, a :class:`monitorgen.mask.spec.PartSpecs`; default: the
    monitor pipeline's packaged ``monitorgen/mask/specs/default.toml``): colour (hue/saturation/value) cues, the
    colour ``key`` and the ``near`` prior; opacity cues and growths need the blue/black pair and do not apply to
    a depth camera. Ids from ``taxonomy`` (the capture's; default: the project's own). A given spec must fit the
    taxonomy (one :class:`MonitorgenError` line otherwise); the packaged one, where it does not, gives no rules
    (parts stay 0). Falls back to :data:`FALLBACK_RULES` (the default taxonomy's) when the packaged spec cannot
    be read. Returns (rules by class id, where they came from)."""
    tax = taxonomy or default_taxonomy()
    if spec is not None:
        spec = check_spec(spec, tax)
    else:
        try:
            spec = default_spec()
        except Exception:  # the packaged spec cannot be read: our own thresholds then
            if not tax.same_ids(default_taxonomy()):
                return {}, "none (no part spec for this object set)"
            return FALLBACK_RULES, "fallback thresholds (monitorgen.label_depth.pipeline.FALLBACK_RULES)"
        try:
            spec = check_spec(spec, tax)
        except MonitorgenError as e:
            return {}, f"none (the packaged part spec does not fit the object set: {e})"
    rules: dict[int, tuple[PartRule, ...]] = {}
    for class_name, parts in spec.classes.items():
        out = []
        for p in parts:
            full = p.colour.is_full
            out.append(PartRule(
                tax.part_classes.index(p.part), rest=p.rest,
                hue=None if full else tuple(p.colour.hue), saturation=tuple(p.colour.saturation),
                value=tuple(p.colour.value), largest=p.select in ("largest", "most_opaque"),
                key_hue=tuple(p.key.colour.hue) if p.key else None,
                key_saturation=tuple(p.key.colour.saturation) if p.key else (0, 255),
                near_m=tuple(p.near.point_m) if p.near else None,
                near_radius=p.near.radius_mm / 1000.0 if p.near else 0.0, opaque=p.alpha[0] >= 0.9,
                grow_m=p.grow_mm / 1000.0, fill_holes=p.fill_holes))
        rules[tax.class_id(class_name)] = tuple(out)
    return rules, f"part spec {spec.name!r} (sha256 {spec.sha256[:12]})"


@dataclass(frozen=True)
class LabelDepthConfig:
    """Every threshold of variant A (lengths in metres, pixel sizes at 480 px, scaled with the image)."""

    cell: float = 0.004
    """Morphological filter grid cell."""
    max_window: float = 0.14
    """Largest filter window: wider than the widest object (0.105 m bag)."""
    slope: float = 0.05
    initial_threshold: float = 0.003
    """dh_0: the smallest object height the filter sees (about 6 sigma of the D435's noise at 0.4 m + 1 mm)."""
    max_threshold: float = 0.010
    plane_threshold: float = 0.003
    """RANSAC inlier distance, and how close to the plane a point is taken back as table."""
    cluster_tolerance: float = 0.006
    min_cluster_points: int = 40
    """Smaller clusters are noise (flying pixels, speckle), at 480 px (scaled with the pixel count)."""
    core_height: float = 0.005
    """Object points lower than this above the plane are ambiguous (assigned by the clusters)."""
    opaque_saturation: int = 60
    opaque_value: int = 150
    """What an opaque part (the spec's alpha >= 0.9, e.g. the seal's nozzle) looks like in the RGB frame without
    the blue/black pair: saturation <= 60 and value >= 150 (OpenCV HSV), i.e. white or light grey plastic."""
    k: int = 5
    """Neighbours in the k-NN vote: 5 = the point of the pixel itself and its four nearest (a pixel without a
    return gets the majority of the returns around it)."""
    close_px: int = 12
    """Closing radius of the outline finish, pixels at 480 px."""
    hull: bool = False
    """Finish each instance as the convex hull of its pixels instead of the closed, hole-filled outline."""
    thin_classes: tuple[str, ...] = ("transfusion_bag", "medical_bag")
    """Classes with welded rims and lugs thinner than the depth step (the film classes, as variant B's film
    footprints): their instances grow into the thin parts (:func:`~.steps.grow_thin_parts`); () = off."""
    thin_height: float = 0.0002
    """Mean height above the plane that marks a thin part (the table's window mean: 98 % within +-0.2 mm)."""
    thin_window_px: int = 10
    """Side of the height-averaging window, pixels at 480 px."""
    thin_grow_px: int = 60
    """How far from the bag's region a thin part may reach, pixels at 480 px (the lug and the rim beyond the
    chambers reach about 40 mm out: 60 px at 0.35 m)."""
    stride: int = 1
    """Pixel stride of the point cloud (2 = a quarter of the points)."""
    depth: str = "sensor"
    """``sensor`` (depth_sensor.npy) or ``clean`` (the simulator's exact depth, for the ablation)."""
    val_fraction: float = 0.2
    seed: int = 0

    def __post_init__(self) -> None:
        if self.depth not in ("sensor", "clean"):
            raise MonitorgenError(f"--depth must be 'sensor' or 'clean', got {self.depth!r}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise MonitorgenError(f"--val-fraction must be in [0, 1), got {self.val_fraction}")
        if self.k < 1 or self.stride < 1:
            raise MonitorgenError("--k and the stride must be positive")

    def as_dict(self) -> dict[str, Any]:
        return {"labeller": "label-depth (variant A)", **dataclasses.asdict(self)}


def _spec_info(source: str, spec=None) -> dict[str, str]:
    """The dataset's ``part_spec`` entry: the part spec's name, source and sha256."""
    if spec is not None:
        return {"name": spec.name, "source": spec.source, "sha256": spec.sha256}
    try:
        spec = default_spec()
        return {"name": spec.name, "source": spec.source, "sha256": spec.sha256}
    except Exception:
        return {"name": "fallback", "source": source, "sha256": ""}


@dataclass
class PoseLabels:
    labels: L.LabelMap
    instances: list[dict] = field(default_factory=list)
    dropped_clusters: int = 0
    points: int = 0


def _footprints(placed: list[dict], K: np.ndarray, world_T_camera: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Label image of the placed objects' projected bounding boxes (index + 1; 0 = none; later on top)."""
    feet = np.zeros(shape, np.int32)
    for i, rec in enumerate(placed):
        obj = PlacedObject.from_manifest(rec)
        uv, front = project(obj.corners(), K, world_T_camera)
        if not front.all():
            continue
        hull = cv2.convexHull(np.rint(uv).astype(np.int32))
        cv2.fillConvexPoly(feet, hull, i + 1)
    return feet


def _object_frame(rec: dict, points: np.ndarray) -> np.ndarray:
    """World points in a placed object's frame (origin at its position, x along its length)."""
    return (points - np.asarray(rec["position"], float)) @ unit_quat_matrix(rec["quat_wxyz"])


def label_parts(colours: np.ndarray, points: np.ndarray, placed: dict, rules: tuple[PartRule, ...],
                tolerance: float, opaque_saturation: int = 60, opaque_value: int = 150) -> np.ndarray:
    """Part id per point of one object (0 where no rule claims it), rules in order."""
    out = np.zeros(len(points), np.uint8)
    free = np.ones(len(points), bool)
    local = None
    for rule in rules:
        if rule.rest:
            out[free] = rule.part
            free[:] = False
            continue
        claim = np.zeros(len(points), bool)
        if rule.key_hue is not None:
            claim |= S.hsv_in_range(colours, rule.key_hue, rule.key_saturation)
        if rule.near_m is not None:
            local = _object_frame(placed, points) if local is None else local
            disc = np.linalg.norm(local[:, :2] - np.asarray(rule.near_m[:2]), axis=1) <= rule.near_radius
            if rule.opaque:  # opaque plastic keeps its own colour over any table; a clear film shows the table
                disc &= S.hsv_in_range(colours, (0, 180), (0, opaque_saturation), (opaque_value, 255))
            claim |= disc
        if rule.hue is not None:
            claim |= S.hsv_in_range(colours, rule.hue, rule.saturation, rule.value)
        claim &= free
        if rule.largest and rule.hue is not None and claim.sum() > 1:
            idx = np.nonzero(claim)[0]
            lab = DBSCAN(eps=tolerance, min_samples=1).fit(points[idx]).labels_
            claim[:] = False
            claim[idx[lab == np.bincount(lab).argmax()]] = True
        out[claim] = rule.part
        free &= ~claim
    return out


def finish_parts(part: np.ndarray, region: np.ndarray, rules: tuple[PartRule, ...], rest: int,
                 px_per_m: float) -> None:
    """The spec's finish of each part in pixel space, in place: ``fill_holes`` (holes inside the part's
    outline, within the object) and ``grow_mm`` (a growth into the rest part by ``grow_m * px_per_m`` pixels).
    The spec's ``grow_px`` grows to the half-opacity line, which needs the blue/black pair: not applied (as a
    plain 3 px growth it took the seal from 0.670 to 0.643 on seed 100)."""
    for rule in rules:
        if rule.rest or not (rule.fill_holes or rule.grow_m > 0):
            continue
        mine = (part == rule.part) & region
        if not mine.any():
            continue
        if rule.fill_holes:
            mine |= S.fill_outline(mine, 0) & region & (part == rest)
        r = int(round(rule.grow_m * px_per_m))
        if r > 0:
            disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
            mine |= cv2.dilate(mine.astype(np.uint8), disc).astype(bool) & region & (part == rest)
        part[mine] = rule.part


def label_pose(depth: np.ndarray, rgb: np.ndarray, K: np.ndarray, world_T_camera: np.ndarray, placed: list[dict],
               cfg: LabelDepthConfig, rng: np.random.Generator,
               rules: dict[int, tuple[PartRule, ...]] | None = None, taxonomy: Taxonomy | None = None) -> PoseLabels:
    """Variant A's labels of one pose (see the module docstring); ids from ``taxonomy`` (the capture's)."""
    shape = depth.shape
    scale = shape[0] / 480.0
    tax = taxonomy or default_taxonomy()
    rules = part_rules(tax)[0] if rules is None else rules
    cloud = from_depth(depth, K, world_T_camera, rgb, cfg.stride)
    semantic = np.full(shape, D.background_class(tax), np.uint8)
    instance = np.zeros(shape, np.uint8)
    part = np.zeros(shape, np.uint8)
    if len(cloud) < 3:
        return PoseLabels(L.LabelMap(semantic, instance, part), points=len(cloud))
    pts = cloud.points
    # 1. objects: morphological filter, plane, clusters.
    ground = S.progressive_morphological_filter(pts, cfg.cell, cfg.max_window, slope=cfg.slope,
                                                initial_threshold=cfg.initial_threshold,
                                                max_threshold=cfg.max_threshold)
    plane = S.fit_table_plane(pts[ground] if ground.sum() >= 3 else pts, cfg.plane_threshold, rng=rng)
    height = S.height_above_plane(pts, plane)
    objects = ~ground & (height > cfg.plane_threshold)
    min_points = max(5, int(round(cfg.min_cluster_points * scale * scale / cfg.stride ** 2)))
    cluster = S.euclidean_clusters(pts, objects, height, cfg.cluster_tolerance, min_points, cfg.core_height)
    # Clusters -> placed objects by their projected footprints.
    feet = _footprints(placed, K, world_T_camera, shape)
    u, v = cloud.pixels[:, 0], cloud.pixels[:, 1]
    owner = np.full(int(cluster.max()) + 1 if (cluster >= 0).any() else 0, -1, np.int64)
    for c in range(len(owner)):
        hits = np.bincount(feet[v[cluster == c], u[cluster == c]], minlength=len(placed) + 1)[1:]
        if hits.sum():
            owner[c] = int(hits.argmax())
    point_owner = np.where(cluster >= 0, owner[np.maximum(cluster, 0)], -1) if len(owner) else np.full(len(pts), -1)
    dropped = int((owner < 0).sum())
    # 2. parts of each object by colour; 3. k-NN into pixels, then the outline finish.
    point_label = point_owner + 1  # 0 table, i + 1 = placed object i
    uv = cloud.pixels.astype(np.float64)
    vote = S.knn_pixel_labels(uv, point_label, shape, cfg.k)
    close = max(1, int(round(cfg.close_px * scale)))
    instances = []
    taken = np.zeros(shape, bool)
    thin_ids = {tax.class_id(c) for c in cfg.thin_classes if c in tax.semantic_classes}
    thin = None
    if thin_ids & {int(placed[i]["class_id"]) for i in set(point_owner[point_owner >= 0].tolist())}:
        window = max(3, int(round(cfg.thin_window_px * scale)) | 1)
        thin = S.smoothed_height_image(cloud.pixels, height, shape, window) > cfg.thin_height
        thin &= vote == 0  # only what the vote left to the table
    grow = max(1, int(round(cfg.thin_grow_px * scale)))
    order = sorted(set(int(o) for o in point_owner if o >= 0), key=lambda i: placed[i]["instance"])
    for i in order:
        rec = placed[i]
        region = S.fill_outline(vote == i + 1, close, cfg.hull) & ~taken
        if not region.any():
            continue
        grown = np.zeros(shape, bool)
        if thin is not None and int(rec["class_id"]) in thin_ids:
            grown = S.grow_thin_parts(region, thin & ~taken, grow)
            region |= grown
        taken |= region
        cid = int(rec["class_id"])
        semantic[region] = cid
        instance[region] = int(rec["instance"])
        mine = point_owner == i
        if cid in rules and mine.any():
            labels = label_parts(cloud.colours[mine], pts[mine], rec, rules[cid], cfg.cluster_tolerance,
                                 cfg.opaque_saturation, cfg.opaque_value)
            part[region] = S.knn_pixel_labels(uv[mine], labels, shape, cfg.k, query=region)[region]
            rest = [r.part for r in rules[cid] if r.rest]
            z = float(np.median(depth[region & (depth > 0)])) if (region & (depth > 0)).any() else 0.35
            finish_parts(part, region, rules[cid], rest[0] if rest else 0, K[0, 0] / z)
            if rest:  # a thin rim or lug is never a seal or a chamber: the class's rest part
                part[grown] = rest[0]
        instances.append({"instance": int(rec["instance"]), "class_id": cid, "pixels": int(region.sum()),
                          "points": int(mine.sum())})
    return PoseLabels(L.LabelMap(semantic, instance, part), instances, dropped, len(cloud))


# --- the whole capture ---------------------------------------------------------------------------------


def check_capture(capture: Path, manifest: dict, cfg: LabelDepthConfig) -> None:
    """Refuse, before anything is written, captures variant A cannot label."""
    scene = manifest.get("scene", "monitor")
    if scene != "tabletop":
        raise MonitorgenError(f"{capture}: a capture of the {scene} scene; variant A labels objects on a table "
                              "(`monitorgen capture --scene tabletop --depth-sensor default`)")
    key = "depth_sensor" if cfg.depth == "sensor" else "depth"
    if not manifest["poses"]:
        raise MonitorgenError(f"{capture / 'manifest.json'}: lists no poses")
    lacking = [p.get("id", "?") if isinstance(p, dict) else "?" for p in manifest["poses"]
               if not isinstance(p, dict) or key not in p]
    if lacking:
        what = "sensor depth (capture with --depth-sensor default)" if key == "depth_sensor" else "depth"
        raise MonitorgenError(f"{capture}: pose {lacking[0]} has no {what}")
    if not any(p.get("textured") for p in manifest["poses"]):
        raise MonitorgenError(f"{capture}: no pose has an RGB frame (capture with --textures 1 or more)")


def _load_depth(path: Path, shape: tuple[int, int]) -> np.ndarray:
    PoseSkipped = D.PoseSkipped
    try:
        d = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise PoseSkipped(f"{path}: unreadable depth ({e})") from None
    if d.ndim != 2 or d.shape != tuple(shape):
        raise PoseSkipped(f"{path}: depth of shape {d.shape}, expected {tuple(shape)}")
    return d.astype(np.float32)


def process_pose(capture: Path, out: Path, pose: dict, index: int, cfg: LabelDepthConfig,
                 rules: dict[int, tuple[PartRule, ...]], taxonomy: Taxonomy | None = None) -> dict:
    """Label one pose and write its files (images, labels, panoptic PNGs); returns its record."""
    PoseSkipped = D.PoseSkipped
    pid = pose["id"]
    textured = list(pose.get("textured") or [])
    if not textured:
        raise PoseSkipped(f"{capture / 'manifest.json'}: pose {pid} has no textured frames")
    rgb = D.read_frame(capture, textured[0], None)
    cam = pose["camera"]
    depth = _load_depth(capture / pose["depth_sensor" if cfg.depth == "sensor" else "depth"], rgb.shape[:2])
    result = label_pose(depth, rgb, np.asarray(cam["K"], float), np.asarray(cam["world_T_camera"], float),
                        list(pose.get("objects", [])), cfg, D.label_rng(cfg.seed, index), rules, taxonomy)
    if not result.instances:
        raise PoseSkipped(f"{capture / textured[0]}: no object found in pose {pid}")
    frames = D.read_frames(capture, textured, rgb.shape[:2])
    images, segments = D.write_pose_images(out, pose, frames, result.labels, rgb.shape[:2])
    return {"pose": pid, "index": index, "images": images, "segments_info": segments,
            "instances": result.instances, "placed": len(pose.get("objects", [])),
            "dropped_regions": result.dropped_clusters, "points": result.points}


def build_label_dataset(capture: Path, out: Path, cfg: LabelDepthConfig, strict: bool = False,
                        progress: bool = True, parts=None):
    """Label every pose of a tabletop capture into ``out`` (resuming); returns the report. ``parts``: a part
    spec (:class:`monitorgen.mask.spec.PartSpecs`, ``--parts FILE``) for the capture's object set, checked
    against its taxonomy before anything is written; default: the packaged one."""
    PoseSkipped = D.PoseSkipped
    capture, out = Path(capture), Path(out)
    manifest = read_manifest(capture)
    taxonomy = manifest_taxonomy(manifest, str(capture / "manifest.json"))
    check_capture(capture, manifest, cfg)
    crowded = next((why for why in map(too_many_instances, manifest["poses"]) if why), None)
    if crowded:
        raise MonitorgenError(f"{capture / 'manifest.json'}: {crowded}")
    rules, source = part_rules(taxonomy, parts)
    fingerprint = json.loads(json.dumps({"capture_seed": manifest.get("seed"),
                                         "capture_arguments": manifest.get("arguments"),
                                         "label_depth": cfg.as_dict(), "parts": source}))
    stamp = out / D.FINGERPRINT
    D.check_dataset_out(out, fingerprint)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    write_json(stamp, fingerprint)
    report = D.LabelReport()
    records = []
    for index, pose in enumerate(tqdm(manifest["poses"], desc="label-depth", unit="pose", file=sys.stderr,
                                      disable=not progress)):
        pid = pose.get("id", f"#{index}")
        rec_path = out / "poses" / f"{pid}.json"
        if rec_path.is_file():
            records.append(read_json(rec_path))
            report.resumed += 1
            continue
        try:
            rec = process_pose(capture, out, pose, index, cfg, rules, taxonomy)
        except PoseSkipped as e:
            if strict:
                raise MonitorgenError(str(e)) from None
            report.skipped.append((str(pid), str(e)))
            continue
        write_json(rec_path, rec)
        records.append(rec)
        report.done += 1
    if not records:
        if created:  # a run that labels nothing leaves nothing behind
            shutil.rmtree(out)
        why = f" (first: {report.skipped[0][1]})" if report.skipped else ""
        raise MonitorgenError(f"{capture}: no pose could be labelled{why}")
    D.write_indexes(out, taxonomy, records, capture=capture, seed=cfg.seed, val_fraction=cfg.val_fraction,
                    mask_config=cfg.as_dict(), labels="label-depth", part_spec=_spec_info(source, parts),
                    skipped=report.skipped)
    report.images = sum(len(r["images"]) for r in records)
    report.parts_source = source
    return report
