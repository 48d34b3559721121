"""The label goals on every capture: a sweep of fresh captures at several sizes.

    python -m benchmarks.label_sweep ROOT [--sizes 320 480 640] [--seeds 100 ... 107] [--poses 6]
        [--extra CAPTURE ...] [--mask-arg=--parts=FILE ...]

For every size and seed: ``monitorgen capture --out ROOT/cap/c<size>_s<seed> --poses P --textures 1 --size
<size> --seed <seed>`` (camera realism on; skipped when the capture is complete), ``monitorgen mask`` into
``ROOT/ds/c<size>_s<seed>`` (its default ``--seed 0``) and ``monitorgen quality``; every ``--extra`` capture
(e.g. make train's ``out/train/capture``, read only) is masked into ``ROOT/ds/<name>``. Writes
``ROOT/sweep.json`` and ``ROOT/sweep.md`` (one row per capture: class IoU, seal IoU, instances found /
visible, spurious, goals) and prints the table. Goals: every object class IoU >= 0.98, seal >= 0.95,
every instance found (``monitorgen.quality.GOALS``); with ``--without-poses`` every capture is also
labelled from the classes present alone (goals: objects >= 0.97, seal >= 0.90, every instance found with
its class). Each step is a subprocess of the command line, so
the sweep measures what a user gets. Re-running resumes: finished captures are not rendered again (the
datasets are rebuilt, masking is cheap). CPU-heavy: run it through ``tools/heavy.sh``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

from monitorgen.io import atomic_write_bytes, write_json

OBJECTS = ("transfusion_bag", "medical_bag", "bottle")
SEAL = "transfusion_bag_seal"
GOAL_OBJECT, GOAL_SEAL = 0.98, 0.95


def _cli(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "monitorgen.cli", *args], check=True, stdout=subprocess.DEVNULL)


def _complete(capture: Path, poses: int) -> bool:
    try:
        manifest = json.loads((capture / "manifest.json").read_text())
    except (OSError, ValueError):
        return False
    return len(manifest.get("poses", [])) >= poses


def measure(capture: Path, dataset: Path, mask_args: list[str]) -> dict:
    """Mask ``capture`` into a fresh ``dataset`` and return its quality row."""
    if dataset.exists():
        shutil.rmtree(dataset)
    _cli("mask", str(capture), "--out", str(dataset), *mask_args)
    q = json.loads((dataset / "quality.json").read_text())
    row = {"capture": str(capture), "poses": q["poses"]}
    for name in OBJECTS:
        row[name] = q["classes"].get(name, {}).get("iou")
    row["seal"] = q["parts"].get(SEAL, {}).get("iou")
    inst = q["instances"]
    row.update(found=inst["found"], visible=inst["visible"], spurious=inst["spurious"])
    objects_ok = all(row[n] is None or row[n] >= GOAL_OBJECT for n in OBJECTS)
    seal_ok = row["seal"] is None or row["seal"] >= GOAL_SEAL
    row["goals"] = objects_ok and seal_ok and inst["found"] == inst["visible"]
    row["worst_pose"] = q["worst_poses"][0] if q["worst_poses"] else None
    return row


def measure_without_poses(capture: Path) -> dict:
    """The same row for the path without placed poses: ``monitorgen.quality.evaluate_without_poses`` (each
    pose labelled from its classes alone, ``monitorgen mask --seed 0``'s generator)."""
    from monitorgen.quality import evaluate_without_poses

    q = evaluate_without_poses(capture, seed=0)
    row = {"capture": str(capture), "poses": q["poses"], "path": "without poses"}
    for name in OBJECTS:
        row[name] = q["classes"].get(name, {}).get("iou")
    row["seal"] = q["parts"].get(SEAL, {}).get("iou")
    inst = q["instances"]
    row.update(found=inst["found_with_class"], visible=inst["visible"], spurious=inst["spurious"],
               class_correct=q["class_correct"], goals=all(q["goals"].values()))
    return row


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.4f}"


def table(rows: list[dict]) -> str:
    lines = ["| capture | transfusion_bag | medical_bag | bottle | seal | instances | spurious | goals |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        def mark(v, goal):
            return _fmt(v) if v is None or v >= goal else f"**{_fmt(v)}**"
        go, gs = (0.97, 0.90) if r.get("path") == "without poses" else (GOAL_OBJECT, GOAL_SEAL)
        lines.append(f"| {r['name']} | " + " | ".join(mark(r[n], go) for n in OBJECTS)
                     + f" | {mark(r['seal'], gs)} | {r['found']}/{r['visible']} | {r['spurious']} | "
                     + ("met" if r["goals"] else "missed") + " |")
    for path in ("with poses", "without poses"):
        sel = [r for r in rows if r.get("path", "with poses") == path]
        if sel:
            lines.append(f"\n{path}: {sum(r['goals'] for r in sel)} of {len(sel)} captures meet every goal.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", type=Path)
    ap.add_argument("--sizes", type=int, nargs="+", default=[320, 480, 640])
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(100, 108)))
    ap.add_argument("--poses", type=int, default=6)
    ap.add_argument("--extra", type=Path, nargs="*", default=[], help="captures to mask as they are")
    ap.add_argument("--mask-arg", action="append", default=[], help="passed to monitorgen mask (repeatable)")
    ap.add_argument("--without-poses", action="store_true",
                    help="also label every capture from the classes present alone (monitorgen.mask.poseless); "
                         "its goals: objects >= 0.97, seal >= 0.90, every instance found with its class")
    args = ap.parse_args(argv)
    root = args.root
    rows = []
    jobs = [(f"c{size}_s{seed}", size, seed) for size in args.sizes for seed in args.seeds]
    jobs += [(p.name if p.name != "capture" else p.parent.name + "_capture", None, p) for p in args.extra]
    for i, (name, size, seed) in enumerate(jobs):
        t0 = time.time()
        if size is None:
            capture = seed
        else:
            capture = root / "cap" / name
            if not _complete(capture, args.poses):
                _cli("capture", "--out", str(capture), "--poses", str(args.poses), "--textures", "1",
                     "--size", str(size), "--seed", str(seed))
        row = measure(capture, root / "ds" / name, args.mask_arg)
        row["name"] = name
        rows.append(row)
        if args.without_poses:
            extra = measure_without_poses(capture)
            extra["name"] = name + " (no poses)"
            rows.append(extra)
            print(f"    without poses: objects {', '.join(_fmt(extra[n]) for n in OBJECTS)} seal "
                  f"{_fmt(extra['seal'])} {extra['found']}/{extra['visible']} (class-aware) spurious "
                  f"{extra['spurious']}", flush=True)
        print(f"[{i + 1}/{len(jobs)}] {name}: objects {', '.join(_fmt(row[n]) for n in OBJECTS)} seal "
              f"{_fmt(row['seal'])} {row['found']}/{row['visible']} {'met' if row['goals'] else 'MISSED'} "
              f"({time.time() - t0:.0f} s)", flush=True)
        write_json(root / "sweep.json", rows)
    md = table(rows)
    atomic_write_bytes(root / "sweep.md", (md + "\n").encode())
    print(md)
    return 0 if all(r["goals"] for r in rows) else 1  # every goal met on every capture


if __name__ == "__main__":
    raise SystemExit(main())
