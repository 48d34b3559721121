"""Run every benchmark module (or those named on the command line: ``python -m benchmarks capture``), then
print one table of the headline figures and write them to ``bench.json`` (``$BENCH_JSON``, default
``out/bench.json``).

Each module runs in a fresh process: a renderer's idle GL threads, a pinned CPU affinity, thread-pool and
allocator settings of one benchmark must not slow the next (measured: the mask pipeline took 27 ms per pose
after the capture benchmark in the same process, 18-19 ms alone). Modules that report figures write
``$BENCH_RESULTS/<name>.json`` (default ``out/bench/``); bench.json collects them, each ratio as measured
by its module against a baseline in the same run (capture vs the bare MuJoCo loop, ONNX vs torch).
"""

from __future__ import annotations

import datetime
import json
import os
import pkgutil
import platform
import subprocess
import sys
import time
from pathlib import Path

import benchmarks

# (key in bench.json, module results file, key there, goal text, test of the goal or None)
FIGURES = [
    ("capture_fps", "capture", "capture_fps", "", None),
    ("capture_vs_bare_render", "capture", "capture_vs_bare_render", ">= 0.8", lambda v: v >= 0.8),
    ("mask_ms_per_pose", "capture", "mask_ms_per_pose", "<= 15 ms (480 px, one core)", lambda v: v <= 15),
    ("mask_vs_read_floor", "capture", "mask_vs_read_floor", "<= 3 (its frames' read + decode)", lambda v: v <= 3),
    ("full_vs_yolo11n_seg", "peers", "full_vs_yolo11n_seg", "<= 1.0 (M_P output / YOLO11n-seg, 480)", lambda v: v <= 1.0),
    ("full_vs_backbone", "peers", "full_vs_backbone", "<= 1.5 (M_P output / bare backbone)", lambda v: v <= 1.5),
    ("full_all_fused_vs_backbone", "peers", "full_all_fused_vs_backbone", "(every detection fused)", None),
    ("efficientpps_ms_480", "peers", "efficientpps_ms_480", "", None),
    ("yolo11n_seg_ms_480", "peers", "yolo11n_seg_ms_480", "", None),
    ("maskrcnn_r50_fpn_ms_480", "peers", "maskrcnn_r50_fpn_ms_480", "", None),
    ("train_step_vs_yolo11n_seg", "train_peers", "train_step_vs_yolo11n_seg",
     "<= 1.0 (a training step, make train's 480 px, batch 4)", lambda v: v <= 1.0),
    ("train_step_vs_maskrcnn_r50_fpn", "train_peers", "train_step_vs_maskrcnn_r50_fpn", "", None),
    ("infer_hz_480_torch", "model", "infer_hz_480_torch", "", None),
    ("infer_hz_480_onnx", "model", "infer_hz_480_onnx", ">= 15 Hz (2 threads)", lambda v: v >= 15),
    ("onnx_speedup", "model", "onnx_speedup", "", None),
    ("train_images_per_s", "model", "train_images_per_s", "", None),
    ("train_step_s_default", "train_profile", "train_step_s", "(make train's step: 4 x 480 px, 2 threads)", None),
    ("train_speedup_freeze2", "train_profile", "train_step_speedup_freeze2", "(freeze_at=2 vs the default)", None),
    ("train_speedup_exact", "train_profile", "train_step_speedup_exact",
     "(the exact speed-ups vs their former paths)", None),
    ("train_guard_curves_moved", "train_guard", "curves_moved",
     "0 (30 steps: frozen data, fresh labels vs accepted)", lambda v: v == 0),
    ("params_millions", "model", "params_millions", "<= 8", lambda v: v <= 8),
    ("capture_peak_rss_mb", "scale", None, "flat in poses", None),
    ("mask_peak_rss_mb", "capture", "mask_peak_rss_mb", "", None),
    ("train_peak_rss_mb", "model", "train_peak_rss_mb", "", None),
    ("capture_time_per_pose_ratio_scale", "scale", "capture_time_ratio_last_vs_first", "~1 (flat)", None),
    ("mask_time_per_pose_ratio_scale", "scale", "mask_time_ratio_last_vs_first", "~1 (flat)", None),
]


def collect(results: Path, started: dict) -> dict:
    """bench.json: the headline figures (None where a module did not run), the machine, every module's file."""
    details = {}
    for f in sorted(results.glob("*.json")):
        try:
            details[f.stem] = json.loads(f.read_text())
        except json.JSONDecodeError:
            continue
    figures = {}
    for key, module, field, _, _ in FIGURES:
        d = details.get(module, {})
        if key == "capture_peak_rss_mb" and d:  # the largest capture of the ladder (fresh process, 96 px)
            rows = d["rows"]
            figures[key] = rows[max(rows, key=int)]["capture_peak_rss_mb"]
        else:
            figures[key] = d.get(field)
    return {"figures": figures, "machine": {**started, "load_average_end": list(os.getloadavg())},
            "details": details}


def print_table(bench: dict) -> None:
    print(f"\n{'figure':36s} {'value':>12s}  goal")
    for key, _, _, goal, test in FIGURES:
        v = bench["figures"].get(key)
        shown = "-" if v is None else f"{v:12.2f}"
        verdict = "" if v is None or test is None else ("  met" if test(v) else "  MISSED")
        print(f"{key:36s} {shown:>12s}  {goal}{verdict}")
    m = bench["machine"]
    print(f"machine: {m['cpus']} CPUs, load average {m['load_average_start'][0]:.1f} at start, "
          f"{m['load_average_end'][0]:.1f} at end (a shared machine: see each module's medians)")


def main(argv: list[str]) -> int:
    names = sorted(m.name for m in pkgutil.iter_modules(benchmarks.__path__) if m.name.startswith("bench_"))
    wanted = [n for n in names if not argv or n.removeprefix("bench_") in argv]
    unknown = set(argv) - {n.removeprefix("bench_") for n in names}
    if unknown:
        print(f"Error: no benchmark named {', '.join(sorted(unknown))}; known: "
              f"{', '.join(n.removeprefix('bench_') for n in names)}", file=sys.stderr)
        return 2
    results = Path(os.environ.setdefault("BENCH_RESULTS", "out/bench"))
    results.mkdir(parents=True, exist_ok=True)
    for name in wanted:  # a module not run this time leaves no stale figures behind
        (results / f"{name.removeprefix('bench_')}.json").unlink(missing_ok=True)
    started = {"date": datetime.datetime.now().isoformat(timespec="seconds"), "cpus": os.cpu_count(),
               "platform": platform.platform(), "python": platform.python_version(),
               "load_average_start": list(os.getloadavg()), "modules": [n.removeprefix("bench_") for n in wanted]}
    failed = False
    for name in wanted:
        print(f"\n=== {name.removeprefix('bench_')} ===", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.call([sys.executable, "-c", f"import benchmarks.{name} as b; b.main()"])
        print(f"({time.perf_counter() - t0:.0f} s)" + (f" exit status {rc}" if rc else ""), flush=True)
        failed = failed or rc != 0
    bench = collect(results, started)
    target = Path(os.environ.get("BENCH_JSON", "out/bench.json"))
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(bench, indent=1) + "\n")
    print_table(bench)
    print(f"wrote {target}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
