"""The resume state: where a run stands, the random streams, and ``RUN/checkpoint_last.pt`` that holds them.

``checkpoint_last.pt`` is the :mod:`model.export.checkpoint` format with ``extra["kind"] == "train-state"``:
the network, optimizer, scheduler, GradScaler, the weight average where kept, :class:`State` (epoch, batches
done in it, steps, time, images, best score, the log's loss window), the torch / numpy / python RNG states
and the training config.

Exact resume: the data order is a function of (seed, epoch) and each item's augmentation of (seed, epoch,
index) (:mod:`model.data`); the checkpoint holds the position in the epoch and the RNG states (torch's drives
the RPN and RoI sampling); validation runs inside :func:`rng_kept`. So on a CPU, stopping after any step and
resuming gives the weights of an uninterrupted run. Owns the state and its file; not when it is saved.
"""

from __future__ import annotations

import contextlib
import dataclasses
import random
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from monitorgen.errors import MonitorgenError

from ..export import checkpoint as ckpt
from ..train_config import TrainConfig
from .optim import Training

STATE_KIND = "train-state"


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


@contextlib.contextmanager
def rng_kept() -> Iterator[None]:
    """The random streams leave the block as they entered it (validation must not move the training's)."""
    saved = rng_state()
    yield
    set_rng_state(saved)


def worker_init(worker_id: int) -> None:
    # Items seed their own generators (model.data); the globals are seeded too, for any library code.
    seed = torch.initial_seed() % 2**32
    np.random.seed(seed)
    random.seed(seed)


def save_state(path: Path, training: Training, state: State, config: TrainConfig, world_size: int) -> None:
    """``checkpoint_last.pt``: everything an exact resume needs."""
    ckpt.save(path, training.net, config.model, extra={
        "kind": STATE_KIND, "optimizer": training.optimizer.state_dict(), "scheduler": training.scheduler.state_dict(),
        "scaler": training.scaler.state_dict(), "state": dataclasses.asdict(state), "rng": rng_state(),
        "train_config": config.to_dict(), "world_size": world_size, "epoch": state.epoch, "step": state.step,
        **({"ema": training.ema.state_dict()} if training.ema is not None else {}),
    })


def restore(training: Training, payload: dict, world_size: int, where: Path) -> State:
    """Put the state of ``payload`` (``where``'s, its network already in ``training.net``) back; returns where it stood.

    Resumed with another number of processes, the epoch restarts from its first batch (the shards differ)."""
    extra = payload["extra"]
    training.optimizer.load_state_dict(extra["optimizer"])
    training.scheduler.load_state_dict(extra["scheduler"])
    if extra.get("scaler"):
        training.scaler.load_state_dict(extra["scaler"])
    state = State(**extra["state"])
    if extra.get("world_size", 1) != world_size and state.batch:
        print(f"Warning: resumed with {world_size} processes, saved with {extra.get('world_size')}: "
              f"epoch {state.epoch + 1} restarts from its first batch", file=sys.stderr)
        state.batch = 0
    set_rng_state(extra["rng"])
    if training.ema is not None:
        if "ema" not in extra:
            raise MonitorgenError(f"{where}: saved without a weight average; resume with ema_decay = 0")
        training.ema.load_state_dict(extra["ema"])
    return state
