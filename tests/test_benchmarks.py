"""make bench's own logic: ratios of interleaved rounds, bench.json's headline figures and goals, the mask's I/O floor,
the training peers' steps and their targets."""

import json
import math
from types import SimpleNamespace

import pytest
import torch

import benchmarks.__main__ as bench_main
from benchmarks.bench_mask import time_captures
from benchmarks.bench_peers import ratio
from benchmarks.bench_train_peers import (EfficientPPSStep, changed_fraction, failures, maskrcnn_step, maskrcnn_targets,
                                          thing_classes, trainable, yolo_batch)
from benchmarks.results import write_results
from benchmarks.bench_train_profile import DEFAULT_CONFIG, DEFAULT_VARIANTS, Step, _parse_variant, batch_from, split_overrides
from benchmarks.timing import rounds
from benchmarks import bench_train_guard as guard_mod
from model.train_config import load_config


def test_ratio_is_the_median_of_per_round_ratios_and_none_without_a_peer():
    times = {"a": [10.0, 30.0, 12.0], "b": [5.0, 10.0, 4.0]}
    assert ratio(times, "a", "b") == 3.0  # per round 2, 3, 3; the ratio of medians would be 12 / 5
    assert ratio(times, "a", "missing") is None


def test_rounds_time_every_function_once_per_round():
    calls = []
    times = rounds({"x": lambda: calls.append("x"), "y": lambda: calls.append("y")}, 3, warmup=1)
    assert calls == ["x", "y"] * 4 and [len(v) for v in times.values()] == [3, 3]
    assert all(t >= 0 for v in times.values() for t in v)


def test_bench_json_carries_the_peer_and_floor_ratios_with_their_goals(tmp_path, capsys):
    (tmp_path / "peers.json").write_text(json.dumps({"full_vs_yolo11n_seg": 0.9, "full_vs_backbone": 1.8,
                                                     "efficientpps_ms_480": 150.0}))
    (tmp_path / "capture.json").write_text(json.dumps({"mask_vs_read_floor": 2.5, "capture_vs_bare_render": 0.7}))
    started = {"cpus": 2, "load_average_start": [1.0, 1.0, 1.0]}
    bench = bench_main.collect(tmp_path, started)
    f = bench["figures"]
    assert (f["full_vs_yolo11n_seg"], f["full_vs_backbone"], f["mask_vs_read_floor"]) == (0.9, 1.8, 2.5)
    assert f["yolo11n_seg_ms_480"] is None  # a figure its module did not write stays empty
    bench_main.print_table(bench)
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines() if line.strip()}
    assert lines["full_vs_yolo11n_seg"].endswith("met") and lines["full_vs_backbone"].endswith("MISSED")
    assert lines["mask_vs_read_floor"].endswith("met") and lines["capture_vs_bare_render"].endswith("MISSED")


def test_a_modules_results_reach_bench_json_through_bench_results(tmp_path, monkeypatch):
    monkeypatch.delenv("BENCH_RESULTS", raising=False)
    assert write_results("peers", {"full_vs_backbone": 1.2}) is None  # run alone: it only prints
    monkeypatch.setenv("BENCH_RESULTS", str(tmp_path / "bench"))
    assert write_results("peers", {"full_vs_backbone": 1.2}) == tmp_path / "bench" / "peers.json"
    assert json.loads((tmp_path / "bench" / "peers.json").read_text()) == {"full_vs_backbone": 1.2}
    bench = bench_main.collect(tmp_path / "bench", {"cpus": 2, "load_average_start": [1.0, 1.0, 1.0]})
    assert bench["figures"]["full_vs_backbone"] == 1.2


def test_mask_floor_is_timed_per_pose_on_a_real_capture(tmp_path):
    from monitorgen.capture import run_capture
    from monitorgen.config import CaptureConfig

    cap = tmp_path / "cap"
    run_capture(CaptureConfig(out=cap, poses=2, textures=1, size=96, seed=3, progress=False))
    median, slowest, floor, mask_vs_floor = time_captures([cap], repeats=2, floor=True)
    assert 0 < median <= slowest and floor > 0 and math.isfinite(mask_vs_floor)
    assert mask_vs_floor > 1  # the 8 mask steps cost more than reading and decoding their two frames
    assert len(time_captures([cap], repeats=1)) == 2  # without floor: (median, slowest), as bench_capture had it


def test_training_peers_steps_train_on_the_batchs_instances_at_a_tiny_size():
    config = load_config(DEFAULT_CONFIG, ["model.input_size=64", "batch_size=1", "model.pretrained=false"])
    images, targets, taxonomy, _ = batch_from(config, None)
    things = thing_classes(taxonomy)
    # Mask R-CNN samples fewer RoIs than its 512 per image here: the same step and targets in a fraction of the time.
    # YOLO11n-seg's step needs ultralytics, outside the test extra: bench_train_peers checks it in make bench.
    steps = {"efficientpps": EfficientPPSStep(config, images, targets, taxonomy),
             "maskrcnn_r50_fpn": maskrcnn_step(images, targets, things, box_batch_size_per_image=64,
                                               rpn_post_nms_top_n_train=200)}
    changed = {}
    for name, step in steps.items():
        before = trainable(step.model)
        step()
        changed[name] = changed_fraction(before, step.model)
        assert math.isfinite(step.loss) and step.loss > 0, name
        assert changed[name] > 0.9, name
    assert failures(steps, changed) == []
    assert len(failures({"x": SimpleNamespace(loss=math.nan)}, {"x": 0.2})) == 2  # a NaN loss, a frozen network


