"""The RoI poolings' forward + backward alone, torchvision's backward against the channel-split one.

``python -m benchmarks.bench_roi_align [--config C] [--dataset DS] [--weights CKPT] [--rounds N] [--threads T]``.
One training forward of the network at ``make train``'s config (configs/default.toml; or of a trained
checkpoint, whose proposals give the mask pooling a trained network's positives) on the batch that
:mod:`benchmarks.bench_train_profile` uses records what the box and the mask pooling receive (the FPN levels,
the sampled RoIs, the image sizes); each pooling then runs forward and backward (a fixed random output
gradient) on fresh leaves of those levels, in the channels-last layout training gives them, with
``parallel_backward`` off (torchvision's backward: :mod:`model.heads.roi_align`) and on, one call of each per
round; the ratio old / new is the median of per-round ratios (> 1: the channel-split backward is faster).
The gradients of the two are compared for equality each round.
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


def bench(inputs: dict[str, tuple], rounds: int) -> dict:
    result = {}
    for name, ((levels, boxes, sizes), pool) in inputs.items():
        boxes = [b.detach() for b in boxes]
        n = sum(len(b) for b in boxes)
        grad = torch.randn((n, next(iter(levels.values())).shape[1], *pool.output_size),
                           generator=torch.Generator().manual_seed(0))
        per_level = torch.bincount(pool.map_levels(boxes), minlength=len(levels)).tolist()
        times: dict[bool, list[float]] = {False: [], True: []}
        equal = True
        for r in range(rounds + 1):
            got = {}
            for parallel in (False, True):
                pool.parallel_backward = parallel
                t, got[parallel] = timed(pool, levels, boxes, sizes, grad)
                if r:  # the first round warms up
                    times[parallel].append(t)
            equal &= all((a is None and b is None) or torch.equal(a, b) for a, b in zip(got[False], got[True]))
        ratio = float(np.median(np.array(times[False]) / np.array(times[True])))
        result[name] = {"rois": n, "rois_per_level": per_level, "output_size": list(pool.output_size),
                        "torchvision_ms": round(1000 * float(np.median(times[False])), 1),
                        "channel_split_ms": round(1000 * float(np.median(times[True])), 1),
                        "speedup": round(ratio, 3), "gradients_equal": bool(equal)}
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
        print(f"{name:14s} {r['rois']:4d} RoIs (per level {r['rois_per_level']}) at {r['output_size']}: torchvision "
              f"{r['torchvision_ms']:6.1f} ms, channel-split {r['channel_split_ms']:6.1f} ms, x{r['speedup']:.2f}, "
              f"gradients equal: {r['gradients_equal']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
