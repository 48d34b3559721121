"""``monitorgen evaluate``: PartPQ and PQ on test sets, laid out as the paper's Table 1, with Figure-7 pictures.

Two sources of predictions:

* ``--predictions DIR``: label PNGs that something else wrote (any model), one fusion column ``given``. For one
  test set, the prediction of the image whose label is ``labels/X.png`` is ``DIR/X.png`` (or ``DIR/labels/X.png``);
  for a root of several sets, ``DIR/<set>/X.png`` (or ``DIR/<set>/labels/X.png``). So a test set scored against
  itself is ``--predictions TESTSET --testset TESTSET``.
* ``--checkpoint C``: the network of an EfficientPPS checkpoint, every fusion variant (M_B, M_C, M_T, M_P) from
  one backbone/head pass per image (:meth:`model.efficientpps.EfficientPPS.predict_fusions`). Its label PNGs are
  kept in ``EVAL/predictions/<fusion>/<set>/X.png`` (the root layout above, so they can be re-scored with
  ``--predictions``); a re-run with the same checkpoint reuses them (resume after a kill).

``TESTSET`` is one dataset folder (``dataset.json``, as ``monitorgen testsets`` or ``monitorgen mask`` write
it) or a root with ``testsets.json`` and one dataset folder per set (D1..D4). Every image record of a set is
scored (test sets hold only "test" images). Outputs, written atomically once everything is scored:

    EVAL/results.json   set -> variant -> {"PartPQ": {class: v, "total": v, "total_paper": v}, "PQ": {...}}
                        (percent; None: absent); ``total`` is the mean over the classes present, ``total_paper``
                        (only for the paper's sets D1-D4 on the default classes) the mean over the paper's
                        Table-1 columns of that set: every class on D1 and D2, the thing classes only on D3 and
                        D4 (the paper gives no table score there), the figure to compare with the paper's total
    EVAL/counts.json    set -> variant -> per-class TP/FP/FN and IoU sums (model.evaluation.partpq.PartPQ.details), plus
                        what was scored (test set, checkpoint or prediction folder, images per set, taxonomies)
    EVAL/results.md     the paper's Table 1 layout, one block per set, the paper's figures in brackets
    EVAL/figure7_<set>.jpg  for a few images of each set: the image, its ground truth, each variant's labels
    EVAL/official.json, official.md   with ``--official``: the Panoptic Parts toolkit's own PartPQ of the same
                        predictions beside ours (:mod:`model.evaluation.official`)

The classes scored are each set's own (its ``dataset.json`` taxonomy, :func:`monitorgen.formats.dataset.dataset_taxonomy`); the
table's columns are that taxonomy's classes, and the paper's figures appear only for the default taxonomy. A
checkpoint trained on other classes than a set's is refused (one line), as is a root whose sets differ.
All inputs (set names, folders, files, image sizes, the checkpoint) are checked before anything is written.

A job, beside the test-set job (:mod:`monitorgen.testsets`) whose output it reads: the network comes from its
checkpoint (:mod:`model.export.checkpoint`), the scores from :mod:`model.evaluation` (PartPQ, the toolkit's
runner); it writes only ``EVAL/``, and nothing in ``model`` imports it.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import struct
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from model.config import FUSIONS
from model.data import image_tensor
from model.evaluation.official import load_toolkit, official_markdown, official_results
from model.evaluation.partpq import PartPQ
from model.export import checkpoint as ckpt
from model.targets import to_label_map

from .errors import MonitorgenError
from .formats import dataset as D
from .io import atomic_write_bytes, read_image, read_json, write_image, write_json
from .labels import LabelMap, overlay
from .sheet import contact_sheet
from .taxonomy import Taxonomy, default_taxonomy

GIVEN = "given"
TOTAL, PAPER_TOTAL = "total", "total_paper"


def columns(taxonomy: Taxonomy) -> tuple[str, ...]:
    """Table 1's columns for a taxonomy: its classes (void left out), then the total."""
    return (*taxonomy.semantic_classes[1:], TOTAL)


COLUMNS = columns(default_taxonomy())
"""The default set's columns (the paper's classes), as Table 1 prints them."""

