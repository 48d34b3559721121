"""Label quality of a dataset measured against the simulator: ``monitorgen quality DATASET``.

Owns the comparison of the auto-labels (``DATASET/labels``) with the capture's exact ground truth
(``CAPTURE/poses/*/ground_truth.png``): IoU per class and per part (intersections and unions summed over
all poses, so big and small poses weigh by their pixels), instances found vs placed, and the boundary
F-score at 2 px. Writes ``DATASET/quality.json`` and prints a table. The only module that reads ground
truth next to auto-labels; it must never feed anything back into the labels.

A dataset's poses are labelled with their placed poses or from their outlines (``monitorgen mask``, per
pose); the report counts each (``labelled_by``). ``--without-poses`` labels the same poses again from the
classes present alone and sets that beside the dataset's own labels (:func:`format_side_by_side`).

Definitions (per pose, then summed):

* IoU(c) = |pred = c and gt = c| / |pred = c or gt = c|, for every class c and every part p;
* an instance of the ground truth is *found* when an auto-label instance of the same class overlaps it
  with IoU >= 0.5 (then the match is unique); *placed* counts the manifest's objects, *visible* those with
  ground-truth pixels;
* boundary F (Csurka et al. 2013; DAVIS's F): boundary pixels of a mask are those whose 3 x 3 erosion
  removes them; precision = share of predicted boundary pixels within ``tolerance`` px of a ground-truth
  boundary pixel, recall the converse, F = 2 P R / (P + R), counts summed over poses per class.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from . import labels as L
from .formats.dataset import dataset_taxonomy, read_dataset
from .formats.manifest import pose_classes, pose_index, read_manifest
from .errors import MonitorgenError
from .io import read_json, write_json
from .taxonomy import Taxonomy

GOALS = {"object_iou": 0.98, "seal_iou": 0.95}


@dataclass
class _Counts:
    inter: int = 0
    union: int = 0

    def add(self, pred: np.ndarray, gt: np.ndarray) -> None:
        self.inter += int((pred & gt).sum())
        self.union += int((pred | gt).sum())

    @property
    def iou(self) -> float | None:
        return self.inter / self.union if self.union else None


@dataclass
class _Boundary:
    pred_hit: int = 0
    pred_total: int = 0
    gt_hit: int = 0
    gt_total: int = 0

    @property
    def f(self) -> float | None:
        if not self.pred_total or not self.gt_total:
            return None
        p, r = self.pred_hit / self.pred_total, self.gt_hit / self.gt_total
        return 2 * p * r / (p + r) if p + r else 0.0


def boundary(mask: np.ndarray) -> np.ndarray:
    """Pixels of ``mask`` that a 3 x 3 erosion removes (the inner boundary)."""
    m = mask.astype(np.uint8)
    return (m - cv2.erode(m, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)).astype(bool)


def boundary_counts(pred: np.ndarray, gt: np.ndarray, tolerance: int = 2) -> tuple[int, int, int, int]:
    """(pred boundary pixels near gt boundary, pred boundary pixels, gt near pred, gt boundary pixels)."""
    bp, bg = boundary(pred), boundary(gt)
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * tolerance + 1, 2 * tolerance + 1))
    near_g = cv2.dilate(bg.astype(np.uint8), disc).astype(bool)
    near_p = cv2.dilate(bp.astype(np.uint8), disc).astype(bool)
    return int((bp & near_g).sum()), int(bp.sum()), int((bg & near_p).sum()), int(bg.sum())


def boundary_f(pred: np.ndarray, gt: np.ndarray, tolerance: int = 2) -> float:
    """Boundary F-score of one mask pair (1.0 when both are empty)."""
    b = _Boundary(*boundary_counts(pred, gt, tolerance))
    if not b.pred_total and not b.gt_total:
        return 1.0
    return b.f or 0.0


def match_instances(pred: L.LabelMap, gt: L.LabelMap, threshold: float = 0.5,
                    thing_ids=None) -> tuple[int, int, int]:
    """(ground-truth instances, found, spurious predictions): class-aware matching at IoU >= threshold, over
    the ``thing_ids`` (the dataset's taxonomy's; default: the project's own)."""
    def things(lm: L.LabelMap) -> dict[tuple[int, int], np.ndarray]:
        out = {}
        for c in (L.THING_IDS if thing_ids is None else thing_ids):
            for i in np.unique(lm.instance[(lm.semantic == c) & (lm.instance > 0)]):
                out[(c, int(i))] = (lm.semantic == c) & (lm.instance == i)
        return out

    g, p = things(gt), things(pred)
    matched = set()
    found = 0
    for (c, _), gm in g.items():
        for key, pm in p.items():
            if key[0] != c or key in matched:
                continue
            inter = int((gm & pm).sum())
            if inter and inter / int((gm | pm).sum()) >= threshold:
                matched.add(key)
                found += 1
                break
    return len(g), found, len(p) - len(matched)


def _any_class(lm: L.LabelMap, thing_ids) -> L.LabelMap:
    """``lm`` with every thing class as the first thing id (instances and parts kept): class-agnostic."""
    sem = np.where(np.isin(lm.semantic, thing_ids), thing_ids[0], lm.semantic).astype(np.uint8)
    return L.LabelMap(sem, lm.instance, lm.part)


@dataclass
class _Scores:
    """One labelling path's counts over poses: IoU per class (and boundary F) and per part, the objects of
    any class (every thing pixel against every thing pixel), instances found with their class and
    detected whatever their class (both at IoU >= 0.5), spurious predictions."""

    tax: Taxonomy
    tolerance: int = 2
    cls: dict = field(default_factory=dict)
    bnd: dict = field(default_factory=dict)
    parts: dict = field(default_factory=dict)
    objects: _Counts = field(default_factory=_Counts)
    visible: int = 0
    found: int = 0
    detected: int = 0
    spurious: int = 0

    def __post_init__(self) -> None:
        self.cls = {c: _Counts() for c in range(1, self.tax.num_semantic)}
        self.bnd = {c: _Boundary() for c in range(1, self.tax.num_semantic)}
        self.parts = {p: _Counts() for p in range(1, self.tax.num_parts)}

    def add(self, pred: L.LabelMap, gt: L.LabelMap) -> tuple[float, int]:
        """Count one pose; returns (its worst thing class IoU, its visible instances not found)."""
        things = list(self.tax.thing_ids)
        worst = 1.0
        for c in self.cls:
            pm, gm = pred.semantic == c, gt.semantic == c
            self.cls[c].add(pm, gm)
            b = self.bnd[c]
            for attr, v in zip(("pred_hit", "pred_total", "gt_hit", "gt_total"),
                               boundary_counts(pm, gm, self.tolerance)):
                setattr(b, attr, getattr(b, attr) + v)
            u = int((pm | gm).sum())
            if c in things and u:
                worst = min(worst, int((pm & gm).sum()) / u)
        for p in self.parts:
            self.parts[p].add(pred.part == p, gt.part == p)
        self.objects.add(np.isin(pred.semantic, things), np.isin(gt.semantic, things))
        n_gt, n_found, n_spur = match_instances(pred, gt, thing_ids=things)
        self.detected += match_instances(_any_class(pred, things), _any_class(gt, things),
                                         thing_ids=things[:1])[1]
        self.visible, self.found, self.spurious = self.visible + n_gt, self.found + n_found, self.spurious + n_spur
        return worst, n_gt - n_found

    @property
    def class_correct(self) -> float | None:
        """Of the objects detected whatever their class, the share found with their class."""
        return self.found / self.detected if self.detected else None

    def class_table(self, only_things: bool = False) -> dict[str, dict]:
        ids = self.tax.thing_ids if only_things else self.cls
        return {self.tax.semantic_classes[c]: {"iou": self.cls[c].iou, "boundary_f": self.bnd[c].f,
                                               "pixels_union": self.cls[c].union} for c in ids}

    def part_table(self) -> dict[str, dict]:
        return {self.tax.part_classes[p]: {"iou": k.iou, "pixels_union": k.union} for p, k in self.parts.items()}


@dataclass
class QualityReport:
    classes: dict[str, dict] = field(default_factory=dict)
    parts: dict[str, dict] = field(default_factory=dict)
    instances: dict[str, int] = field(default_factory=dict)
    """``placed`` (the manifest's objects), ``visible``, ``found`` (with their class), ``detected`` (whatever
    their class), ``spurious``."""
    poses: int = 0
    worst_poses: list[dict] = field(default_factory=list)
    goals: dict[str, bool] = field(default_factory=dict)
    without_poses: dict | None = None
    labelled_by: dict[str, int] = field(default_factory=dict)
    """Poses of the dataset labelled with their placed poses (``poses``) and from their outlines (``outlines``)."""
    ends: dict[str, int] = field(default_factory=dict)
    """Of the poses from their outlines: the boxes whose end each cue decided (``none``: no cue did)."""
    objects: dict = field(default_factory=dict)
    """Every thing pixel against every thing pixel, whatever the class: ``iou``, ``pixels_union``."""
    class_correct: float | None = None

    def as_dict(self) -> dict:
        doc = {"poses": self.poses, "classes": self.classes, "parts": self.parts, "instances": self.instances,
               "objects": self.objects, "class_correct": self.class_correct, "goals": self.goals,
               "worst_poses": self.worst_poses}
        if self.labelled_by.get("outlines"):  # a dataset of placed poses only: no path counts
            doc["labelled_by"] = self.labelled_by
            doc["ends"] = self.ends
        return doc


def labelled_from_outlines(dataset: Path) -> dict[str, dict]:
    """A dataset's poses labelled from their outlines (no placed poses): pose id -> its record (``classes``
    given, ``ends`` decided), by the records' ``labelled_by`` (:func:`monitorgen.dataset.process_pose`; a
    placed pose's record, and every record of an older dataset, lacks it)."""
    meta = read_dataset(dataset)
    found = {}
    for p in meta.get("poses", []):
        path = Path(dataset) / "poses" / f"{p['pose']}.json"
        rec = read_json(path) if path.is_file() else {}
        if rec.get("labelled_by") == "outlines":
            found[p["pose"]] = rec
    return found


def count_ends(ends) -> dict[str, int]:
    """How many boxes' ends each cue decided (``ends``: :class:`~monitorgen.mask.poseless.EndCue` dicts)."""
    out = {c: 0 for c in ("key", "frame", "opacity", "none")}
    for e in ends:
        out[e["cue"]] = out.get(e["cue"], 0) + 1
    return out


def has_ground_truth(capture: Path) -> bool:
    """Whether every pose of the capture names a simulator ground truth that exists (a rig's capture has none)."""
    poses = read_manifest(capture)["poses"]
    return bool(poses) and all(isinstance(p, dict) and isinstance(p.get("ground_truth"), str)
                               and (Path(capture) / p["ground_truth"]).is_file() for p in poses)


def _ground_truth(capture: Path, pose: dict) -> L.LabelMap:
    rel = pose.get("ground_truth")
    if not isinstance(rel, str) or not (capture / rel).is_file():
        raise MonitorgenError(f"{capture / 'manifest.json'}: pose {pose.get('id')} has no simulator ground truth "
                              "(`quality` scores labels against it: a rig's capture cannot be scored)")
    return L.LabelMap.read(capture / rel)


def evaluate(dataset: Path, capture: Path | None = None, tolerance: int = 2) -> QualityReport:
    """Compare every labelled pose of ``dataset`` with its capture's ground truth."""
    dataset = Path(dataset)
    meta = read_dataset(dataset)
    tax = dataset_taxonomy(meta, str(dataset / "dataset.json"))  # class and part ids of the labels
    capture = Path(capture) if capture else Path(meta["capture"])
    manifest = read_manifest(capture)
    by_id = {p.get("id"): p for p in manifest["poses"] if isinstance(p, dict)}
    first_label = {}
    for im in meta["images"]:
        first_label.setdefault(im["pose"], im["label"])
    if not first_label:
        raise MonitorgenError(f"{dataset}: holds no labelled images")
    scores, placed, per_pose = _Scores(tax, tolerance), 0, []
    for pid, rel in first_label.items():
        if pid not in by_id:
            raise MonitorgenError(f"{capture / 'manifest.json'}: has no pose {pid} (dataset from another capture?)")
        pred = L.LabelMap.read(dataset / rel)
        gt = _ground_truth(capture, by_id[pid])
        if pred.shape != gt.shape:
            raise MonitorgenError(f"{dataset / rel}: size {pred.shape} differs from the ground truth's {gt.shape}")
        worst, missed = scores.add(pred, gt)
        placed += len(by_id[pid].get("objects", []))
        per_pose.append({"pose": pid, "min_object_iou": round(worst, 4), "missed": missed})
    outlines = labelled_from_outlines(dataset)
    rep = QualityReport(poses=len(first_label),
                        labelled_by={"poses": sum(p not in outlines for p in first_label),
                                     "outlines": sum(p in outlines for p in first_label)})
    if outlines:
        rep.ends = count_ends(e for p in first_label if p in outlines for e in outlines[p].get("ends", []))
    rep.classes, rep.parts = scores.class_table(), scores.part_table()  # pixels_union: how far to trust a small IoU
    rep.objects = {"iou": scores.objects.iou, "pixels_union": scores.objects.union}
    rep.class_correct = scores.class_correct
    rep.instances = {"placed": placed, "visible": scores.visible, "found": scores.found,
                     "detected": scores.detected, "spurious": scores.spurious}
    per_pose.sort(key=lambda r: r["min_object_iou"])
    rep.worst_poses = per_pose[:5]
    thing_ious = [rep.classes[tax.semantic_classes[c]]["iou"] for c in tax.thing_ids]
    seal = rep.parts.get("transfusion_bag_seal", {}).get("iou")  # the default set's seal goal (None elsewhere)
    rep.goals = {
        "object_iou>=0.98": all(v is None or v >= GOALS["object_iou"] for v in thing_ious),
        **({"seal_iou>=0.95": seal is None or seal >= GOALS["seal_iou"]} if "transfusion_bag_seal" in rep.parts
           else {}),  # a goal of the default set's seal: no such goal for an object set without it
        "every_instance_found": scores.found == scores.visible,
    }
    return rep


POSELESS_GOALS = {"object_iou": 0.97, "seal_iou": 0.90, "class_correct": 0.99}


def evaluate_without_poses(capture: Path, seed: int = 0, config=None, poses: set[str] | None = None,
                           classes_of: dict[str, list[str]] | None = None) -> dict:
    """The labels a rig without measured object poses gets (``monitorgen.mask.poseless``), scored the same way:
    every pose of ``capture`` (those of ``poses`` when given) labelled from its frames, camera and the classes
    present only (:func:`monitorgen.formats.manifest.pose_classes`: a pose's ``classes`` list, else its
    objects' classes; else ``classes_of[pose id]``, the classes ``monitorgen mask`` gave it), with
    ``monitorgen mask``'s generator of that pose (``--seed``). Returns class and part IoU (summed over poses),
    the objects of any class, instances found with their class (class-aware, IoU >= 0.5), objects detected
    whatever their class (class-agnostic) and the share of those that got the right class, the boxes whose
    end each of the outline's cues decided (``ends``; ``none``: no cue), and the goals (objects >= 0.97, seal
    >= 0.90, every instance found, class correct on >= 99 %)."""
    from .formats.dataset import label_rng
    from .formats.manifest import manifest_taxonomy
    from .io import read_image
    from .mask.config import MaskConfig
    from .geometry import Camera
    from .mask.poseless import label_without_poses

    capture = Path(capture)
    manifest = read_manifest(capture)
    tax = manifest_taxonomy(manifest, str(capture / "manifest.json"))
    config = config or MaskConfig()
    scores, done, ends = _Scores(tax), 0, []
    for position, pose in enumerate(manifest["poses"]):
        if poses is not None and pose.get("id") not in poses:
            continue
        classes = pose_classes(pose, tax) or (classes_of or {}).get(pose.get("id"))
        if not classes:
            raise MonitorgenError(f"{capture / 'manifest.json'}: pose {pose.get('id')} names no class present")
        blue, black = read_image(capture / pose["blue"]), read_image(capture / pose["black"])
        gt = _ground_truth(capture, pose)
        masks, told = label_without_poses(blue, black, Camera.from_manifest(pose["camera"]), list(classes), config,
                                          label_rng(seed, pose_index(pose, position)), tax)
        ends += [e.as_dict() for e in told]
        scores.add(masks.labels, gt)
        done += 1
    out = {"poses": done, "classes": scores.class_table(only_things=True), "parts": scores.part_table(),
           "objects": {"iou": scores.objects.iou, "pixels_union": scores.objects.union},
           "instances": {"visible": scores.visible, "found_with_class": scores.found, "detected": scores.detected,
                         "spurious": scores.spurious},
           "class_correct": scores.class_correct, "ends": count_ends(ends)}
    out["goals"] = _poseless_goals(out)
    return out


def _poseless_goals(out: dict) -> dict[str, bool]:
    seal = out["parts"].get("transfusion_bag_seal", {}).get("iou")
    return {
        "object_iou>=0.97": all(v["iou"] is None or v["iou"] >= POSELESS_GOALS["object_iou"]
                               for v in out["classes"].values()),
        **({"seal_iou>=0.90": seal is None or seal >= POSELESS_GOALS["seal_iou"]}
           if "transfusion_bag_seal" in out["parts"] else {}),
        "every_instance_found": out["instances"]["found_with_class"] == out["instances"]["visible"],
        "class_correct>=0.99": out["class_correct"] is None or out["class_correct"] >= POSELESS_GOALS["class_correct"],
    }


def _f(v) -> str:
    return "  -   " if v is None else f"{v:.4f}"


def format_table(rep: QualityReport) -> str:
    """The report as a plain-text table."""
    outlines = rep.labelled_by.get("outlines", 0)
    how = f"; {outlines} labelled from their outlines, {rep.poses - outlines} with placed poses" if outlines else ""
    lines = [f"label quality over {rep.poses} poses (auto-labels vs simulator ground truth{how})",
             f"{'class':<24}{'IoU':>8}{'bound.F@2':>11}{'pixels':>10}"]
    for name, c in rep.classes.items():
        lines.append(f"{name:<24}{_f(c['iou']):>8}{_f(c['boundary_f']):>11}{c['pixels_union']:>10}")
    lines.append(f"{'part':<24}{'IoU':>8}")
    for name, p in rep.parts.items():
        lines.append(f"{name:<24}{_f(p['iou']):>8}{'':>11}{p['pixels_union']:>10}")
    i = rep.instances
    lines.append(f"instances: placed {i['placed']}, visible {i['visible']}, found {i['found']}, "
                 f"spurious {i['spurious']}")
    if outlines:
        lines.append(_ends_line(rep.ends))
    lines.append("goals: " + ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in rep.goals.items()))
    return "\n".join(lines)


