"""Which camera-realism effect makes the blue/black auto-labelling hard?

Captures the same poses (same seed: the same objects, views and textures) once per variant: clean, each
effect group alone, and all effects (the default), labels each capture with the 8-step pipeline and scores
the labels against the simulator's ground truth. Slow (a capture and a mask run per variant)::

    .venv/bin/python tools/realism_ablation.py --out out/ablation --poses 20 --size 240
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
from pathlib import Path

import numpy as np

from monitorgen.capture import run_capture
from monitorgen.config import CaptureConfig
from monitorgen.dataset import DatasetConfig, build_dataset
from monitorgen.quality import evaluate
from monitorgen.realism import RealismConfig


def variants() -> dict[str, RealismConfig]:
    full = RealismConfig()
    # every range collapsed to its neutral value: draws the same numbers as the default, changes nothing
    neutral = RealismConfig(exposure=(1, 1), white_balance=(1, 1), shot_noise=(0, 0), read_noise=(0, 0),
                            blur_sigma=(0, 0), jpeg_probability=0.0, saturation=(1, 1), black_level=(0, 0),
                            gradient_strength=(0, 0), glare_probability=0.0, screen_emission=(1, 1))
    only = lambda **kw: dataclasses.replace(neutral, **kw)  # noqa: E731
    return {
        "clean (--clean)": RealismConfig(enabled=False),
        "saturation+black": only(saturation=full.saturation, black_level=full.black_level),
        "gradient": only(gradient_strength=full.gradient_strength),
        "glare": only(glare_probability=full.glare_probability),
        "emission": only(screen_emission=full.screen_emission),
        "exposure+wb": only(exposure=full.exposure, white_balance=full.white_balance),
        "noise": only(shot_noise=full.shot_noise, read_noise=full.read_noise),
        "blur": only(blur_sigma=full.blur_sigma),
        "jpeg (every pose)": only(jpeg_probability=1.0),
        "all (default)": full,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/ablation"))
    parser.add_argument("--poses", type=int, default=20)
    parser.add_argument("--size", type=int, default=240)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    print(f"{'variant':<18} {'table':>6} {'obj mean':>8} {'obj min':>7} {'seal':>6} {'center':>6} {'other':>6}  found")
    for i, (name, realism) in enumerate(variants().items()):
        cap, ds = args.out / f"capture_{i:02d}", args.out / f"dataset_{i:02d}"
        for p in (cap, ds):
            shutil.rmtree(p, ignore_errors=True)
        run_capture(CaptureConfig(out=cap, poses=args.poses, textures=1, size=args.size, seed=args.seed,
                                  realism=realism))
        build_dataset(DatasetConfig(capture=cap, out=ds), progress=False)
        rep = evaluate(ds).as_dict()
        c, p, inst = rep["classes"], rep["parts"], rep["instances"]
        objects = [c[k]["iou"] for k in ("transfusion_bag", "medical_bag", "bottle") if c[k]["iou"] is not None]
        part = lambda k: p[k]["iou"] or 0.0  # noqa: E731
        print(f"{name:<18} {c['table']['iou']:6.3f} {np.mean(objects):8.3f} {min(objects):7.3f} "
              f"{part('transfusion_bag_seal'):6.3f} {part('transfusion_bag_center'):6.3f} "
              f"{part('transfusion_bag_other'):6.3f}  {inst['found']}/{inst['visible']}", flush=True)


if __name__ == "__main__":
    main()
