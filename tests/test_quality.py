"""``monitorgen quality``: the metrics on known answers, and the report on a real dataset."""

from __future__ import annotations

import shutil

import numpy as np
from click.testing import CliRunner

from monitorgen import labels as L
from monitorgen.cli import main
from monitorgen.io import read_json, write_json
from monitorgen.quality import boundary_f, evaluate, format_side_by_side, format_table, match_instances, run_quality


def _square(shift: int = 0, size: int = 64) -> np.ndarray:
    m = np.zeros((size, size), bool)
    m[16 + shift : 48 + shift, 16:48] = True
    return m


def test_boundary_f_is_one_within_tolerance_and_drops_beyond():
    assert boundary_f(_square(), _square()) == 1.0
    assert boundary_f(_square(1), _square(), tolerance=2) == 1.0
    # Shifted by 4 px, only the two vertical sides' pixels within 2 px of each other still match.
    f = boundary_f(_square(4), _square(), tolerance=2)
    assert 0.3 < f < 0.75
    assert boundary_f(np.zeros((8, 8), bool), np.zeros((8, 8), bool)) == 1.0


def test_match_instances_is_class_aware_at_iou_one_half():
    sem = np.zeros((20, 20), np.uint8)
    inst = np.zeros_like(sem)
    sem[2:8, 2:8], inst[2:8, 2:8] = L.BOTTLE, 1
    sem[10:18, 10:18], inst[10:18, 10:18] = L.MEDICAL_BAG, 2
    gt = L.LabelMap(sem, inst, np.zeros_like(sem))
    assert match_instances(gt, gt) == (2, 2, 0)
    wrong = L.LabelMap(np.where(sem == L.BOTTLE, L.TRANSFUSION_BAG, sem), inst, np.zeros_like(sem))
    assert match_instances(wrong, gt) == (2, 1, 1)


def test_perfect_labels_score_one(tiny_dataset, tiny_capture, tmp_path):
    # Replace the auto-labels by the ground truth itself: every IoU and F must be exactly 1.
    ds = tmp_path / "ds"
    shutil.copytree(tiny_dataset, ds)
    meta = read_json(ds / "dataset.json")
    manifest = read_json(tiny_capture / "manifest.json")
    gt = {p["id"]: p["ground_truth"] for p in manifest["poses"]}
    for im in meta["images"]:
        shutil.copy(tiny_capture / gt[im["pose"]], ds / im["label"])
    rep = evaluate(ds)
    assert all(c["iou"] in (None, 1.0) and c["boundary_f"] in (None, 1.0) for c in rep.classes.values())
    assert all(p["iou"] in (None, 1.0) for p in rep.parts.values())
    assert rep.instances["found"] == rep.instances["visible"] > 0 and rep.instances["spurious"] == 0
    assert all(rep.goals.values())


def test_report_on_the_auto_labels(tiny_dataset, tmp_path):
    ds = tmp_path / "ds"
    shutil.copytree(tiny_dataset, ds)
    rep = run_quality(ds)
    saved = read_json(ds / "quality.json")
    assert saved["classes"]["bottle"]["iou"] == rep.classes["bottle"]["iou"]
    thing_ious = [rep.classes[n]["iou"] for n in ("transfusion_bag", "medical_bag", "bottle")]
    assert all(v is None or 0.5 < v <= 1.0 for v in thing_ious)
    assert rep.instances["placed"] >= rep.instances["visible"] > 0
    result = CliRunner().invoke(main, ["quality", str(ds)])
    assert result.exit_code == 0 and "bound.F@2" in result.output and "transfusion_bag_seal" in result.output


def test_quality_of_a_folder_that_is_no_dataset(tmp_path):
    result = CliRunner().invoke(main, ["quality", str(tmp_path)])
    assert result.exit_code == 2 and "dataset.json" in result.output