def _ends_line(ends: dict[str, int]) -> str:
    said = ", ".join(f"{k} {v}" for k, v in ends.items() if k != "none")
    return (f"ends from the outlines' cues: {said}; undecided {ends.get('none', 0)}"
            + (" (their end priors may sit at the wrong end)" if ends.get("none") else ""))


def _ends_cells(ends: dict[str, int] | None) -> tuple[str, str]:
    """(decided by key / frame / opacity, undecided) for the side-by-side table; '-' without ends."""
    if not ends:
        return "-", "-"
    return f"{ends.get('key', 0)} / {ends.get('frame', 0)} / {ends.get('opacity', 0)}", str(ends.get("none", 0))


def format_side_by_side(rep: QualityReport) -> str:
    """The dataset's labels and the same poses labelled again without poses (``rep.without_poses``), side by
    side, row by row: objects of any class, IoU per class and part, instances visible, found with their
    class, detected whatever their class, the class right of those detected, spurious pieces, the ends the
    outline's cues decided, and each path's goals."""
    res = rep.without_poses
    outlines = rep.labelled_by.get("outlines", 0)
    first = "with poses" if not outlines else ("from outlines" if outlines == rep.poses else "dataset")
    lines = [f"both paths on the same {res['poses']} poses, against the simulator's ground truth",
             f"  {first}: the dataset's labels ({rep.poses - outlines} poses placed, {outlines} from outlines)",
             "  without poses: the same poses labelled again from their frames, camera and classes present",
             f"{'IoU':<32}{first:>14}{'without poses':>15}",
             f"{'objects (any class)':<32}{_f(rep.objects.get('iou')):>14}{_f(res['objects']['iou']):>15}"]
    for name, c in res["classes"].items():
        lines.append(f"{name:<32}{_f(rep.classes[name]['iou']):>14}{_f(c['iou']):>15}")
    for name, p in res["parts"].items():
        if p["pixels_union"] or rep.parts[name]["pixels_union"]:
            lines.append(f"{name:<32}{_f(rep.parts[name]['iou']):>14}{_f(p['iou']):>15}")
    i, j = rep.instances, res["instances"]
    left_ends, right_ends = _ends_cells(rep.ends if outlines else None), _ends_cells(res["ends"])
    lines += [f"{'instances':<32}{first:>14}{'without poses':>15}",
              f"{'visible':<32}{i['visible']:>14}{j['visible']:>15}",
              f"{'found with their class':<32}{i['found']:>14}{j['found_with_class']:>15}",
              f"{'detected, any class':<32}{i['detected']:>14}{j['detected']:>15}",
              f"{'class right, of detected':<32}{_f(rep.class_correct):>14}{_f(res['class_correct']):>15}",
              f"{'spurious pieces':<32}{i['spurious']:>14}{j['spurious']:>15}",
              f"{'ends by key / frame / opacity':<32}{left_ends[0]:>14}{right_ends[0]:>15}",
              f"{'ends undecided':<32}{left_ends[1]:>14}{right_ends[1]:>15}"]
    if res["ends"].get("none"):
        lines.append("(an undecided end: the part's end prior may sit at the wrong end of that object)")
    for name, goals in ((first, rep.goals), ("without poses", res["goals"])):
        lines.append(f"goals, {name}: " + ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in goals.items()))
    return "\n".join(lines)


