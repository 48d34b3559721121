"""Texture generation and camera realism speed, single-threaded, against baselines measured in the same run.

- Generated textures: median ms per 512 x 512 texture, per family group (periodic, noise, cellular, drawn)
  and over all 47 families, against a baseline of one 512 x 512 4-octave OpenSimplex fBm field evaluated
  at full resolution by pyfastnoiselite (the "obvious" way to make one noise texture).
- Camera: median ms per ``apply_camera`` on a 480 x 480 frame (blur + noise, without and with JPEG) and per
  ``apply_screen_appearance`` on a 512 x 512 texture, against a bare ``cv2.GaussianBlur`` plus
  ``Generator.standard_normal`` noise on the same frame (the least a camera model has to do).
"""

from __future__ import annotations

import dataclasses
import statistics

import cv2
import numpy as np
from pyfastnoiselite.pyfastnoiselite import FastNoiseLite, FractalType, NoiseType

from benchmarks.timing import median_seconds
from monitorgen.realism import (
    RealismConfig,
    _screen_fields,
    apply_camera,
    apply_screen_appearance,
    sample_camera_settings,
)
from monitorgen.textures import DTD_CATEGORIES, FAMILY_GROUPS, generate_texture


def _baseline_noise_texture(size: int) -> np.ndarray:
    gen = FastNoiseLite(1)
    gen.noise_type = NoiseType.NoiseType_OpenSimplex2
    gen.fractal_type = FractalType.FractalType_FBm
    gen.fractal_octaves = 4
    gen.frequency = 8.0 / size
    y, x = np.mgrid[0:size, 0:size].astype(np.float32)
    field = gen.gen_from_coords(np.stack([x.ravel(), y.ravel()])).reshape(size, size)
    return cv2.convertScaleAbs(np.repeat(field[..., None], 3, axis=2), alpha=127.5, beta=127.5)


def main() -> None:
    cv2.setNumThreads(1)
    size = 512
    baseline = median_seconds(lambda: _baseline_noise_texture(size), repeats=7) * 1e3
    per_family = {}
    for category in DTD_CATEGORIES:
        seeds = iter(range(1000))
        per_family[category] = 1e3 * median_seconds(
            lambda: generate_texture(category, size, np.random.default_rng(next(seeds))), repeats=5, warmup=1
        )
    print(f"textures {size}x{size}, 1 thread; baseline (one full-res 4-octave fBm field): {baseline:.1f} ms")
    for group in sorted(set(FAMILY_GROUPS.values())):
        times = [t for c, t in per_family.items() if FAMILY_GROUPS[c] == group]
        med = statistics.median(times)
        print(f"  {group:<9} ({len(times):2d} families): median {med:5.1f} ms  max {max(times):5.1f} ms  "
              f"ratio to baseline {med / baseline:.2f}")
    all_med = statistics.median(per_family.values())
    slowest = sorted(per_family.items(), key=lambda kv: -kv[1])[:3]
    print(f"  all 47: median {all_med:.1f} ms, ratio {all_med / baseline:.2f}; slowest: "
          + ", ".join(f"{c} {t:.1f} ms" for c, t in slowest))

    frame = generate_texture("marbled", 480, np.random.default_rng(0))
    settings = dataclasses.replace(sample_camera_settings(RealismConfig(), np.random.default_rng(1)),
                                   blur_sigma=0.8, jpeg_quality=None)
    with_jpeg = dataclasses.replace(settings, jpeg_quality=80)
    rng = np.random.default_rng(2)

    def bare() -> np.ndarray:
        blurred = cv2.GaussianBlur(frame, (0, 0), 0.8).astype(np.float32)
        return np.clip(blurred + rng.standard_normal(frame.shape, dtype=np.float32) * 3.0, 0, 255).astype(np.uint8)

    t_bare = median_seconds(bare, repeats=31, warmup=3) * 1e3
    t_cam = median_seconds(lambda: apply_camera(frame, settings, rng), repeats=31, warmup=3) * 1e3
    t_jpeg = median_seconds(lambda: apply_camera(frame, with_jpeg, rng), repeats=31, warmup=3) * 1e3
    texture = generate_texture("woven", 512, np.random.default_rng(3))
    screen = dataclasses.replace(settings, glare_strength=0.3)
    t_screen = median_seconds(lambda: apply_screen_appearance(texture, screen), repeats=31, warmup=3) * 1e3

    def first_of_pose() -> np.ndarray:
        _screen_fields.cache_clear()  # the gradient and glare fields are computed once per pose
        return apply_screen_appearance(texture, screen)

    t_first = median_seconds(first_of_pose, repeats=31, warmup=3) * 1e3
    print("camera 480x480, 1 thread; baseline (bare GaussianBlur + standard_normal noise): "
          f"{t_bare:.2f} ms")
    print(f"  apply_camera:            {t_cam:5.2f} ms  ratio {t_cam / t_bare:.2f}")
    print(f"  apply_camera with JPEG:  {t_jpeg:5.2f} ms  ratio {t_jpeg / t_bare:.2f}")
    print(f"  apply_screen_appearance (512x512 texture): {t_screen:5.2f} ms per texture of a pose, "
          f"{t_first:5.2f} ms for its first")


if __name__ == "__main__":
    main()
