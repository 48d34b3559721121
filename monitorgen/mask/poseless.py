"""Labels without measured object poses: the objects' boxes from their own outlines.

Owns :func:`outline_objects` (a pose's objects as :class:`~monitorgen.mask.placed.PlacedObject`
boxes found from the blue/black pair alone, and which cue decided each box's end: :class:`EndCue`) and
:func:`label_without_poses` (the pipeline run on them; :func:`mask_pose_without_poses` its masks alone).
Must not read files or ground truth: its inputs are the two frames, the camera (a real rig knows its camera
from the arm's kinematics), the classes present and the config.

A real rig does not measure where a person laid each bag. The placed-pose path (:func:`pipeline.mask_pose`)
uses the placed boxes for four things: which region is which instance, its class, touching objects' split,
and the part priors that need a pose (``end``, ``near``; and the film footprints for a pouch under glare).
Here every one of them comes from the outlines (pass 1 below, then the pipeline on the boxes of 2-5):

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
   outline's principal axis), ``box_height_m`` high;
5. the end: the sign of the principal axis. For a class whose part spec places a part at one end of the
   box's long axis (a ``near`` point off the centre along x, or ``end = "+x"`` / ``"-x"``: the seal), the
   outline's own cues decide which end it is (:func:`end_cue`): the part's colour key among the region's
   pixels of the part's opacity range (the blue cap), else, the key out of view, the one end of the
   outline that the frame cuts (the part beyond it); a keyless part (bag_b's seal) by its most opaque
   pixels; the box is turned half a turn when its end points the other way (:func:`face_part`). Where
   no cue tells, the box keeps the outline's arbitrary sign and the pose's report says so
   (:class:`EndCue`, ``cue = "none"``): the ``end`` / ``near`` prior then lands on either end.

Then the placed-pose pipeline runs on these boxes (:func:`pipeline.mask_pose`: the same steps, film
recovery, split and part priors on them).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from ..geometry import Camera
from ..taxonomy import Taxonomy, default_taxonomy
from . import pipeline as P
from . import steps
from .candidates import confirm_by_own_light, opacity_candidates, opacity_field
from .config import ClassCue, MaskConfig
from .opacity import own_colour
from .placed import PlacedObject, pixels_per_mm
from .spec import PartSpec


def _regions(blue, black, camera, cfg: MaskConfig, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pass 1: steps 1-7 without footprints; returns (object mask, smoothed opacity, opacity, the screen's
    light in the black frame)."""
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
    # No shadow step without footprints: a clear film darker than the glare behind it dims both frames by
    # one ratio as a shadow does (screen.shadow_step_cells), and only a film footprint keeps the growth
    # out of it; pass 2, on the boxes, runs the step with the films' footprints kept out.
    blue_c, black_c, screen, alpha, background, film = P.screen_and_opacity(
        blue, black, replace(cfg, shadow_step_tolerance=0.0), rng, None)
    op = opacity_field(alpha, background, feet, cfg)
    candidate = opacity_candidates(op)
    candidate, light_level = confirm_by_own_light(candidate, black_c, screen, background, op, film, cfg)
    return P.outline_objects(candidate, op, film, cfg), op.smooth, alpha, light_level