def dataset_mask_config(meta: dict, where: str):
    """The mask config a dataset was labelled with, as far as labelling its poses again needs: its quantiser,
    clusters and part spec (found by its sha256: the packaged spec of its name, else its source file). A
    dataset that records no spec: the default config; a spec that cannot be found: one line."""
    from .mask.config import MaskConfig
    from .mask.spec import load_spec, packaged_spec

    rec, mc = meta.get("part_spec") or {}, meta.get("mask_config") or {}
    if not rec:
        return MaskConfig()
    found = []
    try:
        found.append(packaged_spec(rec.get("name") or "default"))
    except MonitorgenError:
        pass
    if rec.get("source") and Path(rec["source"]).is_file():
        found.append(load_spec(rec["source"]))
    spec = next((s for s in found if s.sha256 == rec.get("sha256")), None)
    if spec is None:
        raise MonitorgenError(f"{where}: its part spec {rec.get('source')!r} (sha256 {str(rec.get('sha256'))[:12]}...) "
                              "is no packaged spec and its file is gone or changed; labelling again needs it")
    return MaskConfig(quantiser=mc.get("quantiser", "histogram"), clusters=mc.get("clusters", 8), parts=spec)


def run_quality(dataset: Path, capture: Path | None = None, tolerance: int = 2,
                without_poses: bool = False) -> QualityReport:
    """``monitorgen quality``: evaluate, write ``DATASET/quality.json``, return the report. With
    ``without_poses`` the dataset's poses are also labelled without their placed poses
    (:func:`evaluate_without_poses`, the dataset's labelling seed, quantiser, clusters and part spec:
    :func:`dataset_mask_config`), reported as ``rep.without_poses`` and under ``without_poses`` in the file."""
    rep = evaluate(dataset, capture, tolerance)
    doc = rep.as_dict() | {"tolerance_px": tolerance}
    if without_poses:
        meta = read_dataset(Path(dataset))
        rep.without_poses = evaluate_without_poses(Path(capture) if capture else Path(meta["capture"]),
                                                   int(meta.get("seed", 0) or 0),
                                                   dataset_mask_config(meta, str(Path(dataset) / "dataset.json")),
                                                   poses={im["pose"] for im in meta["images"]},
                                                   classes_of={p: r.get("classes") for p, r in
                                                               labelled_from_outlines(Path(dataset)).items()})
        doc["without_poses"] = rep.without_poses
    write_json(Path(dataset) / "quality.json", doc)
    return rep
