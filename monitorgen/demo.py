"""The demo (``make demo``): the whole chain on a small embedded default, on the CPU, in a few minutes.

    capture (8 poses)  -> contact sheet of one pose
    mask (the 8-step pipeline) -> label quality against the simulator -> preview sheet of the training set
    train (configs/demo.toml: 256 px, 20 epochs of the 24 train images in batches of 2, pretrained Lite0)
    test sets D1-D4 (3 images each at 256 px, the simulator's labels)
    evaluate: every fusion variant (M_B, M_C, M_T, M_P) on the test images, PartPQ / PQ, Figure-7 sheets

Owns only the orchestration; every stage is a call into the component's public function
(:func:`monitorgen.capture.run_capture`, :func:`monitorgen.dataset.build_dataset`,
:func:`monitorgen.quality.run_quality`, :func:`model.engine.loop.train`, :func:`monitorgen.testsets.run_testsets`,
:func:`monitorgen.evaluate.evaluate`), wrapped in a reusable step function here so later steps chain after them.
Every stage resumes: re-running the demo redoes nothing that is complete (the training is reused while its
config and dataset are unchanged, and trained anew when either changed). Same seed, same output on a CPU.
``make train`` (then ``make eval``) is the real run; see docs/demo.md for what this prints and writes.

    python -m monitorgen.demo --out out/demo
"""

from __future__ import annotations

import csv
import hashlib
import json
import resource
import shutil
import sys
import time
from pathlib import Path

import click
import cv2
import numpy as np
import torch

from model.engine.loop import train
from model.engine.run_folder import RunPaths, read_scores
from model.train_config import load_config

from .capture import run_capture
from .config import CaptureConfig
from .dataset import DatasetConfig, build_dataset
from .errors import MonitorgenError
from .evaluate import COLUMNS, EvaluateConfig, evaluate
from .io import read_image, read_json, write_image, write_json
from .labels import LabelMap, overlay
from .preview import write_preview
from .quality import format_table, run_quality
from .realism import RealismConfig
from .sheet import contact_sheet
from .testsets import TestSetsConfig, run_testsets

DEMO_POSES = 8
DEMO_TEXTURES = 4
DEMO_SIZE = 480
DEMO_CONFIG = Path(__file__).resolve().parent.parent / "configs" / "demo.toml"
DEMO_TEST_IMAGES = 3
DEMO_TEST_SIZE = 256
DEMO_PICTURES = 2
DEMO_THREADS = 1
"""torch threads of the demo's training: one. Its steps (256 px, batch 2) are small ops that a second OpenMP
thread spin-waits on: 2 threads took 505 CPU-s for 299 s of training on a fresh 2-core clone, where one
thread's whole demo is ~231 CPU-s; steps timed interleaved on a loaded 2-core machine: 1 thread 3.2 s and
1.5 CPU-s a step, 2 threads 16.8 s and 7.8 CPU-s."""


def demo_capture(out: Path, poses: int = DEMO_POSES, textures: int = DEMO_TEXTURES, size: int = DEMO_SIZE,
                 seed: int = 0, clean: bool = False, progress: bool = True) -> Path:
    """Capture ``poses`` poses into ``out`` (resumes if it is there already) and return ``out``."""
    cfg = CaptureConfig(out=out, poses=poses, textures=textures, size=size, seed=seed,
                        realism=RealismConfig(enabled=not clean), progress=progress)
    run_capture(cfg)
    return out


def pose_contact_sheet(capture: Path, path: Path, pose_index: int = 0, max_textured: int = 4) -> Path:
    """Write a contact sheet of one pose: blue, black, textured frames, then the ground truth overlays
    (semantic, instance, part on the blue frame) and the depth map. Returns ``path``."""
    manifest = read_json(capture / "manifest.json")
    pose = manifest["poses"][pose_index]
    blue = read_image(capture / pose["blue"])
    tiles = [(f"{pose['id']} blue", blue), ("black", read_image(capture / pose["black"]))]
    for rel, name in list(zip(pose["textured"], pose["textures"]))[:max_textured]:
        tiles.append((name.replace("generated:", "").split(":seed")[0], read_image(capture / rel)))
    gt = LabelMap.read(capture / pose["ground_truth"])
    for channel in ("semantic", "instance", "part"):
        tiles.append((f"ground truth: {channel}", overlay(blue, gt, channel, alpha=0.55)))
    depth = np.load(capture / pose["depth"])
    lo, hi = float(depth.min()), float(depth.max())
    depth8 = ((depth - lo) / max(hi - lo, 1e-6) * 255).astype(np.uint8)
    tiles.append((f"depth {lo:.2f}-{hi:.2f} m", cv2.applyColorMap(depth8, cv2.COLORMAP_VIRIDIS)[..., ::-1]))
    write_image(path, contact_sheet(tiles, columns=4, tile=300))
    return path


