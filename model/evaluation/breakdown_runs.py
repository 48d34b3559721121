"""``monitorgen breakdown``: the error breakdown (:mod:`model.evaluation.breakdown`) of stored predictions, per
network and per group of networks (their mean and range), as JSON and a markdown report.

Inputs: ``monitorgen evaluate`` folders (their label PNGs ``EVAL/predictions/<fusion>/<set>/X.png``) or
prediction roots (``DIR/<set>/X.png``, as ``evaluate --predictions`` reads them), and the test-set root they
were scored on (``testsets.json``, a dataset folder per set; the object records of each image give the overlap
share, design and frame of every instance). Runs group as :func:`model.evaluation.seed_table.group_name` has it
(``out/seeds/default_s0/eval`` is in group ``default``).

Figures of a group, per set, each the mean and the range (min-max) over its runs:

* fates: the share (%) of the ground-truth thing instances of each fate, all classes and per class, and per
  overlap-share bin, design and frame;
* false positives per image, by what they lie on;
* points lost: the components of 100 - PartPQ of each class (:mod:`model.evaluation.breakdown`), and of the
  set's total over the columns ``columns_of(set, taxonomy)`` gives (the caller's: as the paper counts, or all
  classes), each class's loss divided by the number of columns.

Reads files only; imports from monitorgen only the label format, file I/O, the error type and the formats.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import numpy as np

from monitorgen.errors import MonitorgenError
from monitorgen.formats.dataset import dataset_taxonomy
from monitorgen.io import read_image, read_json
from monitorgen.labels import LabelMap
from monitorgen.taxonomy import Taxonomy

from .breakdown import FATES, STUFF, BreakdownConfig, ErrorBreakdown
from .seed_table import group_name

FUSION = "M_P"
ColumnsOf = Callable[[str, Taxonomy], "tuple[str, ...] | None"]


def _prediction_root(eval_dir: Path, fusion: str) -> Path:
    """Where a run's per-set prediction folders lie: ``EVAL/predictions/<fusion>`` or the folder itself."""
    stored = eval_dir / "predictions" / fusion
    if stored.is_dir():
        return stored
    if not eval_dir.is_dir():
        raise MonitorgenError(f"{eval_dir}: no such folder")
    if (eval_dir / "predictions").is_dir():
        raise MonitorgenError(f"{eval_dir}: no predictions of fusion {fusion} (predictions/{fusion} missing)")
    return eval_dir


def read_sets(testsets: Path, names: tuple[str, ...] | None) -> list[tuple[str, Path, dict, Taxonomy]]:
    """(name, folder, dataset.json, taxonomy) of each set of the root ``testsets`` (all, or those named)."""
    index = testsets / "testsets.json"
    if not index.is_file():
        raise MonitorgenError(f"{testsets}: not a test-set root (no testsets.json; `make testsets` writes one)")
    listing = read_json(index)
    entries = listing.get("sets", []) if isinstance(listing, dict) else []
    known = {str(e["name"]): testsets / str(e.get("path", e["name"])) for e in entries if isinstance(e, dict)}
    if not known:
        raise MonitorgenError(f"{index}: lists no test sets")
    unknown = [n for n in names or () if n not in known]
    if unknown:
        raise MonitorgenError(f"unknown test set {unknown[0]!r}; {testsets} holds {', '.join(known)}")
    out = []
    for name in names or tuple(known):
        meta_file = known[name] / "dataset.json"
        if not meta_file.is_file():
            raise MonitorgenError(f"{meta_file}: not found (test set {name} is listed but missing)")
        meta = read_json(meta_file)
        out.append((name, known[name], meta, dataset_taxonomy(meta, meta_file)))
    return out


def _label(path: Path) -> LabelMap:
    image = read_image(path)
    if image.ndim != 3:
        raise MonitorgenError(f"{path}: a label PNG has 3 channels (R semantic, G instance, B part)")
    return LabelMap.decode(image)


def breakdown_run(eval_dir: Path, sets: list[tuple[str, Path, dict, Taxonomy]], fusion: str = FUSION,
                  config: BreakdownConfig = BreakdownConfig()) -> dict[str, dict]:
    """Set -> :meth:`ErrorBreakdown.summarize` of one run's stored predictions."""
    root = _prediction_root(Path(eval_dir), fusion)
    out = {}
    for name, folder, meta, taxonomy in sets:
        pred_dir = root / name
        records = meta.get("images") or []
        missing = [r for r in records if not (pred_dir / Path(r["label"]).name).is_file()]
        if missing:
            raise MonitorgenError(f"{pred_dir / Path(missing[0]['label']).name}: prediction not found "
                                  f"({len(missing)} of {len(records)} images of {name} have none)")
        evaluator = ErrorBreakdown(taxonomy, config)
        for r in records:
            truth, pred = _label(folder / r["label"]), _label(pred_dir / Path(r["label"]).name)
            if pred.shape != truth.shape:
                raise MonitorgenError(f"{pred_dir / Path(r['label']).name}: prediction {pred.shape[1]}x"
                                      f"{pred.shape[0]} px, its ground truth {truth.shape[1]}x{truth.shape[0]} px")
            evaluator.process(pred, truth, r.get("objects"), Path(r["label"]).stem)
        out[name] = evaluator.summarize()
    return out