def test_peer_targets_keep_each_instance_with_its_class_box_and_mask():
    masks = torch.zeros(2, 16, 16, dtype=torch.uint8)
    masks[0, 0:4, 0:4] = 1  # a small instance of class 4
    masks[1, 8:16, 4:12] = 1  # a larger one of class 2
    target = {"boxes": torch.tensor([[0.0, 0.0, 4.0, 4.0], [4.0, 8.0, 12.0, 16.0]]), "labels": torch.tensor([4, 2]),
              "masks": masks}
    yolo = yolo_batch([torch.rand(3, 16, 16)], [target], (2, 3, 4))
    assert yolo["img"].shape == (1, 3, 16, 16) and yolo["batch_idx"].tolist() == [0.0, 0.0]
    assert yolo["cls"].ravel().tolist() == [0.0, 2.0]  # the larger first, classes numbered among the things
    assert torch.allclose(yolo["bboxes"], torch.tensor([[0.5, 0.75, 0.5, 0.5], [0.125, 0.125, 0.25, 0.25]]))
    assert yolo["masks"].shape == (1, 4, 4)  # a quarter of the size, instance i marked i + 1
    assert yolo["masks"][0, 3, 2] == 1 and yolo["masks"][0, 0, 0] == 2 and (yolo["masks"] > 0).sum() == 5
    rcnn = maskrcnn_targets([target], (2, 3, 4))[0]
    assert rcnn["labels"].tolist() == [3, 1] and torch.equal(rcnn["boxes"], target["boxes"])  # 0 is background
    assert torch.equal(rcnn["masks"], masks)


def test_bench_json_carries_the_training_step_ratios(tmp_path, capsys):
    (tmp_path / "train_peers.json").write_text(json.dumps({"train_step_vs_yolo11n_seg": 1.7,
                                                           "train_step_vs_maskrcnn_r50_fpn": 0.4}))
    bench = bench_main.collect(tmp_path, {"cpus": 2, "load_average_start": [1.0, 1.0, 1.0]})
    assert bench["figures"]["train_step_vs_maskrcnn_r50_fpn"] == 0.4
    bench_main.print_table(bench)
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines() if line.strip()}
    assert lines["train_step_vs_yolo11n_seg"].endswith("MISSED")


def test_train_profile_variants_parse_run_former_paths_and_reject_unknown_ones():
    for text in DEFAULT_VARIANTS:  # every default variant is a known bench key or a real config field
        config_overrides, _ = split_overrides(_parse_variant(text)[1])
        load_config(DEFAULT_CONFIG, config_overrides)
    config_overrides, bench = split_overrides(["model.box_batch_size_per_image=64", "bench.legacy=losses+heads"])
    assert config_overrides == ["model.box_batch_size_per_image=64"] and bench == {"bench.legacy": "losses+heads"}
    assert load_config(DEFAULT_CONFIG, config_overrides).model.box_batch_size_per_image == 64
    for bad in ("bench.legacy=losses+fast", "bench.legacy=", "bench.optimizer=slow"):
        with pytest.raises(SystemExit):
            split_overrides([bad])
    config = load_config(DEFAULT_CONFIG, ["batch_size=1", "model.input_size=64", "model.pretrained=false"])
    images, targets, taxonomy, _ = batch_from(config, None)
    step = Step(config, images, targets, taxonomy, {"bench.legacy": "activations"})
    assert step() > 0
    trained = [m.inplace for s in step.net.backbone.stages for m in s.modules() if hasattr(m, "inplace")]
    assert trained and not any(trained)  # the former in-place ReLU6 only inside the step


def _curve(n=4, shift_at=None, by=0.0):
    """A handmade loss curve of ``n`` steps (every named loss), ``by`` added to loss_mask from step ``shift_at``."""
    rows = []
    for step in range(1, n + 1):
        row = {"step": step, **{k: 1.0 / (step + i) for i, k in enumerate(guard_mod.LOSS_NAMES)}}
        if shift_at is not None and step >= shift_at:
            row["loss_mask"] += by
        row["loss"] = sum(row[k] for k in guard_mod.LOSS_NAMES)
        rows.append(row)
    return rows


