"""A training step of EfficientPPS against its peers' on the same batch, in one process (``python -m benchmarks train_peers``).

Each candidate's step is forward + its own loss + backward + an AdamW step on one fixed batch: ``make train``'s
(configs/default.toml: 4 images, 2 threads; make train captures them at 480 x 480 and the network's
``input_size`` is 480), real augmented items of ``out/train/dataset`` when it exists, synthetic scenes
(model.synthetic, at ``input_size``) otherwise, every peer given the same images and instances in its own target
format. The peers train at the images' own size (``square_side``), EfficientPPS scales the longer side to its
``input_size``: on a dataset captured at another size (an earlier default's 320 px) the two differ.

* ``efficientpps``: the engine's optimiser step (:class:`benchmarks.bench_train_profile.Step`: the network's losses,
  gradient clipping at the config's norm, the config's AdamW);
* ``yolo11n_seg``: ultralytics' YOLO11n-seg built from its yaml (no weights, nothing downloaded), ``nc`` = the
  taxonomy's thing classes, its own loss (``v8SegmentationLoss`` with ultralytics' default hyperparameters:
  overlap masks at a quarter of the input size, as its data loader makes them), gradients clipped at 10 as its
  trainer does, AdamW (lr 1e-3);
* ``maskrcnn_r50_fpn``: torchvision's Mask R-CNN R50-FPN (``weights=None, weights_backbone=None``: every layer
  trainable, batch norm in training mode), ``num_classes`` = things + background, its transform set to the
  input size (no resize), its own losses summed (its RoI sampling as shipped: 512 per image), AdamW (lr 1e-4,
  as AdamW recipes of R50 detectors use: at 1e-3 its untrained loss grows within a few steps).

Every round times every candidate once, one after the other, after a warm-up step each; figures are the median
step over rounds, images/s, and ``train_step_vs_<peer>`` = the median of the per-round ratios EfficientPPS step /
peer step (< 1: EfficientPPS is faster). After the rounds each candidate's loss must be finite and its parameters
changed, else the module exits non-zero. YOLO11n-seg needs the ``bench`` extra and ultralytics (``make bench``
installs them); without it its row is absent and the line says how to install it.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable

import numpy as np
import torch
import torch.nn.functional as F
from torchvision.models.detection import maskrcnn_resnet50_fpn

from benchmarks.bench_peers import INSTALL, ratio
from benchmarks.results import write_results
from benchmarks.bench_train_profile import DEFAULT_CONFIG, DEFAULT_DATASET, Step, batch_from
from benchmarks.timing import rounds
from model.train_config import TrainConfig, load_config
from monitorgen.taxonomy import Taxonomy, default_taxonomy

THREADS = int(os.environ.get("BENCH_TRAIN_PEERS_THREADS", "2"))
ROUNDS = int(os.environ.get("BENCH_TRAIN_PEERS_ROUNDS", "5"))
YOLO_LR = 1e-3
MASKRCNN_LR = 1e-4  # at 1e-3 its untrained loss grew from 12 to 69 in 3 steps (64 px, batch 1)
YOLO_CLIP = 10.0  # ultralytics' trainer clips the gradient norm at 10
YOLO_MASK_RATIO = 4  # ultralytics' default mask_ratio: masks at a quarter of the input size
PEERS = ("yolo11n_seg", "maskrcnn_r50_fpn")


class OptimiserStep:
    """forward + ``loss_of(model)`` + backward + AdamW of one network on one fixed batch; ``loss`` is the last one's."""

    def __init__(self, model: torch.nn.Module, loss_of: Callable[[torch.nn.Module], torch.Tensor],
                 lr: float, clip: float | None = None) -> None:
        self.model = model.train()
        self.loss_of = loss_of
        self.clip = clip
        self.params = [p for p in model.parameters() if p.requires_grad]
        self.optimizer = torch.optim.AdamW(self.params, lr=lr)
        self.loss = math.nan

    def __call__(self) -> None:
        loss = self.loss_of(self.model)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.clip is not None:
            torch.nn.utils.clip_grad_norm_(self.params, self.clip)
        self.optimizer.step()
        self.loss = float(loss.detach())


class EfficientPPSStep:
    """The engine's step (:class:`Step`) with the loss of its last call kept (a forward hook on the network)."""

    def __init__(self, config: TrainConfig, images, targets, taxonomy: Taxonomy | None) -> None:
        self.step = Step(config, images, targets, taxonomy)
        self.model = self.step.net
        self.loss = math.nan
        self._losses: dict = {}
        self.model.register_forward_hook(self._keep)

    def _keep(self, _module, _args, losses) -> None:
        self._losses = losses

    def __call__(self) -> None:
        self.step()
        self.loss = float(sum(v.detach() for v in self._losses.values()))


