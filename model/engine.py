"""Training and validation of EfficientPPS: the one engine file (after torchvision's references/detection).

Owns the run folder and the loop. ``train(dataset, out, config, resume)`` (what ``monitorgen train`` calls):

    check inputs (dataset, config, run folder, checkpoint) -> nothing written on an error
    for epoch:  train_one_epoch (AdamW, warm-up + cosine, AMP on CUDA, DDP under torchrun)
                validate on the val split (model.evaluation: ValScores through inference_on_dataset)
                RUN/checkpoint_best.pt when the best metric improved; RUN/checkpoint_last.pt (full state)

Run folder ``RUN/``: ``config.toml`` (the resolved config), ``checkpoint_last.pt`` (network, optimizer,
scheduler, GradScaler, epoch, step, RNG states, config; :mod:`model.export.checkpoint` format, ``extra["kind"] ==
"train-state"``), ``checkpoint_best.pt`` (network and its val scores), ``log.csv`` (a row of losses every
``log_every_steps`` steps and one of val scores per validation), ``val_scores.json`` (written when the run
ends: best and last scores), ``tensorboard/`` where the ``tensorboard`` package is installed.

Exact resume: the data order is a function of (seed, epoch) and each item's augmentation of (seed, epoch,
index) (:mod:`model.data`); the checkpoint holds the position in the epoch and the torch / numpy / python
RNG states (torch's drives the RPN and RoI sampling); validation runs with the RNG state saved and put
back. So on a CPU, stopping after any step and resuming gives the weights of an uninterrupted run.

Distributed: under ``torchrun`` (env ``WORLD_SIZE`` > 1) each process joins ``init_process_group`` (nccl on
CUDA, gloo on CPU), trains its :class:`~torch.utils.data.DistributedSampler` shard inside
DistributedDataParallel, and rank 0 alone validates and writes. Must not import capture, render or mask.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import math
import os
import random
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader

from monitorgen.errors import MonitorgenError
from monitorgen.taxonomy import Taxonomy
from monitorgen.io import atomic_write_bytes, read_json, write_json

from .data import EpochSampler, EvalSet, TrainSet, collate, dataset_taxonomy, items, prefetched, read_meta
from .efficientpps import EfficientPPS
from .ema import WeightEMA
from .evaluation.inference import inference_on_dataset
from .evaluation.val_scores import ValScores, val_keys
from .export import checkpoint as ckpt
from .losses import PartLoss
from .train_config import TrainConfig, config_from_dict, load_config

LOSS_NAMES = ("loss_semantic", "loss_part", "loss_objectness", "loss_rpn_box_reg", "loss_classifier",
              "loss_box_reg", "loss_mask")
STATE_KIND = "train-state"


def log_columns(taxonomy: Taxonomy) -> tuple[str, ...]:
    """``log.csv``'s columns: the losses, then the val scores of ``taxonomy``'s classes and parts."""
    return ("kind", "epoch", "step", "elapsed_s", "lr", "images_per_s", "loss", *LOSS_NAMES,
            *(f"val_{k}" for k in val_keys(taxonomy)))


@dataclass(frozen=True)
class RunPaths:
    root: Path

    @property
    def last(self) -> Path:
        return self.root / "checkpoint_last.pt"

    @property
    def best(self) -> Path:
        return self.root / "checkpoint_best.pt"

    @property
    def config(self) -> Path:
        return self.root / "config.toml"

    @property
    def log(self) -> Path:
        return self.root / "log.csv"

    @property
    def scores(self) -> Path:
        return self.root / "val_scores.json"


# --- distributed ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Dist:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0


def init_distributed(device_kind: str) -> Dist:
    """Join the process group when started by torchrun (WORLD_SIZE > 1), else a single process."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Dist()
    import torch.distributed as td

    if not td.is_initialized():
        td.init_process_group(backend="nccl" if device_kind == "cuda" else "gloo")
    return Dist(td.get_rank(), td.get_world_size(), int(os.environ.get("LOCAL_RANK", "0")))


