"""The Panoptic Parts toolkit's own PartPQ of predictions on a dataset or test set, from the specs written beside
it: ``python tools/toolkit_partpq.py TESTSET PREDICTIONS [--json OUT]``.

``TESTSET`` is a dataset folder (``monitorgen testsets`` or ``monitorgen mask`` output) with
``panoptic_parts_evalspec.yaml`` and ``panoptic_parts_datasetspec.yaml`` (:mod:`monitorgen.formats.panoptic_parts`;
for a set written before they were, the same specs are written from its taxonomy into the temporary folder);
``PREDICTIONS`` holds label PNGs in our format, the prediction of ``labels/X.png`` as ``X.png`` or
``labels/X.png`` (``monitorgen evaluate --predictions``' layout for one set). The toolkit runs as ``monitorgen
evaluate --official`` runs it, through the one runner (:mod:`model.evaluation.official`: the ground truth and the
predictions converted to the toolkit's files, its own spec classes reading our YAML, its own pairing, reader and
per-image PartPQ, its ``pq_average``). Prints PartPQ per class (percent; ``-`` for a class neither predicted nor in the ground truth)
and the means; with ``--json``, writes them. Reads only (besides a temporary folder and ``--json``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from model.evaluation.official import set_specs, toolkit_scores
from monitorgen.errors import MonitorgenError
from monitorgen.formats.dataset import dataset_taxonomy, read_dataset
from monitorgen.io import write_json
from monitorgen.labels import LabelMap


def toolkit_partpq(testset: Path, predictions: Path) -> dict:
    """``{"images": n, "classes": {name: PartPQ % or None}, "PartPQ": mean %, "PartPQ_parts": ...,
    "PartPQ_noparts": ...}`` (a group's mean None where it has no class seen)."""
    testset, predictions = Path(testset).resolve(), Path(predictions).resolve()
    meta = read_dataset(testset)
    tax = dataset_taxonomy(meta, str(testset / "dataset.json"))
    gts, preds = {}, {}
    for im in meta["images"]:
        name = Path(im["label"]).stem
        cands = [predictions / f"{name}.png", predictions / "labels" / f"{name}.png"]
        pred = next((p for p in cands if p.is_file()), None)
        if pred is None:
            raise MonitorgenError(f"{cands[0]}: no prediction for {testset / im['label']}")
        gts[name], preds[name] = LabelMap.read(testset / im["label"]), LabelMap.read(pred)
    if not gts:
        raise MonitorgenError(f"{testset}: no images")
    with set_specs(testset, tax) as (specs, _):
        return toolkit_scores(tax, specs, gts, preds)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("testset", type=Path)
    parser.add_argument("predictions", type=Path)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    try:
        result = toolkit_partpq(args.testset, args.predictions)
    except MonitorgenError as e:
        print(f"Error: {e}", file=sys.stderr)
        return 2
    print(f"Panoptic Parts toolkit PartPQ over {result['images']} images of {args.testset}")
    for name, v in result["classes"].items():
        print(f"  {name:<24}{'-' if v is None else f'{v:.1f}':>7}")
    groups = ", ".join(f"{k.removeprefix('PartPQ_')} {v:.1f}" for k, v in result.items()
                       if k.startswith("PartPQ_") and v is not None)
    mean = "-" if result["PartPQ"] is None else f"{result['PartPQ']:.1f}"
    print(f"  {'mean':<24}{mean:>7}" + (f"  ({groups})" if groups else ""))
    if args.json:
        write_json(args.json, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
