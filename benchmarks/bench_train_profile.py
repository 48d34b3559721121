"""Where a training step's time goes, per stage, and A/B variants of the step timed in the same run.

``python -m benchmarks train_profile`` (in ``make bench``: the profile and the default variants below) or
``python -m benchmarks.bench_train_profile [--dataset DS] [--weights CKPT] [--variant NAME=KEY=VALUE[,KEY=VALUE]]...
[--steps N]``. One step is one optimiser step of the engine at ``make train``'s config (configs/default.toml:
batch 4, the network at 480 px, 2 threads): forward, loss, backward, gradient clipping, AdamW. The batch is real: augmented
images of ``make train``'s dataset (``out/train/dataset``) when it exists, synthetic scenes (model.synthetic)
otherwise: the RoI heads' cost depends on the number of objects. The network starts fresh (seed 0) or from a
trained checkpoint's weights (``--weights``: a trained RPN's proposals give the mask head its positive RoIs).

Attribution (CPU milliseconds per step, torch.profiler over ``--steps`` steps after a warm-up step):

* forward: every top-level operator is charged to the innermost named stage that was active when it ran (a
  ``record_function`` scope opened and closed by forward hooks on the network's modules: backbone, fpn,
  semantic_head, part_head, rpn, box RoIAlign, box head, mask RoIAlign, mask head; the losses; the rest);
* backward: each autograd node's time (``autograd::engine::evaluate_function: ...``) is charged to the stage
  of the forward operator that created it, matched by the profiler's sequence numbers;
* optimizer: gradient clipping and AdamW; data: reading and decoding a PNG pair, augmentation, targets, each
  timed per image outside the profiler.

A variant is a list of config overrides (``train_config``'s ``KEY=VALUE``, e.g. ``model.freeze_at=1``);
variants and the baseline are timed round-robin, one step each per round, and the ratio baseline / variant
is the median of per-round ratios, so a drift in the machine's speed hits all alike.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from torch.profiler import ProfilerActivity, profile, record_function

from model.data import TrainSet, collate
from model.efficientpps import EfficientPPS
from model.engine.memory import keep_freed_memory
from model.engine.optim import build_optimizer
from model.heads.roi_align import BACKWARDS, MultiScaleRoIAlign
from model.export import checkpoint
from model.losses import PartLoss
from model.synthetic import synthetic_scene
from model.targets import targets_from_label_map
from model.train_config import TrainConfig, load_config
from monitorgen.io import write_json

from benchmarks.legacy_step import LEGACY_PATHS, legacy
from benchmarks.results import write_results

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CONFIG = ROOT / "configs" / "default.toml"
DEFAULT_DATASET = ROOT / "out" / "train" / "dataset"
THREADS = 2

# (stage name, attribute path on the network); the innermost active scope wins
STAGES = (
    ("backbone", "backbone"),
    ("fpn", "fpn"),
    ("semantic_head", "semantic_head"),
    ("part_head", "part_head"),
    ("rpn", "instance_head.rpn"),
    ("roi_box_align", "instance_head.roi_heads.box_roi_pool"),
    ("roi_box_head", "instance_head.roi_heads.box_head"),
    ("roi_box_head", "instance_head.roi_heads.box_predictor"),
    ("roi_mask_align", "instance_head.roi_heads.mask_roi_pool"),
    ("roi_mask_head", "instance_head.roi_heads.mask_head"),
    ("roi_mask_head", "instance_head.roi_heads.mask_predictor"),
)
SCOPE = "stage::"
DEFAULT_VARIANTS = [
    "freeze1=model.freeze_at=1",
    "freeze2=model.freeze_at=2",
    "nchw=model.channels_last=false",
    "per_tensor_adamw=bench.optimizer=loop",
    "roi64=model.box_batch_size_per_image=64",
    "old_losses=bench.legacy=losses",
    "old_heads=bench.legacy=heads",
    "old_relu6=bench.legacy=activations",
    "old_exact=bench.legacy=losses+heads+activations",
    "old_roi_align=bench.legacy=roi_align",
    "old_lovasz_sort=bench.legacy=lovasz_sort",
    "old_bn_fold=bench.legacy=bn_fold",
]
"""``make bench``'s A/B: each speed-up against the default step (ratio > 1: the variant is faster). The
``old_*`` variants run the default step on former paths (:mod:`benchmarks.legacy_step`) that an exact speed-up
replaced: there the ratio is below 1, and its inverse is that speed-up."""


def _module(net: torch.nn.Module, path: str) -> torch.nn.Module | None:
    m = net
    for part in path.split("."):
        m = getattr(m, part, None)
        if m is None:
            return None
    return m


def instrument(net: EfficientPPS) -> None:
    """Open a ``stage::NAME`` profiler scope around each stage's forward, and around the losses."""
    for name, path in STAGES:
        module = _module(net, path)
        if module is None:
            continue
        scopes: list = []

        def pre(_m, _args, name=name, scopes=scopes):
            scopes.append(record_function(SCOPE + name).__enter__())

        def post(_m, _args, _out, scopes=scopes):
            scopes.pop().__exit__(None, None, None)

        module.register_forward_pre_hook(pre)
        module.register_forward_hook(post)
    losses = net._losses

    def scoped_losses(*args, **kwargs):
        with record_function(SCOPE + "losses"):
            return losses(*args, **kwargs)

    net._losses = scoped_losses


