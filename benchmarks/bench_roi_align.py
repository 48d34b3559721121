"""The RoI poolings' forward + backward alone: torchvision's backward against model.heads.roi_align's.

``python -m benchmarks.bench_roi_align [--config C] [--dataset DS] [--weights CKPT] [--rounds N] [--threads T]``.
One training forward of the network at ``make train``'s config (configs/default.toml; or of a trained
checkpoint, whose proposals give the mask pooling a trained network's positives) on the batch that
:mod:`benchmarks.bench_train_profile` uses records what the box and the mask pooling receive (the FPN levels,
the sampled RoIs, the image sizes); each pooling then runs forward and backward (a fixed random output
gradient) on fresh leaves of those levels, in the channels-last layout training gives them, with each
``backward`` of :mod:`model.heads.roi_align` (torchvision's first; the other two with the forward split by
channels, as in training), one call of each per round; the ratio
torchvision / other is the median of per-round ratios (> 1: faster than torchvision's). Each round checks
that the gradients equal torchvision's to the bit (and their largest difference).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from model.efficientpps import EfficientPPS
from model.export import checkpoint
from model.train_config import load_config

from benchmarks.bench_train_profile import DEFAULT_CONFIG, DEFAULT_DATASET, THREADS, batch_from

POOLS = ("box_roi_pool", "mask_roi_pool")


def recorded_inputs(config, dataset: Path | None, weights: Path | None = None) -> dict[str, tuple]:
    """What each RoI pooling received in one training forward: (levels, boxes, image sizes). ``weights``: a
    trained checkpoint (its proposals, hence the mask head's positive RoIs, are a trained network's)."""
    images, targets, taxonomy, _ = batch_from(config, dataset)
    torch.manual_seed(0)
    net = (checkpoint.load(weights) if weights else EfficientPPS(config.model, taxonomy=taxonomy)).train()
    seen: dict[str, tuple] = {}

    def record(name: str):
        def hook(_module, args, _out) -> None:
            seen.setdefault(name, args)
        return hook

    for name in POOLS:
        getattr(net.instance_head.roi_heads, name).register_forward_hook(record(name))
    net(images, targets)
    return {name: (pool_args, getattr(net.instance_head.roi_heads, name)) for name, pool_args in seen.items()}


def timed(pool, levels: dict, boxes: list, sizes: list, grad: torch.Tensor) -> tuple[float, list]:
    leaves = {k: v.detach().clone(memory_format=torch.channels_last).requires_grad_() for k, v in levels.items()}
    t0 = time.perf_counter()
    out = pool(leaves, boxes, sizes)
    grads = torch.autograd.grad(out, list(leaves.values()), grad, allow_unused=True)
    return time.perf_counter() - t0, grads


def bench(inputs: dict[str, tuple], rounds: int, backwards: tuple[str, ...] = ("torchvision", "sparse", "channels")) -> dict:
    result = {}
    for name, ((levels, boxes, sizes), pool) in inputs.items():
        boxes = [b.detach() for b in boxes]
        n = sum(len(b) for b in boxes)
        grad = torch.randn((n, next(iter(levels.values())).shape[1], *pool.output_size),
                           generator=torch.Generator().manual_seed(0))
        per_level = torch.bincount(pool.map_levels(boxes), minlength=len(levels)).tolist()
        times: dict[str, list[float]] = {b: [] for b in backwards}
        equal = {b: True for b in backwards}
        diff = {b: 0.0 for b in backwards}
        for r in range(rounds + 1):
            got = {}
            for b in backwards:
                pool.backward = b
                t, got[b] = timed(pool, levels, boxes, sizes, grad)
                if r:  # the first round warms up
                    times[b].append(t)
                pairs = [(x, y) for x, y in zip(got[b], got[backwards[0]]) if x is not None or y is not None]
                equal[b] &= all(x is not None and y is not None and torch.equal(x, y) for x, y in pairs)
                diff[b] = max([diff[b], *(float((x - y).abs().max()) for x, y in pairs if x is not None and y is not None)])
        result[name] = {"rois": n, "rois_per_level": per_level, "output_size": list(pool.output_size),
                        "ms": {b: round(1000 * float(np.median(t)), 1) for b, t in times.items()},
                        "speedup": {b: round(float(np.median(np.array(times[backwards[0]]) / np.array(t))), 3)
                                    for b, t in times.items()},
                        "equal_to_torchvision": equal, "max_abs_difference": diff}
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG)
    p.add_argument("--dataset", type=Path, default=DEFAULT_DATASET)
    p.add_argument("--rounds", type=int, default=10)
    p.add_argument("--weights", type=Path, default=None, help="a trained checkpoint (default: a fresh network)")
    p.add_argument("--threads", type=int, default=THREADS, help="torch intra-op threads (make train: 2)")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    config = load_config(args.config)
    dataset = args.dataset if (args.dataset / "dataset.json").is_file() else None
    result = bench(recorded_inputs(config, dataset, args.weights), args.rounds)
    print(f"RoI poolings at {args.config} ({config.batch_size} x {config.model.input_size} px, {args.threads} threads), "
          f"forward + backward, median of {args.rounds} interleaved rounds:")
    for name, r in result.items():
        print(f"{name:14s} {r['rois']:4d} RoIs (per level {r['rois_per_level']}) at {r['output_size']}: " + ", ".join(
            f"{b} {ms:6.1f} ms x{r['speedup'][b]:.2f} (equal {r['equal_to_torchvision'][b]}, "
            f"max diff {r['max_abs_difference'][b]:.1e})" for b, ms in r["ms"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