def demo_dataset(capture: Path, out: Path, progress: bool = True):
    """Auto-label ``capture`` into the training set ``out``; returns (mask report, quality report)."""
    report = build_dataset(DatasetConfig(capture, out), progress=progress)
    return report, run_quality(out)


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def demo_train(dataset: Path, run: Path, config_path: Path = DEMO_CONFIG, progress: bool = True) -> tuple[dict, bool]:
    """Train ``config_path`` on ``dataset`` into the run folder ``run`` with :func:`model.engine.loop.train`.

    Returns (the run's ``val_scores.json``, whether a finished run was reused). ``RUN.inputs.json`` beside the
    run folder records what it was trained from (the resolved config's TOML and the dataset.json's SHA-256):
    the same inputs and a finished run -> reused; an unfinished one -> resumed (``--resume``); other inputs ->
    the run folder is removed and trained anew (as ``make train`` does when its inputs changed).
    """
    config = load_config(config_path)  # one-line error for a bad file, before anything is written
    stamp = {"config": config.to_toml(), "dataset_json_sha256": _sha256(Path(dataset) / "dataset.json")}
    stamp_path = run.parent / f"{run.name}.inputs.json"
    paths = RunPaths(run)
    old = json.loads(stamp_path.read_text()) if stamp_path.is_file() else None
    if run.exists() and old != stamp:
        click.echo(f"{run}: trained from other inputs (config or dataset changed): training anew", err=True)
        shutil.rmtree(run)
    elif old == stamp and paths.scores.is_file():
        scores = read_scores(run)
        if scores.get("complete"):
            return scores, True
    write_json(stamp_path, stamp)
    return train(dataset, run, config_path, resume=True, progress=progress), False


def demo_testsets(out: Path, images: int = DEMO_TEST_IMAGES, size: int = DEMO_TEST_SIZE, seed: int = 0,
                  progress: bool = True):
    """The test sets D1-D4 with ``images`` images each at ``size`` px (:func:`monitorgen.testsets.run_testsets`;
    resumes). Returns its list of :class:`~monitorgen.testsets.SetSummary`."""
    return run_testsets(TestSetsConfig(out=out, images=images, size=size, seed=seed, progress=progress))


def demo_evaluate(testsets: Path, checkpoint: Path, out: Path, pictures: int = DEMO_PICTURES,
                  progress: bool = True) -> dict:
    """Every fusion variant of ``checkpoint`` on the test sets, PartPQ / PQ and the Figure-7 sheets
    (:func:`monitorgen.evaluate.evaluate`; reuses its stored predictions of the same checkpoint)."""
    return evaluate(EvaluateConfig(testset=testsets, out=out, checkpoint=checkpoint, pictures=pictures,
                                   progress=progress))


# --- what the demo prints ------------------------------------------------------------------------------


def _f(v, digits: int = 1) -> str:
    return "-" if v is None or v == "" else f"{float(v):.{digits}f}"


def format_training(run: Path, scores: dict, config_path: Path) -> str:
    """The training's summary: size, speed, and each validation's scores (from RUN/log.csv)."""
    c = load_config(config_path)
    lines = [f"training ({config_path.name}: {c.model.input_size} px, {c.epochs} epochs of batch {c.batch_size}, "
             f"{'pretrained ' if c.model.pretrained else ''}{c.model.backbone}): {scores['step']} steps, "
             f"{scores['images']} images in {scores['train_seconds']:.0f} s "
             f"({_f(scores['images_per_s'], 2)} images/s)",
             f"validation on {scores['val_images']} val images (fusion {scores['fusion']}):",
             f"{'epoch':>5} {'step':>5} {'PartPQ':>7} {'PQ':>6} {'mIoU':>6} {'seal IoU':>9} "
             f"{'instances matched %':>20}"]
    with open(Path(run) / "log.csv", newline="") as f:
        for r in csv.DictReader(f):
            if r["kind"] == "val":
                lines.append(f"{r['epoch']:>5} {r['step']:>5} {_f(r['val_PartPQ']):>7} {_f(r['val_PQ']):>6} "
                             f"{_f(r['val_mIoU']):>6} {_f(r['val_iou_seal']):>9} {_f(r['val_instances_recall']):>20}")
    best = scores.get("best") or {}
    lines.append(f"best ({scores['best_metric']}): epoch {scores['best_epoch']}, PartPQ {_f(best.get('PartPQ'))}, "
                 f"PQ {_f(best.get('PQ'))} -> {Path(run) / 'checkpoint_best.pt'}")
    return "\n".join(lines)


def format_results(results: dict, images: dict[str, int]) -> str:
    """Table 1's layout, compact: PartPQ per class and total, then PQ total, per test set and fusion variant."""
    head = f"{'set (images)':<12} {'variant':<7} " + " ".join(f"{c:>15}" for c in COLUMNS) + f" {'PQ total':>9}"
    lines = ["PartPQ (Table 1's layout) on the demo's test sets, every fusion variant:", head]
    for name, per in results.items():
        for k, (variant, r) in enumerate(per.items()):
            label = f"{name} ({images[name]})" if k == 0 else ""
            lines.append(f"{label:<12} {variant:<7} " + " ".join(f"{_f(r['PartPQ'][c]):>15}" for c in COLUMNS)
                         + f" {_f(r['PQ']['total']):>9}")
    return "\n".join(lines)


