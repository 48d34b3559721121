"""monitorgen seeds: per-run figures from evaluate folders, grouped by config, with mean and range."""

import json

import numpy as np
from click.testing import CliRunner

from model.evaluation.seed_table import group_name, seed_table
from monitorgen.cli import main
from monitorgen.labels import LabelMap
from monitorgen.taxonomy import default_taxonomy


def _label(tax, boxes):
    """A 40 x 40 label map: each (class, instance, y0, y1, x0, x1, seal rows) box painted in."""
    m = LabelMap(np.zeros((40, 40), np.int64), np.zeros((40, 40), np.int64), np.zeros((40, 40), np.int64))
    for cls, inst, y0, y1, x0, x1, seal in boxes:
        cid = tax.class_id(cls)
        m.semantic[y0:y1, x0:x1], m.instance[y0:y1, x0:x1] = cid, inst
        if seal:
            m.part[y0:y0 + seal, x0:x1] = tax.part_id("transfusion_bag", "seal")
    return m


def _fixture(tmp_path, partpq_d1):
    tax = default_taxonomy()
    root = tmp_path / "testsets"
    (root / "D1" / "labels").mkdir(parents=True)
    (root / "testsets.json").write_text("{}")
    gt = _label(tax, [("transfusion_bag", 1, 0, 20, 0, 20, 4), ("bottle", 2, 25, 35, 25, 35, 0)])
    gt.write(root / "D1" / "labels" / "a.png")
    objects = [{"class": "transfusion_bag", "class_id": tax.class_id("transfusion_bag"), "instance": 1,
                "unseen": True, "visible_px": 400},
               {"class": "bottle", "class_id": tax.class_id("bottle"), "instance": 2, "unseen": True,
                "visible_px": 100}]
    meta = {"taxonomy": tax.to_dict(), "images": [
        {"file": "images/a.png", "label": "labels/a.png", "objects": objects}]}
    (root / "D1" / "dataset.json").write_text(json.dumps(meta))
    runs = []
    for seed, shift in ((0, 0), (1, 12)):  # seed 1's bag is shifted: IoU 8/32 < 0.5, the seal overlaps less
        ev = tmp_path / "seeds" / f"cfg_s{seed}" / "eval"
        (ev / "predictions" / "M_P" / "D1").mkdir(parents=True)
        _label(tax, [("transfusion_bag", 1, shift, 20 + shift, 0, 20, 4)]).write(ev / "predictions" / "M_P" / "D1" / "a.png")
        (ev / "results.json").write_text(json.dumps({"D1": {"M_P": {"PartPQ": {"total_paper": partpq_d1[seed]}}}}))
        runs.append(ev)
    return root, runs


def test_runs_are_scored_and_grouped_with_mean_and_range(tmp_path):
    root, runs = _fixture(tmp_path, {0: 60.0, 1: 70.0})
    assert group_name(runs[0]) == "cfg"
    groups, table = seed_table(runs, root)
    first, second = groups["cfg"]
    assert first.seal_iou == 1.0 and second.seal_iou == 0.0  # seed 1's seal rows lie 12 px off
    assert first.found == {"transfusion_bag": (1, 1), "bottle": (0, 1)}
    assert second.found["transfusion_bag"] == (0, 1)
    assert "| **cfg: mean (range) of 2** | 65.0 (60.0-70.0)" in table


def test_cli_prints_the_table_and_refuses_a_folder_that_is_not_an_evaluation(tmp_path):
    root, runs = _fixture(tmp_path, {0: 60.0, 1: 70.0})
    out = tmp_path / "table.md"
    r = CliRunner().invoke(main, ["seeds", *map(str, runs), "--testset", str(root), "--markdown", str(out)])
    assert r.exit_code == 0, r.output
    assert out.read_text() == r.output and "cfg_s1" in r.output
    r = CliRunner().invoke(main, ["seeds", str(tmp_path), "--testset", str(root)])
    assert r.exit_code != 0 and "no results.json" in r.output and "Traceback" not in r.output
