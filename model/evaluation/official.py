"""The Panoptic Parts toolkit's own PartPQ on our predictions: ``monitorgen evaluate ... --official``.

The project's PartPQ (:mod:`model.evaluation.partpq`) follows the toolkit's rules; this module runs the toolkit itself
(``panoptic_parts`` 2.0rc6, the test extra) on the same label maps, so that the two numbers can be shown side
by side. For each test set:

1. the set's written specs, ``panoptic_parts_datasetspec.yaml`` and ``panoptic_parts_evalspec.yaml``
   (:mod:`monitorgen.formats.panoptic_parts`, beside every dataset and test set); a set written before them
   gets both generated from its ``dataset.json`` taxonomy into the temporary folder below (said in the report);
2. the ground truth and the predictions in the toolkit's file formats (:func:`monitorgen.formats.panoptic_parts.
   write_toolkit_inputs`: ground-truth uids as 32-bit TIFF, predictions as 3-channel PNG with per-class part
   ids, ``images.json``), in a temporary folder removed afterwards;
3. the toolkit: ``PartPQEvalSpec`` reads the eval spec (from the spec's folder, as its relative
   ``dataset_spec_path`` needs), ``eval_PartPQ.filepaths_pairs_fn`` pairs the files and ``pred_reader_fn`` reads
   the predictions, ``evaluation_PartPQ.evaluate_single_core`` runs its per-image loop (annotation parsing,
   ignore regions, ``pq_part``) and ``PQStat.pq_average`` averages. With fewer than 5 images the toolkit's loop
   divides by zero in its progress print (``counter % (len // 5)``); there the same steps run here in its order.

Per class the toolkit's PartPQ is ``iou / (tp + fp/2 + fn/2)`` of its own counts (a class it never saw is left
out, as ours is None); its total is ``pq_average``'s mean over the classes seen. The toolkit refuses to import
on Python >= 3.10 (it reads "3.11"[:3] as 3.1 < 3.7): its import sees ``platform.python_version`` as 3.9.0, put
back afterwards (:func:`load_toolkit`). The one runner of the toolkit: ``evaluate --official``
(:func:`official_results`, results in ``EVAL/official.json`` and ``official.md``; :mod:`monitorgen.evaluate`)
and ``tools/toolkit_partpq.py`` (one set, one predictions folder) both score through :func:`set_specs` and
:func:`toolkit_scores`.
"""

from __future__ import annotations

import contextlib
import io
import os
import platform
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from PIL import Image

from monitorgen.errors import MonitorgenError
from monitorgen.formats import panoptic_parts as pp
from monitorgen.labels import LabelMap
from monitorgen.taxonomy import Taxonomy


def load_toolkit():
    """The toolkit's evaluation modules (``evaluation_PartPQ``, ``eval_PartPQ``, ``PartPQEvalSpec``); one
    line (MonitorgenError) when it is not installed."""
    real = platform.python_version
    platform.python_version = lambda: "3.9.0"
    try:  # optional dependency (the test extra), imported under the version patch above
        from panoptic_parts.evaluation import eval_PartPQ
        from panoptic_parts.specs.eval_spec import PartPQEvalSpec
        from panoptic_parts.utils import evaluation_PartPQ
    except ImportError:
        raise MonitorgenError("the Panoptic Parts toolkit is not installed: pip install 'monitorgen[test]' "
                              "(panoptic-parts==2.0rc6, scikit-learn)") from None
    finally:
        platform.python_version = real
    return evaluation_PartPQ, eval_PartPQ, PartPQEvalSpec


def spec_folder(folder: Path, taxonomy: Taxonomy, work: Path) -> tuple[Path, bool]:
    """The folder holding the set's two spec files: the set's own, or ones generated from its taxonomy in
    ``work`` when the set has none (second value True)."""
    if (folder / pp.EVAL_SPEC).is_file() and (folder / pp.DATASET_SPEC).is_file():
        return folder, False
    if pp.write_specs(work, taxonomy) is None:
        raise MonitorgenError(f"{folder}: the toolkit holds at most 99 classes and 99 parts a class")
    return work, True