def batch_from(config: TrainConfig, dataset: Path | None, seed: int = 0):
    """One training batch: real augmented items of ``dataset`` (if it exists) or synthetic scenes."""
    if dataset is not None and (dataset / "dataset.json").is_file():
        trainset = TrainSet(dataset, config.augment, config.seed)
        keys = [(i % len(trainset), 0) for i in range(config.batch_size)]
        images, targets = collate([trainset[k] for k in keys])
        return images, targets, trainset.taxonomy, f"{dataset} (augmented)"
    rng = np.random.default_rng(seed)
    scenes = [synthetic_scene(rng, config.model.input_size, config.model.input_size) for _ in range(config.batch_size)]
    return [s[0] for s in scenes], [targets_from_label_map(s[1]) for s in scenes], None, "synthetic scenes"


BENCH_KEYS = {"bench.optimizer": ("loop", "fused"), "bench.legacy": LEGACY_PATHS, "bench.roi_backward": BACKWARDS,
              "bench.roi_forward": ("split", "torchvision")}
"""Overrides the benchmark itself applies (not config fields): ``bench.optimizer=loop`` steps AdamW tensor by
tensor and clips without foreach (the engine's former step); ``bench.legacy=NAME[+NAME...]`` runs the step
on those former paths of :mod:`benchmarks.legacy_step`; ``bench.roi_backward=NAME`` gives the RoI poolings
that backward of :mod:`model.heads.roi_align`, ``bench.roi_forward=torchvision`` their forward op unsplit."""


def split_overrides(overrides: list[str]) -> tuple[list[str], dict[str, str]]:
    config, bench = [], {}
    for text in overrides:
        key, _, value = text.partition("=")
        if key in BENCH_KEYS:
            values = value.split("+") if key == "bench.legacy" else [value]
            if not value or any(v not in BENCH_KEYS[key] for v in values):
                raise SystemExit(f"Error: {key} must be {'a +-list' if key == 'bench.legacy' else 'one'} of "
                                 f"{', '.join(BENCH_KEYS[key])}, got {value!r}")
            bench[key] = value
        else:
            config.append(text)
    return config, bench


class Step:
    """The engine's optimiser step (train_one_epoch's body on the CPU) for one config."""

    def __init__(self, config: TrainConfig, images, targets, taxonomy, bench: dict[str, str] | None = None,
                 weights: Path | None = None) -> None:
        torch.manual_seed(0)
        self.net = EfficientPPS(config.model, taxonomy=taxonomy).train()
        if weights is not None:
            self.net.load_state_dict(checkpoint.read(weights)["state_dict"])
        for pool in (m for m in self.net.modules() if isinstance(m, MultiScaleRoIAlign)):
            pool.backward = (bench or {}).get("bench.roi_backward", pool.backward)
            pool.split_forward = (bench or {}).get("bench.roi_forward", "split") == "split"
        self.net.part_loss = PartLoss(config.part_class_balance, config.part_lovasz_weight)
        self.optimizer = build_optimizer(self.net, config)
        self.foreach = (bench or {}).get("bench.optimizer") != "loop"
        if not self.foreach:
            groups = [{"params": g["params"], "lr": g["lr"]} for g in self.optimizer.param_groups]
            self.optimizer = torch.optim.AdamW(groups, lr=config.lr, betas=config.betas,
                                               weight_decay=config.weight_decay, foreach=False)
        self.config = config
        self.images, self.targets = images, targets
        legacy_paths = (bench or {}).get("bench.legacy")
        self.legacy = legacy_paths.split("+") if legacy_paths else []

    def __call__(self) -> float:
        t0 = time.perf_counter()
        with legacy(self.net, self.legacy):
            losses = self.net(self.images, self.targets)
            loss = sum(losses.values())
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
        with record_function(SCOPE + "optimizer"):
            if self.config.grad_clip_norm is not None:
                torch.nn.utils.clip_grad_norm_(
                    [p for g in self.optimizer.param_groups for p in g["params"]], self.config.grad_clip_norm,
                    foreach=self.foreach)
            self.optimizer.step()
        return time.perf_counter() - t0


