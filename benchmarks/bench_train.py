"""Training throughput per shipped config (``python -m benchmarks train``): images/s of one optimiser step
(forward + backward + AdamW, the engine's loss) at each config's input size and batch, and the cost of the
data path (PNG-free: augmentation + targets) per image, on 2 CPU threads (GPU rows where CUDA is available).

Every candidate is timed once per round, rounds repeat, and each figure is the median over rounds, so drift in
the shared machine's load hits all alike; the ratio full / default is the median of per-round ratios (the
default config is the baseline timed in the same run). Inputs are synthetic scenes (model.synthetic) at each
config's size: speed does not depend on the pixels, only on the size and the number of objects.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

THREADS = 2
ROUNDS = 3
CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def _step_fn(config, device):
    from model import EfficientPPS
    from model.engine.optim import build_optimizer
    from model.synthetic import synthetic_scene
    from model.targets import targets_from_label_map

    size = config.model.input_size
    rng = np.random.default_rng(0)
    scenes = [synthetic_scene(rng, size, size) for _ in range(config.batch_size)]
    images = [s[0].to(device) for s in scenes]
    targets = [{k: v.to(device) for k, v in targets_from_label_map(s[1]).items()} for s in scenes]
    torch.manual_seed(0)
    net = EfficientPPS(config.model).to(device).train()
    optimizer = build_optimizer(net, config)
    use_amp = config.amp and device.type == "cuda"
    scaler = torch.amp.GradScaler("cuda", enabled=use_amp)

    def step() -> None:
        with torch.autocast(device_type=device.type, dtype=torch.float16, enabled=use_amp):
            loss = sum(net(images, targets).values())
        optimizer.zero_grad(set_to_none=True)
        scaler.scale(loss).backward()
        scaler.step(optimizer)
        scaler.update()
        if device.type == "cuda":
            torch.cuda.synchronize()

    return step


def _data_fn(config):
    from model.augment import augment
    from model.synthetic import synthetic_scene
    from model.targets import targets_from_label_map

    size = config.model.input_size
    image, labels = synthetic_scene(np.random.default_rng(1), size, size)
    rgb = (image.permute(1, 2, 0).numpy() * 255).astype(np.uint8)
    rng = np.random.default_rng(2)

    def item() -> None:
        a, lab = augment(rgb, labels, config.augment, rng)
        targets_from_label_map(lab)

    return item


def main() -> None:
    from model.train_config import load_config

    torch.set_num_threads(THREADS)
    configs = {name: load_config(CONFIGS / f"{name}.toml") for name in ("default", "full")}
    devices = [torch.device("cpu")] + ([torch.device("cuda")] if torch.cuda.is_available() else [])
    for device in devices:
        steps = {name: _step_fn(c, device) for name, c in configs.items()}
        for fn in steps.values():  # warm-up
            fn()
        times = {name: [] for name in steps}
        for _ in range(ROUNDS):
            for name, fn in steps.items():
                t0 = time.perf_counter()
                fn()
                times[name].append(time.perf_counter() - t0)
        per_image = {name: np.array(t) / configs[name].batch_size for name, t in times.items()}
        for name, c in configs.items():
            s = float(np.median(times[name]))
            print(f"{device.type} {name:8s} {c.model.input_size} px batch {c.batch_size}: step {s:6.2f} s = "
                  f"{c.batch_size / s:5.2f} images/s" + (" (amp)" if c.amp and device.type == "cuda" else ""))
        ratio = float(np.median(per_image["full"] / per_image["default"]))
        print(f"{device.type} full / default time per image: {ratio:.2f}x (pixels {(480 / 320) ** 2:.2f}x)")
    for name, c in configs.items():
        fn = _data_fn(c)
        fn()
        t = []
        for _ in range(10):
            t0 = time.perf_counter()
            fn()
            t.append(time.perf_counter() - t0)
        print(f"data path {name:8s} (augment + targets, one image, one thread): {1000 * np.median(t):.1f} ms")


if __name__ == "__main__":
    main()
