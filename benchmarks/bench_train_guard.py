"""The training guard: 30 steps of ``make train``'s config on two small datasets, each loss curve against its
last accepted one, so that a silent change to what the network learns is seen the day it is made.

``python -m benchmarks train_guard`` (in ``make bench``) or ``python -m benchmarks.bench_train_guard [--accept]``.

* **reference**: the frozen dataset committed in ``benchmarks/reference/dataset`` (auto-labels of
  :data:`CAPTURE`, made once with ``--make-reference``). No code change alters it, so its curve moves only
  when the training code (reader, augmentation, targets, network, losses, optimiser, engine) does.
* **fresh**: the same capture and ``monitorgen mask`` made by today's code in a temporary folder each run (the
  CLI in subprocesses, as ``make train`` runs them). Its curve moves with the training code and with the
  capture and the labels; the share of label pixels that differ from the frozen reference says which.

Each run is ``model.engine.loop.train`` with ``configs/default.toml`` and :data:`OVERRIDES` (30 steps, a log row
per step, one validation image) at 2 torch threads, pretrained backbone as in the config; the curve is the
per-step total and named losses of the run's ``log.csv``. Verdict per curve: ``same`` (every value within
:data:`TOLERANCE` of the accepted one), ``moved`` (with the first step that differs and the largest
difference) or ``no reference``. ``--accept`` rewrites ``benchmarks/reference/train_guard.json`` (atomically)
with this run's curves: how a developer accepts an intended change. The accepted file names the machine and
the torch version it was made with: another CPU or torch may move a curve by a few 1e-4 with no code change.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import hashlib
import math
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from model.data import items, read_meta
from model.engine.log import LOSS_NAMES
from model.engine.loop import train
from monitorgen.errors import MonitorgenError
from monitorgen.io import read_image, read_json, write_json

from benchmarks.results import write_results

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CONFIG = ROOT / "configs" / "default.toml"
REFERENCE = ROOT / "benchmarks" / "reference"
REFERENCE_DATASET = REFERENCE / "dataset"
ACCEPTED = REFERENCE / "train_guard.json"
CAPTURE = ("--poses", "5", "--textures", "4", "--size", "128", "--seed", "3")
"""The guard's capture: 5 poses x 4 textures, 16 train + 4 val images (mask's default split). 128 px keeps the
frozen copy under 1 MB; the network scales every image to 320 px (:data:`OVERRIDES`: half the cost of
``make train``'s 480 px step, and the same training code), so the guard stays a few minutes."""
OVERRIDES = ("max_steps=30", "log_every_steps=1", "val_max_images=1", "model.input_size=320")
THREADS = 2
TOLERANCE = 1e-4
CURVE_KEYS = ("loss", *LOSS_NAMES)
KEPT = ("dataset.json", "images", "labels")
"""What the frozen copy keeps of a mask output: what ``model.data.TrainSet`` and ``EvalSet`` read."""
FORMAT = "monitorgen-train-guard"


# --- datasets -------------------------------------------------------------------------------------------


def _monitorgen(*args: str) -> None:
    """One ``monitorgen`` command in a fresh process; its last error line as a MonitorgenError on failure."""
    done = subprocess.run([sys.executable, "-m", "monitorgen.cli", *args], capture_output=True, text=True)
    if done.returncode != 0:
        lines = [line for line in (done.stderr or done.stdout).splitlines() if line.strip()]
        raise MonitorgenError(f"monitorgen {args[0]} failed (exit status {done.returncode}): "
                              f"{lines[-1] if lines else 'no output'}")


def make_dataset(out: Path, work: Path) -> Path:
    """The guard's capture (into ``work``) and its auto-labels (into ``out``), by today's code."""
    capture = work / "capture"
    _monitorgen("capture", "--out", str(capture), *CAPTURE)
    _monitorgen("mask", str(capture), "--out", str(out), "--no-quality")
    return out


def freeze(dataset: Path) -> None:
    """Cut a mask output down to :data:`KEPT`; its dataset.json names only files that stay (a frozen copy)."""
    for p in dataset.iterdir():
        if p.name not in KEPT:
            shutil.rmtree(p) if p.is_dir() else p.unlink()
    meta = read_meta(dataset)
    meta["capture"] = "monitorgen capture " + " ".join(CAPTURE) + " (not kept)"
    meta.pop("panoptic_parts_specs", None)
    for im in meta["images"]:
        for key in ("panoptic", "matte"):
            im.pop(key, None)
    write_json(dataset / "dataset.json", meta)


def _pixels(dataset: Path) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(image file, RGB image, RGB label) of every train and val item, in dataset.json's order."""
    meta = read_meta(dataset)
    return [(it.image.name, read_image(it.image), read_image(it.label))
            for split in ("train", "val") for it in items(dataset, split, meta)]


def data_digest(dataset: Path) -> str:
    """sha256 over the decoded pixels of every image and label (PNG encoder versions do not move it)."""
    h = hashlib.sha256()
    for name, image, label in _pixels(dataset):
        h.update(name.encode())
        h.update(np.ascontiguousarray(image).tobytes())
        h.update(np.ascontiguousarray(label).tobytes())
    return h.hexdigest()


def label_change(fresh: Path, frozen: Path) -> dict:
    """How far today's capture and labels are from the frozen ones: shares of differing pixels (None when
    the two datasets do not hold the same image files)."""
    a, b = _pixels(fresh), _pixels(frozen)
    if [n for n, _, _ in a] != [n for n, _, _ in b] or any(x[1].shape != y[1].shape for x, y in zip(a, b)):
        return {"image_pixels_changed": None, "label_pixels_changed": None}
    total = sum(im.shape[0] * im.shape[1] for _, im, _ in a)
    images = sum(int(np.any(x[1] != y[1], axis=2).sum()) for x, y in zip(a, b))
    labels = sum(int(np.any(x[2] != y[2], axis=2).sum()) for x, y in zip(a, b))
    return {"image_pixels_changed": images / total, "label_pixels_changed": labels / total}


# --- curves ---------------------------------------------------------------------------------------------


def _number(text: str | None) -> float | None:
    """A log.csv cell as a float; None for an empty cell and for a non-finite loss (JSON has no NaN)."""
    if text is None or text == "":
        return None
    v = float(text)
    return v if math.isfinite(v) else None


def read_curve(log_csv: Path) -> list[dict]:
    """The train rows of a run's log.csv: ``{"step": n, "loss": ..., "loss_semantic": ..., ...}`` by step."""
    with open(log_csv, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("kind") == "train"]
    return sorted(({"step": int(r["step"]), **{k: _number(r.get(k)) for k in CURVE_KEYS if k in r}} for r in rows),
                  key=lambda r: r["step"])


def train_curve(dataset: Path, run: Path) -> list[dict]:
    """30 steps of make train's config on ``dataset`` (a new run in ``run``): the per-step losses."""
    train(dataset, run, DEFAULT_CONFIG, OVERRIDES, progress=False)
    return read_curve(run / "log.csv")


_ABSENT = object()


def _difference(a, b) -> float:
    """|a - b|; 0 when both are None (both non-finite), infinite when one is absent, None or NaN."""
    if a is None and b is None:
        return 0.0
    if a is _ABSENT or b is _ABSENT or a is None or b is None:
        return math.inf
    d = abs(float(a) - float(b))
    return d if not math.isnan(d) else math.inf


def compare(curve: list[dict], accepted: list[dict] | None, tolerance: float = TOLERANCE) -> dict:
    """The verdict of one curve against its accepted one (module docstring).

    ``moved`` carries ``first_step`` (the first step at which some value differs by more than ``tolerance``)
    and ``largest_difference`` with its step and loss name; a step, a loss or a finite value present on one
    side only (a loss gone NaN) counts as a difference without size (``largest_difference`` None, ``missing``
    True)."""
    if accepted is None:
        return {"verdict": "no reference"}
    first, largest, where = None, 0.0, None
    for i in range(max(len(curve), len(accepted))):
        row = curve[i] if i < len(curve) else {}
        old = accepted[i] if i < len(accepted) else {}
        step = row.get("step", old.get("step"))
        keys = ["step", *sorted((set(row) | set(old)) - {"step"})]
        for key in keys:
            d = _difference(row.get(key, _ABSENT), old.get(key, _ABSENT))
            if d > tolerance and first is None:
                first = step
            if d > largest:
                largest, where = d, (step, key)
    if first is None:
        return {"verdict": "same", "largest_difference": largest}
    out = {"verdict": "moved", "first_step": first, "largest_difference": None if math.isinf(largest) else largest,
           "largest_at_step": where[0], "largest_in": where[1]}
    if math.isinf(largest):
        out["missing"] = True
    return out


# --- accepted curves ------------------------------------------------------------------------------------


def machine() -> dict:
    """What a curve depends on besides the code: the CPU model, torch and numpy, the thread count."""
    cpu = platform.processor() or ""
    try:
        cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                    if line.startswith("model name")), cpu)
    except OSError:
        pass
    return {"cpu": cpu, "torch": torch.__version__, "numpy": np.__version__, "python": platform.python_version(),
            "threads": THREADS}


