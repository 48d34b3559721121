"""The processes and the device of a run: one process, or several under ``torchrun`` with DDP.

Under ``torchrun`` (env ``WORLD_SIZE`` > 1) each process joins ``init_process_group`` (nccl on CUDA, gloo on
the CPU), takes the GPU of its ``LOCAL_RANK``, trains its shard of every epoch (:class:`model.data.EpochSampler`
pads each shard to ``ceil(n / world_size)`` items) inside DistributedDataParallel, and rank 0 alone validates
and writes (:attr:`Dist.main`); :func:`barrier` keeps the others waiting while it does. One process otherwise,
with nothing initialised. Owns the process group, the device and the DDP wrapper only.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import torch
import torch.distributed as td

from monitorgen.errors import MonitorgenError

from ..train_config import TrainConfig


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
    if not td.is_initialized():
        td.init_process_group(backend="nccl" if device_kind == "cuda" else "gloo")
    return Dist(td.get_rank(), td.get_world_size(), int(os.environ.get("LOCAL_RANK", "0")))


def barrier(dist: Dist) -> None:
    if dist.world_size > 1:
        td.barrier()


def resolve_device(config: TrainConfig, dist: Dist) -> torch.device:
    if config.device == "cuda" or (config.device == "auto" and torch.cuda.is_available()):
        if not torch.cuda.is_available():
            raise MonitorgenError("device = \"cuda\" in the config, but no CUDA device is available")
        return torch.device("cuda", dist.local_rank)
    return torch.device("cpu")


def start(config: TrainConfig) -> tuple[Dist, torch.device]:
    """This process's place in the run and its device (the process group joined first, as torchrun needs)."""
    wants_cuda = config.device == "cuda" or (config.device == "auto" and torch.cuda.is_available())
    dist = init_distributed("cuda" if wants_cuda else "cpu")
    device = resolve_device(config, dist)
    if device.type == "cuda":
        torch.cuda.set_device(device)
    return dist, device


def steps_per_epoch(items: int, dist: Dist, batch_size: int) -> int:
    """Optimiser steps of one epoch in each process: its shard (padded to the same size everywhere) in batches."""
    per_rank = math.ceil(items / dist.world_size)
    return math.ceil(per_rank / batch_size)


def wrap(net: torch.nn.Module, dist: Dist, device: torch.device) -> torch.nn.Module:
    """``net`` inside DistributedDataParallel under torchrun (gradients averaged over the processes), else itself."""
    if dist.world_size == 1:
        return net
    return torch.nn.parallel.DistributedDataParallel(net, device_ids=[device.index] if device.type == "cuda" else None)
