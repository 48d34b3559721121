"""The Panoptic Parts toolkit's dataset spec and PartPQ evaluation spec of a taxonomy, written beside every
dataset and test set (``panoptic_parts_datasetspec.yaml``, ``panoptic_parts_evalspec.yaml``), so that the
official toolkit (``panoptic_parts``: ``DatasetSpec``, ``PartPQEvalSpec``, ``evaluation/eval_PartPQ.py``)
reads them as they are. The keys are the toolkit's own (its ``specs/dataset_specs/*.yaml`` and
``specs/eval_specs/ppq_*.yaml``).

Ids, and how ours map onto the toolkit's:

* scene-level ids (``sid``) are ours: the toolkit's ``UNLABELED`` (sid 0) is our ``void``, and
  ``scene_class2part_classes`` lists our classes in id order (the toolkit numbers them by that order);
* the toolkit's part ids (``pid``) count per class, 1..n in the class's own order (``sid_pid = 100 sid + pid``);
  our label PNGs store *global* part ids (:attr:`monitorgen.taxonomy.Taxonomy.part_classes`), which are the
  eval spec's flat part ids (``eval_sid_pid2eval_pid_flat``). :func:`toolkit_part_ids` turns one into the
  other *for the pixel's own semantic class* (identical for a taxonomy in which one class has parts, the
  default one), :func:`toolkit_uids` makes the toolkit's ground-truth uids (``sid``, ``sid_iid``,
  ``sid_iid_pid``) of a label map;
* a *foreign part* (a pixel of class c whose part belongs to another class: a semantic-part conflict that
  M_B and M_P leave) has no pid in c's list, so a prediction writes it as the toolkit's "unknown part",
  ``ignore_label`` 255, as the toolkit's own merge does (``merging/merge_to_pps.py`` sets a part that is not
  among the class's parts to ``ignore_label``; EfficientPPS's top-down fusion sets a conflicting part to
  void): ``pq_part`` counts such a pixel against the true part and leaves label 255 out of the mean part IoU.
  Writing it as the class's part with the same place in its list (what a global-to-local lookup alone does)
  would credit a wrong part as right. Part 255 itself ("unknown") is written 255 too; a pixel of a class
  without parts gets pid 0 (the toolkit reads no parts there). Ground truth cannot hold pid 255 in a uid: a
  foreign or unknown ground-truth part is written as no part (pid 0, not annotated: left out of the part
  IoU). :class:`model.evaluation.partpq.PartPQ` reads both the same way;
* every class is evaluated; void is ``IGNORED``; ``ignore_label`` 255.

``dataset_spec_path`` in the eval spec is the dataset spec's file name, which the toolkit opens relative to the
working directory: run the toolkit from the dataset folder (``model.evaluation.official.run_toolkit`` does). The toolkit's
limits are 99 scene classes and 99 parts per class (``sid_pid <= 99_99``): :func:`fits` says whether a
taxonomy keeps them.

YAML is written by :func:`to_yaml` (block mappings, flow lists, strings quoted unless they are plain names:
a class named ``no`` or ``null`` stays a string); no YAML library is needed to write it.
Ground floor: imports only io, errors, taxonomy and labels.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from ..io import atomic_write_bytes, write_json
from ..labels import LabelMap, class_colour
from ..taxonomy import Taxonomy

DATASET_SPEC = "panoptic_parts_datasetspec.yaml"
EVAL_SPEC = "panoptic_parts_evalspec.yaml"
"""File names: the toolkit's eval script names its results after ``<name>_evalspec.yaml``."""
IGNORE_LABEL = 255
TOOLKIT_MAX = 99


def fits(taxonomy: Taxonomy) -> bool:
    """Whether the toolkit can hold the taxonomy (at most 99 scene classes and 99 parts per class)."""
    return taxonomy.num_semantic - 1 <= TOOLKIT_MAX and all(
        len(p) <= TOOLKIT_MAX for p in taxonomy.parts_of.values())


def dataset_spec(taxonomy: Taxonomy) -> dict[str, Any]:
    """The toolkit's dataset spec of ``taxonomy`` (``DatasetSpec`` keys)."""
    names = taxonomy.semantic_classes
    return {
        "version": 2.0,
        "name": taxonomy.name or "monitorgen",
        "comments": ["written by monitorgen from the dataset's taxonomy (dataset.json 'taxonomy'); sid 0, the",
                     "toolkit's UNLABELED, is monitorgen's void; pids count per class (pid = the part's place",
                     "in its class's list, 1..n); label PNGs store global part ids (panoptic_parts_evalspec.yaml",
                     "'eval_sid_pid2eval_pid_flat' maps one onto the other)"],
        "scene_class2part_classes": {names[c]: [taxonomy.part_name(p) for p in taxonomy.parts_of.get(c, ())]
                                     for c in range(1, len(names))},
        "scene_classes_with_instances": [names[c] for c in taxonomy.thing_ids],
        "scene_class2color": {names[c]: class_colour(c) for c in range(1, len(names))},
    }