# The paper's Table 1 (PartPQ of EfficientPPS trained on real monitor data; ../shared/paper/EfficientPPS.md),
# columns table, transfusion_bag, medical_bag, bottle, total; None where the paper prints "-".
PAPER_TABLE1: dict[str, dict[str, tuple[float | None, ...]]] = {
    "D1": {"M_B": (93.5, 84.1, 68.8, 63.4, 77.4), "M_C": (93.5, 83.2, 68.8, 63.4, 77.2),
           "M_T": (93.5, 84.3, 68.8, 63.4, 77.5), "M_P": (93.5, 84.3, 68.8, 63.4, 77.5)},
    "D2": {"M_B": (90.6, 37.3, 43.9, 53.4, 56.3), "M_C": (90.6, 36.3, 43.9, 53.4, 56.1),
           "M_T": (90.6, 37.9, 43.9, 53.4, 56.5), "M_P": (90.7, 43.1, 44.1, 53.4, 57.8)},
    "D3": {"M_B": (None, 66.8, 18.5, 35.4, 40.2), "M_C": (None, 66.4, 18.5, 35.4, 40.1),
           "M_T": (None, 67.1, 18.5, 35.4, 40.3), "M_P": (None, 67.4, 18.5, 35.4, 40.3)},
    "D4": {"M_B": (None, 61.2, 13.3, 20.4, 31.6), "M_C": (None, 61.0, 13.3, 20.4, 31.6),
           "M_T": (None, 61.4, 13.3, 20.4, 31.7), "M_P": (None, 61.5, 13.3, 20.4, 31.7)},
}


@dataclass(frozen=True)
class EvaluateConfig:
    """``monitorgen evaluate``: what to score (exactly one of ``predictions`` / ``checkpoint``), on which sets.

    testset: one dataset folder, or a root with ``testsets.json``.
    out: the evaluation folder.
    sets: names of the sets to score (None: all of ``testset``).
    fusions: the variants run from a checkpoint.
    pictures: images per set in the Figure-7 sheet (0: none).
    batch_size: images per network pass (checkpoint only).
    official: also score every variant with the Panoptic Parts toolkit itself (:mod:`model.evaluation.official`).
    """

    testset: Path
    out: Path
    predictions: Path | None = None
    checkpoint: Path | None = None
    sets: tuple[str, ...] | None = None
    fusions: tuple[str, ...] = FUSIONS
    pictures: int = 4
    batch_size: int = 1
    progress: bool = True
    official: bool = False


@dataclass(frozen=True)
class TestSet:
    name: str
    folder: Path
    records: tuple[dict, ...]
    taxonomy: Taxonomy


# --- inputs -------------------------------------------------------------------------------------------------


def _read_set(folder: Path, name: str | None = None) -> TestSet:
    path = folder / "dataset.json"
    if not path.is_file():
        raise MonitorgenError(f"{path}: not found (a test set is a dataset folder made by `monitorgen testsets`)")
    meta = read_json(path)
    if not isinstance(meta, dict) or meta.get("format") != D.FORMAT:
        raise MonitorgenError(f"{path}: not a monitorgen dataset")
    images = meta.get("images")
    if not isinstance(images, list) or not images:
        raise MonitorgenError(f"{path}: no images to score")
    for k, im in enumerate(images):
        if not isinstance(im, dict) or not isinstance(im.get("label"), str) or not isinstance(im.get("file"), str):
            raise MonitorgenError(f"{path}: image record {k} lacks 'file' or 'label'")
    return TestSet(name or str(meta.get("testset") or folder.name), folder, tuple(images), D.dataset_taxonomy(meta, path))


def _listed_sets(root: Path) -> list[tuple[str, Path]]:
    """(name, folder) of each set listed in ``root/testsets.json`` (a list of names or of {"name", "path"}
    records, under "sets" or "testsets", or a name -> folder mapping)."""
    path = root / "testsets.json"
    listing = read_json(path)
    if isinstance(listing, dict):
        listing = next((listing[k] for k in ("sets", "testsets") if k in listing), listing)
    entries: list[tuple[str, Path]] = []
    items = listing.items() if isinstance(listing, dict) else enumerate(listing if isinstance(listing, list) else [])
    for key, value in items:
        if isinstance(value, str) and isinstance(key, int):
            entries.append((value, root / value))
        elif isinstance(value, str):
            entries.append((str(key), root / value))
        elif isinstance(value, dict):
            name = value.get("name") or value.get("testset") or (key if isinstance(key, str) else None)
            sub = value.get("path") or value.get("folder") or value.get("dir") or name
            if name:
                entries.append((str(name), root / str(sub)))
    if not entries:
        raise MonitorgenError(f"{path}: lists no test sets")
    return entries


