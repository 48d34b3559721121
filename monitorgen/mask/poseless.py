"""Labels without measured object poses: the objects' boxes from their own outlines.

Owns :func:`outline_objects_as_placed` (a pose's objects as :class:`~monitorgen.mask.pipeline.PlacedObject`
boxes found from the blue/black pair alone) and :func:`mask_pose_without_poses` (the pipeline run on
them). Must not read files or ground truth: its inputs are the two frames, the camera (a real rig knows its
camera from the arm's kinematics), the classes present and the config.

A real rig does not measure where a person laid each bag. The placed-pose path (:func:`pipeline.mask_pose`)
uses the placed boxes for four things: which region is which instance, its class, touching objects' split,
and the part priors that need a pose (``end``, ``near``; and the film footprints for a pouch under glare).
Here every one of them comes from the outlines, in two passes:

1. the steps 1-7 with no footprint (no film recovery): the object regions;
2. regions that touch (their blurred outlines merged) split by shape: the region eroded by a disc of
   ``neck_px`` (px at 480) falls apart into cores of at least ``min_object_area``; every pixel goes to its
   nearest core (distance transform with labels);
3. the class of each region: the single class present, or, with several, the class whose cues
   (:class:`~monitorgen.mask.config.ClassCue`: opacity median and 90th percentile, aspect of the
   minimum-area rectangle) it misses by least (the sum over cues of the distance outside the range, in
   units of each cue's spread, :data:`CUE_SCALE`);
4. its box: the minimum-area rectangle of its outline, cast onto the screen plane (``screen_plane_z_m``,
   the rig's calibration of the monitor's surface) along the camera's rays: x along the long side (the
   outline's principal axis), ``box_height_m`` high. Then the placed-pose pipeline runs on these boxes
   (:func:`pipeline.mask_pose`: the same steps, film recovery, split and part priors on them).

The sign of the principal axis is unknown: an ``end = "-x"`` prior or a ``near`` point on one end may land
on the other; the default spec finds the seal by its colour key first, so it needs neither where the cap
is in view.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..taxonomy import Taxonomy, default_taxonomy
from . import pipeline as P
from . import steps
from .config import ClassCue, MaskConfig


def _regions(blue, black, camera, cfg: MaskConfig, rng) -> tuple[np.ndarray, np.ndarray]:
    """Pass 1: steps 1-7 without footprints; returns (object mask, smoothed opacity)."""
    h, w = blue.shape[:2]
    # The monitor's screen (the rig's calibration) stands in for the footprints: the void test (an opaque
    # region at the image's border outside every footprint is bezel or table) then spares an object that
    # lies on the screen and is cut by the frame.
    feet = np.zeros((h, w), np.uint8)
    (cx, cy), (hx, hy) = cfg.screen_centre_m, cfg.screen_half_m
    corners = np.array([[cx - hx, cy - hy], [cx + hx, cy - hy], [cx + hx, cy + hy], [cx - hx, cy + hy]])
    uv, front = camera.project(np.c_[corners, np.full(4, cfg.screen_plane_z_m)])
    if front.all():
        cv2.fillConvexPoly(feet, np.rint(uv).astype(np.int32), 1)
    else:
        feet[:] = 1
    blue_c, black_c, screen, alpha, background, film = P.screen_and_opacity(blue, black, cfg, rng, None)
    op = P.opacity_field(alpha, background, feet, cfg)
    candidate = P.opacity_candidates(op)
    candidate, _ = P.confirm_by_own_light(candidate, black_c, screen, background, op, film, cfg)
    return P.outline_objects(candidate, op, film, cfg), op.smooth


def split_by_shape(objects: np.ndarray, neck_px: int, min_area: int) -> tuple[np.ndarray, int]:
    """Regions of ``objects`` (int32 labels 1..n, n): each separate region, and a region whose erosion by a
    disc of ``neck_px`` falls apart into two or more cores of at least ``min_area`` pixels split between
    them (every pixel to its nearest core)."""
    comp, n = steps.object_masks(objects, min_area)
    comp = comp.astype(np.int32)
    if n == 0 or neck_px < 1:
        return comp, n
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * neck_px + 1, 2 * neck_px + 1))
    out = np.zeros_like(comp)
    nxt = 0
    for r in range(1, n + 1):
        m = (comp == r).astype(np.uint8)
        cores_n, cores, stats, _ = cv2.connectedComponentsWithStats(cv2.erode(m, disc), connectivity=8)
        big = [i for i in range(1, cores_n) if stats[i, cv2.CC_STAT_AREA] >= min_area]
        if len(big) < 2:
            nxt += 1
            out[m.view(bool)] = nxt
            continue
        seeds = np.zeros(m.shape, np.uint8)
        for j, i in enumerate(big):
            seeds[cores == i] = j + 1
        # nearest core of every pixel: distance transform of the non-core pixels, labelled by core
        _, nearest = cv2.distanceTransformWithLabels((seeds == 0).astype(np.uint8), cv2.DIST_L2, 5,
                                                     labelType=cv2.DIST_LABEL_CCOMP)
        # DIST_LABEL_CCOMP numbers the zero-pixel components of its input: map them back to the cores
        core_of = np.zeros(int(nearest.max()) + 1, np.int32)
        core_of[nearest[seeds > 0]] = seeds[seeds > 0]
        piece = core_of[nearest]
        for j in range(1, len(big) + 1):
            nxt += 1
            out[m.view(bool) & (piece == j)] = nxt
    return out, nxt


def region_cues(mask: np.ndarray, alpha: np.ndarray) -> dict[str, float]:
    """The measured cues of one region: opacity median and 90th percentile, aspect of its minimum-area
    rectangle (long side over short side), and its area as a share of the frame."""
    a = alpha[mask]
    pts = cv2.findNonZero(mask.astype(np.uint8))
    (_, _), (rw, rh), _ = cv2.minAreaRect(pts)
    return {"median_alpha": float(np.median(a)), "p90_alpha": float(np.percentile(a, 90)),
            "aspect": float(max(rw, rh) / max(1.0, min(rw, rh))), "area": float(mask.mean())}


CUE_SCALE = {"median_alpha": 0.1, "p90_alpha": 0.1, "aspect": 0.5}
"""The unit of each cue's miss in :func:`classify`: about its spread within one class."""


