"""``monitorgen seeds``: several training seeds' test-set scores as one row each, and their mean and range.

A training result is a level only over seeds (one seed's D1 moves by several points), so every config is
reported as a group of runs. For each ``monitorgen evaluate`` folder of a network (``EVAL/results.json`` and the
stored label PNGs ``EVAL/predictions/M_P/<set>/``), against the test sets it scored:

* **PartPQ as the paper counts** (``total_paper`` of ``results.json``): M_P, D1 and D2 over every class, D3 and
  D4 over the thing classes;
* **seal IoU**: the seal part's IoU on D1, pixels pooled over the set (intersection and union summed over the
  images before the ratio), M_P's part labels against the ground truth's;
* **unseen found**: on D1 and D3, the share of the ground-truth instances of unseen designs (the test set's
  object records, ``unseen: true``) that some predicted instance of the same class overlaps with IoU > 0.5,
  per class.

Runs are grouped by their folder's parent name with a trailing ``_sN`` removed (``out/seeds/default_s3/eval``
is in group ``default``), or by ``--group NAME=EVAL,...``. Reads files only; imports from monitorgen only the
label format, file I/O and the error type.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from monitorgen.errors import MonitorgenError
from monitorgen.io import read_json
from monitorgen.labels import LabelMap

from monitorgen.formats.dataset import dataset_taxonomy

SETS = ("D1", "D2", "D3", "D4")
FOUND_SETS = ("D1", "D3")
FOUND_IOU = 0.5
FUSION = "M_P"


@dataclass
class RunScores:
    """One evaluated network: the figures of the module docstring."""

    name: str
    partpq: dict[str, float | None]
    seal_iou: float | None
    found: dict[str, tuple[int, int]] = field(default_factory=dict)  # class -> (found, unseen instances)

    def found_share(self, cls: str) -> float | None:
        hit, total = self.found.get(cls, (0, 0))
        return 100.0 * hit / total if total else None


def group_name(eval_dir: Path) -> str:
    """``out/seeds/default_s3/eval`` -> ``default``; a folder not named ``eval`` stands for itself."""
    run = eval_dir.parent if eval_dir.name == "eval" else eval_dir
    return re.sub(r"_s\d+$", "", run.name)


def _instances_iou(gt: LabelMap, pred: LabelMap, gt_id: int, cls: int) -> float:
    """Best IoU of ground-truth instance ``gt_id`` with a predicted instance of semantic class ``cls``."""
    mask = gt.instance == gt_id
    area = int(mask.sum())
    if area == 0:
        return 0.0
    candidates = (pred.semantic == cls) & (pred.instance > 0)
    ids, inter = np.unique(pred.instance[mask & candidates], return_counts=True)
    best = 0.0
    for pid, n in zip(ids.tolist(), inter.tolist()):
        union = area + int(((pred.instance == pid) & candidates).sum()) - n
        best = max(best, n / union)
    return best


def score_run(eval_dir: Path, testsets: Path, name: str | None = None) -> RunScores:
    """The figures of one ``monitorgen evaluate`` folder against the test-set root ``testsets``."""
    results_file = eval_dir / "results.json"
    if not results_file.is_file():
        raise MonitorgenError(f"{eval_dir}: no results.json (not a finished `monitorgen evaluate` folder)")
    results = read_json(results_file)
    partpq = {s: results.get(s, {}).get(FUSION, {}).get("PartPQ", {}).get("total_paper") for s in SETS}
    seal_iou, found = None, {}
    for set_name in sorted(set(FOUND_SETS) | {"D1"}):
        set_dir = testsets / set_name
        meta_file = set_dir / "dataset.json"
        pred_dir = eval_dir / "predictions" / FUSION / set_name
        if not meta_file.is_file() or not pred_dir.is_dir():
            continue
        meta = read_json(meta_file)
        taxonomy = dataset_taxonomy(meta, meta_file)
        has_seal = "transfusion_bag" in taxonomy.things and "seal" in taxonomy.parts_of_class("transfusion_bag")
        seal = taxonomy.part_id("transfusion_bag", "seal") if has_seal else None
        inter = union = 0
        for record in meta["images"]:
            label = Path(record["label"])
            pred_file = pred_dir / label.name
            if not pred_file.is_file():
                raise MonitorgenError(f"{pred_file}: prediction not found (evaluate the checkpoint again)")
            gt, pred = LabelMap.read(set_dir / label), LabelMap.read(pred_file)
            if set_name == "D1" and seal is not None:
                a, b = gt.part == seal, pred.part == seal
                inter += int((a & b).sum())
                union += int((a | b).sum())
            if set_name in FOUND_SETS:
                for obj in record.get("objects", []):
                    if not obj.get("unseen") or obj.get("visible_px", 1) == 0:
                        continue
                    hit, total = found.get(obj["class"], (0, 0))
                    ok = _instances_iou(gt, pred, int(obj["instance"]), int(obj["class_id"])) > FOUND_IOU
                    found[obj["class"]] = (hit + ok, total + 1)
        if set_name == "D1" and union:
            seal_iou = inter / union
    return RunScores(name or eval_dir.parent.name, partpq, seal_iou, found)


def _stats(values: list[float | None]) -> tuple[float, float, float] | None:
    v = [x for x in values if x is not None]
    return (float(np.mean(v)), float(min(v)), float(max(v))) if v else None


def markdown(groups: dict[str, list[RunScores]]) -> str:
    """One row per run, then per group its mean and range (min-max) over the runs."""
    classes = sorted({c for runs in groups.values() for r in runs for c in r.found})
    head = ["run", *SETS, "D1 seal IoU", *(f"unseen {c} found %" for c in classes)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def cells(values: list) -> list[str]:
        return ["" if v is None else f"{v:.2f}" if isinstance(v, float) and v < 1.0 else f"{v:.1f}" for v in values]

    for group, runs in groups.items():
        for r in runs:
            values = [*(r.partpq[s] for s in SETS), r.seal_iou, *(r.found_share(c) for c in classes)]
            lines.append("| " + " | ".join([r.name, *cells(values)]) + " |")
        columns = [[r.partpq[s] for r in runs] for s in SETS] + [[r.seal_iou for r in runs]]
        columns += [[r.found_share(c) for r in runs] for c in classes]
        summary = []
        for col in columns:
            st = _stats(col)
            fmt = ".2f" if st and st[2] < 1.0 else ".1f"
            summary.append("" if st is None else f"{st[0]:{fmt}} ({st[1]:{fmt}}-{st[2]:{fmt}})")
        lines.append(f"| **{group}: mean (range) of {len(runs)}** | " + " | ".join(summary) + " |")
    return "\n".join(lines) + "\n"


def seed_table(eval_dirs: list[Path], testsets: Path) -> tuple[dict[str, list[RunScores]], str]:
    """Score every folder, group them (:func:`group_name`), and the markdown table."""
    if not (testsets / "testsets.json").is_file():
        raise MonitorgenError(f"{testsets}: not a test-set root (no testsets.json; `make testsets` writes one)")
    groups: dict[str, list[RunScores]] = {}
    for d in eval_dirs:
        groups.setdefault(group_name(d), []).append(score_run(d, testsets))
    return groups, markdown(groups)