def resolve_sets(testset: Path, names: tuple[str, ...] | None = None) -> tuple[list[TestSet], bool]:
    """The test sets to score and whether ``testset`` is a root of several (the prediction layout follows)."""
    testset = Path(testset)
    if (testset / "testsets.json").is_file():
        entries, root = _listed_sets(testset), True
    elif (testset / "dataset.json").is_file():
        entries, root = [(None, testset)], False
    else:
        raise MonitorgenError(f"{testset}: neither a test set (dataset.json) nor a root of test sets (testsets.json)")
    sets = [_read_set(folder, name) for name, folder in entries]
    for s in sets[1:]:
        if not s.taxonomy.same_ids(sets[0].taxonomy):
            raise MonitorgenError(f"{testset}: test sets {sets[0].name} and {s.name} have other classes "
                                  f"({sets[0].taxonomy.difference(s.taxonomy)})")
    if names:
        known = {s.name: s for s in sets}
        unknown = [n for n in names if n not in known]
        if unknown:
            raise MonitorgenError(f"unknown test set {unknown[0]!r}; {testset} holds {', '.join(known)}")
        sets = [known[n] for n in names]
    return sets, root


def _image_size(path: Path) -> tuple[int, int]:
    """(height, width) of an image; PNG from its header alone, other formats decoded."""
    with open(path, "rb") as f:
        head = f.read(24)
    if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
        w, h = struct.unpack(">II", head[16:24])
        return h, w
    return read_image(path).shape[:2]


def prediction_path(base: Path, record: dict) -> Path | None:
    """Where the prediction of one image record lies below ``base``: the label's file name, or its path."""
    for candidate in (base / Path(record["label"]).name, base / record["label"]):
        if candidate.is_file():
            return candidate
    return None


def _check(config: EvaluateConfig) -> tuple[list[TestSet], bool, dict[tuple[str, int], Path]]:
    if (config.predictions is None) == (config.checkpoint is None):
        raise MonitorgenError("give exactly one of --predictions DIR or --checkpoint FILE")
    if config.pictures < 0 or config.batch_size < 1:
        raise MonitorgenError("--pictures must be >= 0 and the batch size >= 1")
    unknown = [f for f in config.fusions if f not in FUSIONS]
    if unknown or not config.fusions:
        raise MonitorgenError(f"unknown fusion {unknown[0] if unknown else ''!r}; choose from {', '.join(FUSIONS)}")
    if config.out.exists() and not config.out.is_dir():
        raise MonitorgenError(f"{config.out}: exists and is not a folder")
    sets, root = resolve_sets(config.testset, config.sets)
    if len({s.name for s in sets}) != len(sets):
        raise MonitorgenError(f"{config.testset}: two test sets share a name")
    if config.predictions is not None and not Path(config.predictions).is_dir():
        raise MonitorgenError(f"{config.predictions}: no such prediction folder")
    predictions: dict[tuple[str, int], Path] = {}
    for s in sets:
        pictured = set(_picture_indices(len(s.records), config.pictures))
        missing = []
        for k, record in enumerate(s.records):
            label = s.folder / record["label"]
            if not label.is_file():
                raise MonitorgenError(f"{label}: ground-truth label not found")
            if config.checkpoint is not None or k in pictured:
                if not (s.folder / record["file"]).is_file():
                    raise MonitorgenError(f"{s.folder / record['file']}: image not found")
            if config.predictions is None:
                continue
            base = Path(config.predictions) / s.name if root else Path(config.predictions)
            pred = prediction_path(base, record)
            if pred is None:
                missing.append(base / Path(record["label"]).name)
                continue
            if _image_size(pred) != _image_size(label):
                raise MonitorgenError(
                    f"{pred}: prediction is {'x'.join(map(str, _image_size(pred)[::-1]))} px, its ground truth "
                    f"{label} {'x'.join(map(str, _image_size(label)[::-1]))} px"
                )
            predictions[(s.name, k)] = pred
        if missing:
            raise MonitorgenError(f"{missing[0]}: prediction not found ({len(missing)} of {len(s.records)} "
                                  f"images of {s.name} have none)")
    return sets, root, predictions