def split_by_shape(objects: np.ndarray, neck_px: int, min_area: int,
                   min_body_px: float = 0.0) -> tuple[np.ndarray, int]:
    """Regions of ``objects`` (int32 labels 1..n, n): each separate region, and a region whose erosion by a
    disc of ``neck_px`` falls apart into two or more cores of at least ``min_area`` pixels, each an object's
    body, split between them (every pixel to its nearest core).

    A core is a body when the region is at least ``min_body_px`` half-wide there (the largest distance to
    the region's outline over the core's pixels): an object's own narrow part beyond a neck (a pouch's
    tube and connector, a bag's port cap, a syringe's end) leaves a core too, but a thin one, and stays
    with the object (without this test, every one of the 20 splits on make train's 480 px capture and
    on seeds 102, 112-117 cut such a part off its own object: the parts 5-15 px half-wide, the objects
    44-95 px; no region there held two touching objects)."""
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
        if len(big) >= 2 and min_body_px > 0:
            width = cv2.distanceTransform(m, cv2.DIST_L2, 5)
            big = [i for i in big if float(width[cores == i].max()) >= min_body_px]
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
    """The measured cues of one region: opacity median, 10th and 90th percentile, aspect of its
    minimum-area rectangle (long side over short side), and its area as a share of the frame."""
    a = alpha[mask]
    pts = cv2.findNonZero(mask.astype(np.uint8))
    (_, _), (rw, rh), _ = cv2.minAreaRect(pts)
    p10, p50, p90 = np.percentile(a, [10, 50, 90])
    return {"median_alpha": float(p50), "p90_alpha": float(p90), "p10_alpha": float(p10),
            "aspect": float(max(rw, rh) / max(1.0, min(rw, rh))), "area": float(mask.mean())}


CUE_SCALE = {"median_alpha": 0.1, "p90_alpha": 0.1, "p10_alpha": 0.1, "aspect": 0.5}
"""The unit of each cue's miss in :func:`classify`: about its spread within one class."""


def classify(cues: dict[str, float], candidates: tuple[ClassCue, ...]) -> str:
    """The class whose cue ranges the region misses by least (sum over cues of the distance outside the
    range, in units of :data:`CUE_SCALE`); ties go to the first listed. A cue the region lacks counts as
    met."""
    best, best_miss = candidates[0].name, float("inf")
    for c in candidates:
        miss = 0.0
        for key, (lo, hi) in c.ranges():
            if key not in cues:
                continue
            v = cues[key]
            miss += max(0.0, lo - v, v - hi) / CUE_SCALE[key]
        if miss < best_miss:
            best, best_miss = c.name, miss
    return best


def _on_plane(camera: Camera, uv: np.ndarray, z: float) -> np.ndarray:
    """World points (N x 3) where the camera's rays through pixels ``uv`` (N x 2) meet the plane at height z."""
    rays = np.linalg.solve(camera.K, np.c_[uv, np.ones(len(uv))].T).T  # camera frame, z = 1
    rot, origin = camera.world_T_camera[:3, :3], camera.world_T_camera[:3, 3]
    d = rays @ rot.T
    s = (z - origin[2]) / np.where(np.abs(d[:, 2]) > 1e-9, d[:, 2], 1e-9)
    return origin + s[:, None] * d


def _pixels_per_mm_at_centre(camera: Camera, plane_z: float) -> float:
    """The image scale on the screen plane where the camera's optical axis meets it (0 when it does not)."""
    centre = _on_plane(camera, camera.K[:2, 2][None], plane_z)[0]
    if not np.isfinite(centre).all():
        return 0.0
    return pixels_per_mm(PlacedObject(0, 0, centre, np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3)), camera)


def box_from_outline(mask: np.ndarray, camera: Camera, class_id: int, instance: int,
                     plane_z: float, height: float) -> PlacedObject | None:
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
    return PlacedObject(class_id, instance, np.array([centre[0], centre[1], plane_z]), quat,
                          np.array([hx, hy, height / 2]))


END_MIN_OFFSET = 0.15
"""The least offset of a cue's pixels (the key, or the most opaque) from the outline's centre, along its
long axis, in half-lengths of the outline, for them to decide the end the part lies at (:func:`end_cue`)."""
END_OPAQUE_ALPHA = 0.98
"""A keyless part's opacity cue: its pixels of at least this opacity (within the part's own range)."""
END_EDGE_SPAN = 0.5
"""The ends of an outline, for the frame cue of :func:`end_cue`: its pixels beyond this many half-lengths
from its centre along its long axis, either way."""
END_EDGE_MIN_PIXELS = 3
"""The least pixels on the frame's edge at one end (none at the other) for the frame cue to tell."""
END_FRAME_ALONG_ASPECT = 1.5
"""The least aspect (long over short, from the outline's second moments) for the frame cue to leave out a
side of the frame that the outline runs along (:func:`_frame_cut_ends`)."""


