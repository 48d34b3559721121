"""The training's validation scores, as an evaluator (:class:`model.evaluation.evaluator.DatasetEvaluator`).

Over the val images of one pass, ``ValScores`` accumulates:

* the semantic and the part confusion matrices C (ground truth x prediction, pixels; void ground-truth
  pixels left out): the IoU of class or part k is ``C[k, k] / (sum_j C[k, j] + sum_i C[i, k] - C[k, k])``,
  ``mIoU`` and ``part_mIoU`` the means over the classes (parts) present;
* thing instances matched one to one by class and mask IoU > 0.5 (unique at that threshold):
  ``instances_recall`` = matched / ground-truth instances, ``instances_precision`` = matched / predicted ones;
* PartPQ and PQ (:class:`model.evaluation.partpq.PartPQ`): their totals and PartPQ per class.

The names of the scores (:func:`val_keys`) are the columns of the run's ``log.csv`` and the keys of
``val_scores.json``. Pure numpy; owns these scores only, not the pass of the network that feeds them.
"""

from __future__ import annotations

import numpy as np

from monitorgen.labels import LabelMap
from monitorgen.taxonomy import VOID, Taxonomy

from .evaluator import DatasetEvaluator
from .partpq import PartPQ


def part_names(taxonomy: Taxonomy) -> dict[int, str]:
    """Part id -> the name in val score keys (``iou_<name>``): the short name (``seal``) where no other class
    has a part of that name, else the full ``<class>_<part>``."""
    short = {p: taxonomy.part_name(p) for p in range(1, taxonomy.num_parts)}
    clash = {n for n in short.values() if list(short.values()).count(n) > 1}
    return {p: (taxonomy.part_classes[p] if n in clash else n) for p, n in short.items()}


def val_keys(taxonomy: Taxonomy) -> tuple[str, ...]:
    """The val score names of a run on ``taxonomy``'s classes and parts."""
    classes = taxonomy.semantic_classes[1:]
    return ("PartPQ", "PQ", "mIoU", *(f"iou_{n}" for n in classes), *(f"iou_{n}" for n in part_names(taxonomy).values()),
            "part_mIoU", "instances_recall", "instances_precision", *(f"PartPQ_{n}" for n in classes))


class ValScores(DatasetEvaluator):
    """The validation scores of a pass over the val split; see the module docstring."""

    def __init__(self, taxonomy: Taxonomy) -> None:
        self.taxonomy = taxonomy
        self.partpq = PartPQ(taxonomy)
        self.reset()

    def reset(self) -> None:
        """Zero the confusion matrices, the instance counts and the PartPQ counts."""
        n, m = self.taxonomy.num_semantic, self.taxonomy.num_parts
        self.semantic = np.zeros((n, n), np.int64)  # [gt, pred]
        self.part = np.zeros((m, m), np.int64)
        self.gt_instances = self.pred_instances = self.matched = 0
        self.partpq.reset()

    def process(self, prediction: LabelMap, ground_truth: LabelMap) -> None:
        """Add one image to the confusion matrices, the instance matches and PartPQ."""
        pred, gt = prediction, ground_truth
        valid = gt.semantic != VOID
        n, m = self.semantic.shape[0], self.part.shape[0]
        g, p = gt.semantic[valid].astype(np.int64), np.clip(pred.semantic[valid].astype(np.int64), 0, n - 1)
        self.semantic += np.bincount(g * n + p, minlength=n * n).reshape(n, n)
        g, p = np.clip(gt.part[valid].astype(np.int64), 0, m - 1), np.clip(pred.part[valid].astype(np.int64), 0, m - 1)
        self.part += np.bincount(g * m + p, minlength=m * m).reshape(m, m)
        things = self.taxonomy.thing_ids
        gts = [(gt.instance == i) & (gt.semantic == c) for i, c in _instances(gt, things)]
        preds = [(pred.instance == i) & (pred.semantic == c) for i, c in _instances(pred, things)]
        classes_gt, classes_pred = [c for _, c in _instances(gt, things)], [c for _, c in _instances(pred, things)]
        self.gt_instances += len(gts)
        self.pred_instances += len(preds)
        used = set()
        for mg, cg in zip(gts, classes_gt):
            for j, (mp, cp) in enumerate(zip(preds, classes_pred)):
                if j in used or cp != cg:
                    continue
                inter = np.count_nonzero(mg & mp)
                if inter and inter / np.count_nonzero(mg | mp) > 0.5:  # IoU > 0.5 matches are unique
                    used.add(j)
                    self.matched += 1
                    break
        self.partpq.process(pred, gt)

    def summarize(self) -> dict[str, float | None]:
        """The scores named by :func:`val_keys` (percent; None where nothing was there to score)."""
        def iou(conf, k):
            union = conf[k, :].sum() + conf[:, k].sum() - conf[k, k]
            return None if union == 0 else float(100 * conf[k, k] / union)

        out: dict[str, float | None] = {}
        classes = self.taxonomy.semantic_classes[1:]
        ious = [iou(self.semantic, k) for k in range(1, len(classes) + 1)]
        for name, v in zip(classes, ious):
            out[f"iou_{name}"] = v
        present = [v for v in ious if v is not None]
        out["mIoU"] = float(np.mean(present)) if present else None
        names = part_names(self.taxonomy)
        part_ious = [iou(self.part, k) for k in names]
        for name, v in zip(names.values(), part_ious):
            out[f"iou_{name}"] = v
        present = [v for v in part_ious if v is not None]
        out["part_mIoU"] = float(np.mean(present)) if present else None
        out["instances_recall"] = 100 * self.matched / self.gt_instances if self.gt_instances else None
        out["instances_precision"] = 100 * self.matched / self.pred_instances if self.pred_instances else None
        r = self.partpq.summarize()
        out["PartPQ"], out["PQ"] = r["PartPQ"].get("total"), r["PQ"].get("total")
        for name in classes:
            out[f"PartPQ_{name}"] = r["PartPQ"].get(name)
        return out


def _instances(m: LabelMap, thing_ids: tuple[int, ...]) -> list[tuple[int, int]]:
    """(instance id, class) of each thing instance in a label map."""
    out = []
    for i in np.unique(m.instance[m.instance > 0]):
        cls = np.bincount(m.semantic[m.instance == i].astype(np.int64)).argmax()
        if int(cls) in thing_ids:
            out.append((int(i), int(cls)))
    return out