class Clock:
    """Wall and CPU seconds (this process's threads and its children) per stage, for the closing table."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, float, float]] = []
        self._wall, self._cpu = time.perf_counter(), self._cpu_now()

    @staticmethod
    def _cpu_now() -> float:
        s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime

    def lap(self, stage: str) -> float:
        wall, cpu = time.perf_counter(), self._cpu_now()
        self.rows.append((stage, wall - self._wall, cpu - self._cpu))
        self._wall, self._cpu = wall, cpu
        return self.rows[-1][1]

    def table(self) -> str:
        lines = [f"{'stage':<26} {'wall s':>8} {'CPU s':>8}"]
        lines += [f"{s:<26} {w:>8.1f} {c:>8.1f}" for s, w, c in self.rows]
        lines.append(f"{'total':<26} {sum(r[1] for r in self.rows):>8.1f} {sum(r[2] for r in self.rows):>8.1f}")
        return "\n".join(lines)


@click.command()
@click.option("--out", "out", type=click.Path(path_type=Path), default=Path("out/demo"), show_default=True,
              help="Folder for everything the demo writes.")
@click.option("--poses", type=int, default=DEMO_POSES, show_default=True)
@click.option("--textures", type=int, default=DEMO_TEXTURES, show_default=True)
@click.option("--size", type=int, default=DEMO_SIZE, show_default=True)
@click.option("--pose", "pose_index", type=int, default=0, show_default=True, help="Pose shown in the sheet.")
@click.option("--config", "config_path", type=click.Path(path_type=Path), default=DEMO_CONFIG,
              show_default="configs/demo.toml", help="The training config.")
@click.option("--test-images", type=int, default=DEMO_TEST_IMAGES, show_default=True, help="Images per test set.")
@click.option("--test-size", type=int, default=DEMO_TEST_SIZE, show_default=True, help="Test images' size (px).")
@click.option("--threads", type=click.IntRange(1, 64), default=DEMO_THREADS, show_default=True,
              help="torch threads for training and evaluation (docs/demo.md: one is faster for this small net).")
def main(out: Path, poses: int, textures: int, size: int, pose_index: int, config_path: Path, test_images: int,
         test_size: int, threads: int) -> None:
    """Capture a few poses, auto-label them, train the network for a few minutes, score it on D1-D4."""
    torch.set_num_threads(threads)  # whatever OMP_NUM_THREADS says (the Makefile exports 2 for make test)
    clock = Clock()
    try:
        load_config(config_path)  # bad arguments: one line before anything is written
        TestSetsConfig(out=out / "testsets", images=test_images, size=test_size).validate()
        capture = demo_capture(out / "capture", poses=poses, textures=textures, size=size)
        sheet = pose_contact_sheet(capture, out / "contact_sheet.png", pose_index)
        clock.lap("capture + contact sheet")
        dataset = out / "dataset"
        mask_report, quality = demo_dataset(capture, dataset)
        preview = write_preview(dataset, out / "dataset_preview.png")
        clock.lap("mask + quality + preview")
        click.echo("\nlabel quality of the auto-labels against the simulator's ground truth:")
        click.echo(format_table(quality))

        run = out / "run"
        scores, reused = demo_train(dataset, run, config_path)
        clock.lap("train" + (" (reused)" if reused else ""))
        click.echo(("\n(reused the finished run)\n" if reused else "\n") + format_training(run, scores, config_path))

        testsets = out / "testsets"
        summaries = demo_testsets(testsets, test_images, test_size)
        clock.lap("test sets D1-D4")
        evaluation = out / "eval"
        results = demo_evaluate(testsets, run / "checkpoint_best.pt", evaluation)
        clock.lap("predict + PartPQ")
    except MonitorgenError as e:
        click.echo(f"Error: {e}", err=True)
        sys.exit(e.exit_code)

    click.echo("\n" + format_results(results, {s.name: s.images_total for s in summaries}))
    click.echo(f"(percent; {test_images} images per set at {test_size} px with the simulator's exact labels; "
               f"the paper's figures beside ours: {evaluation / 'results.md'})")
    click.echo(f"\ncapture:         {capture}  ({poses} poses x {2 + textures} frames)")
    click.echo(f"contact sheet:   {sheet}")
    click.echo(f"dataset:         {dataset}  ({mask_report.images} images, {len(mask_report.skipped)} poses skipped)")
    click.echo(f"dataset preview: {preview}")
    click.echo(f"training run:    {run}  (checkpoint_best.pt, log.csv, val_scores.json)")
    click.echo(f"test sets:       {testsets}  ({', '.join(s.name for s in summaries)})")
    click.echo(f"evaluation:      {evaluation}  (results.md, results.json, "
               + ", ".join(p.name for p in sorted(evaluation.glob("figure7_*.jpg"))) + ")")
    click.echo("\n" + clock.table())
    click.echo("\nThis was the demo scale (8 poses, a few minutes of training, 3 test images a set). The real run: "
               "`make train` (40 poses, configs/default.toml at 480 px, <= 15 min), then `make eval` (D1-D4, "
               "50 images each at 480 px).")


if __name__ == "__main__":
    main()