def _picture_indices(n: int, pictures: int) -> list[int]:
    """Evenly spread image indices for the Figure-7 sheet (always the same ones)."""
    if pictures <= 0 or n == 0:
        return []
    return sorted({int(round(v)) for v in np.linspace(0, n - 1, min(n, pictures))})


# --- scoring ------------------------------------------------------------------------------------------------


def _stamp(config: EvaluateConfig, sets: list[TestSet]) -> dict:
    """What the cached predictions were made from: the checkpoint's bytes and each set's dataset.json."""
    def sha(path: Path) -> str:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()

    return {"checkpoint": sha(config.checkpoint), "fusions": list(config.fusions),
            "sets": {s.name: sha(s.folder / "dataset.json") for s in sets}}


def _network_predictions(config: EvaluateConfig, sets: list[TestSet], net, bar):
    """Yield (set, index, {fusion: LabelMap}) for every image, from the network (or its cached PNGs)."""
    cache = config.out / "predictions"
    stamp = _stamp(config, sets)
    stamp_path = cache / "checkpoint.json"
    if stamp_path.is_file():
        try:
            same = json.loads(stamp_path.read_text()) == stamp
        except (OSError, json.JSONDecodeError):
            same = False
        if not same:  # predictions of another checkpoint or test set: not to be reused
            shutil.rmtree(cache)
    write_json(stamp_path, stamp)
    for s in sets:
        todo: list[int] = []
        for k, record in enumerate(s.records):
            paths = {f: cache / f / s.name / Path(record["label"]).name for f in config.fusions}
            if all(p.is_file() for p in paths.values()):
                bar.update(1)
                yield s, k, {f: LabelMap.read(p) for f, p in paths.items()}
            else:
                todo.append(k)
        for start in range(0, len(todo), config.batch_size):
            chunk = todo[start : start + config.batch_size]
            images = [image_tensor(read_image(s.folder / s.records[k]["file"])) for k in chunk]
            with torch.inference_mode():
                outputs = net.predict_fusions(images, fusions=config.fusions)
            for k, out in zip(chunk, outputs):
                maps = {f: to_label_map(out[f]) for f in config.fusions}
                for f, m in maps.items():  # each written atomically: a kill leaves whole files only
                    m.write(cache / f / s.name / Path(s.records[k]["label"]).name)
                bar.update(1)
                yield s, k, maps


