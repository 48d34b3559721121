"""The training engine on a real tiny dataset: exact resume after a stop, make train's config, torchrun (gloo), bad inputs."""

import csv
import json
import os
import pickletools
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner

from model.engine.ema import WeightEMA
from model.engine.loop import train
from model.engine.optim import lr_factor
from model.export import checkpoint
from monitorgen.cli import main

ROOT = Path(__file__).resolve().parent.parent
TINY_NET = ["model.input_size=64", "model.pretrained=false", "model.fpn_channels=16", "model.head_channels=16",
            "model.mask_head_channels=16", "model.box_representation_size=32", "model.group_norm_groups=4"]
TINY = TINY_NET + ["batch_size=1", "epochs=2", "warmup_steps=1", "log_every_steps=1", "val_max_images=1"]

pytestmark = pytest.mark.usefixtures("torch_one_thread")


def weights(run: Path) -> dict:
    return torch.load(run / "checkpoint_last.pt", weights_only=True)["state_dict"]


def train_rows(run: Path) -> list[dict]:
    with open(run / "log.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k.startswith("loss") or k in ("step", "epoch", "lr")}
                for r in csv.DictReader(f) if r["kind"] == "train"]


@pytest.fixture(scope="module")
def tiny_run(tiny_dataset, tmp_path_factory) -> Path:
    """An uninterrupted tiny run: 2 train images, batch 1, 2 epochs = 4 steps (read-only)."""
    run = tmp_path_factory.mktemp("engine") / "run"
    # One thread, as the tests that compare with it (torch_one_thread is function-scoped and would only apply
    # after this module fixture): another thread count rounds the convolutions differently.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        train(tiny_dataset, run, None, TINY, progress=False)
    finally:
        torch.set_num_threads(threads)
    return run


def test_stop_and_resume_gives_the_uninterrupted_weights(tiny_dataset, tiny_run, tmp_path):
    run = tmp_path / "run"
    # "Kill" after step 3 (past an epoch's end and its validation, mid-epoch 2), then resume to the end.
    r1 = train(tiny_dataset, run, None, TINY + ["max_steps=3"], progress=False)
    assert not r1["complete"] and r1["step"] == 3
    r2 = train(tiny_dataset, run, None, TINY, resume=True, progress=False)
    assert r2["complete"] and r2["step"] == 4 and r2["epoch"] == 2
    a, b = weights(tiny_run), weights(run)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert train_rows(run) == train_rows(tiny_run) and len(train_rows(run)) == 4  # the same loss curve
    sa = torch.load(tiny_run / "checkpoint_last.pt", weights_only=True)["extra"]["optimizer"]["state"]
    sb = torch.load(run / "checkpoint_last.pt", weights_only=True)["extra"]["optimizer"]["state"]
    assert all(torch.equal(sa[k]["exp_avg"], sb[k]["exp_avg"]) for k in sa)


def test_run_folder_contents(tiny_run):
    for name in ("checkpoint_last.pt", "checkpoint_best.pt", "config.toml", "log.csv", "val_scores.json"):
        assert (tiny_run / name).is_file(), name
    net = checkpoint.load(tiny_run / "checkpoint_best.pt")  # the model.export.checkpoint format, weights_only
    assert net.config.fpn_channels == 16
    extra = torch.load(tiny_run / "checkpoint_last.pt", weights_only=True)["extra"]
    assert {"optimizer", "scheduler", "scaler", "rng", "train_config", "state"} <= set(extra)
    assert set(extra["rng"]) >= {"python", "numpy", "torch"} and extra["state"]["epoch"] == 2
    scores = json.loads((tiny_run / "val_scores.json").read_text())
    assert scores["complete"] and {"PartPQ", "PQ", "mIoU", "iou_seal"} <= set(scores["last"])
    with open(tiny_run / "log.csv", newline="") as f:
        kinds = [r["kind"] for r in csv.DictReader(f)]
    assert kinds.count("val") == 2 and kinds.count("train") == 4


def pickled_globals(path: Path) -> set[str]:
    """Every class or function a torch checkpoint's pickle names, as ``module.name``."""
    with zipfile.ZipFile(path) as z:
        data = z.read(next(n for n in z.namelist() if n.endswith("/data.pkl")))
    names, strings = set(), []
    for op, arg, _ in pickletools.genops(data):
        if op.name == "GLOBAL":
            names.add(arg.replace(" ", "."))
        elif op.name == "STACK_GLOBAL":
            names.add(".".join(strings[-2:]))
        if isinstance(arg, str):
            strings.append(arg)
    return names