def _barrier(dist: Dist) -> None:
    if dist.world_size > 1:
        import torch.distributed as td

        td.barrier()


def resolve_device(config: TrainConfig, dist: Dist) -> torch.device:
    if config.device == "cuda" or (config.device == "auto" and torch.cuda.is_available()):
        if not torch.cuda.is_available():
            raise MonitorgenError("device = \"cuda\" in the config, but no CUDA device is available")
        return torch.device("cuda", dist.local_rank)
    return torch.device("cpu")


# --- inputs ---------------------------------------------------------------------------------------------


@dataclass
class Plan:
    """Everything checked before anything is written."""

    dataset: Path
    paths: RunPaths
    config: TrainConfig
    meta: dict
    state: dict | None  # the payload of checkpoint_last.pt when resuming
    taxonomy: Taxonomy  # the dataset's classes and parts: the network is sized from them


def plan_run(dataset: str | Path, out: str | Path, config_path: str | Path | None = None,
             overrides: tuple[str, ...] | list[str] = (), resume: bool = False) -> Plan:
    """Check dataset, config and run folder; read the checkpoint to resume. Raises MonitorgenError, writes nothing.

    With ``resume`` and no config given, the run's own stored config is used; a given config must describe
    the same network (another architecture is an error); other fields may change (a warning is printed).
    ``resume`` on a run folder without a checkpoint starts a new run (what ``make train`` relies on).
    """
    dataset, paths = Path(dataset), RunPaths(Path(out))
    meta = read_meta(dataset)
    taxonomy = dataset_taxonomy(meta, dataset / "dataset.json")
    if not items(dataset, "train", meta):
        raise MonitorgenError(f"{dataset}: the train split is empty (nothing to train on)")
    if paths.root.exists() and not paths.root.is_dir():
        raise MonitorgenError(f"{paths.root}: exists and is not a folder")
    given = config_path is not None or bool(overrides)
    config = load_config(config_path, tuple(overrides)) if given else None
    state = None
    if paths.last.exists():
        if not resume:
            raise MonitorgenError(f"{paths.root}: holds a training run; pass --resume to continue it or choose "
                                  f"another --out")
        payload = ckpt.read(paths.last)
        extra = payload.get("extra") or {}
        if extra.get("kind") != STATE_KIND or "train_config" not in extra:
            raise MonitorgenError(f"{paths.last}: not a training checkpoint (no optimizer state); choose another --out")
        try:
            stored = config_from_dict(extra["train_config"])
        except MonitorgenError as e:
            raise MonitorgenError(f"{paths.last}: its training config does not load ({e})") from None
        if stored.model.to_dict() != payload.get("config"):
            raise MonitorgenError(f"{paths.last}: network config and training config disagree")
        if config is None:
            config = stored
        else:
            check_same_network(config, stored, paths.last)
            changed = [f.name for f in dataclasses.fields(TrainConfig) if getattr(config, f.name) != getattr(stored, f.name)]
            if changed:
                print(f"Warning: resuming {paths.root} with changed fields: {', '.join(changed)}", file=sys.stderr)
        stored_taxonomy = ckpt.taxonomy(payload, paths.last)
        if not stored_taxonomy.same_ids(taxonomy):
            raise MonitorgenError(f"{paths.last}: trained on other classes than {dataset} "
                                  f"({stored_taxonomy.difference(taxonomy)}); choose another --out")
        state = payload
    config = config or TrainConfig()
    try:
        config = dataclasses.replace(config, model=config.model.for_taxonomy(taxonomy))
    except ValueError as e:
        raise MonitorgenError(f"{dataset}: {e}") from None
    return Plan(dataset, paths, config, meta, state, taxonomy)