def set_figures(summary: dict, columns: tuple[str, ...] | None) -> dict:
    """One run's figures of one set: fate shares (%) overall, per class and per axis value, false positives
    per image by what they lie on, points lost per class and of the total over ``columns``."""
    classes = summary["classes"]
    things = [c for c, v in classes.items() if "fates" in v and v["lost"] and STUFF not in v["lost"]]
    total_fates = {f: sum(classes[c]["fates"][f] for c in things) for f in FATES}
    figures = {"fates": _shares(total_fates), "class_fates": {c: _shares(classes[c]["fates"]) for c in things}}
    figures["instances"] = float(sum(total_fates.values()))
    detail = {k: sum(classes[c]["detail"][k] for c in things) for k in classes[things[0]]["detail"]} if things else {}
    figures["merged_into_a_match"] = 100.0 * detail.get("merged_into_a_match", 0) / max(total_fates["merged"], 1)
    figures["poor_mask_under_half_covered"] = (100.0 * detail.get("poor_mask_under_half_covered", 0)
                                               / max(total_fates["poor_mask"], 1))
    for axis, groups in summary["by"].items():
        figures[f"by_{axis}"] = {g: _shares(v) for g, v in groups.items()}
        figures[f"n_{axis}"] = {g: float(sum(v.values())) for g, v in groups.items()}
    images = max(summary["images"], 1)
    fp = {}
    for c in things:
        for on, n in classes[c]["false_positives"].items():
            fp[on] = fp.get(on, 0.0) + n / images
    figures["fp_per_image"] = fp
    figures["class_lost"] = {c: dict(v["lost"]) for c, v in classes.items() if v["lost"]}
    figures["PartPQ"] = {c: v["PartPQ"] for c, v in classes.items()}
    cols = [c for c in (columns or tuple(classes)) if classes.get(c, {}).get("PartPQ") is not None]
    lost: dict[str, float] = {}
    for c in cols:
        for key, v in classes[c]["lost"].items():
            key = f"{c} (stuff)" if key == STUFF else key
            lost[key] = lost.get(key, 0.0) + v / len(cols)
    figures["total_lost"] = lost
    figures["total"] = float(np.mean([classes[c]["PartPQ"] for c in cols])) if cols else None
    return figures


def _shares(counts: dict[str, int]) -> dict[str, float]:
    n = sum(counts.values())
    return {k: (100.0 * v / n if n else 0.0) for k, v in counts.items()}


def _stats(values: list) -> list | dict | None:
    """Mean, min and max over runs of numbers, or of dicts of them, key by key (a key a run lacks counts as 0)."""
    present = [v for v in values if v is not None]
    if not present:
        return None
    if isinstance(present[0], dict):
        out = {}
        for k in dict.fromkeys(k for v in present for k in v):
            sample = next(v[k] for v in present if k in v)
            default = {} if isinstance(sample, dict) else 0.0
            out[k] = _stats([v.get(k, default) for v in present])
        return out
    return [float(np.mean(present)), float(min(present)), float(max(present))]


def breakdown_groups(eval_dirs: list[Path], testsets: Path, sets: tuple[str, ...] | None = None,
                     fusion: str = FUSION, config: BreakdownConfig = BreakdownConfig(),
                     columns_of: ColumnsOf | None = None) -> dict:
    """``{"groups": {group: {"runs": [...], "sets": {set: stats}}}, "runs": {run: {set: summary}}}``: every run
    broken down, its figures per set, and each group's mean and range of them."""
    if not eval_dirs:
        raise MonitorgenError("give at least one evaluation folder")
    chosen = read_sets(Path(testsets), sets)
    runs: dict[str, dict] = {}
    groups: dict[str, list[str]] = {}
    for d in map(Path, eval_dirs):
        name = d.parent.name if d.name == "eval" else d.name
        if name in runs:
            raise MonitorgenError(f"{d}: two runs named {name}")
        runs[name] = breakdown_run(d, chosen, fusion, config)
        groups.setdefault(group_name(d), []).append(name)
    taxonomies = {set_name: taxonomy for set_name, _, _, taxonomy in chosen}
    return report(runs, groups, taxonomies, str(testsets), fusion, config, columns_of)