def load_accepted(path: Path) -> dict | None:
    """The accepted curves file, or None where there is none; a file of another format is one clear line."""
    if not path.is_file():
        return None
    doc = read_json(path)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or not isinstance(doc.get("curves"), dict):
        raise MonitorgenError(f"{path}: not a training guard file (format {FORMAT!r}); remove it or run --accept")
    return doc


def accept(path: Path, curves: dict[str, dict]) -> None:
    """Write ``curves`` as the accepted ones (atomically: a killed run leaves the old file whole)."""
    write_json(path, {
        "format": FORMAT, "version": 1,
        "accepted": datetime.datetime.now().isoformat(timespec="seconds"),
        "config": str(DEFAULT_CONFIG.relative_to(ROOT)), "overrides": list(OVERRIDES), "tolerance": TOLERANCE,
        "capture": list(CAPTURE), "machine": machine(),
        "curves": {name: {"data_sha256": c.get("data_sha256"), "steps": c["steps"]} for name, c in curves.items()},
    })


def guard(curves: dict[str, dict], accepted_path: Path, do_accept: bool = False) -> dict:
    """Compare each of ``curves`` (name -> ``{"steps": [...], "data_sha256": ...}``) with the accepted file;
    with ``do_accept`` then write them as the new accepted curves. Returns the results (verdicts before
    accepting): ``verdict`` over all (``moved`` if any moved, ``same`` if all are same, else
    ``no reference``) and ``curves_moved`` (None when no curve had an accepted one)."""
    doc = load_accepted(accepted_path)
    old = (doc or {}).get("curves", {})
    results: dict = {"curves": {}}
    for name, c in curves.items():
        ref = old.get(name)
        r = compare(c["steps"], None if ref is None else ref.get("steps"))
        if ref is not None:
            r["data_same"] = ref.get("data_sha256") == c.get("data_sha256")
        last = c["steps"][-1] if c["steps"] else {}
        results["curves"][name] = {**r, "steps": len(c["steps"]), "final_loss": last.get("loss")}
    verdicts = [r["verdict"] for r in results["curves"].values()]
    judged = [v for v in verdicts if v != "no reference"]
    if "moved" in verdicts:
        results["verdict"] = "moved"
    else:
        results["verdict"] = "same" if verdicts and all(v == "same" for v in verdicts) else "no reference"
    results["curves_moved"] = sum(v == "moved" for v in judged) if judged else None
    if doc is not None:
        results["accepted"] = doc.get("accepted")
        results["accepted_on_this_machine"] = doc.get("machine") == machine()
    if do_accept:
        accept(accepted_path, curves)
        results["accepted_now"] = True
    return results