def eval_spec(taxonomy: Taxonomy, dataset_spec_path: str = DATASET_SPEC) -> dict[str, Any]:
    """The toolkit's PartPQ eval spec of ``taxonomy`` (``PartPQEvalSpec`` keys): every class evaluated."""
    names = taxonomy.semantic_classes
    sids = list(range(1, len(names)))
    with_parts = list(taxonomy.classes_with_parts)
    sid_pid: dict[Any, Any] = {}
    flat: dict[int, int] = {}
    flat_names: dict[int, str] = {}
    for c in with_parts:
        for k, gid in enumerate(taxonomy.parts_of[c], start=1):
            sid_pid[100 * c + k] = 100 * c + k
            flat[100 * c + k] = gid
            flat_names[gid] = f"{names[c]}-{taxonomy.part_name(gid)}"
    for c in with_parts:  # a part class's segment without part information
        sid_pid[c] = "IGNORED"
    if not with_parts:  # the toolkit needs one sid_pid; classes without parts are scored on pid 1 (as PPP's 4_00)
        for c in sids:
            sid_pid[c] = 100 * c + 1
    sid_pid[0] = "IGNORED"
    sid_pid["DEFAULT"] = "IGNORED"
    return {
        "version": 2.0,
        "comments": ["written by monitorgen from the dataset's taxonomy: every class evaluated, void ignored;",
                     "run the toolkit from this folder (dataset_spec_path is relative to the working directory)"],
        "dataset_spec_path": dataset_spec_path,
        "ignore_label": IGNORE_LABEL,
        "dataset_sid2eval_sid": {**{c: c for c in sids}, 0: "IGNORED", "DEFAULT": "IGNORED"},
        "dataset_sid_pid2eval_sid_pid": sid_pid,
        "eval_sid_things": list(taxonomy.thing_ids),
        "eval_sid_stuff": list(taxonomy.stuff_ids),
        "eval_sid_parts": with_parts,
        "eval_sid_no_parts": [c for c in sids if c not in with_parts],
        "eval_sid_pid2eval_pid_flat": flat,
        "eval_sid2scene_label": {c: names[c] for c in sids},
        "eval_pid_flat2scene_part_label": flat_names,
    }


# --- YAML ---------------------------------------------------------------------------------------------------


_PLAIN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_RESERVED = {"y", "n", "yes", "no", "on", "off", "true", "false", "null"}
"""Words a YAML 1.1 reader takes for booleans or null: written quoted."""