def evaluate(config: EvaluateConfig) -> dict:
    """Score, write results.json / counts.json / results.md / the pictures; returns the results dict."""
    sets, root, predictions = _check(config)
    if config.official:
        load_toolkit()  # one line before anything is written when the toolkit is not installed
    net = None
    if config.checkpoint is not None:
        net = ckpt.load(config.checkpoint, fold_batch_norm=True)  # its one-line errors come before any write
        for s in sets:
            if not net.taxonomy.same_ids(s.taxonomy):
                raise MonitorgenError(f"{config.checkpoint}: the network was trained on other classes than test set "
                                      f"{s.name} ({net.taxonomy.difference(s.taxonomy)})")
    variants = (GIVEN,) if config.predictions is not None else tuple(config.fusions)
    bar = tqdm(total=sum(len(s.records) for s in sets), desc="evaluate", unit="image", file=sys.stderr,
               disable=not config.progress)
    metrics = {s.name: {v: PartPQ(s.taxonomy) for v in variants} for s in sets}
    pictures: dict[str, list[tuple[int, LabelMap, dict[str, LabelMap]]]] = {s.name: [] for s in sets}
    shown = {s.name: set(_picture_indices(len(s.records), config.pictures)) for s in sets}

    if config.predictions is not None:
        def source():
            for s in sets:
                for k in range(len(s.records)):
                    bar.update(1)
                    yield s, k, {GIVEN: _read_labels(predictions[(s.name, k)])}
    else:
        source = lambda: _network_predictions(config, sets, net, bar)  # noqa: E731

    for s, k, maps in source():
        truth = _read_labels(s.folder / s.records[k]["label"])
        for v, m in maps.items():
            if m.shape != truth.shape:
                raise MonitorgenError(f"{s.name} image {k}: prediction {m.shape} and ground truth {truth.shape} differ")
            metrics[s.name][v].process(m, truth)
        if k in shown[s.name]:
            pictures[s.name].append((k, truth, maps))
    bar.close()

    taxonomies = {s.name: s.taxonomy for s in sets}
    results = {name: {v: with_paper_total(acc.summarize(), name, taxonomies[name]) for v, acc in per.items()}
               for name, per in metrics.items()}
    source_note = (
        {"predictions": str(config.predictions)} if config.predictions is not None
        else {"checkpoint": str(config.checkpoint)}
    )
    counts = {
        "testset": str(config.testset), **source_note,
        "images": {s.name: len(s.records) for s in sets},
        "taxonomy": {s.name: s.taxonomy.to_dict() for s in sets},
        "sets": {name: {v: acc.details() for v, acc in per.items()} for name, per in metrics.items()},
    }
    write_json(config.out / "results.json", results)
    write_json(config.out / "counts.json", counts)
    atomic_write_bytes(config.out / "results.md", results_markdown(results, counts).encode())
    if config.official:
        def predictions_of(s: TestSet, variant: str) -> dict[str, LabelMap]:
            if variant == GIVEN:
                paths = {k: predictions[(s.name, k)] for k in range(len(s.records))}
            else:
                paths = {k: config.out / "predictions" / variant / s.name / Path(s.records[k]["label"]).name
                         for k in range(len(s.records))}
            return {Path(s.records[k]["label"]).stem: _read_labels(p) for k, p in paths.items()}

        official = official_results(sets, predictions_of, results)
        write_json(config.out / "official.json", official)
        atomic_write_bytes(config.out / "official.md", official_markdown(official).encode())
    for s in sets:
        if pictures[s.name]:
            write_image(config.out / f"figure7_{s.name}.jpg", figure7(s, pictures[s.name], variants), jpeg_quality=90)
    return results


def _read_labels(path: Path) -> LabelMap:
    image = read_image(path)
    if image.ndim != 3:
        raise MonitorgenError(f"{path}: a label PNG has 3 channels (R semantic, G instance, B part)")
    return LabelMap.decode(image)


def paper_columns(set_name: str, taxonomy: Taxonomy) -> tuple[str, ...] | None:
    """The classes the paper's Table 1 scores on ``set_name`` (None: not one of its sets, or other classes)."""
    if set_name not in PAPER_TABLE1 or not taxonomy.same_ids(default_taxonomy()):
        return None
    paper = PAPER_TABLE1[set_name]["M_P"]
    return tuple(c for c, v in zip(COLUMNS[:-1], paper) if v is not None)


def with_paper_total(result: dict, set_name: str, taxonomy: Taxonomy) -> dict:
    """``result`` (:meth:`model.evaluation.partpq.PartPQ.summarize`) with ``total_paper`` beside each ``total`` where the paper
    has the set: the mean over the paper's columns of the classes present (module docstring)."""
    cols = paper_columns(set_name, taxonomy)
    if cols is None:
        return result
    out = {}
    for metric, values in result.items():
        present = [values[c] for c in cols if values.get(c) is not None]
        out[metric] = {**values, PAPER_TOTAL: float(np.mean(present)) if present else None}
    return out


# --- outputs ------------------------------------------------------------------------------------------------


def _cell(value: float | None, paper: float | None | str = "") -> str:
    ours = "-" if value is None else f"{value:.1f}"
    if paper == "":
        return ours
    return f"{ours} ({'-' if paper is None else f'{paper:.1f}'})"


