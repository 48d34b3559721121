"""Capture speed: frames per second of ``monitorgen capture`` and, in the same run, of a bare MuJoCo render
loop of the same frames (goal: capture / bare >= 0.8).

The bare loop is what any MuJoCo capture must do for these frames and nothing else: for each pose of the
capture just made, set the same joint angles and object poses, then per frame upload a screen texture and
render + read the RGB image, plus the same depth and segmentation renders, with a plain
``mujoco.Renderer``. The capture adds everything else: IK and placement, texture generation, camera
realism, ground-truth composition, PNG encoding and the atomic writes, the manifest.

``python -m benchmarks capture`` (``BENCH_CAPTURE_POSES``, ``BENCH_CAPTURE_SIZE`` override the defaults).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import monitorgen  # noqa: F401  (MUJOCO_GL before mujoco)
import mujoco
import numpy as np

from benchmarks.results import write_results
from monitorgen.capture import run_capture
from monitorgen.config import CaptureConfig, SceneConfig
from monitorgen.realism import RealismConfig
from monitorgen.render import SceneRenderer
from monitorgen.scene import SceneDescription
from monitorgen.scene.builder import build_scene
from monitorgen.scene.objectset import load_object_set

POSES = int(os.environ.get("BENCH_CAPTURE_POSES", "6"))
SIZE = int(os.environ.get("BENCH_CAPTURE_SIZE", "480"))
TEXTURES = 4
REPEATS = 3


def _capture(out: Path, clean: bool, shadows: bool = True, workers: int = 1):
    if out.exists():
        shutil.rmtree(out)
    poses = []
    cfg = CaptureConfig(out=out, poses=POSES, textures=TEXTURES, size=SIZE, progress=False,
                        realism=RealismConfig(enabled=not clean), scene=SceneConfig(shadows=shadows),
                        workers=workers)
    summary = run_capture(cfg, on_pose=(lambda i, r: poses.append(r)) if workers == 1 else None)
    return summary, poses, cfg


def _bare_loop(cfg, poses) -> tuple[float, int]:
    """Seconds and RGB frames of the bare MuJoCo loop over the same poses (model built as the capture does)."""
    pool = load_object_set("default").train_pool()
    scene = build_scene(SceneDescription(pool=pool, texture_size=cfg.scene.texture_size,
                                         image_size=cfg.size))
    # SceneRenderer only to share the calibrated screen material; the loop below calls mujoco directly.
    helper = SceneRenderer(scene, cfg.size, cfg.size, shadows=cfg.scene.shadows)
    renderer = helper._renderer
    ctx = renderer._mjr_context
    model, data = scene.model, scene.make_data()
    rng = np.random.default_rng(0)
    textures = [rng.integers(0, 256, scene.screen.texture_shape, dtype=np.uint8) for _ in range(2 + TEXTURES)]
    adr, n = scene.screen.texture_adr, textures[0].size
    options = helper._options
    frames = 0
    t0 = time.perf_counter()
    for result in poses:
        scene.pose_scene(data, np.array(result.record["joint_angles"]), result.placements)
        helper.set_screen_emission(result.record["camera_settings"]["screen_emission"])
        renderer.update_scene(data, camera=scene.camera_id, scene_option=options[False])
        for tex in textures:
            model.tex_data[adr: adr + n] = tex.reshape(-1)
            mujoco.mjr_uploadTexture(model, ctx, scene.screen.texture_id)
            renderer.render()
            frames += 1
        renderer.enable_depth_rendering()
        renderer.render()
        renderer.enable_segmentation_rendering()
        renderer.render()
        if any(scene.pool[p.slot].has_parts for p in result.placements):
            renderer.update_scene(data, camera=scene.camera_id, scene_option=options[True])
            renderer.render()
        renderer.disable_segmentation_rendering()
    seconds = time.perf_counter() - t0
    helper.close()
    return seconds, frames


def main() -> None:
    tmp = Path(tempfile.mkdtemp(prefix="bench_capture_"))
    try:
        print(f"{POSES} poses x (blue + black + {TEXTURES} textured) at {SIZE} x {SIZE}, shadows + 4x MSAA, "
              f"LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS', 'default')}; medians of {REPEATS} runs; "
              f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs (a busy machine makes both loops noisy)")
        results: dict = {}
        for label, clean, shadows in (("realism on", False, True), ("--clean", True, True),
                                      ("--no-shadows", False, False)):
            capture_s, bare_s = [], []
            for _ in range(REPEATS):
                summary, poses, cfg = _capture(tmp / "cap", clean, shadows)
                capture_s.append(summary.seconds)
                seconds, frames = _bare_loop(dataclass_replace_shadows(cfg, shadows), poses)
                bare_s.append(seconds)
            frames = POSES * (2 + TEXTURES)
            c, b = statistics.median(capture_s), statistics.median(bare_s)
            print(f"  {label:13s} capture {frames / c:6.1f} RGB frames/s ({c / POSES * 1000:5.0f} ms/pose)   "
                  f"bare MuJoCo loop {frames / b:6.1f} frames/s   ratio {b / c:.2f}  (goal >= 0.8)")
            if label == "realism on":  # the default product path: bench.json's figures, and the mask's input
                ratios = [bs / cs for bs, cs in zip(bare_s, capture_s)]
                results.update(capture_fps=frames / c, bare_render_fps=frames / b,
                               capture_vs_bare_render=statistics.median(ratios), capture_ms_per_pose=1000 * c / POSES)
                results.update(_mask_figures(tmp / "cap"))
                print(f"  mask of that capture at {SIZE} x {SIZE}, one core (benchmarks.bench_mask.time_captures, "
                      f"fresh process): {results['mask_ms_per_pose']:.1f} ms/pose (slowest "
                      f"{results['mask_ms_slowest_pose']:.1f}; goal <= 15), peak RSS {results['mask_peak_rss_mb']:.0f} MB")
                print(f"  its I/O floor, reading + decoding the pose's blue and black frames (same process, between "
                      f"the mask runs): {results['mask_floor_ms_per_pose']:.1f} ms/pose; mask / floor "
                      f"{results['mask_vs_read_floor']:.2f} (goal <= 3)")
        # Processes instead of threads: N single-threaded renderers (LP_NUM_THREADS=1 each) against one.
        one, two = [], []
        for _ in range(REPEATS):
            one.append(_capture(tmp / "cap", False)[0].seconds)
            two.append(_capture(tmp / "cap", False, workers=2)[0].seconds)
        frames = POSES * (2 + TEXTURES)
        o, t = statistics.median(one), statistics.median(two)
        print(f"  --workers 2   capture {frames / t:6.1f} RGB frames/s vs {frames / o:6.1f} with one process: "
              f"x{o / t:.2f} (includes the workers' start-up, about 1 s)")
        results.update(capture_workers2_speedup=o / t, capture_poses=POSES, capture_size=SIZE,
                       load_average_1min=os.getloadavg()[0])
        write_results("capture", results)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _mask_figures(capture: Path) -> dict:
    """The mask room's own timing (benchmarks.bench_mask.time_captures: one core, median of 5 runs per pose)
    on ``capture``, in a fresh process (a renderer's threads in this one slow the mask down)."""
    code = ("import json, resource; from pathlib import Path; from benchmarks.bench_mask import time_captures; "
            f"m, w, f, r = time_captures([Path({str(capture)!r})], floor=True); "
            "print(json.dumps([m, w, f, r, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    median, worst, floor, ratio, rss = json.loads(out.stdout.strip().splitlines()[-1])
    return {"mask_ms_per_pose": 1000 * median, "mask_ms_slowest_pose": 1000 * worst, "mask_peak_rss_mb": rss,
            "mask_floor_ms_per_pose": 1000 * floor, "mask_vs_read_floor": ratio}


def dataclass_replace_shadows(cfg, shadows: bool):
    return dataclasses.replace(cfg, scene=dataclasses.replace(cfg.scene, shadows=shadows))


if __name__ == "__main__":
    main()