# --- the run --------------------------------------------------------------------------------------------


def run_curves(work: Path) -> tuple[dict[str, dict], dict, dict]:
    """Both curves (reference, fresh), the fresh data's distance from the frozen data, seconds per part."""
    if not (REFERENCE_DATASET / "dataset.json").is_file():
        raise MonitorgenError(f"{REFERENCE_DATASET}: the frozen reference dataset is missing "
                              "(python -m benchmarks.bench_train_guard --make-reference writes it)")
    seconds, curves = {}, {}
    t0 = time.perf_counter()
    fresh = make_dataset(work / "fresh", work)
    seconds["fresh_labels"] = round(time.perf_counter() - t0, 1)
    for name, dataset in (("reference", REFERENCE_DATASET), ("fresh", fresh)):
        t0 = time.perf_counter()
        curves[name] = {"data_sha256": data_digest(dataset), "steps": train_curve(dataset, work / f"run_{name}")}
        seconds[f"train_{name}"] = round(time.perf_counter() - t0, 1)
    return curves, label_change(fresh, REFERENCE_DATASET), seconds


def _print(results: dict) -> None:
    for name, r in results["curves"].items():
        line = f"{name:10s} {r['verdict']:12s} {r['steps']} steps, final loss {r['final_loss']}"
        if r["verdict"] == "same":
            line += f", largest difference {r['largest_difference']:.2g}"
        elif r["verdict"] == "moved":
            size = "missing" if r.get("missing") else f"{r['largest_difference']:.4g}"
            line += (f" from step {r['first_step']}, largest difference {size} "
                     f"({r['largest_in']} at step {r['largest_at_step']})")
        if "data_same" in r:
            line += "" if r["data_same"] else "; its data differ from the accepted run's"
        print(line)
    if results.get("accepted_on_this_machine") is False:
        print("note: the accepted curves were made on another CPU or torch version (train_guard.json 'machine')")
    print(f"train guard: {results['verdict']}" + (" (now accepted)" if results.get("accepted_now") else ""))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--accept", action="store_true",
                   help="write this run's curves to benchmarks/reference/train_guard.json")
    p.add_argument("--make-reference", action="store_true",
                   help="(re)make the frozen dataset benchmarks/reference/dataset and stop")
    args = p.parse_args(argv)
    torch.set_num_threads(THREADS)
    try:
        with tempfile.TemporaryDirectory(prefix="train_guard_") as tmp:
            if args.make_reference:
                shutil.rmtree(REFERENCE_DATASET, ignore_errors=True)
                freeze(make_dataset(REFERENCE_DATASET, Path(tmp)))
                print(f"wrote {REFERENCE_DATASET} ({data_digest(REFERENCE_DATASET)[:12]})")
                return 0
            curves, change, seconds = run_curves(Path(tmp))
        results = guard(curves, ACCEPTED, args.accept)
    except MonitorgenError as e:
        print(f"Error: {e}", file=sys.stderr)
        return 1
    results.update({"fresh_vs_reference": change, "seconds": seconds, "overrides": list(OVERRIDES),
                    "threads": THREADS, "tolerance": TOLERANCE})
    _print(results)
    print(f"fresh data vs the frozen reference: {change}")
    write_results("train_guard", results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