@dataclass(frozen=True)
class EndCue:
    """Which cue decided the end of an object's box (pass 5): ``"key"`` (the part's colour key), ``"frame"``
    (the key out of view and one end cut by the frame), ``"opacity"`` (a keyless part's most opaque
    pixels), or ``"none"`` (no cue: the outline's arbitrary sign). ``box``: the box's instance number, its
    object's id in the label PNGs' G channel (a per-instance flag of the labels)."""

    box: int
    class_name: str
    part: str
    cue: str

    def as_dict(self) -> dict:
        return {"box": self.box, "class": self.class_name, "part": self.part, "cue": self.cue}


def directional_part(parts) -> tuple[PartSpec, float] | None:
    """The first of a class's parts whose prior lies at one end of the box's long axis (``near`` off the
    centre along x, or ``end`` "+x" / "-x"), and that end (+1: +x, -1: -x); None when none has one."""
    for part in parts or ():
        if part.near is not None and abs(part.near.point_m[0]) > abs(part.near.point_m[1]):
            return part, float(np.sign(part.near.point_m[0]))
        if part.end in ("+x", "-x"):
            return part, 1.0 if part.end == "+x" else -1.0
    return None


def end_cue(region: np.ndarray, alpha: np.ndarray, key: np.ndarray | None, part: PartSpec,
            min_pixels: int = 20) -> tuple[np.ndarray | None, str]:
    """Where along the region's long axis ``part`` lies, from the outline's own cues: an image point (x, y)
    at that end and the cue's name; (None, ``"none"``) when no cue tells. Each cue's pixels must sit at
    least :data:`END_MIN_OFFSET` half-lengths off the centre.

    A part with a colour key (``key``: its bool mask over the frame): ``"key"``, the key on the region's
    pixels of the part's opacity range (at least the key's ``min_pixels``); else ``"frame"``, exactly one
    end of the outline on the frame's edge (at least :data:`END_EDGE_MIN_PIXELS` pixels there, none at
    the other; a side of the frame the outline runs along, with pixels at both ends, left out): the part
    lies beyond it (its key would show otherwise). A part without a key:
    ``"opacity"``, its most opaque pixels (at least :data:`END_OPAQUE_ALPHA`, ``min_pixels`` of them).

    Why not opacity for a keyed part: with the default bag's cap out of view its most opaque pixels lie
    toward the far end (6 of 6 such bags on make train's capture and seeds 110-112 at 320 px, by 0.22-0.36
    half-lengths); with the cap in view the key decides anyway."""
    ys, xs = np.nonzero(region)
    pts = np.c_[xs, ys].astype(np.float64)
    centre = pts.mean(axis=0)
    var, vecs = np.linalg.eigh(np.cov((pts - centre).T))
    axis = vecs[:, -1]  # the principal axis (largest variance)
    aspect = float(np.sqrt(var[-1] / max(var[0], 1e-9)))  # long side over short side, for a rectangle
    t = (pts - centre) @ axis
    half = max(float(np.abs(t).max()), 1.0)
    least = END_MIN_OFFSET * half
    a = alpha[ys, xs]
    lo, hi = part.alpha
    if key is None:
        o = (a >= max(lo, END_OPAQUE_ALPHA)) & (a <= hi)
        if o.sum() >= min_pixels and abs(t[o].mean()) >= least:
            return centre + t[o].mean() * axis, "opacity"
        return None, "none"
    k = key[ys, xs] & (a >= lo) & (a <= hi)
    if k.sum() >= max(1, part.key.min_pixels) and abs(t[k].mean()) >= least:
        return centre + t[k].mean() * axis, "key"
    ends = _frame_cut_ends(xs, ys, t, half, region.shape, along=aspect >= END_FRAME_ALONG_ASPECT)
    counts = [int(e.sum()) for e in ends]
    for this, other in ((0, 1), (1, 0)):
        if counts[this] >= END_EDGE_MIN_PIXELS and counts[other] == 0:
            return pts[ends[this]].mean(axis=0), "frame"
    return None, "none"


