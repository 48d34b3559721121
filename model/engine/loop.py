"""The training loop (after torchvision's references/detection): ``train(dataset, out, config, resume)``.

What ``monitorgen train`` calls:

    plan_run: check dataset, config, run folder, checkpoint -> nothing written on an error
    for epoch:  train_one_epoch (AdamW, warm-up + cosine, AMP on CUDA, DDP under torchrun)
                validate on the val split when due (ValScores through inference_on_dataset, on the weight average)
                RUN/checkpoint_best.pt when the best metric improved; RUN/checkpoint_last.pt (the resume state)

A stop by ``max_steps`` validates and saves where it stopped; ``checkpoint_every_steps`` saves inside an
epoch too. Owns the order of the steps; the run folder, resume state, processes, optimisation and log are
the engine's other modules (:mod:`model.engine`). Must not import capture, render or mask.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from monitorgen.io import write_json

from ..data import EpochSampler, EvalSet, TrainSet, collate, prefetched
from ..evaluation.inference import inference_on_dataset
from ..evaluation.val_scores import ValScores
from . import distributed
from .distributed import Dist, barrier
from .log import Log, add_losses, empty_window, progress_bar, step_text, val_summary
from .memory import keep_freed_memory
from .optim import Training, build_training
from .resume import State, restore, rng_kept, save_state, seed_everything, worker_init
from .run_folder import Plan, keep_if_best, open_run_folder, plan_run, run_result


@dataclass
class Run:
    """One run as the loop sees it: the checked plan, this process, the network and its optimisation, the state."""

    plan: Plan
    dist: Dist
    device: torch.device
    training: Training
    state: State
    trainset: TrainSet
    valset: EvalSet
    steps_per_epoch: int
    log: Log | None  # rank 0's
    progress: bool


def train(dataset: str | Path, out: str | Path, config_path: str | Path | None = None,
          overrides: tuple[str, ...] | list[str] = (), resume: bool = False, progress: bool = True) -> dict:
    """Train (or resume) a run; returns the contents of ``RUN/val_scores.json``. See the module docstring."""
    plan = plan_run(dataset, out, config_path, overrides, resume)
    config = plan.config
    dist, device = distributed.start(config)
    if device.type == "cpu":
        keep_freed_memory()  # each step reuses the last one's pages (model.engine.memory)
    trainset = TrainSet(plan.dataset, config.augment, config.seed, meta=plan.meta)
    valset = EvalSet(plan.dataset, "val", meta=plan.meta)
    seed_everything(config.seed)
    steps = distributed.steps_per_epoch(len(trainset), dist, config.batch_size)
    weights = None if plan.state is None else plan.state["state_dict"]  # resuming: from the checkpoint
    training = build_training(config, plan.taxonomy, weights, device, config.epochs * steps)
    state = State() if plan.state is None else restore(training, plan.state, dist.world_size, plan.paths.last)
    training.model = distributed.wrap(training.net, dist, device)
    log = open_run_folder(plan, None if plan.state is None else state.step) if dist.main else None
    barrier(dist)
    run = Run(plan, dist, device, training, state, trainset, valset, steps, log, progress)
    try:
        while state.epoch < config.epochs and not (config.max_steps is not None and state.step >= config.max_steps):
            if not run_epoch(run):
                break
    finally:
        if log is not None:
            log.close()
    result = run_result(plan, state, valset)
    if dist.main:
        write_json(plan.paths.scores, result)
    barrier(dist)
    return result


def run_epoch(run: Run) -> bool:
    """The rest of epoch ``state.epoch``, its validation when due, ``checkpoint_last.pt``. False: ``max_steps``
    stopped it (then it validates where it stopped)."""
    config, state, dist = run.plan.config, run.state, run.dist
    sampler = EpochSampler(len(run.trainset), state.epoch, config.seed, dist.rank, dist.world_size,
                           start=state.batch * config.batch_size)
    loader = DataLoader(run.trainset, batch_size=config.batch_size, sampler=sampler, collate_fn=collate,
                        num_workers=config.num_workers, worker_init_fn=worker_init,
                        generator=torch.Generator().manual_seed(config.seed + state.epoch),
                        pin_memory=run.device.type == "cuda")
    finished = train_one_epoch(run, loader)
    if state.batch >= run.steps_per_epoch:  # the epoch's end
        if (state.epoch + 1) % config.val_every == 0 or state.epoch + 1 == config.epochs or not finished:
            validate(run)
        state.epoch += 1
        state.batch = 0
    else:
        validate(run)
    save_last(run)
    return finished


def train_one_epoch(run: Run, loader: DataLoader) -> bool:
    """Train over ``loader`` (the rest of one epoch). Returns False when ``config.max_steps`` stopped it."""
    config, state, dist, device, t = run.plan.config, run.state, run.dist, run.device, run.training
    t.model.train()
    use_amp = config.amp and device.type == "cuda"
    bar = progress_bar(run.steps_per_epoch, state.batch, state.epoch + 1, config.epochs, run.progress and dist.main)
    window_t, window_images = time.perf_counter(), 0
    window = state.window or empty_window()
    every = config.checkpoint_every_steps
    try:
        batches = prefetched(loader) if config.prefetch and config.num_workers == 0 else loader
        for images, targets in batches:
            t0 = time.perf_counter()
            images = [im.to(device, non_blocking=True) for im in images]
            targets = [{k: v.to(device, non_blocking=True) for k, v in target.items()} for target in targets]
            with torch.autocast(device_type=device.type, dtype=torch.float16, enabled=use_amp):
                losses = t.model(images, targets)
                loss = sum(losses.values())
            t.optimizer.zero_grad(set_to_none=True)
            t.scaler.scale(loss).backward()
            if config.grad_clip_norm is not None:
                t.scaler.unscale_(t.optimizer)
                torch.nn.utils.clip_grad_norm_(
                    [p for g in t.optimizer.param_groups for p in g["params"]], config.grad_clip_norm, foreach=True)
            t.scaler.step(t.optimizer)
            t.scaler.update()
            t.scheduler.step()
            n_images = len(images) * dist.world_size
            state.step += 1
            if t.ema is not None:
                t.ema.update(state.step)
            state.batch += 1
            state.images += n_images
            state.elapsed_s += time.perf_counter() - t0
            window_images += n_images
            values = {k: float(v.detach()) for k, v in losses.items()}
            add_losses(window, values)
            if dist.main:
                rate = window_images / max(1e-9, time.perf_counter() - window_t)
                bar.set_postfix_str(step_text(float(loss.detach()), values, rate), refresh=False)
                bar.update(1)
                if run.log is not None and state.step % config.log_every_steps == 0:
                    run.log.train(state.epoch + 1, state.step, state.elapsed_s, t.scheduler.get_last_lr()[0], rate,
                                  window)
                    window_t, window_images = time.perf_counter(), 0
            if state.step % config.log_every_steps == 0:
                window = empty_window()
            state.window = window
            if every and state.step % every == 0 and state.batch < run.steps_per_epoch:
                save_last(run)
            if config.max_steps is not None and state.step >= config.max_steps:
                return False
    finally:
        bar.close()
    return True


def validate(run: Run) -> None:
    """Rank 0 scores the network (its weight average where kept) on the val split, logs the scores and keeps
    ``checkpoint_best.pt`` when the best metric improved; the other processes wait for it."""
    if run.dist.main:
        config, state, net = run.plan.config, run.state, run.training.net
        t0 = time.perf_counter()
        with rng_kept(), run.training.averaged():
            scores = inference_on_dataset(net, run.valset, ValScores(net.taxonomy), run.device, config.val_fusion,
                                          config.val_max_images, run.progress) if len(run.valset) else {}
        state.last_val = scores
        run.log.val(state.epoch + 1, state.step, state.elapsed_s, scores)
        keep_if_best(run.plan.paths.best, run.training, config, state, scores, always=not len(run.valset))
        if run.progress:
            print(f"val epoch {state.epoch + 1} step {state.step}: {val_summary(scores)} "
                  f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    barrier(run.dist)


def save_last(run: Run) -> None:
    """Rank 0 writes ``checkpoint_last.pt`` (:func:`model.engine.resume.save_state`)."""
    if run.dist.main:
        save_state(run.plan.paths.last, run.training, run.state, run.plan.config, run.dist.world_size)
