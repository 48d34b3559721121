"""Linear cost: capture and mask 10, 30 and 100 poses (``BENCH_SCALE_POSES=10,100,1000`` for the long ladder)
at a small size; time per pose and peak memory must stay flat in the number of poses (nothing is held per
pose beyond the one in flight).

Each (step, N) runs in a fresh process, so its peak resident set (``resource.getrusage(RUSAGE_SELF)
.ru_maxrss``) is its own: interpreter, MuJoCo model, GL context, the pose in flight, plus whatever grows
with N (the manifest's records, the dataset's index). ``tracemalloc``'s peak of the Python heap (numpy
arrays included) is measured in a second, untimed run of the mask step only, as tracemalloc slows it.
Capture time per pose is the capture loop's (:class:`monitorgen.capture.CaptureSummary`, the GL start-up
excluded); mask time per pose is ``build_dataset``'s whole run (indexes included) over N.

``python -m benchmarks scale``; results also go to ``$BENCH_RESULTS/scale.json`` when set (``make bench``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.results import write_results

LADDER = tuple(int(n) for n in os.environ.get("BENCH_SCALE_POSES", "10,30,100").split(","))
SIZE = int(os.environ.get("BENCH_SCALE_SIZE", "96"))
TEXTURES = 1
SEED = 11  # not a seed any quality figure was tuned on; speed does not depend on it


def _cpu_s() -> float:
    """CPU seconds (user + system, all threads) of this process so far: unlike wall time, barely changed by
    other processes competing for the cores, so the per-pose comparison survives a busy machine."""
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _peak_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux


def child(step: str, poses: int, root: str) -> None:
    """One measurement in this (fresh) process; prints one JSON line."""
    root_path = Path(root)
    capture = root_path / f"cap_{poses}"
    if step == "capture":
        from monitorgen.capture import run_capture
        from monitorgen.config import CaptureConfig, SceneConfig

        cfg = CaptureConfig(out=capture, poses=poses, textures=TEXTURES, size=SIZE, seed=SEED, progress=False,
                            scene=SceneConfig(shadows=False))
        t0, c0 = time.perf_counter(), _cpu_s()
        summary = run_capture(cfg)
        wall, cpu = time.perf_counter() - t0, _cpu_s() - c0
        print(json.dumps({"seconds": summary.seconds, "wall": wall, "cpu": cpu, "peak_mb": _peak_mb()}))
    elif step in ("mask", "mask_tracemalloc"):
        from monitorgen.dataset import DatasetConfig, build_dataset

        out = root_path / f"ds_{poses}_{step}"
        if step == "mask_tracemalloc":
            import tracemalloc

            tracemalloc.start()
        t0, c0 = time.perf_counter(), _cpu_s()
        report = build_dataset(DatasetConfig(capture, out), progress=False)
        seconds, cpu = time.perf_counter() - t0, _cpu_s() - c0
        result = {"seconds": seconds, "cpu": cpu, "peak_mb": _peak_mb(), "labelled": report.done, "skipped": len(report.skipped)}
        if step == "mask_tracemalloc":
            result["tracemalloc_peak_mb"] = tracemalloc.get_traced_memory()[1] / 2**20
        shutil.rmtree(out)
        print(json.dumps(result))
    else:
        raise ValueError(step)


def _run(step: str, poses: int, root: Path) -> dict:
    code = f"import benchmarks.bench_scale as b; b.child({step!r}, {poses}, {str(root)!r})"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"{step} {poses}: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure(ladder=LADDER) -> dict:
    rows = {}
    tmp = Path(tempfile.mkdtemp(prefix="bench_scale_"))
    try:
        for n in ladder:
            c = _run("capture", n, tmp)
            m = _run("mask", n, tmp)
            t = _run("mask_tracemalloc", n, tmp)
            rows[n] = {
                "capture_ms_per_pose": 1000 * c["seconds"] / n, "capture_wall_s": c["wall"],
                "capture_cpu_ms_per_pose": 1000 * c["cpu"] / n, "mask_cpu_ms_per_pose": 1000 * m["cpu"] / n,
                "capture_peak_rss_mb": c["peak_mb"],
                "mask_ms_per_pose": 1000 * m["seconds"] / n, "mask_peak_rss_mb": m["peak_mb"],
                "mask_tracemalloc_peak_mb": t["tracemalloc_peak_mb"],
                "labelled": m["labelled"], "skipped": m["skipped"], "load_average_1min": os.getloadavg()[0],
                "capture_bytes_per_pose": sum(p.stat().st_size for p in (tmp / f"cap_{n}").rglob("*")
                                              if p.is_file()) / n,
            }
            shutil.rmtree(tmp / f"cap_{n}")
            print(f"  {n:5d} poses: capture {rows[n]['capture_ms_per_pose']:6.1f} ms/pose "
                  f"(CPU {rows[n]['capture_cpu_ms_per_pose']:6.1f}), peak RSS {c['peak_mb']:6.0f} MB | mask "
                  f"{rows[n]['mask_ms_per_pose']:6.1f} ms/pose (CPU {rows[n]['mask_cpu_ms_per_pose']:5.1f}), peak RSS "
                  f"{m['peak_mb']:6.0f} MB, Python heap peak {t['tracemalloc_peak_mb']:5.1f} MB "
                  f"({m['labelled']} labelled, {m['skipped']} skipped); load {os.getloadavg()[0]:.1f}", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    # Marginal CPU per pose between successive steps: start-up (model build, GL context) cancels out.
    for lo, hi in zip(ladder, ladder[1:]):
        for step in ("capture", "mask"):
            extra = rows[hi][f"{step}_cpu_ms_per_pose"] * hi - rows[lo][f"{step}_cpu_ms_per_pose"] * lo
            rows[hi][f"{step}_cpu_marginal_ms_per_pose"] = extra / (hi - lo)
        print(f"  poses {lo + 1}..{hi}: marginal CPU per pose capture {rows[hi]['capture_cpu_marginal_ms_per_pose']:.1f} ms, "
              f"mask {rows[hi]['mask_cpu_marginal_ms_per_pose']:.1f} ms")
    first, last = rows[ladder[0]], rows[ladder[-1]]
    summary = {
        "size": SIZE, "textures": TEXTURES, "shadows": False, "seed": SEED, "ladder": list(ladder),
        "rows": {str(n): r for n, r in rows.items()},
        "capture_time_ratio_last_vs_first": last["capture_ms_per_pose"] / first["capture_ms_per_pose"],
        "mask_time_ratio_last_vs_first": last["mask_ms_per_pose"] / first["mask_ms_per_pose"],
        "capture_cpu_ratio_last_vs_first": last["capture_cpu_ms_per_pose"] / first["capture_cpu_ms_per_pose"],
        "mask_cpu_ratio_last_vs_first": last["mask_cpu_ms_per_pose"] / first["mask_cpu_ms_per_pose"],
        "capture_rss_growth_mb": last["capture_peak_rss_mb"] - first["capture_peak_rss_mb"],
        "mask_rss_growth_mb": last["mask_peak_rss_mb"] - first["mask_peak_rss_mb"],
        "load_average_1min": os.getloadavg()[0],
    }
    return summary


def main() -> None:
    print(f"capture + mask at {SIZE} x {SIZE}, {TEXTURES} textured frame, no shadows, seed {SEED}; each step a "
          f"fresh process; ladder {LADDER}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    s = measure()
    print(f"  per-pose time, {LADDER[-1]} vs {LADDER[0]} poses: capture x{s['capture_time_ratio_last_vs_first']:.2f}, "
          f"mask x{s['mask_time_ratio_last_vs_first']:.2f}; CPU time per pose: capture "
          f"x{s['capture_cpu_ratio_last_vs_first']:.2f}, mask x{s['mask_cpu_ratio_last_vs_first']:.2f} (flat = 1); "
          f"peak RSS growth capture "
          f"{s['capture_rss_growth_mb']:+.0f} MB, mask {s['mask_rss_growth_mb']:+.0f} MB")
    write_results("scale", s)


if __name__ == "__main__":
    main()