def _stage_of(event) -> str:
    """The innermost ``stage::`` scope around ``event`` ("other" outside every stage)."""
    e = event
    while e is not None:
        if e.name.startswith(SCOPE):
            return e.name[len(SCOPE):]
        e = e.cpu_parent
    return "other"


def _inside_backward(event) -> bool:
    e = event.cpu_parent
    while e is not None:
        if e.name.startswith("autograd::engine"):
            return True
        e = e.cpu_parent
    return False


def attribute(events) -> dict[str, dict[str, float]]:
    """CPU microseconds per stage: forward (top-level operators) and backward (autograd nodes)."""
    forward: dict[str, float] = defaultdict(float)
    backward: dict[str, float] = defaultdict(float)
    seq_stage: dict[int, str] = {}
    for e in events:
        if e.name.startswith(SCOPE) or e.name.startswith("autograd::engine") or _inside_backward(e):
            continue
        stage = _stage_of(e)
        if e.sequence_nr >= 0:
            seq_stage.setdefault(e.sequence_nr, stage)
        if e.cpu_parent is None or e.cpu_parent.name.startswith(SCOPE):
            forward[stage] += e.cpu_time_total
    for e in events:
        if e.name.startswith("autograd::engine::evaluate_function"):
            backward[seq_stage.get(e.sequence_nr, "other")] += e.cpu_time_total
    return {"forward": dict(forward), "backward": dict(backward)}


def profile_step(step: Step, steps: int) -> dict:
    """Per-stage CPU ms of one step (mean over ``steps`` profiled steps) and the wall time of each."""
    instrument(step.net)
    step()  # warm-up
    walls = []
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            walls.append(step())
    parts = attribute(prof.events())
    ms = {kind: {k: round(v / 1000 / steps, 1) for k, v in sorted(d.items(), key=lambda kv: -kv[1])}
          for kind, d in parts.items()}
    ops = sorted(prof.key_averages(), key=lambda a: -a.self_cpu_time_total)[:15]
    top = {a.key: round(a.self_cpu_time_total / 1000 / steps, 1) for a in ops}
    return {"cpu_ms": ms, "top_ops_self_cpu_ms": top, "step_wall_s_profiled": [round(w, 3) for w in walls]}


def data_ms(config: TrainConfig, dataset: Path | None, n: int = 8) -> dict | None:
    """Per image: read + decode (PNG image and label), augment, targets (one thread, median of ``n``)."""
    if dataset is None or not (dataset / "dataset.json").is_file():
        return None
    from model.augment import augment
    from model.data import image_tensor
    from monitorgen.io import read_image
    from monitorgen.labels import LabelMap

    trainset = TrainSet(dataset, config.augment, config.seed)
    rng = np.random.default_rng(0)
    read, aug, targ = [], [], []
    for i in range(n):
        item = trainset.items[i % len(trainset)]
        t0 = time.perf_counter()
        image, labels = read_image(item.image), LabelMap.read(item.label)
        t1 = time.perf_counter()
        image, labels = augment(image, labels, config.augment, rng)
        t2 = time.perf_counter()
        image_tensor(image), targets_from_label_map(labels, trainset.taxonomy)
        t3 = time.perf_counter()
        read.append(t1 - t0), aug.append(t2 - t1), targ.append(t3 - t2)
    return {k: round(1000 * float(np.median(v)), 1) for k, v in (("read_decode", read), ("augment", aug),
                                                                   ("targets", targ))}


def ab(variants: dict[str, list[str]], config_path: Path, dataset: Path | None, rounds: int,
       weights: Path | None = None) -> dict:
    """Images/s of the baseline and each variant, round-robin; ratio = median per-round time ratio."""
    base = load_config(config_path)
    images, targets, taxonomy, _ = batch_from(base, dataset)
    steps = {"baseline": Step(base, images, targets, taxonomy, weights=weights)}
    for name, overrides in variants.items():
        config_overrides, bench = split_overrides(overrides)
        steps[name] = Step(load_config(config_path, config_overrides), images, targets, taxonomy, bench, weights)
    first = {name: s() for name, s in steps.items()}  # a compiled variant compiles here
    times: dict[str, list[float]] = {k: [] for k in steps}
    for _ in range(rounds):
        for name, s in steps.items():
            times[name].append(s())
    out = {}
    for name, t in times.items():
        ratio = float(np.median(np.array(times["baseline"]) / np.array(t)))
        out[name] = {"overrides": variants.get(name, []), "step_s": round(float(np.median(t)), 3),
                     "images_per_s": round(base.batch_size / float(np.median(t)), 2),
                     "speedup_vs_baseline": round(ratio, 3), "first_step_s": round(first[name], 2)}
        if steps[name].legacy:  # a former path: the current one's speed-up is the inverse
            out[name]["current_path_speedup"] = round(1.0 / ratio, 3)
    return out