def test_checkpoints_name_no_module_of_ours(tiny_run):
    """Both checkpoints of a run pickle only torch's tensor rebuilders and plain containers: no class is stored by
    its module path, so moving or renaming a module of model/ or monitorgen/ never breaks a saved run."""
    for name in ("checkpoint_last.pt", "checkpoint_best.pt"):
        names = pickled_globals(tiny_run / name)
        assert names and all(n.startswith(("torch.", "collections.OrderedDict")) for n in names), (name, names)
        assert not any(n.startswith(("model.", "monitorgen.")) for n in names)


def test_lr_schedule_warms_up_then_decays():
    f = [lr_factor(s, 100, 10, 0.02) for s in range(101)]
    assert f[0] == pytest.approx(0.1) and f[10] == pytest.approx(1.0) and f[100] == pytest.approx(0.02)
    assert all(a <= b for a, b in zip(f[:10], f[1:11])) and all(a >= b for a, b in zip(f[10:], f[11:]))


def test_make_train_config_trains_a_few_steps(tiny_dataset, tmp_path):
    run = tmp_path / "run"
    args = ["train", "--dataset", str(tiny_dataset), "--out", str(run), "--config", str(ROOT / "configs/default.toml"),
            "--set", "model.input_size=64", "--set", "batch_size=1", "--set", "max_steps=2", "--no-progress"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    assert "step 2" in result.output and "PartPQ" in result.output
    stored = (run / "config.toml").read_text()
    assert "pretrained = true" in stored and "input_size = 64" in stored
    assert checkpoint.load(run / "checkpoint_best.pt").config.input_size == 64


def test_torchrun_two_processes_gloo(tiny_dataset, tmp_path):
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2", "-m", "monitorgen.cli",
           "train", "--dataset", str(tiny_dataset), "--out", str(run), "--no-progress",
           *sum((["--set", s] for s in TINY + ["max_steps=2", "device=cpu"]), [])]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    extra = torch.load(run / "checkpoint_last.pt", weights_only=True)["extra"]
    assert extra["world_size"] == 2 and extra["state"]["step"] == 2
    assert extra["state"]["images"] == 4  # 2 processes x batch 1 x 2 steps
    assert p.stdout.count("images/s") == 1  # rank 0 alone reports


def _one_line_error(args, out: Path):
    before = sorted((p.relative_to(out), p.stat().st_mtime_ns) for p in out.rglob("*")) if out.exists() else None
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.output
    after = sorted((p.relative_to(out), p.stat().st_mtime_ns) for p in out.rglob("*")) if out.exists() else None
    assert before == after  # nothing written
    return lines[0]


def test_bad_inputs_are_one_line_errors(tiny_dataset, tiny_run, tmp_path):
    out = tmp_path / "run"
    base = ["train", "--out", str(out), "--no-progress"]
    assert "no such dataset folder" in _one_line_error(base + ["--dataset", str(tmp_path / "nope")], out)
    (tmp_path / "plain").mkdir()
    assert "not a dataset" in _one_line_error(base + ["--dataset", str(tmp_path / "plain")], out)
    empty = tmp_path / "empty_train"
    shutil.copytree(tiny_dataset, empty)
    meta = json.loads((empty / "dataset.json").read_text())
    meta["images"] = [im | {"split": "val"} for im in meta["images"]]
    (empty / "dataset.json").write_text(json.dumps(meta))
    assert "train split is empty" in _one_line_error(base + ["--dataset", str(empty)], out)
    bad = tmp_path / "bad.toml"
    bad.write_text("epochs = 2\nlearning_rate = 0.1\n")
    assert "unknown config field 'learning_rate'" in _one_line_error(
        base + ["--dataset", str(tiny_dataset), "--config", str(bad)], out)
    bad.write_text("[model]\nfpn_channels = \"wide\"\n")
    assert "model.fpn_channels: expected an integer" in _one_line_error(
        base + ["--dataset", str(tiny_dataset), "--config", str(bad)], out)
    # An existing run: without --resume, and with a config of another network.
    run = tmp_path / "existing"
    shutil.copytree(tiny_run, run)
    args = ["train", "--dataset", str(tiny_dataset), "--out", str(run), "--no-progress"]
    assert "--resume" in _one_line_error(args + [*sum((["--set", s] for s in TINY), [])], run)
    other = [s.replace("fpn_channels=16", "fpn_channels=24") for s in TINY]
    msg = _one_line_error(args + ["--resume", *sum((["--set", s] for s in other), [])], run)
    assert "another architecture" in msg and "fpn_channels" in msg
    (run / "checkpoint_last.pt").write_bytes(b"not a checkpoint")
    assert "not an EfficientPPS checkpoint" in _one_line_error(args + ["--resume"], run)
    assert not out.exists()