def thing_classes(taxonomy: Taxonomy | None) -> tuple[int, ...]:
    """The semantic ids of the thing classes, in the order that numbers the peers' classes."""
    return tuple(sorted((taxonomy or default_taxonomy()).thing_ids))


def square_side(images: list[torch.Tensor]) -> int:
    """The common side of the batch's square images; a clear error where they are not all S x S."""
    sizes = sorted({tuple(i.shape[-2:]) for i in images})
    if len(sizes) != 1 or sizes[0][0] != sizes[0][1]:
        raise SystemExit(f"Error: the peers need square images of one size; the batch has {sizes}")
    return sizes[0][0]


def yolo_batch(images: list[torch.Tensor], targets: list[dict], things: tuple[int, ...]) -> dict:
    """ultralytics' training batch of the same instances: img [B,3,S,S] in [0,1]; per instance batch_idx, cls [N,1]
    (0-based among ``things``) and bboxes [N,4] (normalised centre x, y, width, height); masks [B,S/4,S/4] uint8
    with ``overlap_mask``'s numbering: an image's i-th instance (largest first, as its loader sorts) marked i + 1,
    smaller ones drawn over larger."""
    side = square_side(images)
    small = side // YOLO_MASK_RATIO
    index = {c: k for k, c in enumerate(things)}
    batch_idx, cls, bboxes, masks = [], [], [], []
    for b, t in enumerate(targets):
        canvas = torch.zeros(small, small, dtype=torch.uint8)
        order = torch.argsort(t["masks"].flatten(1).sum(1), descending=True, stable=True) if len(t["masks"]) else []
        for i, n in enumerate(order):
            x1, y1, x2, y2 = (t["boxes"][n] / side).tolist()
            batch_idx.append(float(b))
            cls.append([float(index[int(t["labels"][n])])])
            bboxes.append([(x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1])
            shrunk = F.interpolate(t["masks"][n][None, None].float(), size=(small, small), mode="area")[0, 0]
            canvas[shrunk > 0.5] = i + 1
        masks.append(canvas)
    return {"img": torch.stack(images).float(), "batch_idx": torch.tensor(batch_idx, dtype=torch.float32),
            "cls": torch.tensor(cls, dtype=torch.float32).reshape(-1, 1),
            "bboxes": torch.tensor(bboxes, dtype=torch.float32).reshape(-1, 4), "masks": torch.stack(masks)}


def maskrcnn_targets(targets: list[dict], things: tuple[int, ...]) -> list[dict]:
    """torchvision's detection targets of the same instances: boxes (pixel x1 y1 x2 y2), labels 1.. (0 is background),
    masks [N,H,W] uint8."""
    index = {c: k + 1 for k, c in enumerate(things)}
    return [{"boxes": t["boxes"].float(), "labels": torch.tensor([index[int(c)] for c in t["labels"]], dtype=torch.int64),
             "masks": t["masks"].to(torch.uint8)} for t in targets]


def yolo_step(images: list[torch.Tensor], targets: list[dict], things: tuple[int, ...]) -> OptimiserStep | None:
    """YOLO11n-seg's training step on the batch, or None when ultralytics is not installed."""
    os.environ.setdefault("YOLO_OFFLINE", "1")  # no update checks, no downloads
    try:  # ultralytics: an optional, heavy dependency (make bench installs it)
        from ultralytics.cfg import get_cfg
        from ultralytics.nn.tasks import SegmentationModel
    except ImportError:
        return None
    torch.manual_seed(0)
    model = SegmentationModel("yolo11n-seg.yaml", nc=len(things), verbose=False)
    model.args = get_cfg()  # the loss's hyperparameters (box, cls, dfl gains; overlap_mask), as its trainer sets them
    batch = yolo_batch(images, targets, things)
    return OptimiserStep(model, lambda m: m.loss(batch)[0].sum(), YOLO_LR, clip=YOLO_CLIP)


def maskrcnn_step(images: list[torch.Tensor], targets: list[dict], things: tuple[int, ...],
                  **options) -> OptimiserStep:
    """torchvision Mask R-CNN R50-FPN's training step on the batch (no weights; the transform keeps the size);
    ``options`` go to ``maskrcnn_resnet50_fpn`` (the benchmark passes none)."""
    side = square_side(images)
    torch.manual_seed(0)
    model = maskrcnn_resnet50_fpn(weights=None, weights_backbone=None, num_classes=len(things) + 1,
                                  min_size=side, max_size=side, **options)
    rcnn_targets = maskrcnn_targets(targets, things)
    return OptimiserStep(model, lambda m: sum(m(images, rcnn_targets).values()), MASKRCNN_LR)


def build_steps(config: TrainConfig, images, targets, taxonomy: Taxonomy | None) -> dict:
    """Every candidate's step on the batch (YOLO11n-seg absent without ultralytics)."""
    things = thing_classes(taxonomy)
    steps = {"efficientpps": EfficientPPSStep(config, images, targets, taxonomy)}
    yolo = yolo_step(images, targets, things)
    if yolo is not None:
        steps["yolo11n_seg"] = yolo
    steps["maskrcnn_r50_fpn"] = maskrcnn_step(images, targets, things)
    return steps


def trainable(model: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in model.parameters() if p.requires_grad]


def changed_fraction(before: list[torch.Tensor], model: torch.nn.Module) -> float:
    """The fraction of the trainable parameter tensors whose values differ from ``before``."""
    after = [p.detach() for p in model.parameters() if p.requires_grad]
    return sum(not torch.equal(a, b) for a, b in zip(before, after)) / max(1, len(after))


def figures(times: dict, steps: dict, changed: dict, batch_size: int) -> dict:
    """bench.json's rows of the timed rounds (milliseconds per round in ``times``)."""
    step_s = {k: float(np.median(v)) / 1000 for k, v in times.items()}
    out = {"train_step_s": step_s, "train_images_per_s": {k: batch_size / v for k, v in step_s.items()},
           **{f"{k}_train_step_s": v for k, v in step_s.items()},
           **{f"train_step_vs_{p}": ratio(times, "efficientpps", p) for p in PEERS},
           "final_loss": {k: s.loss for k, s in steps.items()}, "parameters_changed_fraction": changed,
           "params_millions": {k: sum(p.numel() for p in s.model.parameters()) / 1e6 for k, s in steps.items()}}
    return out


def failures(steps: dict, changed: dict) -> list[str]:
    """What a candidate's step failed to do: a finite loss, a change to most of its parameters."""
    bad = [f"{k}: loss {s.loss}" for k, s in steps.items() if not math.isfinite(s.loss)]
    return bad + [f"{k}: only {f:.0%} of its parameter tensors changed" for k, f in changed.items() if f < 0.5]


def main() -> None:
    torch.set_num_threads(THREADS)
    config = load_config(DEFAULT_CONFIG)
    dataset = DEFAULT_DATASET if (DEFAULT_DATASET / "dataset.json").is_file() else None
    images, targets, taxonomy, source = batch_from(config, dataset)
    instances = sum(len(t["labels"]) for t in targets)
    print(f"one training step each: {len(images)} images at {config.model.input_size} px, {instances} instances "
          f"({source}), threads={THREADS}, rounds={ROUNDS}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    steps = build_steps(config, images, targets, taxonomy)
    before = {k: trainable(s.model) for k, s in steps.items()}
    times = rounds(steps, ROUNDS, warmup=1)
    changed = {k: changed_fraction(before[k], s.model) for k, s in steps.items()}
    results = figures(times, steps, changed, len(images))
    for k, s in results["train_step_s"].items():
        print(f"  {k:18s} step {s:6.3f} s = {len(images) / s:5.2f} images/s  loss {steps[k].loss:8.3f}  "
              f"{changed[k]:.0%} of parameter tensors changed  {results['params_millions'][k]:5.1f} M params")
    for p in PEERS:
        v = results[f"train_step_vs_{p}"]
        print(f"  train_step_vs_{p:18s} {'-' if v is None else f'{v:.2f}'}")
    if "yolo11n_seg" not in steps:
        print(f"  (no ultralytics: {INSTALL})")
    results.update({"batch": source, "batch_size": len(images), "input_size": config.model.input_size,
                    "instances": instances, "threads": THREADS, "rounds": ROUNDS,
                    "load_average_1min": os.getloadavg()[0], "torch": torch.__version__})
    write_results("train_peers", results)
    bad = failures(steps, changed)
    if bad:
        raise SystemExit("Error: a training step did not train: " + "; ".join(bad))


if __name__ == "__main__":
    sys.exit(main())