def _scalar(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        if _PLAIN.match(v) and v.lower() not in _RESERVED:
            return v
        return "'" + v.replace("'", "''") + "'"
    raise TypeError(f"cannot write {type(v).__name__} as a YAML scalar")


def _flow(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_flow(x) for x in v) + "]"
    return _scalar(v)


def to_yaml(doc: dict[str, Any]) -> str:
    """Block mappings (two spaces a level), flow lists, quoted strings: the subset the specs need."""
    lines: list[str] = []

    def block(d: dict, indent: int) -> None:
        pad = " " * indent
        for k, v in d.items():
            key = _scalar(k)
            if isinstance(v, dict):
                if not v:
                    lines.append(f"{pad}{key}: {{}}")
                else:
                    lines.append(f"{pad}{key}:")
                    block(v, indent + 2)
            else:
                lines.append(f"{pad}{key}: {_flow(v)}")

    block(doc, 0)
    return "\n".join(lines) + "\n"


def write_specs(folder: str | Path, taxonomy: Taxonomy) -> dict[str, str] | None:
    """Write both specs into ``folder`` (atomically); returns their file names, or None (nothing written)
    when the taxonomy exceeds the toolkit's limits (:func:`fits`)."""
    if not fits(taxonomy):
        return None
    folder = Path(folder)
    atomic_write_bytes(folder / DATASET_SPEC, to_yaml(dataset_spec(taxonomy)).encode())
    atomic_write_bytes(folder / EVAL_SPEC, to_yaml(eval_spec(taxonomy)).encode())
    return {"dataset": DATASET_SPEC, "eval": EVAL_SPEC}


# --- our labels in the toolkit's ids ---------------------------------------------------------------------------


def _part_lut(taxonomy: Taxonomy, foreign: int) -> np.ndarray:
    """A 256 x 256 lookup ``[semantic id, global part id] -> toolkit pid``: a class's own parts 1..n, part 0
    stays 0, any other part of a class with parts is ``foreign``; every pixel of a class without parts 0."""
    lut = np.zeros((256, 256), np.uint8)
    for c, gids in taxonomy.parts_of.items():
        if not gids:
            continue
        lut[c, 1:] = foreign
        for k, gid in enumerate(gids, start=1):
            lut[c, gid] = k
    return lut


def toolkit_part_ids(labels: LabelMap, taxonomy: Taxonomy, foreign: int = IGNORE_LABEL) -> np.ndarray:
    """The part channel in the toolkit's per-class pids, from our global part ids: for a pixel of class c,
    c's own part k is pid k (1..n in c's list), part 0 is 0, and a part that is not c's (another class's, or
    255 "unknown") is ``foreign``: 255 by default, the toolkit's unknown part, what the B channel of a
    prediction PNG for ``eval_PartPQ.py`` holds (module docstring); 0 for ground truth (:func:`toolkit_uids`).
    Pixels of classes without parts are 0."""
    s = np.asarray(labels.semantic, np.int64).clip(0, 255)
    p = np.asarray(labels.part, np.int64).clip(0, 255)
    return _part_lut(taxonomy, foreign)[s, p]


def toolkit_prediction(labels: LabelMap, taxonomy: Taxonomy) -> np.ndarray:
    """An H x W x 3 uint8 prediction in the toolkit's 3-channel format (sid, iid, per-class pid)."""
    return np.stack([labels.semantic, labels.instance, toolkit_part_ids(labels, taxonomy)], -1).astype(np.uint8)


def toolkit_uids(labels: LabelMap, taxonomy: Taxonomy) -> np.ndarray:
    """The toolkit's ground-truth uids of a label map (int32): ``sid`` for stuff and void, ``sid * 1000 + iid``
    for a thing pixel without a part (or with a part that is not its class's), ``sid * 100000 + iid * 100 +
    pid`` with one of its class's parts (``pid`` per class)."""
    s = np.asarray(labels.semantic, np.int64)
    i = np.asarray(labels.instance, np.int64)
    p = toolkit_part_ids(labels, taxonomy, foreign=0).astype(np.int64)  # a uid holds pids 0..99 only
    return np.where(i == 0, s, np.where(p == 0, s * 1000 + i, s * 100_000 + i * 100 + p)).astype(np.int32)


# --- files for the toolkit's eval_PartPQ.py -------------------------------------------------------------------


def write_toolkit_inputs(out: str | Path, taxonomy: Taxonomy, ground_truth: dict[str, LabelMap],
                         predictions: dict[str, LabelMap] | None = None) -> dict[str, Path]:
    """What ``python -m panoptic_parts.evaluation.eval_PartPQ EVALSPEC GT PRED IMAGES_JSON`` reads, for
    labels keyed by an image name (fixed width, e.g. ``img_00003``: the toolkit finds files by substring):
    ``out/gt/<name>.tif`` (:func:`toolkit_uids`, 32-bit), ``out/pred/<name>.png`` (:func:`toolkit_prediction`)
    and ``out/images.json`` (``{"images": [{"id": name}]}``). Returns the three paths (``pred`` even when no
    predictions are given, for a caller that writes them later)."""
    out = Path(out)
    gt_dir, pred_dir = out / "gt", out / "pred"
    for d in (gt_dir, pred_dir):
        d.mkdir(parents=True, exist_ok=True)
    names = sorted(ground_truth)
    for k, a in enumerate(names):
        if any(a in b for b in names[k + 1:]) or any(a in b for b in names[:k]):
            raise ValueError(f"image name {a!r} is part of another name: the toolkit would mix them up")
    for name in names:
        _save_atomic(Image.fromarray(toolkit_uids(ground_truth[name], taxonomy)), gt_dir / f"{name}.tif")
    for name, labels in (predictions or {}).items():
        _save_atomic(Image.fromarray(toolkit_prediction(labels, taxonomy)), pred_dir / f"{name}.png")
    write_json(out / "images.json", {"images": [{"id": name} for name in names]})
    return {"gt": gt_dir, "pred": pred_dir, "images": out / "images.json"}


def _save_atomic(image, path: Path) -> None:
    import io as _io

    buf = _io.BytesIO()
    image.save(buf, format="TIFF" if path.suffix == ".tif" else "PNG")
    atomic_write_bytes(path, buf.getvalue())