def _frame_cut_ends(xs: np.ndarray, ys: np.ndarray, t: np.ndarray, half: float, shape: tuple[int, int],
                    along: bool) -> tuple[np.ndarray, np.ndarray]:
    """The region's pixels (``xs``, ``ys``; ``t`` along its long axis) on the frame's edge at its +t and its
    -t end (beyond :data:`END_EDGE_SPAN` half-lengths). With ``along`` (an outline long enough for its
    axis to be the object's), only over the frame's sides that cut the outline at one end: a side that
    holds pixels of both ends runs along the outline (an object lying along the frame's edge) and tells
    nothing of which end the frame cut. A squat piece's axis may lie across the object (a bag cut short
    by the frame): there every side counts."""
    h, w = shape
    plus, minus = t >= END_EDGE_SPAN * half, t <= -END_EDGE_SPAN * half
    at_plus, at_minus = np.zeros(len(xs), bool), np.zeros(len(xs), bool)
    for side in (xs == 0, ys == 0, xs == w - 1, ys == h - 1):
        if along and (side & plus).any() and (side & minus).any():
            continue
        at_plus |= side & plus
        at_minus |= side & minus
    return at_plus, at_minus


def face_part(box: PlacedObject, camera: Camera, toward_uv: np.ndarray, end: float) -> PlacedObject:
    """``box`` turned half a turn about its vertical axis when its ``end`` (+1: +x, -1: -x) points away,
    in the image, from ``toward_uv``; else ``box``."""
    tip = box.position + box.rotation @ np.array([end * box.half_extent[0], 0.0, 0.0])
    uv, front = camera.project(np.stack([box.position, tip]))
    if not front.all() or float(np.dot(uv[1] - uv[0], np.asarray(toward_uv) - uv[0])) >= 0:
        return box
    w, _, _, z = box.quat_wxyz  # the quaternion times a half turn about z
    return PlacedObject(box.class_id, box.instance, box.position, np.array([-z, 0.0, 0.0, w]), box.half_extent)


def reach_beyond_frame(box: PlacedObject, end: float, half_length: float) -> PlacedObject:
    """``box`` grown along its x axis toward its ``end`` (+1: +x, -1: -x) to at least ``half_length``, its
    other end kept: an outline the frame cuts at the part's end is shorter than its object, and a ``near``
    point placed from the piece's centre would land inside the piece (on a chamber the frame cut) instead
    of beyond the frame. ``half_length``: the near point's distance from the object's centre, a lower
    bound of its half-length (the point lies on the object)."""
    hx = float(box.half_extent[0])
    if hx >= half_length:
        return box
    shift = end * (half_length - hx) * box.rotation[:, 0]
    shift[2] = 0.0  # along the screen plane
    return PlacedObject(box.class_id, box.instance, box.position + shift, box.quat_wxyz,
                          np.array([half_length, box.half_extent[1], box.half_extent[2]]))


def _key_mask(part: PartSpec, blue, black, alpha, light_level) -> np.ndarray | None:
    """The part's colour key over the frame (its plane: the object's own colour, or a frame), or None."""
    if part.key is None:
        return None
    c = part.key.colour
    if c.space == "own":
        rgb = own_colour(black, alpha, light_level)
    else:
        rgb = np.ascontiguousarray(black if c.space == "black" else blue)
    return steps.in_hsv_range(cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV), c.hue, c.saturation, c.value)