def classify(cues: dict[str, float], candidates: tuple[ClassCue, ...]) -> str:
    """The class whose cue ranges the region misses by least (sum over cues of the distance outside the
    range, in units of :data:`CUE_SCALE`); ties go to the first listed."""
    best, best_miss = candidates[0].name, float("inf")
    for c in candidates:
        miss = 0.0
        for key, (lo, hi) in c.ranges():
            v = cues[key]
            miss += max(0.0, lo - v, v - hi) / CUE_SCALE[key]
        if miss < best_miss:
            best, best_miss = c.name, miss
    return best


def _on_plane(camera: P.Camera, uv: np.ndarray, z: float) -> np.ndarray:
    """World points (N x 3) where the camera's rays through pixels ``uv`` (N x 2) meet the plane at height z."""
    rays = np.linalg.solve(camera.K, np.c_[uv, np.ones(len(uv))].T).T  # camera frame, z = 1
    rot, origin = camera.world_T_camera[:3, :3], camera.world_T_camera[:3, 3]
    d = rays @ rot.T
    s = (z - origin[2]) / np.where(np.abs(d[:, 2]) > 1e-9, d[:, 2], 1e-9)
    return origin + s[:, None] * d


def box_from_outline(mask: np.ndarray, camera: P.Camera, class_id: int, instance: int,
                     plane_z: float, height: float) -> P.PlacedObject | None:
    """A placed-object box from a region's outline: its minimum-area rectangle cast onto the screen plane,
    x along the long side, ``height`` metres high from the plane."""
    pts = cv2.findNonZero(mask.astype(np.uint8))
    corners = cv2.boxPoints(cv2.minAreaRect(pts)) + 0.5  # pixel centres
    world = _on_plane(camera, corners.astype(float), plane_z)
    if not np.isfinite(world).all():
        return None
    centre = world.mean(axis=0)
    e1, e2 = world[1] - world[0], world[2] - world[1]
    long_, short = (e1, e2) if np.linalg.norm(e1) >= np.linalg.norm(e2) else (e2, e1)
    hx, hy = np.linalg.norm(long_) / 2, np.linalg.norm(short) / 2
    if hx <= 0 or hy <= 0:
        return None
    yaw = float(np.arctan2(long_[1], long_[0]))
    quat = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    return P.PlacedObject(class_id, instance, np.array([centre[0], centre[1], plane_z]), quat,
                          np.array([hx, hy, height / 2]))


def outline_objects_as_placed(blue: np.ndarray, black: np.ndarray, camera: P.Camera, classes: list[str],
                              config: MaskConfig, rng: np.random.Generator,
                              taxonomy: Taxonomy | None = None) -> list[P.PlacedObject]:
    """The pose's objects as boxes found from the pair alone (passes 1-4 of the module doc); ``classes``: the
    class names present (one: every object is of it)."""
    tax = taxonomy or default_taxonomy()
    if not classes:
        raise ValueError("a pose without placed objects needs the classes present")
    unknown = [c for c in classes if c not in tax.semantic_classes or tax.class_id(c) not in tax.thing_ids]
    if unknown:
        raise ValueError(f"unknown object classes {unknown}; the taxonomy's things are "
                         f"{[tax.semantic_classes[i] for i in tax.thing_ids]}")
    h, w = blue.shape[:2]
    cfg = P._scaled(config, h, w)
    objects, alpha = _regions(blue, black, camera, cfg, rng)
    neck = max(1, int(round(config.neck_px * (h * w) ** 0.5 / 480.0)))
    comp, n = split_by_shape(objects, neck, cfg.min_object_area)
    cues = tuple(c for c in config.class_cues if c.name in classes)
    missing = [c for c in classes if c not in {q.name for q in cues}]
    if len(classes) > 1 and missing:
        raise ValueError(f"classes {missing} have no cues (MaskConfig.class_cues) to tell them apart")
    placed = []
    for r in range(1, n + 1):
        m = comp == r
        name = classes[0] if len(classes) == 1 else classify(region_cues(m, alpha), cues)
        box = box_from_outline(m, camera, tax.class_id(name), len(placed) + 1, config.screen_plane_z_m,
                               config.box_height_m)
        if box is not None:
            placed.append(box)
    return placed


def mask_pose_without_poses(blue: np.ndarray, black: np.ndarray, camera: P.Camera, classes: list[str],
                            config: MaskConfig, rng: np.random.Generator,
                            taxonomy: Taxonomy | None = None) -> P.PoseMasks:
    """:func:`pipeline.mask_pose` on the boxes :func:`outline_objects_as_placed` finds (the same ``rng``
    state for both passes' quantiser: a copy of it is spent on pass 1)."""
    first = np.random.Generator(type(rng.bit_generator)())
    first.bit_generator.state = rng.bit_generator.state
    placed = outline_objects_as_placed(blue, black, camera, classes, config, first, taxonomy)
    return P.mask_pose(blue, black, placed, camera, config, rng, taxonomy=taxonomy)

