"""PartPQ and PQ: part-aware panoptic quality (de Geus et al., CVPR 2021), on label maps, pure numpy.

This module owns the metric only: an evaluator (:class:`model.evaluation.evaluator.DatasetEvaluator`) that
takes two :class:`monitorgen.labels.LabelMap` (prediction, ground truth) per image, accumulates per-class
counts, and turns them into percentages. It never reads files, runs the
network or imports torch. The rules follow the Panoptic Parts toolkit's evaluator (``panoptic_parts`` 2.0,
``utils/evaluation_PartPQ.py``: ``annotation_parsing``, ``generate_ignore_info_tiff``, ``pq_part``,
``PQStat.pq_average``) wherever the paper leaves a choice open; tests/test_partpq.py checks agreement with it.

Segments
    Scene classes are the non-void classes of the taxonomy given (:class:`monitorgen.taxonomy.Taxonomy`: its
    stuff and thing classes, and which of them have parts; in the default set ``table`` stuff,
    ``transfusion_bag`` with parts, ``medical_bag`` and ``bottle`` without). A segment is one (semantic id, instance id) pair of an image, for prediction and ground
    truth alike; a stuff class has instance 0, so one segment per stuff class per image.
Void and crowd (ground truth only)
    * void V: ground-truth pixels whose semantic id is not a scene class (0 = void / unlabelled).
    * crowd C_c of class c: ground-truth pixels of a thing class with instance 0 (no instance: not a segment),
      and, for a class with parts, every ground-truth segment that has no part label at all (part 0 only):
      such a segment cannot be scored on parts, so it is removed and its pixels become crowd.
Matching (per image, per class c; ground-truth segment g excludes C_c)
    IoU(p, g) = |p ∩ g| / (|p ∪ g| - |p ∩ V|)
    (p, g) is a true positive (TP) when IoU(p, g) > 0.5; the match is unique because segments of one label
    map are disjoint. An unmatched ground-truth segment is a false negative (FN); an unmatched predicted
    segment is a false positive (FP) unless |p ∩ (V ∪ C_c)| / |p| > 0.5 (it lies mostly where nothing is
    labelled, so it is not counted at all).
Credited IoU of a TP
    * PQ, and PartPQ for a class without parts: IoU(p, g) above.
    * PartPQ for a class with parts (the taxonomy's ``classes_with_parts``): IoU_p(p, g), the mean IoU of a part labelling over
      the whole image, where the labelling is the part id inside the segment and 0 outside it:
      y_g = part id on g, 0 elsewhere; y_p = part id on p, 0 elsewhere. Pixels in V, in C_c, and pixels of g
      whose ground-truth part is 0 (no part annotated) are left out. Over the labels L present in y_g or y_p
      on the remaining pixels E:
          IoU_p(p, g) = 1/|L| * sum_{l in L} |{y_g = l} ∩ {y_p = l}| / |{y_g = l} ∪ {y_p = l}|   (on E)
      As in the toolkit, label 0 (outside the pair, or a predicted pixel with no part) is one of the labels
      (``part_background=True``; its IoU is near 1 as the rest of the image agrees), and a predicted part
      ``unknown_part`` (255) is dropped from the mean while its pixels still count against the true part.
Foreign parts (a semantic-part conflict: a pixel of class c whose part id belongs to another class)
    A predicted foreign part is read as ``unknown_part``: "none of c's parts". It counts against the true part
    of its pixel but is no label of its own in the mean. This is the toolkit's reading: its prediction files
    hold per-class pids, which cannot name another class's part, and its own merge writes a part that is not
    among the class's parts as ``ignore_label`` 255 (``merging/merge_to_pps.py``), the unknown part of
    ``pq_part``; EfficientPPS's top-down fusion likewise sets a conflicting part to void. Scoring it as a
    part label of its own (an extra label of IoU 0 in the mean) or as the class's part with the same place
    in its list would each differ from the toolkit. A ground-truth foreign part is read as 0 (not annotated),
    the only way a toolkit uid can hold it (:mod:`monitorgen.formats.panoptic_parts`). On a taxonomy with one
    class with parts (the default) no part is foreign to a class with parts, so nothing changes there.
Per class and total
    PartPQ_c = sum_TP IoU_p / (|TP| + |FP|/2 + |FN|/2),   PQ_c = sum_TP IoU / (|TP| + |FP|/2 + |FN|/2),
    with the counts summed over all images before the division (as the toolkit's ``PQStat``). A class with
    |TP| + |FP| + |FN| = 0 (absent from prediction and ground truth in every image) is None and is left out of
    ``total``, the mean over the classes present. Values are percentages (0..100).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from monitorgen.labels import LabelMap
from monitorgen.taxonomy import VOID, Taxonomy

from .evaluator import DatasetEvaluator


@dataclass
class ClassCounts:
    """Accumulated counts of one scene class: TP, FP, FN and the two sums of credited IoU over the TPs."""

    tp: int = 0
    fp: int = 0
    fn: int = 0
    iou_sum: float = 0.0  # segment IoU (PQ)
    part_iou_sum: float = 0.0  # part-aware IoU (PartPQ; equals iou_sum for a class without parts)

    def quality(self, part_aware: bool) -> float | None:
        n = self.tp + 0.5 * self.fp + 0.5 * self.fn
        if self.tp + self.fp + self.fn == 0:
            return None
        return 100.0 * (self.part_iou_sum if part_aware else self.iou_sum) / n


class PartPQ(DatasetEvaluator):
    """Accumulator of PartPQ and PQ over (prediction, ground truth) label-map pairs; see the module docstring.

    ``match_iou``: a pair matches when its IoU is above this (0.5, which makes matches unique).
    ``void_fraction``: an unmatched predicted segment whose share in void or crowd is above this is no FP.
    ``part_background``: count label 0 (outside the matched pair) in the part mean IoU, as the toolkit does.
    ``unknown_part``: a predicted part id meaning "part unknown", dropped from the part mean IoU.
    ``taxonomy``: the classes scored (every semantic id but void, in id order) and which have parts.
    """

    def __init__(
        self,
        taxonomy: Taxonomy,
        match_iou: float = 0.5,
        void_fraction: float = 0.5,
        part_background: bool = True,
        unknown_part: int = 255,
    ) -> None:
        self.match_iou = match_iou
        self.void_fraction = void_fraction
        self.part_background = part_background
        self.unknown_part = unknown_part
        self.taxonomy = taxonomy
        self.class_ids = tuple(c for c in range(taxonomy.num_semantic) if c != VOID)
        self.reset()

    # --- accumulation -----------------------------------------------------------------------------------

    def reset(self) -> None:
        """Zero every class's counts and the image count."""
        self.counts = {c: ClassCounts() for c in self.class_ids}
        self.images = 0

    def process(self, prediction: LabelMap, ground_truth: LabelMap) -> None:
        """Score one image and add its counts."""
        if prediction.shape != ground_truth.shape:
            raise ValueError(f"prediction {prediction.shape} and ground truth {ground_truth.shape} differ in size")
        ps, pi, pp = (np.asarray(a).astype(np.int64) for a in (prediction.semantic, prediction.instance, prediction.part))
        gs, gi, gp = (np.asarray(a).astype(np.int64) for a in (ground_truth.semantic, ground_truth.instance, ground_truth.part))
        void = ~np.isin(gs, self.class_ids)
        for c in self.class_ids:
            self._add_class(c, ps == c, pi, pp, gs == c, gi, gp, void)
        self.images += 1

    def _add_class(self, c, pred_c, pi, pp, gt_c, gi, gp, void) -> None:
        has_parts = len(self.taxonomy.parts_of.get(c, ())) > 1
        if has_parts:
            pp, gp = self.own_parts(c, pp, gp)
        crowd = gt_c & (gi == 0) if c in self.taxonomy.thing_ids else np.zeros_like(gt_c)
        gt_ids = [int(i) for i in np.unique(gi[gt_c & ~crowd])]
        if has_parts:  # a segment without any part label cannot be scored on parts: it becomes crowd
            keep = []
            for i in gt_ids:
                seg = gt_c & (gi == i)
                if np.any(gp[seg] != 0):
                    keep.append(i)
                else:
                    crowd = crowd | seg
            gt_ids = keep
        pred_ids = [int(i) for i in np.unique(pi[pred_c])]
        counts = self.counts[c]
        if not gt_ids and not pred_ids:
            return
        # Segment index maps (-1: not a segment of this class) and all pair intersections in one histogram.
        g_map = np.full(gt_c.shape, -1, np.int64)
        for k, i in enumerate(gt_ids):
            g_map[gt_c & (gi == i)] = k
        p_map = np.full(gt_c.shape, -1, np.int64)
        for j, i in enumerate(pred_ids):
            p_map[pred_c & (pi == i)] = j
        ng, np_ = len(gt_ids), len(pred_ids)
        both = (g_map >= 0) & (p_map >= 0)
        inter = np.bincount(g_map[both] * np_ + p_map[both], minlength=ng * np_).reshape(ng, np_)
        g_area = np.bincount(g_map[g_map >= 0], minlength=ng)
        p_in = p_map >= 0
        p_area = np.bincount(p_map[p_in], minlength=np_)
        p_void = np.bincount(p_map[p_in & void], minlength=np_)
        p_crowd_or_void = np.bincount(p_map[p_in & (void | crowd)], minlength=np_)

        matched_pred: set[int] = set()
        for k in range(ng):
            for j in range(np_):
                if j in matched_pred:
                    continue
                union = g_area[k] + p_area[j] - inter[k, j] - p_void[j]
                iou = inter[k, j] / union if union > 0 else 0.0
                if iou > self.match_iou:
                    matched_pred.add(j)
                    counts.tp += 1
                    counts.iou_sum += float(iou)
                    counts.part_iou_sum += (
                        self._part_iou(g_map == k, p_map == j, gp, pp, void | crowd) if has_parts else float(iou)
                    )
                    break
        for j in range(np_):
            if j not in matched_pred and p_crowd_or_void[j] / p_area[j] <= self.void_fraction:
                counts.fp += 1
        counts.fn += ng - len(matched_pred)  # each match used one ground-truth segment

    def own_parts(self, c: int, pp: np.ndarray, gp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The part maps as class ``c`` (one with parts) is scored on them: a predicted part that is not c's
        (another class's: a foreign part) becomes ``unknown_part``, a ground-truth one 0 (module docstring)."""
        own = self.taxonomy.parts_of.get(c, ())
        return np.where((pp == 0) | np.isin(pp, own), pp, self.unknown_part), np.where(np.isin(gp, own), gp, 0)

    def _part_iou(self, g_seg, p_seg, gp, pp, ignored) -> float:
        """Mean IoU of the part labelling of one matched pair over the evaluated pixels (module docstring)."""
        evaluated = ~ignored & ~(g_seg & (gp == 0))
        y_g = np.where(g_seg, gp, 0)[evaluated]
        y_p = np.where(p_seg, pp, 0)[evaluated]
        n = int(max(y_g.max(initial=0), y_p.max(initial=0))) + 1
        cm = np.bincount(y_g * n + y_p, minlength=n * n).reshape(n, n)
        present = (cm.sum(0) + cm.sum(1)) > 0
        inter = np.diag(cm)
        union = cm.sum(0) + cm.sum(1) - inter
        labels = np.flatnonzero(present)
        if not self.part_background:
            labels = labels[labels != 0]
        labels = labels[labels != self.unknown_part]  # present only if predicted (ground truth has no such part)
        if labels.size == 0:
            return 0.0
        return float(np.mean(inter[labels] / union[labels]))

    # --- results ----------------------------------------------------------------------------------------

    def summarize(self) -> dict[str, dict[str, float | None]]:
        """``{"PartPQ": {class: v, ..., "total": v}, "PQ": {...}}``, percentages; None for an absent class."""
        out: dict[str, dict[str, float | None]] = {}
        for metric, part_aware in (("PartPQ", True), ("PQ", False)):
            values = {self.taxonomy.semantic_classes[c]: self.counts[c].quality(part_aware) for c in self.class_ids}
            present = [v for v in values.values() if v is not None]
            values["total"] = float(np.mean(present)) if present else None
            out[metric] = values
        return out

    def details(self) -> dict[str, dict[str, float | int]]:
        """Per class: ``tp``, ``fp``, ``fn``, ``iou_sum`` (PQ) and ``part_iou_sum`` (PartPQ), plus ``images``."""
        out: dict = {
            self.taxonomy.semantic_classes[c]: {
                "tp": k.tp, "fp": k.fp, "fn": k.fn, "iou_sum": k.iou_sum, "part_iou_sum": k.part_iou_sum
            }
            for c, k in self.counts.items()
        }
        out["images"] = self.images
        return out