def outline_objects(blue: np.ndarray, black: np.ndarray, camera: Camera, classes: list[str],
                    config: MaskConfig, rng: np.random.Generator,
                    taxonomy: Taxonomy | None = None) -> tuple[list[PlacedObject], list[EndCue]]:
    """The pose's objects as boxes found from the pair alone (passes 1-5 of the module doc), and, for each
    box of a class with a part at one end, which cue decided that end; ``classes``: the class names present
    (one: every object is of it)."""
    tax = taxonomy or default_taxonomy()
    if not classes:
        raise ValueError("a pose without placed objects needs the classes present")
    unknown = [c for c in classes if c not in tax.semantic_classes or tax.class_id(c) not in tax.thing_ids]
    if unknown:
        raise ValueError(f"unknown object classes {unknown}; the taxonomy's things are "
                         f"{[tax.semantic_classes[i] for i in tax.thing_ids]}")
    h, w = blue.shape[:2]
    cfg = P.scaled_config(config, h, w)
    objects, alpha_s, alpha, light = _regions(blue, black, camera, cfg, rng)
    neck = max(1, int(round(config.neck_px * (h * w) ** 0.5 / 480.0)))
    comp, n = split_by_shape(objects, neck, cfg.min_object_area,
                             config.neck_min_body_mm * _pixels_per_mm_at_centre(camera, config.screen_plane_z_m))
    cues = tuple(c for c in config.class_cues if c.name in classes)
    missing = [c for c in classes if c not in {q.name for q in cues}]
    if len(classes) > 1 and missing:
        raise ValueError(f"classes {missing} have no cues (MaskConfig.class_cues) to tell them apart")
    ends = {c: directional_part(cfg.parts.get(c)) for c in classes}
    keys = {c: _key_mask(e[0], blue, black, alpha, light) for c, e in ends.items() if e is not None}
    placed, told = [], []
    for r in range(1, n + 1):
        m = comp == r
        name = classes[0] if len(classes) == 1 else classify(region_cues(m, alpha_s), cues)
        box = box_from_outline(m, camera, tax.class_id(name), len(placed) + 1, config.screen_plane_z_m,
                               config.box_height_m)
        if box is None:
            continue
        if ends[name] is not None:
            part, end = ends[name]
            toward, cue = end_cue(m, alpha_s, keys[name], part, cfg.min_part_area)
            box = box if toward is None else face_part(box, camera, toward, end)
            if cue == "frame" and part.near is not None:
                box = reach_beyond_frame(box, end, abs(part.near.point_m[0]))
            told.append(EndCue(len(placed) + 1, name, part.part, cue))
        placed.append(box)
    return placed, told


def outline_objects_as_placed(blue: np.ndarray, black: np.ndarray, camera: Camera, classes: list[str],
                              config: MaskConfig, rng: np.random.Generator,
                              taxonomy: Taxonomy | None = None) -> list[PlacedObject]:
    """The boxes of :func:`outline_objects` alone."""
    return outline_objects(blue, black, camera, classes, config, rng, taxonomy)[0]


def label_without_poses(blue: np.ndarray, black: np.ndarray, camera: Camera, classes: list[str],
                        config: MaskConfig, rng: np.random.Generator,
                        taxonomy: Taxonomy | None = None) -> tuple[P.PoseMasks, list[EndCue]]:
    """:func:`pipeline.mask_pose` on the boxes :func:`outline_objects` finds (the same ``rng`` state for
    both passes' quantiser: a copy of it is spent on pass 1), and which cue decided each box's end."""
    first = np.random.Generator(type(rng.bit_generator)())
    first.bit_generator.state = rng.bit_generator.state
    placed, told = outline_objects(blue, black, camera, classes, config, first, taxonomy)
    return P.mask_pose(blue, black, placed, camera, config, rng, taxonomy=taxonomy), told


def mask_pose_without_poses(blue: np.ndarray, black: np.ndarray, camera: Camera, classes: list[str],
                            config: MaskConfig, rng: np.random.Generator,
                            taxonomy: Taxonomy | None = None) -> P.PoseMasks:
    """The masks of :func:`label_without_poses`."""
    return label_without_poses(blue, black, camera, classes, config, rng, taxonomy)[0]