@contextlib.contextmanager
def set_specs(folder: Path, taxonomy: Taxonomy) -> Iterator[tuple[Path, bool]]:
    """:func:`spec_folder` of a set, with specs it lacks generated into a temporary folder removed afterwards."""
    with tempfile.TemporaryDirectory(prefix="official_specs_") as work:
        yield spec_folder(Path(folder), taxonomy, Path(work))


def run_toolkit(taxonomy: Taxonomy, specs: Path, ground_truth: dict[str, LabelMap],
                predictions: dict[str, LabelMap]):
    """The toolkit's summed statistics (``PQStat``) and its eval spec for label maps keyed by image name,
    with the spec files read from folder ``specs`` (:func:`spec_folder`); the third value is the image count."""
    ev, script, PartPQEvalSpec = load_toolkit()
    specs = Path(specs).resolve()
    with tempfile.TemporaryDirectory(prefix="official_partpq_") as tmp:
        paths = pp.write_toolkit_inputs(tmp, taxonomy, ground_truth, predictions)
        cwd = os.getcwd()
        quiet = io.StringIO()
        try:
            os.chdir(specs)  # the eval spec names the dataset spec relative to the working directory
            with contextlib.redirect_stdout(quiet):
                spec = PartPQEvalSpec(str(specs / pp.EVAL_SPEC))
                pairs = script.filepaths_pairs_fn(str(paths["gt"]), str(paths["pred"]), str(paths["images"]))
                if len(pairs) >= 5:
                    stat = ev.evaluate_single_core(0, pairs, script.pred_reader_fn, spec)
                else:
                    stat = _single_core(ev, pairs, script.pred_reader_fn, spec)
        finally:
            os.chdir(cwd)
    return stat, spec, len(pairs)


def class_partpq(stat, spec, taxonomy: Taxonomy) -> dict[str, float | None]:
    """The toolkit's PartPQ (percent) per class name, ``iou / (tp + fp/2 + fn/2)`` of its counts; None for a
    class it never saw (neither predicted nor in the ground truth)."""
    out: dict[str, float | None] = {}
    for k, cat in enumerate(spec.cat_definition["cat_def"]):
        c = stat.pq_per_cat[k]
        name = taxonomy.semantic_classes[cat["sem_cls"][0]]
        out[name] = None if c.tp + c.fp + c.fn == 0 else 100.0 * c.iou / (c.tp + 0.5 * c.fp + 0.5 * c.fn)
    return {n: out.get(n) for n in taxonomy.semantic_classes[1:]}


def toolkit_means(stat, spec) -> dict[str, float | None]:
    """The toolkit's means (percent): ``PartPQ`` over the classes seen, ``PartPQ_parts`` and ``PartPQ_noparts``
    over those seen with and without parts. ``pq_average`` divides by each group's count, so where a group is
    empty the same means are taken here and the empty group's is None."""
    try:
        (total, parts, noparts), _ = stat.pq_average(spec.cat_definition)
        return {"PartPQ": 100.0 * total["PartPQ"], "PartPQ_parts": 100.0 * parts["PartPQ_parts"],
                "PartPQ_noparts": 100.0 * noparts["PartPQ_noparts"]}
    except ZeroDivisionError:
        pass
    seen = []  # (has parts, PartPQ) of each class the toolkit saw
    for k, cat in enumerate(spec.cat_definition["cat_def"]):
        c = stat.pq_per_cat[k]
        if c.tp + c.fp + c.fn:
            seen.append((len(cat["parts_cls"]) > 1, c.iou / (c.tp + 0.5 * c.fp + 0.5 * c.fn)))

    def mean(scores: list[float]) -> float | None:
        return 100.0 * sum(scores) / len(scores) if scores else None

    return {"PartPQ": mean([q for _, q in seen]), "PartPQ_parts": mean([q for p, q in seen if p]),
            "PartPQ_noparts": mean([q for p, q in seen if not p])}