def check_same_network(config: TrainConfig, stored: TrainConfig, where: Path) -> None:
    """One-line error when the checkpoint at ``where`` holds another architecture than ``config.model``."""
    a, b = config.model.to_dict(), stored.model.to_dict()
    counts = ("num_semantic_classes", "num_part_classes")  # None: the dataset's, checked against the checkpoint's
    diff = [k for k in a if a[k] != b.get(k) and not (k in counts and None in (a[k], b.get(k)))]
    if diff:
        k = diff[0]
        raise MonitorgenError(f"{where}: checkpoint of another architecture ({k} {b.get(k)!r} there, {a[k]!r} in "
                              f"the config{'' if len(diff) == 1 else f'; {len(diff)} fields differ'})")


# --- optimisation ---------------------------------------------------------------------------------------


def build_optimizer(net: torch.nn.Module, config: TrainConfig) -> torch.optim.Optimizer:
    """AdamW: the backbone at ``lr * backbone_lr_factor``, everything else at ``lr``."""
    backbone, rest = [], []
    for name, p in net.named_parameters():
        if p.requires_grad:
            (backbone if name.startswith("backbone.") else rest).append(p)
    groups = [{"params": rest, "lr": config.lr}]
    if backbone and config.backbone_lr_factor > 0:
        groups.append({"params": backbone, "lr": config.lr * config.backbone_lr_factor})
    elif backbone:
        for p in backbone:
            p.requires_grad_(False)
    # fused: one vectorised kernel over all tensors (the same update to rounding) instead of ~10 small ops each
    return torch.optim.AdamW(groups, lr=config.lr, betas=config.betas, weight_decay=config.weight_decay, fused=True)


def lr_factor(step: int, total: int, warmup: int, final: float) -> float:
    """Multiplier of the peak lr at ``step``: linear 0.1 -> 1 over ``warmup``, then cosine to ``final``."""
    if step < warmup:
        return 0.1 + 0.9 * step / warmup
    t = min(1.0, (step - warmup) / max(1, total - warmup))
    return final + (1 - final) * 0.5 * (1 + math.cos(math.pi * t))


def build_scheduler(optimizer: torch.optim.Optimizer, config: TrainConfig, total_steps: int):
    w, f = config.warmup_steps, config.min_lr_fraction
    return torch.optim.lr_scheduler.LambdaLR(optimizer, lambda s: lr_factor(s, total_steps, w, f))