def _synthetic_dataset(folder: Path, taxonomy, n_train: int = 2, n_val: int = 1) -> Path:
    """A dataset in the mask's format (images, labels, dataset.json with its taxonomy) of synthetic scenes."""
    import numpy as np

    from model.synthetic import synthetic_scene
    from monitorgen.formats.dataset import taxonomy_header
    from monitorgen.io import write_image, write_json

    rng = np.random.default_rng(0)
    records = []
    for i in range(n_train + n_val):
        image, labels = synthetic_scene(rng, 64, 64, taxonomy=taxonomy)
        write_image(folder / "images" / f"p{i}.png", (image.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8))
        labels.write(folder / "labels" / f"p{i}.png")
        records.append({"file": f"images/p{i}.png", "label": f"labels/p{i}.png", "pose": f"p{i}", "frame": 0,
                        "split": "train" if i < n_train else "val"})
    write_json(folder / "dataset.json", {"format": "monitorgen-dataset", "version": 1, **taxonomy_header(taxonomy),
                                         "images": records})
    return folder


def test_a_dataset_of_other_classes_sizes_the_network_and_a_run_refuses_to_resume_on_others(tmp_path):
    from monitorgen.taxonomy import Taxonomy, default_taxonomy

    other = Taxonomy(("floor", "wall"), ("vial", "swab", "syringe"),
                     (("vial", ("body", "cap")), ("syringe", ("barrel", "plunger", "cap"))), "other")
    data = _synthetic_dataset(tmp_path / "other", other)
    run = tmp_path / "run"
    scores = train(data, run, None, TINY, progress=False)
    assert scores["complete"] and "PartPQ_syringe" in scores["last"] and "iou_plunger" in scores["last"]
    with open(run / "log.csv", newline="") as f:
        header = next(csv.reader(f))
    # "cap" belongs to two classes: its val columns carry the full name; "body" is unique and stays short
    assert {"val_iou_vial_cap", "val_iou_syringe_cap", "val_iou_body", "val_PartPQ_swab"} <= set(header)
    assert "val_iou_seal" not in header
    for name in ("checkpoint_best.pt", "checkpoint_last.pt"):
        net = checkpoint.load(run / name)
        assert net.taxonomy == other and net.semantic_head.num_classes == 6
    assert checkpoint.read(run / "checkpoint_last.pt")["config"]["num_part_classes"] == 6
    default = _synthetic_dataset(tmp_path / "default", default_taxonomy())
    args = ["train", "--dataset", str(default), "--out", str(run), "--resume", "--no-progress"]
    msg = _one_line_error(args, run)
    assert "trained on other classes" in msg and "floor, wall" in msg


def test_weight_average_is_validated_and_saved_and_resumes_exactly(tiny_dataset, tmp_path):
    ema = TINY + ["ema_decay=0.5", "ema_tau_steps=1"]
    whole, part = tmp_path / "whole", tmp_path / "part"
    train(tiny_dataset, whole, None, ema, progress=False)
    train(tiny_dataset, part, None, ema + ["max_steps=3"], progress=False)
    train(tiny_dataset, part, None, ema, resume=True, progress=False)
    last = torch.load(whole / "checkpoint_last.pt", weights_only=True)
    average, own = last["extra"]["ema"], last["state_dict"]
    resumed = torch.load(part / "checkpoint_last.pt", weights_only=True)["extra"]["ema"]
    assert all(torch.equal(average[k], resumed[k]) for k in average)  # exact resume of the average
    moved = [k for k in own if own[k].is_floating_point() and not torch.equal(own[k], average[k])]
    assert moved  # the average is not the last step's weights
    best = torch.load(whole / "checkpoint_best.pt", weights_only=True)
    assert best["extra"]["weights"] == "ema"
    if best["extra"]["step"] == last["extra"]["step"]:  # the best is the last epoch: it holds the average
        assert all(torch.equal(best["state_dict"][k], average[k]) for k in moved)


def test_weight_average_follows_its_formula():
    net = torch.nn.Linear(2, 1)
    ema = WeightEMA(net, decay=0.9, tau_steps=2.0)
    start = net.weight.detach().clone()
    with torch.no_grad():
        net.weight.add_(1.0)
    ema.update(1)
    d = 0.9 * (1 - torch.exp(torch.tensor(-0.5))).item()
    assert torch.allclose(ema.average["weight"], d * start + (1 - d) * (start + 1.0))
    with ema.applied():
        assert torch.equal(net.weight, ema.average["weight"])
    assert torch.equal(net.weight, start + 1.0)