def results_markdown(results: dict, counts: dict) -> str:
    """Table 1 of the paper for PartPQ (its figures in brackets where it has the set and variant), then PQ.

    Columns: the set's classes, ``total`` (over the classes present) and, for the paper's sets, ``total
    (paper's classes)``; the paper's total is shown against that last one only."""
    source = counts.get("checkpoint") or counts.get("predictions")
    kind = "checkpoint" if "checkpoint" in counts else "predictions"
    lines = [
        "# PartPQ and PQ on the test sets",
        "",
        f"Test sets `{counts['testset']}`, {kind} `{source}`; images per set: "
        + ", ".join(f"{n} {c}" for n, c in counts["images"].items()) + ".",
        "Scored by `monitorgen evaluate` (model/evaluation/partpq.py, the Panoptic Parts toolkit's rules); percent, "
        "`-`: the class is in neither prediction nor ground truth. `total`: the mean over the classes present; "
        "`total (paper's classes)`: over the paper's columns of the set (D3 and D4: the things only, as the paper "
        "gives no table score there), the figure to compare with the paper's total.",
        "",
    ]
    taxonomies = counts.get("taxonomy", {})
    for metric in ("PartPQ", "PQ"):
        lines.append(f"## {metric}")
        lines.append("")
        if metric == "PartPQ":
            lines += ["In brackets: the paper's Table 1 (EfficientPPS trained on the authors' real monitor data, "
                      "evaluated on their real test sets), for reference.", ""]
        previous = None
        for name, per in results.items():
            taxonomy = Taxonomy.from_dict(taxonomies[name]) if name in taxonomies else default_taxonomy()
            paper_cols = paper_columns(name, taxonomy)
            cols = columns(taxonomy) + ((PAPER_TOTAL,) if paper_cols is not None else ())
            names = [("total (paper's classes)" if c == PAPER_TOTAL else c) for c in cols]
            header = f"| {name} ({counts['images'][name]} images) | " + " | ".join(names) + " |"
            if previous is None or previous != cols:
                lines += ([""] if previous is not None else []) + [header, "|" + "---|" * (len(cols) + 1)]
            else:
                lines.append(header.replace(f"| {name}", f"| **{name}**", 1))
            previous = cols
            paper = PAPER_TABLE1.get(name, {}) if metric == "PartPQ" and paper_cols is not None else {}
            for variant, values in per.items():
                ref = paper.get(variant)
                cells = [_cell(values[metric].get(c), _paper_cell(ref, c) if ref else "") for c in cols]
                lines.append(f"| {variant} | " + " | ".join(cells) + " |")
            if paper and GIVEN in per:
                row = [_paper_cell(paper["M_P"], c) for c in cols]
                lines.append("| paper M_P | " + " | ".join(_cell(None if v == "" else v) for v in row) + " |")
        lines.append("")
    return "\n".join(lines)


def _paper_cell(ref: tuple, column: str) -> float | None | str:
    """The paper's figure for one of our columns: its class columns, its total against ``total_paper`` only."""
    if column == TOTAL:
        return ""
    if column == PAPER_TOTAL:
        return ref[-1]
    return ref[COLUMNS.index(column)]


def _labels_tile(image: np.ndarray, labels: LabelMap) -> np.ndarray:
    """Semantic colours, part colours on top, white instance outlines (Figure 7's look)."""
    tile = overlay(image, labels, "semantic")
    tile = overlay(tile, labels, "part")
    return overlay(tile, labels, "instance", alpha=0.0)


def figure7(s: TestSet, shown: list[tuple[int, LabelMap, dict[str, LabelMap]]], variants: tuple[str, ...]) -> np.ndarray:
    """One row per pictured image: the image, its ground truth, then each variant (its image PartPQ in the title)."""
    tiles = []
    for k, truth, maps in shown:
        image = read_image(s.folder / s.records[k]["file"])
        stem = Path(s.records[k]["label"]).stem
        tiles += [(f"{s.name} {stem}", image), ("ground truth", _labels_tile(image, truth))]
        for v in variants:
            m = PartPQ(s.taxonomy)
            m.process(maps[v], truth)
            total = m.summarize()["PartPQ"]["total"]
            tiles.append((f"{v} PartPQ {'-' if total is None else f'{total:.0f}'}", _labels_tile(image, maps[v])))
    side = max(_image_size(s.folder / s.records[shown[0][0]]["file"]))
    return contact_sheet(tiles, columns=2 + len(variants), tile=max(160, min(320, side)))