def test_train_guard_verdicts_same_moved_and_no_reference():
    assert guard_mod.compare(_curve(), None) == {"verdict": "no reference"}
    same = guard_mod.compare(_curve(shift_at=2, by=5e-5), _curve())
    assert same["verdict"] == "same" and 4e-5 < same["largest_difference"] < 6e-5  # within 1e-4
    moved = guard_mod.compare(_curve(shift_at=3, by=2e-3), _curve())
    assert moved["verdict"] == "moved" and moved["first_step"] == 3 and moved["largest_at_step"] == 3
    assert abs(moved["largest_difference"] - 2e-3) < 1e-9 and moved["largest_in"] in ("loss", "loss_mask")
    short = guard_mod.compare(_curve(n=3), _curve(n=4))  # a step missing: moved at that step, no size
    assert short["verdict"] == "moved" and short["first_step"] == 4 and short["missing"] is True
    nan = _curve()
    nan[1]["loss"] = float("nan")  # a NaN compares false with everything: must still count as moved
    assert guard_mod.compare(nan, _curve())["first_step"] == 2
    dropped = [{k: v for k, v in r.items() if k != "loss_part"} for r in _curve()]  # a loss no longer logged
    assert guard_mod.compare(dropped, _curve())["first_step"] == 1


def test_train_guard_reads_the_engines_log_csv_train_rows_by_step(tmp_path):
    from model.engine.log import Log, log_columns
    from monitorgen.taxonomy import default_taxonomy

    log = Log(tmp_path / "log.csv", None, log_columns(default_taxonomy()))
    for row in _curve(n=3):
        log.row(kind="train", epoch=1, elapsed_s=0.1, lr=1e-3, images_per_s=2.0, **row)
    log.row(kind="val", epoch=1, step=3, elapsed_s=0.2, val_PartPQ=12.0)
    log.close()
    curve = guard_mod.read_curve(tmp_path / "log.csv")
    assert [r["step"] for r in curve] == [1, 2, 3] and set(curve[0]) == {"step", *guard_mod.CURVE_KEYS}
    assert guard_mod.compare(curve, _curve(n=3))["verdict"] == "same"  # the log's 6 digits are within 1e-4


def test_train_guard_accept_writes_the_curves_that_the_next_run_finds_same(tmp_path):
    path = tmp_path / "train_guard.json"
    curves = {"reference": {"data_sha256": "a", "steps": _curve()}, "fresh": {"data_sha256": "b", "steps": _curve()}}
    first = guard_mod.guard(curves, path)
    assert first["verdict"] == "no reference" and first["curves_moved"] is None and not path.exists()
    assert guard_mod.guard(curves, path, do_accept=True)["accepted_now"] and path.is_file()
    again = guard_mod.guard(curves, path)
    assert again["verdict"] == "same" and again["curves_moved"] == 0 and again["accepted_on_this_machine"]
    changed = {**curves, "fresh": {"data_sha256": "c", "steps": _curve(shift_at=2, by=0.01)}}
    r = guard_mod.guard(changed, path)
    assert r["verdict"] == "moved" and r["curves_moved"] == 1 and r["curves"]["reference"]["verdict"] == "same"
    assert r["curves"]["fresh"]["first_step"] == 2 and r["curves"]["fresh"]["data_same"] is False
    bench = bench_main.collect(_results_dir(tmp_path, r), {"cpus": 2, "load_average_start": [1.0, 1.0, 1.0]})
    assert bench["figures"]["train_guard_curves_moved"] == 1


def _results_dir(tmp_path, results):
    folder = tmp_path / "bench"
    folder.mkdir()
    (folder / "train_guard.json").write_text(json.dumps(results))
    return folder


def test_train_guard_accept_is_atomic_a_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    import monitorgen.io

    path = tmp_path / "train_guard.json"
    guard_mod.accept(path, {"reference": {"data_sha256": "a", "steps": _curve()}})
    before = path.read_bytes()

    def killed(*args):
        raise KeyboardInterrupt  # the run killed between writing the new file and moving it into place

    monkeypatch.setattr(monitorgen.io.os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        guard_mod.guard({"reference": {"data_sha256": "a", "steps": _curve(by=1.0, shift_at=1)}}, path, do_accept=True)
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["train_guard.json"]
    foreign = tmp_path / "other.json"
    foreign.write_text('{"format": "something else"}')
    with pytest.raises(guard_mod.MonitorgenError, match="not a training guard file"):
        guard_mod.load_accepted(foreign)


def test_train_guard_reference_dataset_is_small_and_what_the_reader_trains_on():
    from model.data import EvalSet, TrainSet

    root = guard_mod.REFERENCE_DATASET
    files = [p for p in root.rglob("*") if p.is_file()]
    assert sum(p.stat().st_size for p in files) < 1_000_000
    assert {p.relative_to(root).parts[0] for p in files} == set(guard_mod.KEPT)
    assert len(TrainSet(root)) == 16 and len(EvalSet(root, "val")) == 4
    if guard_mod.ACCEPTED.is_file():  # the frozen data are the data the accepted reference curve was trained on
        accepted = json.loads(guard_mod.ACCEPTED.read_text())
        assert accepted["curves"]["reference"]["data_sha256"] == guard_mod.data_digest(root)
