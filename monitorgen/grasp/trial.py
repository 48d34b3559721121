"""A scene's picks: every transfusion bag of a scene picked by its lug, one pick after another, each in up to
``max_trials`` trials: look, perceive, choose the target, compute its grasp point, plan, pinch, lift, hold,
check; a failed trial re-looks from a new view and tries again.

Owns the per-scene loop, the choice of the next target and what a pick records. Must not write files (the
caller does, atomically) and must not draw randomness from anywhere but the generator passed in.

A trial. (1) The arm moves the flange camera to a look pose: the first trial of a pick from the fixed
overview look above the work area, each retry from a new view centred on the last target's estimate
(distance, elevation and azimuth drawn from the scene's generator). (2) The camera's view goes through the
perception: a label map, and the network's confidence in it (detection scores, part probabilities; none for
the oracle). (3) Every instance of the target class (by name, in the perception's taxonomy) with its seal part
gives a candidate grasp point (:func:`.candidate.locate`: on the table plane from the depth, metres) and its
cues (:mod:`.confidence`: the instance's score, the seal's probability mass and its share at the seal's end,
the length and width against the object models' designs; a mask longer or wider than any design, or with too
faint a seal, is rejected with that reason), and each plausible bag its candidate pinches, checked against the
depth (:func:`.fit.choose`: both fingers' footprints and the palm's path in the height map; the straight pinch,
turned, further in, shifted sideways; pinches that failed earlier in the pick excluded). The robot takes a
trusted bag first (score and seal end share above their thresholds), then one whose pinch fits, then a whole
one (its length matches a known design: a bag partly under another looks short), then the smaller change of
pinch, then the free one (the fewest pixels of other objects in the fingers' footprint), then the more trusted,
then the longest (:meth:`.candidate.Candidate.key`); a clear pinch (one that fits, or nearly) comes before all
of these. Where the chosen bag's cues disagree (rejected, not trusted, not whole, or no grasp point from a seen
bag) or its pinch is not clear, and the perception has a confidence of its own, the flange camera looks at it
again from another view (``second_distance`` from its centroid at ``second_elevation_deg``, from across its
axis, then the other side, then along it; up to ``second_looks`` times) and the other view's candidate replaces
it where it is surer, or clear where the first was not (:func:`.candidate.second_choice`). Where no
bag's pinch fits, the least blocked pinch is tried; a bag whose least blocked pinch is hopeless (a finger
well onto another object: :meth:`.fit.Verdict.hopeless`) comes after every other bag of the same trust, and is
pushed once (``hopeless_pushes``) before its pinch is tried; once a pinch that did not fit has failed in the
pick, the next trial may also push first (``max_pushes``): the bag slides away from what blocks it
(:func:`.fit.push_plan`, :func:`.pinch.push`) and the camera looks again.
Where the chosen bag touches the image border the camera re-centres once within the trial, half-way from its
grasp point to its mask's centroid. No target, no seal, a seal not at an end, or a lug cut by the image border
are clear results of the trial (and a retry). (4) The pinch runs in the physics under force control
(:func:`.pinch.pinch`: the descent stops on contact; a contact above the lug's top gives the pinch up, and the
pinch is chosen again on the same view, the landing marked, where another then fits; the gripper's object
detection skips the lift of an empty pinch and of one closed narrower than the lug; the arm under joint
servos: contacts push back). (5) Success: after the hold a bag's lowest point is at least ``success_height``
above the table and both pads touch it, at its lug (a pinch elsewhere that lifts it is recorded as such and
is not a success). The held bag is then hung up (taken out of the
scene: parked) and the gripper opens. Otherwise the failed pinch is remembered (:class:`.fit.FailureMemory`:
excluded, a slipped pad moves the next pinch further in, a pad that landed above the lug marks the spot),
the gripper opens, retracts, and the next trial starts from wherever the objects now lie. A pick that moves
other objects (by more than ``disturb_distance`` or ``disturb_angle_deg``) is allowed; the number it moved is
recorded.

The scene ends when every bag is picked, when a pick's trials all see no target (the robot believes the table
clear), or after ``len(bags) + extra_picks`` picks.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Callable, Sequence

import mujoco
import numpy as np

from ..realism import RealismConfig
from ..render import CameraRenderer
from . import confidence as C
from . import cut as X
from . import fit as F
from . import grasp_point as G
from . import lug as L
from . import pinch as P
from .bag import LUG_HALF_THICKNESS, BagPose
from .candidate import (Candidate, choose_pinch, cut_target, footprint_blocked, locate, lug_at_border, rank,
                        second_choice, same_bag, touches_border)
from .motion import Executor, MotionConfig, Planner, Segment
from .perceive import (Confidence, SplitConfig, View, look, part_iou, perceive, project, ray_to_height, split_instances,
                       support_plane, target_masks)
from .scene import FINGER_OPEN, GraspScene, moved_pose

LUG_AT_BORDER = "lug at the image border"
UNREACHABLE = "grasp point out of reach"
DROPPED = "not held after the lift"
NO_FIT = "no pinch fits"
NOT_BY_LUG = "held, but not by the lug"
DEPTHS = ("sensor", "clean")


@dataclass(frozen=True)
class TrialConfig:
    """The look poses, the grasp point's inset, the known bag geometry, the success test."""

    look_target: tuple[float, float, float] = (0.0, 0.05, 0.0)
    """Centre of the work area: the first look of every pick is straight down on it."""
    look_distance: float = 0.42
    retry_distance: tuple[float, float] = (0.30, 0.40)
    retry_elevation_deg: tuple[float, float] = (65.0, 90.0)
    search_distance: float = 0.55
    """A retry of a pick that has seen no bag yet looks straight down from this high over the work area (it shows
    +-0.21 m where the first look shows +-0.16 m: a bag pushed to the side is in view again), then re-centres on
    what it finds; 0: the usual retry view, m."""
    inset: float = 0.006
    """Grasp point inside the bag's far end along its axis, m: the 22 mm wide pads then reach 5 mm past the
    lug's outer end and stop 3-5 mm short of the rim (on a face-down bag the lug panel's rim strip lies level
    with the lug's top, where a descending pad lands on it and pushes the bag away)."""
    border_px: int = 2
    centre_distance: float = 0.40
    """Camera height of the re-centred look (straight down on the bag's estimate), m."""
    success_height: float = 0.06
    max_trials: int = 3
    settle_time: float = 0.3
    drop_time: float = 1.0
    """Simulated time the scene's pile settles for before the first look, s."""
    depth: str = "sensor"
    """Which depth the grasp's 3-D point comes from: ``sensor`` (the simulated RGB-D camera) or ``clean``."""
    confidence: C.ConfidenceConfig = C.ConfidenceConfig()
    """The candidates' cues: score, seal mass and end, length and width against the object models' designs
    (:mod:`.confidence`)."""
    second_look: bool = True
    second_looks: int = 3
    """Looks from other views (each from the next side of the bag: across its axis, the other side, along it)
    while the chosen bag's cues disagree or its pinch is not clear (and the perception has a confidence of its
    own), at most this many per trial; the surer of the looks' views of the bag is kept."""
    second_distance: float = 0.32
    second_elevation_deg: float = 70.0
    match_distance: float = 0.04
    """The second look's candidate is the same bag where its mask's centroid lies within this of the first's, m."""
    lug_length: float | None = 0.018
    """The far strip whose principal axis refines the closing direction (the lug is 20-22 mm long), m."""
    lug: L.LugConfig = L.LugConfig()
    """The lug found in 3-D on its own pixels: its top plane from their depth, its outline, tilt and width
    (:mod:`.lug`)."""
    footprint: tuple[float, float] = (0.042, 0.016)
    """Half-size (across, along the bag's axis) of what the pre-opened fingers (68 mm, 8 mm pads) sweep down
    through, m."""
    extra_picks: int = 1
    disturb_distance: float = 0.01
    disturb_angle_deg: float = 10.0
    split: SplitConfig = SplitConfig()
    """The detections the fusion dropped brought back, and the class's pixels shared out by their masks
    (:func:`.perceive.split_instances`; only for a perception with a confidence of its own)."""
    cut: X.CutConfig = X.CutConfig()
    """A mask that bleeds onto a neighbour cut back to one bag of a known design, anchored at its seal
    (:mod:`.cut`)."""
    fit: F.FitConfig = F.FitConfig()
    """The pads' and the path's check against the depth, the candidate pinches, the push (:mod:`.fit`)."""
    pinch: P.PinchConfig = P.PinchConfig()
    """The force-controlled descent's thresholds (:mod:`.pinch`)."""
    check_fit: bool = True
    """False: the straight pinch of the free bag, no check (the former behaviour, for comparison)."""
    max_pushes: int = 0
    """Pushes per trial where no pinch fits (each then re-perceives). 0: on seeds 101 and 102 the pushes slid bags
    under others or to the image border more often than they freed a lug."""
    hopeless_pushes: int = 1
    """Pushes per trial of a bag whose pinch is hopeless (:meth:`.fit.Verdict.hopeless`: even its least blocked
    candidate comes down well onto another object), before its pinch is tried: on the tuning seeds such a pinch
    never held, and the bag stayed where it was for every later trial."""
    descents: int = 3
    """Descents per trial: one stopped above the lug (a pad landed on something, before closing) is remembered
    and the pinch chosen again on the same view (:meth:`PickRunner._replan`; only a pinch that then fits is
    tried), at most this many descents in all."""
    push_first: bool = False
    """Push as soon as no pinch fits (False: only once the least blocked pinch, tried instead, has failed; on
    seed 101's scenes pushing first slid bags to the image border and lost a scene's two bags)."""