# --- RNG states -----------------------------------------------------------------------------------------


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def rng_state() -> dict[str, Any]:
    """python, numpy and torch (CPU and CUDA) generator states as plain data and tensors."""
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    state = {
        "python": random.getstate(),
        "numpy": {"kind": kind, "keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
                  "has_gauss": int(has_gauss), "cached_gaussian": float(cached)},
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    n = state["numpy"]
    np.random.set_state((n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached_gaussian"]))
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _worker_init(worker_id: int) -> None:
    # Items seed their own generators (model.data); the globals are seeded too, for any library code.
    seed = torch.initial_seed() % 2**32
    np.random.seed(seed)
    random.seed(seed)


# --- logging --------------------------------------------------------------------------------------------


class Log:
    """RUN/log.csv (and TensorBoard where installed); on resume, rows after the checkpoint's step are dropped."""

    def __init__(self, path: Path, resume_step: int | None, columns: tuple[str, ...]) -> None:
        self.path = path
        self.columns = columns
        rows = []
        if resume_step is not None and path.is_file():
            with open(path, newline="") as f:
                rows = [r for r in csv.DictReader(f) if r.get("step", "").isdigit() and int(r["step"]) <= resume_step
                        and None not in r.values()]
        text = _csv_text([dict.fromkeys(columns, "") | r for r in rows], columns, header=True)
        atomic_write_bytes(path, text.encode())
        self.file = open(path, "a", newline="")
        self.tb = None
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(path.parent / "tensorboard"), purge_step=resume_step)
        except ImportError:
            pass

    def row(self, **values) -> None:
        self.file.write(_csv_text([values], self.columns, header=False))
        self.file.flush()
        if self.tb is not None:
            for k, v in values.items():
                if isinstance(v, (int, float)) and k not in ("epoch", "step") and v is not None:
                    self.tb.add_scalar(f"{values['kind']}/{k}", v, values["step"])

    def close(self) -> None:
        self.file.close()
        if self.tb is not None:
            self.tb.close()


def _csv_text(rows: list[dict], columns: tuple[str, ...], header: bool) -> str:
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    if header:
        w.writeheader()
    for r in rows:
        w.writerow({k: _fmt(v) for k, v in r.items()})
    return buf.getvalue()


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


# --- training -------------------------------------------------------------------------------------------


@dataclass
class State:
    """Where the run stands: epoch, batches done in it, optimiser steps, time and images so far, best score."""

    epoch: int = 0
    batch: int = 0
    step: int = 0
    elapsed_s: float = 0.0
    images: int = 0
    best_value: float | None = None
    best_epoch: int | None = None
    last_val: dict | None = None
    best_val: dict | None = None
    window: dict | None = None  # loss sums and step count since the last log row (a resumed row averages the same steps)


def train_one_epoch(net, optimizer, scheduler, scaler, loader, device, config: TrainConfig, state: State,
                    dist: Dist, log: Log | None, steps_in_epoch: int, on_step=None, progress: bool = True,
                    ema: WeightEMA | None = None) -> bool:
    """Train over ``loader`` (the rest of one epoch). Returns False when ``config.max_steps`` stopped it."""
    from tqdm import tqdm

    net.train()
    use_amp = config.amp and device.type == "cuda"
    bar = tqdm(total=steps_in_epoch, initial=state.batch, desc=f"epoch {state.epoch + 1}/{config.epochs}",
               unit="step", file=sys.stderr, disable=not (progress and dist.main), dynamic_ncols=True)
    window_t, window_images = time.perf_counter(), 0
    window = state.window or {"count": 0, "sums": dict.fromkeys(LOSS_NAMES, 0.0)}
    try:
        batches = prefetched(loader) if config.prefetch and config.num_workers == 0 else loader
        for images, targets in batches:
            t0 = time.perf_counter()
            images = [im.to(device, non_blocking=True) for im in images]
            targets = [{k: v.to(device, non_blocking=True) for k, v in t.items()} for t in targets]
            with torch.autocast(device_type=device.type, dtype=torch.float16, enabled=use_amp):
                losses = net(images, targets)
                loss = sum(losses.values())
            optimizer.zero_grad(set_to_none=True)
            scaler.scale(loss).backward()
            if config.grad_clip_norm is not None:
                scaler.unscale_(optimizer)
                torch.nn.utils.clip_grad_norm_(
                    [p for g in optimizer.param_groups for p in g["params"]], config.grad_clip_norm, foreach=True)
            scaler.step(optimizer)
            scaler.update()
            scheduler.step()
            n_images = len(images) * dist.world_size
            state.step += 1
            if ema is not None:
                ema.update(state.step)
            state.batch += 1
            state.images += n_images
            state.elapsed_s += time.perf_counter() - t0
            window_images += n_images
            values = {k: float(v.detach()) for k, v in losses.items()}
            for k in LOSS_NAMES:
                window["sums"][k] += values.get(k, 0.0)
            window["count"] += 1
            if dist.main:
                rate = window_images / max(1e-9, time.perf_counter() - window_t)
                bar.set_postfix_str(f"loss {float(loss.detach()):.3f} sem {values.get('loss_semantic', 0):.3f} "
                                    f"part {values.get('loss_part', 0):.3f} mask {values.get('loss_mask', 0):.3f} "
                                    f"{rate:.2f} img/s", refresh=False)
                bar.update(1)
                if log is not None and state.step % config.log_every_steps == 0:
                    n, sums = window["count"], window["sums"]
                    log.row(kind="train", epoch=state.epoch + 1, step=state.step, elapsed_s=state.elapsed_s,
                            lr=scheduler.get_last_lr()[0], images_per_s=rate, loss=sum(sums.values()) / n,
                            **{k: v / n for k, v in sums.items()})
                    window_t, window_images = time.perf_counter(), 0
            if state.step % config.log_every_steps == 0:
                window = {"count": 0, "sums": dict.fromkeys(LOSS_NAMES, 0.0)}
            state.window = window
            if on_step is not None:
                on_step()
            if config.max_steps is not None and state.step >= config.max_steps:
                return False
    finally:
        bar.close()
    return True


def train(dataset: str | Path, out: str | Path, config_path: str | Path | None = None,
          overrides: tuple[str, ...] | list[str] = (), resume: bool = False, progress: bool = True) -> dict:
    """Train (or resume) a run; returns the contents of ``RUN/val_scores.json``. See the module docstring."""
    plan = plan_run(dataset, out, config_path, overrides, resume)
    config, paths = plan.config, plan.paths
    device_kind = "cuda" if config.device == "cuda" or (config.device == "auto" and torch.cuda.is_available()) else "cpu"
    dist = init_distributed(device_kind)
    device = resolve_device(config, dist)
    if device.type == "cuda":
        torch.cuda.set_device(device)
    trainset = TrainSet(plan.dataset, config.augment, config.seed, meta=plan.meta)
    valset = EvalSet(plan.dataset, "val", meta=plan.meta)

    seed_everything(config.seed)
    state = State()
    if plan.state is None:
        net = EfficientPPS(config.model, taxonomy=plan.taxonomy)
    else:  # weights come from the checkpoint
        net = EfficientPPS(config.model, taxonomy=plan.taxonomy, pretrained=False, weights_path=None)
        net.load_state_dict(plan.state["state_dict"])
        net.config = config.model
    net.part_loss = PartLoss(config.part_class_balance, config.part_lovasz_weight)
    net.to(device)
    ema = WeightEMA(net, config.ema_decay, config.ema_tau_steps) if config.ema_decay > 0 else None
    optimizer = build_optimizer(net, config)
    per_rank = math.ceil(len(trainset) / dist.world_size)  # DistributedSampler pads every shard to this
    steps_per_epoch = math.ceil(per_rank / config.batch_size)
    scheduler = build_scheduler(optimizer, config, config.epochs * steps_per_epoch)
    scaler = torch.amp.GradScaler("cuda", enabled=config.amp and device.type == "cuda")
    if plan.state is not None:
        extra = plan.state["extra"]
        optimizer.load_state_dict(extra["optimizer"])
        scheduler.load_state_dict(extra["scheduler"])
        if extra.get("scaler"):
            scaler.load_state_dict(extra["scaler"])
        state = State(**extra["state"])
        if extra.get("world_size", 1) != dist.world_size and state.batch:
            print(f"Warning: resumed with {dist.world_size} processes, saved with {extra.get('world_size')}: "
                  f"epoch {state.epoch + 1} restarts from its first batch", file=sys.stderr)
            state.batch = 0
        set_rng_state(extra["rng"])
        if ema is not None:
            if "ema" not in extra:
                raise MonitorgenError(f"{paths.last}: saved without a weight average; resume with ema_decay = 0")
            ema.load_state_dict(extra["ema"])
    model = net
    if dist.world_size > 1:
        model = torch.nn.parallel.DistributedDataParallel(net, device_ids=[device.index] if device.type == "cuda" else None)

    log = None
    if dist.main:
        paths.root.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(paths.config, config.to_toml().encode())
        log = Log(paths.log, state.step if plan.state is not None else None, log_columns(plan.taxonomy))
        if plan.state is None and paths.scores.exists():
            paths.scores.unlink()
    _barrier(dist)

    def save_last() -> None:
        if not dist.main:
            return
        ckpt.save(paths.last, net, config.model, extra={
            "kind": STATE_KIND, "optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(),
            "scaler": scaler.state_dict(), "state": dataclasses.asdict(state), "rng": rng_state(),
            "train_config": config.to_dict(), "world_size": dist.world_size, "epoch": state.epoch, "step": state.step,
            **({"ema": ema.state_dict()} if ema is not None else {}),
        })

    def averaged():
        return ema.applied() if ema is not None else contextlib.nullcontext()

    def validate() -> None:
        if dist.main:
            saved = rng_state()  # validation must not move the training's random streams
            t0 = time.perf_counter()
            with averaged():
                scores = inference_on_dataset(net, valset, ValScores(net.taxonomy), device, config.val_fusion,
                                              config.val_max_images, progress) if len(valset) else {}
            set_rng_state(saved)
            state.last_val = scores
            log.row(kind="val", epoch=state.epoch + 1, step=state.step,
                    elapsed_s=state.elapsed_s, **{f"val_{k}": v for k, v in scores.items()})
            value = _metric(scores, config.best_metric)
            if state.best_value is None or (value is not None and value > state.best_value) or not len(valset):
                state.best_value, state.best_epoch, state.best_val = value, state.epoch + 1, scores
                with averaged():
                    ckpt.save(paths.best, net, config.model, extra={
                        "kind": "best", "epoch": state.epoch + 1, "step": state.step,
                        "val": {k: v for k, v in scores.items() if v is not None}, "metric": config.best_metric,
                        "train_config": config.to_dict(), **({"weights": "ema"} if ema is not None else {})})
            if progress:
                print(f"val epoch {state.epoch + 1} step {state.step}: {_summary(scores)} "
                      f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
        _barrier(dist)

    stopped = False
    try:
        while state.epoch < config.epochs and not stopped:
            if config.max_steps is not None and state.step >= config.max_steps:
                break
            sampler = EpochSampler(len(trainset), state.epoch, config.seed, dist.rank, dist.world_size,
                                   start=state.batch * config.batch_size)
            loader = DataLoader(trainset, batch_size=config.batch_size, sampler=sampler, collate_fn=collate,
                                num_workers=config.num_workers, worker_init_fn=_worker_init,
                                generator=torch.Generator().manual_seed(config.seed + state.epoch),
                                pin_memory=device.type == "cuda")
            every = config.checkpoint_every_steps

            def on_step() -> None:
                if every and state.step % every == 0 and state.batch < steps_per_epoch:
                    save_last()

            finished = train_one_epoch(model, optimizer, scheduler, scaler, loader, device, config, state, dist,
                                       log, steps_per_epoch, on_step, progress, ema)
            epoch_end = state.batch >= steps_per_epoch
            stopped = not finished and not epoch_end
            if epoch_end:
                last = state.epoch + 1 == config.epochs
                if (state.epoch + 1) % config.val_every == 0 or last or not finished:
                    validate()
                state.epoch += 1
                state.batch = 0
                stopped = not finished
            else:
                validate()
            save_last()
    finally:
        if log is not None:
            log.close()
    result = {
        "complete": state.epoch >= config.epochs, "epoch": state.epoch, "step": state.step,
        "train_seconds": round(state.elapsed_s, 1), "images": state.images,
        "images_per_s": round(state.images / state.elapsed_s, 3) if state.elapsed_s else None,
        "best_metric": config.best_metric, "best_epoch": state.best_epoch,
        "best": state.best_val, "last": state.last_val, "fusion": config.val_fusion,
        "val_images": len(valset) if config.val_max_images is None else min(len(valset), config.val_max_images),
        "dataset": str(plan.dataset),
    }
    if dist.main:
        write_json(paths.scores, result)
    _barrier(dist)
    return result


def _metric(scores: dict, name: str) -> float | None:
    v = scores.get(name)
    if v is None and name != "mIoU":
        v = scores.get("mIoU")  # PartPQ missing (no class present): fall back
    return v


def _summary(scores: dict) -> str:
    def f(k):
        v = scores.get(k)
        return "-" if v is None else f"{v:.1f}"

    return (f"PartPQ {f('PartPQ')} PQ {f('PQ')} mIoU {f('mIoU')} seal IoU {f('iou_seal')} "
            f"instances matched {f('instances_recall')} %")


def read_scores(run: str | Path) -> dict:
    return read_json(RunPaths(Path(run)).scores)