def toolkit_scores(taxonomy: Taxonomy, specs: Path, ground_truth: dict[str, LabelMap],
                   predictions: dict[str, LabelMap]) -> dict:
    """The toolkit's figures for label maps keyed by image name: ``{"images": n, "classes": {name: PartPQ % or
    None}, "PartPQ": mean %, "PartPQ_parts": ..., "PartPQ_noparts": ...}`` (:func:`class_partpq`,
    :func:`toolkit_means`)."""
    stat, spec, images = run_toolkit(taxonomy, specs, ground_truth, predictions)
    return {"images": images, "classes": class_partpq(stat, spec, taxonomy), **toolkit_means(stat, spec)}


def _single_core(ev, pairs, pred_reader_fn, spec):
    """``evaluation_PartPQ.evaluate_single_core``'s loop, step by step, for fewer than 5 images."""
    total = ev.PQStat()
    cat_definition = spec.cat_definition
    for gt_file, pred_file in pairs:
        gt = np.array(Image.open(gt_file)).astype(np.int32)
        gt_dict, ignore_extra = ev.annotation_parsing(spec, gt)
        pred_dict = ev.prediction_parsing(cat_definition, *pred_reader_fn(pred_file))
        ignore = ev.generate_ignore_info_tiff(gt, spec)
        ignore[ignore_extra != 0] = ignore_extra[ignore_extra != 0]
        total += ev.pq_part(pred_dict, gt_dict, ev.ignore_img_parsing(ignore, cat_definition), cat_definition,
                            spec.ignore_label)
    return total


def official_results(sets, predictions_of, ours: dict) -> dict:
    """Per set and variant: the toolkit's PartPQ, ours (from ``ours``, results.json's) and their largest
    difference over the classes and the total. ``predictions_of(set, variant)`` gives ``{name: LabelMap}``
    keyed as the set's label file stems."""
    out: dict = {}
    for s in sets:
        with set_specs(s.folder, s.taxonomy) as (specs, generated):
            truth = {Path(r["label"]).stem: LabelMap.read(s.folder / r["label"]) for r in s.records}
            per: dict = {"specs": "generated from dataset.json's taxonomy (the set has none)" if generated
                         else f"{s.folder / pp.EVAL_SPEC}"}
            for variant, theirs_in in ours[s.name].items():
                scores = toolkit_scores(s.taxonomy, specs, truth, predictions_of(s, variant))
                toolkit = {**scores["classes"], "total": scores["PartPQ"]}
                mine = {k: v for k, v in theirs_in["PartPQ"].items() if k in toolkit}
                diffs = [abs(mine[k] - toolkit[k]) for k in toolkit
                         if mine.get(k) is not None and toolkit[k] is not None]
                agree = all((mine.get(k) is None) == (toolkit[k] is None) for k in toolkit)
                per[variant] = {"toolkit": toolkit, "ours": mine,
                                "max_difference": max(diffs) if diffs else 0.0, "same_classes": agree}
        out[s.name] = per
    return out


def official_markdown(official: dict) -> str:
    """Both PartPQ figures per set and variant: ours / the toolkit's, per class and total."""
    lines = ["# PartPQ: ours and the Panoptic Parts toolkit's on the same predictions", "",
             "`monitorgen evaluate --official`: each cell is `ours / toolkit` (percent; `-`: class absent). "
             "The toolkit (panoptic_parts 2.0rc6) reads the set's written specs and the predictions in its "
             "own file formats (model/evaluation/official.py).", ""]

    def f(v):
        return "-" if v is None else f"{v:.1f}"

    for name, per in official.items():
        variants = [v for v in per if v != "specs"]
        classes = list(per[variants[0]]["toolkit"]) if variants else []
        lines += [f"## {name}", "", f"Specs: {per['specs']}.", "",
                  "| variant | " + " | ".join(classes) + " | largest difference |",
                  "|" + "---|" * (len(classes) + 2)]
        for v in variants:
            r = per[v]
            cells = [f"{f(r['ours'].get(c))} / {f(r['toolkit'][c])}" for c in classes]
            lines.append(f"| {v} | " + " | ".join(cells) + f" | {r['max_difference']:.4f} |")
        lines.append("")
    return "\n".join(lines)