def report(runs: dict[str, dict[str, dict]], groups: dict[str, list[str]], taxonomies: dict[str, Taxonomy],
           testset: str, fusion: str, config: BreakdownConfig, columns_of: ColumnsOf | None = None) -> dict:
    """The report of runs already broken down (run -> set -> summary): each group's figures per set."""
    columns = {name: (columns_of(name, tax) if columns_of else None) or tax.semantic_classes[1:]
               for name, tax in taxonomies.items()}
    out: dict = {"testset": testset, "fusion": fusion, "config": asdict(config), "total_columns": columns,
                 "groups": {}, "runs": runs}
    for group, names in groups.items():
        per_set = {}
        for set_name in taxonomies:
            per_set[set_name] = _stats([set_figures(runs[n][set_name], columns[set_name]) for n in names])
        out["groups"][group] = {"runs": names, "sets": per_set}
    return out


def _cell(stat, digits: int = 1, ranged: bool = True) -> str:
    """``mean (min-max)`` of a :func:`_stats` triple, the mean alone when not ``ranged`` or all runs agree."""
    if not stat:
        return "-"
    mean, lo, hi = stat
    return f"{mean:.{digits}f} ({lo:.{digits}f}-{hi:.{digits}f})" if ranged and lo != hi else f"{mean:.{digits}f}"


def _fate_table(title: str, rows: dict, counts: dict | None, ranged: bool) -> list[str]:
    head = [title, *(["instances"] if counts is not None else []), *FATES]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, shares in rows.items():
        n = [_cell(counts.get(key), 0, False)] if counts is not None else []
        lines.append("| " + " | ".join([key, *n, *(_cell(shares.get(f), 1, ranged) for f in FATES)]) + " |")
    return lines + [""]


def set_markdown(name: str, stats: dict, columns: tuple[str, ...]) -> list[str]:
    """One set's block: fates (all, per class, per axis), false positives, and the total's points lost."""
    lines = [f"### {name}", "", f"Ground-truth thing instances per run: {_cell(stats['instances'], 0, False)}; "
             f"PartPQ total over {', '.join(columns)}: {_cell(stats['total'])}.", ""]
    lines += _fate_table("fate, % of instances", {"all classes": stats["fates"]}, None, True)
    lines += [f"Merged instances annexed by a neighbour's matched mask: {_cell(stats['merged_into_a_match'])} %; "
              f"poor masks covered less than half by any one prediction (found in part): "
              f"{_cell(stats['poor_mask_under_half_covered'])} % (the rest outlined too large).", ""]
    lines += _fate_table("class", stats["class_fates"], None, True)
    for axis, title in (("occlusion", "hidden share"), ("design", "design"), ("frame", "frame")):
        lines += _fate_table(title, stats[f"by_{axis}"], stats[f"n_{axis}"], False)
    fp = stats.get("fp_per_image") or {}
    lines += ["| false positives per image | " + " | ".join(fp) + " |", "|" + "---|" * (len(fp) + 1),
              "| all classes | " + " | ".join(_cell(v, 2) for v in fp.values()) + " |", ""]
    lost = stats["total_lost"]
    keys = [k for k in FATES if k in lost] + sorted(k for k in lost if k.startswith("fp_"))
    keys += [k for k in lost if k.endswith("(stuff)")]
    lines += ["| PartPQ points lost (of the total) | " + " | ".join(keys) + " |", "|" + "---|" * (len(keys) + 1),
              "| mean (range) | " + " | ".join(_cell(lost[k]) for k in keys) + " |", ""]
    classes = list(stats["class_lost"])
    lines += ["| points lost, per class | " + " | ".join(classes) + " |", "|" + "---|" * (len(classes) + 1)]
    for k in keys:
        key = STUFF if "(stuff)" in k else k
        lines.append(f"| {k} | " + " | ".join(_cell(stats["class_lost"][c].get(key), 1, False)
                                              if stats["class_lost"][c] else "-" for c in classes) + " |")
    lines.append("| PartPQ | " + " | ".join(_cell(stats["PartPQ"].get(c), 1, False) for c in classes) + " |")
    return lines + [""]


def markdown(report: dict) -> str:
    """The report of :func:`breakdown_groups` as markdown: per group, per set, its blocks."""
    lines = ["# Error breakdown", "",
             f"Test sets `{report['testset']}`, fusion {report['fusion']}; model/evaluation/breakdown.py. Fates in % "
             "of the ground-truth thing instances, mean (range) over the runs of a group where the runs differ; "
             "points lost: the parts of 100 - PartPQ that each kind of error costs (they add up to it).", ""]
    for group, g in report["groups"].items():
        lines += [f"## {group} ({len(g['runs'])} runs: {', '.join(g['runs'])})", ""]
        for set_name, stats in g["sets"].items():
            lines += set_markdown(set_name, stats, report["total_columns"][set_name])
    return "\n".join(lines)