def _parse_variant(text: str) -> tuple[str, list[str]]:
    name, sep, rest = text.partition("=")
    if not sep or not rest:
        raise SystemExit(f"Error: --variant wants NAME=KEY=VALUE[,KEY=VALUE...], got {text!r}")
    return name, rest.split(",")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG)
    p.add_argument("--dataset", type=Path, default=DEFAULT_DATASET)
    p.add_argument("--weights", type=Path, default=None, help="a trained checkpoint's weights (default: fresh)")
    p.add_argument("--steps", type=int, default=3, help="profiled steps (after one warm-up)")
    p.add_argument("--rounds", type=int, default=4, help="A/B rounds (one step of each variant per round)")
    p.add_argument("--variant", action="append", default=None,
                   help="NAME=KEY=VALUE[,KEY=VALUE]: an A/B variant (default: the speed-ups of DEFAULT_VARIANTS)")
    p.add_argument("--threads", type=int, default=THREADS, help="torch intra-op threads (make train: 2)")
    p.add_argument("--no-profile", action="store_true")
    p.add_argument("--malloc", choices=("keep", "system"), default="keep",
                   help="keep: freed memory stays in the heap, as the engine sets it (model.engine.memory); "
                        "system: glibc's default (large blocks mapped and unmapped each step)")
    p.add_argument("--out", type=Path, default=None, help="also write the figures here (JSON)")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    kept = keep_freed_memory() if args.malloc == "keep" else False
    config = load_config(args.config)
    dataset = args.dataset if (args.dataset / "dataset.json").is_file() else None
    result: dict = {"config": str(args.config), "threads": args.threads, "batch_size": config.batch_size,
                    "input_size": config.model.input_size, "torch": torch.__version__, "malloc_keeps_freed": kept,
                    "weights": None if args.weights is None else str(args.weights)}
    if not args.no_profile:
        images, targets, taxonomy, source = batch_from(config, dataset)
        result["batch"] = source
        result["profile"] = profile_step(Step(config, images, targets, taxonomy, weights=args.weights), args.steps)
        result["data_ms_per_image"] = data_ms(config, dataset)
        _print_profile(result)
    variants = dict(_parse_variant(v) for v in (DEFAULT_VARIANTS if args.variant is None else args.variant))
    if variants:
        result["ab"] = ab(variants, args.config, dataset, args.rounds, args.weights)
        for name, r in result["ab"].items():
            current = f"  (current path x{r['current_path_speedup']:.2f})" if "current_path_speedup" in r else ""
            print(f"{name:24s} step {r['step_s']:6.3f} s  {r['images_per_s']:5.2f} images/s  "
                  f"x{r['speedup_vs_baseline']:.2f} vs baseline  (first step {r['first_step_s']:.1f} s)  "
                  f"{','.join(r['overrides'])}{current}")
    if "ab" in result:
        result["train_step_speedup_freeze2"] = result["ab"].get("freeze2", {}).get("speedup_vs_baseline")
        result["train_step_speedup_exact"] = result["ab"].get("old_exact", {}).get("current_path_speedup")
        result["train_step_s"] = result["ab"]["baseline"]["step_s"]
    written = write_results("train_profile", result)
    if args.out is not None:
        write_json(args.out, result)
        written = args.out
    if written is not None:
        print(f"wrote {written}")
    return 0


def _print_profile(result: dict) -> None:
    ms = result["profile"]["cpu_ms"]
    stages = sorted(set(ms["forward"]) | set(ms["backward"]), key=lambda s: -(ms["forward"].get(s, 0) + ms["backward"].get(s, 0)))
    total_f, total_b = sum(ms["forward"].values()), sum(ms["backward"].values())
    print(f"one step of {result['config']} ({result['batch_size']} x {result['input_size']} px, {result['threads']} threads, "
          f"{result.get('batch')}): CPU ms forward {total_f:.0f}, backward {total_b:.0f}")
    print(f"{'stage':16s} {'forward':>8s} {'backward':>9s}")
    for s in stages:
        print(f"{s:16s} {ms['forward'].get(s, 0):8.1f} {ms['backward'].get(s, 0):9.1f}")
    print("operators by self CPU ms per step: " + ", ".join(f"{k} {v}" for k, v in result["profile"]["top_ops_self_cpu_ms"].items()))
    print(f"wall s per profiled step: {result['profile']['step_wall_s_profiled']}")
    if result.get("data_ms_per_image"):
        print("data ms per image (one thread): " + ", ".join(f"{k} {v}" for k, v in result["data_ms_per_image"].items()))


if __name__ == "__main__":
    sys.exit(main())
