"""Mask pipeline speed: ms per pose at 480 x 480 on one core, k-means vs the histogram quantiser, and the
cost per textured frame; baseline in the same run: one 3 x 3 closing + findContours on the same frame."""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np

from benchmarks.timing import median_seconds


def main() -> None:
    cv2.setNumThreads(1)
    from monitorgen.io import read_image, read_json
    from monitorgen.mask.config import MaskConfig
    from monitorgen.mask.pipeline import Camera, PlacedObject, mask_pose
    from monitorgen.mask import steps

    with tempfile.TemporaryDirectory() as tmp:
        from monitorgen.capture import run_capture
        from monitorgen.config import CaptureConfig

        out = Path(tmp) / "cap"
        run_capture(CaptureConfig(out=out, poses=2, textures=4, size=480, seed=0, progress=False))
        pose = read_json(out / "manifest.json")["poses"][0]
        blue, black = read_image(out / pose["blue"]), read_image(out / pose["black"])
        placed = [PlacedObject.from_manifest(o) for o in pose["objects"]]
        camera = Camera.from_manifest(pose["camera"])
        n_frames = len(pose["textured"])

    def baseline():
        m = cv2.morphologyEx(blue, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        cv2.findContours((m[..., 2] < 128).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)

    half = cv2.resize(blue, (240, 240), interpolation=cv2.INTER_AREA)
    base = median_seconds(baseline, repeats=21)
    print(f"baseline (closing + findContours, 480x480): {base * 1e3:.2f} ms")
    for q in ("histogram", "kmeans"):
        cfg = MaskConfig(quantiser=q)
        t = median_seconds(lambda: mask_pose(blue, black, placed, camera, cfg, np.random.default_rng(0)), repeats=7)
        print(f"pipeline, {q:9s} quantiser: {t * 1e3:6.1f} ms/pose, {t * 1e3 / n_frames:5.1f} ms per textured "
              f"frame ({n_frames}/pose), {t / base:5.1f}x baseline")
        tq = median_seconds(lambda: steps.quantise_colours(blue, 8, np.random.default_rng(0), q), repeats=7)
        tq2 = median_seconds(lambda: steps.quantise_colours(half, 8, np.random.default_rng(0), q), repeats=7)
        print(f"  quantiser alone: {tq * 1e3:.1f} ms at 480 x 480, {tq2 * 1e3:.1f} ms at 240 x 240 "
              f"(what the pipeline runs, screen_scale 2)")
    a = steps.quantise_colours(blue, 8, np.random.default_rng(0), "kmeans")
    b = steps.quantise_colours(blue, 8, np.random.default_rng(0), "histogram")
    print(f"histogram vs k-means cluster-label agreement: {steps.label_agreement(a, b):.4f}")