def test_quality_without_poses_scores_the_capture_labelled_from_its_classes_alone(tiny_dataset, tmp_path):
    ds = tmp_path / "ds"
    shutil.copytree(tiny_dataset, ds)
    result = CliRunner().invoke(main, ["quality", str(ds), "--without-poses"])
    assert result.exit_code == 0, result.output
    alone = read_json(ds / "quality.json")["without_poses"]
    inst = alone["instances"]
    # the tiny capture's objects are found and classed from the outlines alone (class-aware matching)
    assert inst["visible"] > 0 and inst["found_with_class"] == inst["visible"] == inst["detected"]
    assert alone["class_correct"] == 1.0
    for name, c in alone["classes"].items():
        assert c["iou"] is None or c["iou"] > 0.9, name
    # the placed-pose report is unchanged by it, and both paths stand side by side, row by row
    rep = run_quality(ds)
    saved = read_json(ds / "quality.json")
    assert saved["classes"] == rep.classes and "labelled_by" not in saved
    lines = result.output.splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith("IoU "))
    assert lines[head].split() == ["IoU", "with", "poses", "without", "poses"]

    def row(label):
        line = next(line for line in lines[head:] if line.startswith(label + " "))
        return line[len(label):].split()

    assert row("bottle") == [f"{rep.classes['bottle']['iou']:.4f}", f"{alone['classes']['bottle']['iou']:.4f}"]
    assert row("objects (any class)") == [f"{rep.objects['iou']:.4f}", f"{alone['objects']['iou']:.4f}"]
    assert rep.objects["iou"] > 0.9 and alone["objects"]["iou"] > 0.9  # every thing pixel, whatever its class
    # the same instance rows for both paths, from the same counting
    i = rep.instances
    assert row("visible") == [str(i["visible"]), str(inst["visible"])] and i["visible"] == inst["visible"]
    assert row("found with their class") == [str(i["found"]), str(inst["found_with_class"])]
    assert row("detected, any class") == [str(i["detected"]), str(inst["detected"])]
    assert row("class right, of detected") == [f"{rep.class_correct:.4f}", f"{alone['class_correct']:.4f}"]
    assert row("spurious pieces") == [str(i["spurious"]), str(inst["spurious"])]
    ends = alone["ends"]
    assert row("ends by key / frame / opacity") == ["-", f"{ends['key']}", "/", f"{ends['frame']}", "/",
                                                    f"{ends['opacity']}"]
    assert row("ends undecided") == ["-", str(ends["none"])]


def test_quality_of_a_dataset_labelled_from_outlines_counts_its_path(tiny_capture, copy_capture, tmp_path):
    from monitorgen.dataset import DatasetConfig, build_dataset

    cap = copy_capture(tiny_capture)
    manifest = read_json(cap / "manifest.json")
    manifest["poses"][1]["objects"] = [{"class": o["class"]} for o in manifest["poses"][1]["objects"]]
    write_json(cap / "manifest.json", manifest)
    build_dataset(DatasetConfig(capture=cap, out=tmp_path / "ds"), progress=False)
    rep = run_quality(tmp_path / "ds", without_poses=True)
    assert rep.labelled_by == {"poses": 1, "outlines": 1}
    assert read_json(tmp_path / "ds" / "quality.json")["labelled_by"] == rep.labelled_by
    assert "1 labelled from their outlines, 1 with placed poses" in format_table(rep)
    assert "dataset" in format_side_by_side(rep).splitlines()[1]
    # every pose from its outlines: `mask`'s labels are the in-process path's, figure for figure
    manifest["poses"][0]["objects"] = [{"class": o["class"]} for o in manifest["poses"][0]["objects"]]
    write_json(cap / "manifest.json", manifest)
    build_dataset(DatasetConfig(capture=cap, out=tmp_path / "all"), progress=False)
    rep = run_quality(tmp_path / "all", without_poses=True)
    assert rep.labelled_by == {"poses": 0, "outlines": 2}
    assert "from outlines" in format_side_by_side(rep).splitlines()[1]
    assert {n: c["iou"] for n, c in rep.without_poses["classes"].items()} == \
        {n: rep.classes[n]["iou"] for n in rep.without_poses["classes"]}
    assert rep.instances["found"] == rep.without_poses["instances"]["found_with_class"] > 0


def test_labelling_again_uses_the_datasets_own_part_spec_or_says_it_is_gone(tiny_dataset):
    from monitorgen.errors import MonitorgenError
    from monitorgen.mask.spec import default_spec, packaged_spec
    from monitorgen.quality import dataset_mask_config

    meta = read_json(tiny_dataset / "dataset.json")
    assert dataset_mask_config(meta, "ds").parts.sha256 == default_spec().sha256
    bag_b = packaged_spec("bag_b")
    other = meta | {"part_spec": {"name": "bag_b", "source": "elsewhere/bag_b.toml", "sha256": bag_b.sha256},
                    "mask_config": meta["mask_config"] | {"clusters": 6}}
    config = dataset_mask_config(other, "ds")
    assert config.parts.sha256 == bag_b.sha256 and config.clusters == 6
    gone = meta | {"part_spec": {"name": "mine", "source": "/nowhere/mine.toml", "sha256": "0" * 64}}
    try:
        dataset_mask_config(gone, "ds/dataset.json")
    except MonitorgenError as e:
        assert "/nowhere/mine.toml" in str(e) and "\n" not in str(e)
    else:
        raise AssertionError("a lost part spec was taken for another")