@dataclass
class Frame:
    """What a trial shows: the perception's view with its grasp point, for the report's pictures."""

    view_rgb: np.ndarray
    labels: object
    grasp_px: np.ndarray | None
    closing_px: np.ndarray | None
    class_id: int = 0
    part_id: int = 0


class PickRunner:
    """Runs the picks of scenes (physics data, planner and renderer reused across a scene's picks)."""

    def __init__(self, scene: GraspScene, renderer: CameraRenderer, perception, realism: RealismConfig,
                 cfg: TrialConfig = TrialConfig(), motion: MotionConfig = MotionConfig(),
                 planner: Planner | None = None) -> None:
        self.scene, self.renderer, self.perception = scene, renderer, perception
        self.realism, self.cfg, self.motion = realism, cfg, motion
        self.planner = Planner(scene, motion) if planner is None else planner
        self.data = scene.make_data()
        self.executor = Executor(scene, self.data)
        tax = getattr(perception, "taxonomy", None) or scene.taxonomy
        self.class_id = tax.class_id(scene.config.target_class)
        self.part_id = tax.part_id(scene.config.target_class, scene.config.target_part)
        self.stuff_ids = tuple(tax.stuff_ids)
        self.true_part_id = scene.target_part_id
        self.designs = C.design_sizes(scene.config.target_class)
        q = self.planner.look(np.array(cfg.look_target), cfg.look_distance, np.pi / 2, 0.0)
        if q is None:
            raise RuntimeError("the overview look is out of reach")
        self.q_overview = q

    # --- looks ------------------------------------------------------------------------------------------
    def _look_pose(self, trial: int, estimate: np.ndarray | None, rng: np.random.Generator) -> np.ndarray:
        if trial == 1:
            return self.q_overview
        c = self.cfg
        if estimate is None and c.search_distance:  # nothing seen yet in this pick: a wider look from higher up
            q = self.planner.look(np.array(c.look_target), c.search_distance, np.pi / 2, 0.0)
            if q is not None:
                return q
        target = np.array([*(estimate if estimate is not None else c.look_target[:2]), 0.0])
        for _ in range(50):
            q = self.planner.look(target, rng.uniform(*c.retry_distance),
                                  np.deg2rad(rng.uniform(*c.retry_elevation_deg)), rng.uniform(-np.pi, np.pi))
            if q is not None:
                return q
        return self.q_overview

    def _labels(self, view: View) -> tuple[object, Confidence | None]:
        """The perception's label map of ``view`` and its confidence, the target class's pixels shared out by the
        detections' own masks where it has them (:func:`.perceive.split_instances`)."""
        labels, conf = perceive(self.perception, view)
        if conf is not None:
            labels, conf = split_instances(labels, conf, self.class_id, self.cfg.split)
        return labels, conf

    def _cues(self, target, result: G.GraspPoint, point: np.ndarray, view: View, conf: Confidence | None) -> C.Cues:
        """The candidate's cues (:func:`.confidence.cues`): its mask on the lug's plane, the seal's probability
        there (the network's, else the seal mask as 0 / 1) and its detection score (else 1)."""
        px = G.mask_points(target.mask)
        height = point[2] - self.motion.fingertip_clearance + self.cfg.lug.thickness / 2
        xy = ray_to_height(px, view.K, view.world_T_camera, height)[:, :2]
        rows, cols = px[:, 1].astype(int), px[:, 0].astype(int)
        seal = (conf.part_probability(self.part_id) if conf is not None else target.part.astype(np.float32))
        score = 1.0 if conf is None else conf.scores.get(int(target.instance), 0.0)
        return C.cues(xy, seal[rows, cols], score, result.far_end, result.axis, result.length, self.designs,
                      self.cfg.confidence)

    def _candidates(self, view: View, labels, rng: np.random.Generator, memory: F.FailureMemory | None = None,
                    conf: Confidence | None = None) -> list[Candidate]:
        c = self.cfg
        depth = view.sensor_depth if c.depth == "sensor" and view.sensor_depth is not None else view.depth
        memory = F.FailureMemory() if memory is None else memory
        table = support_plane(np.zeros(depth.shape, bool), labels, depth, view.K, view.world_T_camera,
                              self.stuff_ids, rng)
        things = (labels.instance > 0) & (labels.semantic != self.class_id)
        rigid = frozenset(int(i) for i in np.unique(labels.instance[things]))
        hm = F.height_map(depth, labels.instance, view.K, view.world_T_camera, table, c.fit.stride, rigid)
        out = []
        seal_p = conf.part_probability(self.part_id) if conf is not None else None
        for t in target_masks(labels, self.class_id, self.part_id):
            cand = self._candidate(t, labels, view, depth, conf, seal_p, rng)
            bag_hm = hm
            if cand.cues is not None and cand.cues.rejected in (C.LONGER, C.WIDER):  # bled: cut back to one bag
                cut_t, cut = cut_target(t, labels, view, depth, self.stuff_ids,
                                        t.part.astype(np.float32) if seal_p is None else seal_p, self.designs, c, rng)
                if cut is not None:
                    cand = self._candidate(cut_t, labels, view, depth, conf, seal_p, rng, cut)
                    bag_hm = hm.relabelled(labels.instance == t.instance, cut_t.mask, c.fit.stride)
            t, result, point = cand.target, cand.result, cand.point
            if isinstance(result, G.GraspPoint) and (cand.cues is None or cand.cues.rejected is None):
                cand.blocked = footprint_blocked(t, labels, result, point, view, c)
                cand.support_z = float(table[0] * point[0] + table[1] * point[1] + table[2])
                cand.hm, cand.lug_under = bag_hm, point[2] - self.motion.fingertip_clearance - cand.support_z
                if c.check_fit:
                    choose_pinch(cand, memory, c.fit, c.inset)
                else:
                    cand.pinch = cand.fallback = F.Pinch(point, result.closing)
                    cand.clear = True
                if lug_at_border(t.mask, result, view, c):
                    cand.result = G.NoGrasp(LUG_AT_BORDER)
            out.append(cand)
        return rank(out, c.fit)

    def _candidate(self, t, labels, view: View, depth: np.ndarray, conf: Confidence | None,
                   seal_p: np.ndarray | None, rng: np.random.Generator, cut: X.Cut | None = None) -> Candidate:
        """One target's candidate: its grasp point and lug (:func:`.candidate.locate`), centroid and cues; a mask
        rejected by its cues has the rejection as its result. A cut mask (``cut``) is never whole: its size is
        the design's by construction."""
        result, point, lug = locate(t, labels, view, depth, self.stuff_ids, self.cfg, self.motion.fingertip_clearance,
                                    rng, seal_p)
        cand = Candidate(t, result, point, lug=lug, cut=cut)
        cand.centre = ray_to_height(G.mask_points(t.mask), view.K, view.world_T_camera, 0.005)[:, :2].mean(axis=0)
        if isinstance(result, G.GraspPoint):
            cand.seen = result
            cand.cues = self._cues(t, result, point, view, conf)
            if cut is not None:
                cand.cues = replace(cand.cues, whole=False)
            cand.whole = cand.cues.whole
            if cand.cues.rejected is not None:
                cand.result = G.NoGrasp(cand.cues.rejected)
        return cand

    def _hopeless(self, cand: Candidate) -> bool:
        return cand.verdict is not None and cand.pinch is None and cand.verdict.hopeless(self.cfg.fit)

    # --- a scene -----------------------------------------------------------------------------------------
    def run_scene(self, poses: Sequence[BagPose | None], rng: np.random.Generator,
                  on_step: Callable[[mujoco.MjData], None] | None = None, max_picks: int | None = None
                  ) -> tuple[list[dict], list[Frame]]:
        """All picks of one scene (objects at ``poses``, None: not in the scene): one record (JSON-ready) per
        pick, and each trial's frame."""
        s, d, c = self.scene, self.data, self.cfg
        s.place(d, poses, self.q_overview)
        self._observer_s = 0.0

        def observe(t: float) -> None:
            t0 = time.perf_counter()
            on_step(d)
            self._observer_s += time.perf_counter() - t0

        self._step = observe if on_step is not None else None
        self.executor.settle(c.drop_time, self._step)
        bags = [b for b in s.bags if poses[b.index] is not None]
        picks, frames = [], []
        for k in range(len(bags) + c.extra_picks if max_picks is None else max_picks):
            if all(s.is_parked(d, b.index) for b in bags):
                break
            record, pick_frames = self._pick(rng)
            record["pick"] = k
            picks.append(record)
            frames += pick_frames
            if all(t["outcome"] == G.NO_BAG for t in record["trial_log"]):
                break
        return picks, frames

    def _pick(self, rng: np.random.Generator) -> tuple[dict, list[Frame]]:
        s, d, c = self.scene, self.data, self.cfg
        live = [k for k in range(len(s.assets)) if not s.is_parked(d, k)]
        before = {k: s.object_pose(d, k) for k in live}
        trials, frames, memory = [], [], F.FailureMemory()
        estimate, held = None, None
        for trial in range(1, c.max_trials + 1):
            t0, observed0 = time.perf_counter(), self._observer_s
            q_look = self._look_pose(trial, estimate, rng)
            seen = self._perceive(q_look, rng, memory, search=trial > 1 and estimate is None)
            estimate = seen["estimate"] if seen["estimate"] is not None else estimate
            view, labels, best = seen["view"], seen["labels"], seen["best"]
            record = {"trial": trial, "looks": seen["looks"], "candidates": len(seen["cands"]),
                      "seal_iou": part_iou(labels, view.ground_truth, self.part_id, self.true_part_id)}
            if seen["pushes"]:
                record["pushes"] = seen["pushes"]
            if seen["second_look"] is not None:
                record["second_look"] = seen["second_look"]
            frame = Frame(view.rgb, labels, None, None, self.class_id, self.part_id)
            frames.append(frame)
            held = self._attempt(best, view, record, frame, memory, seen["cands"])
            record["perception_s"] = seen["perception_s"]
            record["time_s"] = time.perf_counter() - t0 - (self._observer_s - observed0)
            trials.append(record)
            if held is not None:
                break
        moved = [k for k in live if (held is None or k != held.index)
                 and moved_pose(before[k], s.object_pose(d, k), c.disturb_distance, c.disturb_angle_deg)]
        errors = [t["grasp_error_mm"] for t in trials if "grasp_error_mm" in t]
        errors_3d = [t["grasp_error_3d_mm"] for t in trials if "grasp_error_3d_mm" in t]
        heights = [t["height_error_mm"] for t in trials if "height_error_mm" in t]
        ious = [t["seal_iou"] for t in trials if t["seal_iou"] is not None]
        return {
            "success": held is not None,
            "picked": None if held is None else held.index,
            "picked_model": None if held is None else held.name,
            "trials": len(trials),
            "grasp_error_mm": errors[-1] if errors else None,
            "grasp_error_3d_mm": errors_3d[-1] if errors_3d else None,
            "height_error_mm": heights[-1] if heights else None,
            "seal_iou": ious[-1] if ious else None,
            "disturbed": len(moved),
            "disturbed_objects": moved,
            "time_per_trial_s": float(np.mean([t["time_s"] for t in trials])),
            "trial_log": trials,
        }, frames

    def _perceive(self, q_look: np.ndarray, rng: np.random.Generator, memory: F.FailureMemory,
                  search: bool = False) -> dict:
        """The trial's looks: the look pose, once re-centred where the chosen bag touches the image border (or
        wherever it lies, after a ``search`` look from higher up), and after a push (where no pinch fits for any
        bag) once more from the look pose."""
        s, d, c = self.scene, self.data, self.cfg
        step = self._step
        looks, perceive_s, centred, pushes, estimate, second, extra = 0, 0.0, False, [], None, None, 0
        tries, kept = 0, False
        q = q_look
        while True:
            self.executor.run([Segment(q, self.motion.move_time, FINGER_OPEN, "look")], step)
            self.executor.settle(0.1, step)
            looks += 1
            view = look(s, d, self.renderer, rng.spawn(1)[0], self.realism)
            t_perceive = time.perf_counter()
            labels, conf = self._labels(view)
            perceive_s += time.perf_counter() - t_perceive
            cands = self._candidates(view, labels, rng, memory, conf)
            best = cands[0] if cands else None
            at_border = best is not None and not centred and (search or touches_border(best.target.mask, c.border_px))
            while (conf is not None and c.second_look and tries < c.second_looks and best is not None
                   and not at_border and (best.cues is None or best.cues.doubtful
                                          or (best.point is not None and not best.clear))):
                # a bag at the border is re-centred on first
                record, again = self._second_look(best, rng, memory, tries)
                tries += 1
                second = {**record, "tries": tries, "kept": "second" if kept or record["kept"] == "second" else "first"}
                if again is not None:
                    looks, extra = looks + 1, extra + 1
                    perceive_s += again["perception_s"]
                    if record["kept"] == "second":
                        kept = True
                        view, labels, cands, best = again["view"], again["labels"], again["cands"], again["best"]
            if best is not None:  # the grasp point where there is one (also with its lug cut by the border)
                estimate = best.point[:2] if best.point is not None else best.centre
            if best is None or looks - extra >= 2 + max(c.max_pushes, c.hopeless_pushes):
                break
            if not centred and (search or touches_border(best.target.mask, c.border_px)):
                # the whole bag after a search; else half-way from its lug towards its mask's centroid: centred on
                # the lug the 0.40 m look (+-0.15 m) lost a long bag's seal (seed 101's tuning scene 8)
                middle = (best.centre if search else (estimate + best.centre) / 2) if best.centre is not None \
                    else estimate
                centred, q = True, self.planner.look(np.array([*middle, 0.0]), c.centre_distance, np.pi / 2, 0.0)
                if q is None:
                    break
                continue
            if not self._should_push(best, memory, len(pushes)):
                break
            pushes.append(self._push(best))
            q = q_look
        return {"view": view, "labels": labels, "cands": cands, "best": best, "looks": looks,
                "perception_s": perceive_s, "pushes": pushes, "estimate": estimate, "second_look": second}

    def _should_push(self, best: Candidate, memory: F.FailureMemory, pushed: int) -> bool:
        """Whether to push ``best`` before its pinch: none of its pinches fits, within the trial's pushes, and
        it is hopeless, or pushes come first, or such a pinch has failed in the pick."""
        c = self.cfg
        if best.fits or not isinstance(best.result, G.GraspPoint):
            return False
        hopeless = self._hopeless(best)
        if pushed >= max(c.max_pushes, c.hopeless_pushes if hopeless else 0):
            return False
        return hopeless or c.push_first or memory.unfit_failures > 0

    def _second_pose(self, best: Candidate, k: int = 0) -> np.ndarray | None:
        """The second look's joint angles: the camera ``second_distance`` from the bag's centroid at
        ``second_elevation_deg``, from across its axis (either side), else along it; None where none is reachable."""
        c = self.cfg
        g = best.seen
        n = g.closing if g is not None else np.array([1.0, 0.0])
        phi = float(np.arctan2(n[1], n[0]))
        sides = (phi, phi + np.pi, phi + np.pi / 2, phi - np.pi / 2)
        for azimuth in sides[k % 4:] + sides[:k % 4]:  # the k-th look starts from the k-th side
            q = self.planner.look(np.array([*best.centre, 0.0]), c.second_distance,
                                  np.deg2rad(c.second_elevation_deg), azimuth)
            if q is not None:
                return q
        return None

    def _second_look(self, best: Candidate, rng: np.random.Generator, memory: F.FailureMemory, k: int = 0
                     ) -> tuple[dict, dict | None]:
        """Where the chosen bag's cues disagree: the flange camera over it from another view, its candidates, and
        which look's candidate is kept (:func:`second_choice`): (the record, the second look's view, labels,
        candidates, best and perception time, or None where no view was reachable)."""
        q = self._second_pose(best, k)
        record = {"first": best.cues.to_json() if best.cues is not None else {"result": best.result.reason},
                  "second": None, "kept": "first"}
        if q is None:
            record["why"] = "out of reach"
            return record, None
        self.executor.run([Segment(q, self.motion.move_time, FINGER_OPEN, "second look")], self._step)
        self.executor.settle(0.1, self._step)
        view = look(self.scene, self.data, self.renderer, rng.spawn(1)[0], self.realism)
        t0 = time.perf_counter()
        labels, conf = self._labels(view)
        dt = time.perf_counter() - t0
        cands = self._candidates(view, labels, rng, memory, conf)
        chosen = second_choice(best, cands, self.cfg.match_distance)
        match = chosen if chosen is not None else same_bag(best, cands, self.cfg.match_distance)
        if match is not None and match.cues is not None:
            record["second"] = match.cues.to_json()
        if chosen is not None:
            record["kept"] = "second"
            if best.seen is not None and chosen.seen is not None:
                record["lug_moved_mm"] = float(1000 * np.linalg.norm(chosen.seen.far_end - best.seen.far_end))
        return record, {"view": view, "labels": labels, "cands": cands, "best": chosen or best, "perception_s": dt}

    def _push(self, best: Candidate) -> dict:
        """Slide the bag whose pinches are all blocked away from what blocks them (:func:`.fit.push_plan`)."""
        c, result = self.cfg, best.result
        blocking = best.verdict.blocking if best.verdict is not None else None
        press, direction = F.push_plan(result.far_end, result.axis, blocking, c.fit, np.array(c.look_target))
        info = P.push(self.planner, self.executor, press, direction, best.support_z, c.fit.push_distance,
                      self.motion, c.pinch, self._step)
        self.executor.settle(c.settle_time, self._step)
        return {"pushed": False, "why": "out of reach"} if info is None else info

    def _attempt(self, best: Candidate | None, view: View, record: dict, frame: Frame,
                 memory: F.FailureMemory, cands: Sequence[Candidate] = ()):
        """The chosen pinch of ``best`` (the first that fits, else the least blocked) under force control; one
        stopped above the lug (before closing) re-plans on the same view's ``cands`` (:meth:`_replan`), up to
        ``descents`` descents; fills ``record`` and ``frame``; the bag held at its lug, or None."""
        c = self.cfg
        result = best.result if best is not None else G.NoGrasp(G.NO_BAG)
        if best is not None and best.cues is not None:
            record["cues"] = best.cues.to_json()
        if best is not None and best.cut is not None:
            record["cut"] = best.cut.to_json()
        if isinstance(result, G.NoGrasp):
            record["outcome"] = result.reason
            return None
        for k in range(c.descents):
            chosen = best.pinch or best.fallback
            target_bag, lug_before = self._record_pinch(best, chosen, view, record, frame)
            roll = best.lug.roll if best.lug is not None else 0.0
            got = P.pinch(self.planner, self.executor, chosen.point, chosen.closing, best.support_z, self.motion,
                          c.pinch, self._step, 2 * c.lug.half_width * np.cos(roll), chosen.opening)
            if got is None:
                record["outcome"] = UNREACHABLE
                return None
            info, q_above = got
            record["descent"] = info
            if not info["landed_high"]:
                break
            memory.learn(chosen, None, best.fits)
            memory.landed(chosen, np.array(info["closing_used"]), info["pads_touch"],
                          info["contact_z"] - best.support_z, c.fit)
            again = self._replan(cands, memory) if k + 1 < c.descents else None
            if again is None:
                break
            self.executor.run([Segment(q_above, self.motion.move_time, FINGER_OPEN, "retract")], self._step)
            record.setdefault("blocked_descents", []).append({"pinch_point": record["pinch_point"], **{
                key: info[key] for key in ("contact_z", "expected_z", "pads_touch")}, "target": record["target"]})
            best = again
        return self._finish(best, chosen, info, q_above, record, memory, target_bag, lug_before)

    def _replan(self, cands: Sequence[Candidate], memory: F.FailureMemory) -> Candidate | None:
        """After a descent stopped above the lug: every candidate's pinch chosen again with the memory (the failed
        pinch excluded, its landing marked) on the same view; the best where its pinch fits, else None (the trial
        ends there: a pinch that does not fit, tried again beside the landing, lands on it again)."""
        live = [k for k in cands if isinstance(k.result, G.GraspPoint) and k.hm is not None]
        if not live or not self.cfg.check_fit:
            return None
        for k in live:
            choose_pinch(k, memory, self.cfg.fit, self.cfg.inset)
        best = rank(live, self.cfg.fit)[0]
        return best if best.fits else None

    def _record_pinch(self, best: Candidate, chosen: F.Pinch, view: View, record: dict, frame: Frame):
        """What the record and the frame say of the pinch about to be made: (the nearest bag, its lug's centre)."""
        s, d = self.scene, self.data
        point, result = chosen.point, best.result
        px = project(point[None], view.K, view.world_T_camera)[0]
        tip = project((point + 0.03 * np.r_[chosen.closing, 0.0])[None], view.K, view.world_T_camera)[0]
        frame.grasp_px, frame.closing_px = px, tip
        target_bag, err = s.nearest_bag(d, best.point)
        lug_before = s.lug_position(d, target_bag)
        record.update(grasp_point=[float(v) for v in best.point], grasp_error_mm=err, target=target_bag.index,
                      seal_error_mm=s.nearest_seal_mm(d, best.point),
                      target_model=target_bag.name, pinch_point=[float(v) for v in point],
                      height_error_mm=float(1000 * (best.point[2] - self.motion.fingertip_clearance
                                                    - (lug_before[2] - LUG_HALF_THICKNESS))),
                      yaw_deg=float(np.rad2deg(result.yaw)), blocked=best.blocked, whole=best.whole,
                      fit=best.choice(), grasp_error_3d_mm=float(1000 * np.linalg.norm(self._aim(best) - lug_before)))
        if best.lug is not None:
            record["lug"] = {"tilt_deg": float(np.rad2deg(best.lug.tilt)), "roll_deg": float(np.rad2deg(best.lug.roll)),
                             "returns": best.lug.returns, "plane_fitted": best.lug.from_plane}
        if best.verdict is not None:
            record["fit"].update(blocked_share=best.verdict.share, hopeless=self._hopeless(best))
        return target_bag, lug_before

    def _finish(self, best: Candidate, chosen: F.Pinch, info: dict, q_above: np.ndarray, record: dict,
                memory: F.FailureMemory, target_bag, lug_before: np.ndarray):
        """The pinch's outcome (held, lifted not by the lug, dropped, closed narrower than the lug, landed high,
        closed on nothing); the held bag hung up, else the failure remembered and the gripper backed off."""
        s, d, c, step = self.scene, self.data, self.cfg, self._step
        held, lifted, hold_info = (None, False, {}) if not info.get("lifted") else s.held(d, c.success_height)
        record.update(hold_info)
        record["outcome"] = ("held" if held is not None else NOT_BY_LUG if lifted
                             else DROPPED if info.get("lifted") else P.NARROW if info.get("narrow")
                             else P.LANDED_HIGH if info["landed_high"] else P.NOTHING_CAUGHT)
        release = Segment(s.arm_reference(d), self.motion.release_time, FINGER_OPEN, "release")
        if held is not None:  # hang it up: out of the scene, then open
            s.park(d, held.index)
            self.executor.run([release], step)
        else:  # remember the failed pinch, let go and back off before the next look
            if not info["landed_high"]:  # (a landing was remembered where it happened)
                memory.learn(chosen, hold_info.get("contacts"), best.fits)
            self.executor.run([release, Segment(q_above, self.motion.move_time, FINGER_OPEN, "retract")], step)
            record["lug_moved_mm"] = float(1000 * np.linalg.norm(s.lug_position(d, target_bag) - lug_before))
        self.executor.settle(c.settle_time, step)
        return held

    def _aim(self, best: Candidate) -> np.ndarray:
        """Where the pinch aims on the lug's mid-plane (world): the lug's centre as found, else the pinch point
        raised from the fingertips to the lug's mid-height."""
        if best.lug is not None:
            return best.lug.centre
        return best.point + np.array([0.0, 0.0, self.cfg.lug.thickness / 2 - self.motion.fingertip_clearance])



class PoseRunner(PickRunner):
    """The single-bag scene: one bag, one pick (the quick check)."""

    def run(self, pose: BagPose, rng: np.random.Generator, on_step: Callable[[mujoco.MjData], None] | None = None
            ) -> tuple[dict, list[Frame]]:
        picks, frames = self.run_scene([pose] + [None] * (len(self.scene.assets) - 1), rng, on_step, max_picks=1)
        record = dict(picks[0])
        record["pose"] = pose.to_json()
        return record, frames
