"""The network and what moves it: AdamW, the lr schedule, the GradScaler and the weight average, built for a config.

AdamW takes two parameter groups: the backbone at ``lr * backbone_lr_factor`` (frozen when the factor is 0)
and everything else at ``lr``. The lr after optimiser step s of S (``warmup_steps`` = W, ``min_lr_fraction`` =
f) is the peak times

    0.1 + 0.9 s / W                                   for s < W
    f + (1 - f) (1 + cos(pi t)) / 2,  t = min(1, (s - W) / max(1, S - W))   after

The GradScaler is on with AMP on CUDA only. :class:`Training` holds them together for the loop and the resume
state; this module builds them and decides nothing about when they step.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import torch

from monitorgen.taxonomy import Taxonomy

from ..efficientpps import EfficientPPS
from ..losses import PartLoss
from ..train_config import TrainConfig
from .ema import WeightEMA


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


@dataclass
class Training:
    """The network, the module the loop calls (``net`` inside DDP under torchrun), and what moves the weights."""

    net: EfficientPPS
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LambdaLR
    scaler: torch.amp.GradScaler
    ema: WeightEMA | None
    model: torch.nn.Module | None = None  # set by the loop once the resume state is in (model.engine.distributed.wrap)

    def averaged(self) -> contextlib.AbstractContextManager:
        """The network holds its weight average inside the block, where one is kept."""
        return self.ema.applied() if self.ema is not None else contextlib.nullcontext()


def build_training(config: TrainConfig, taxonomy: Taxonomy, weights: dict | None, device: torch.device,
                   total_steps: int) -> Training:
    """A new network sized from ``taxonomy`` (or one holding ``weights``, a checkpoint's) and its optimisation."""
    if weights is None:
        net = EfficientPPS(config.model, taxonomy=taxonomy)
    else:
        net = EfficientPPS(config.model, taxonomy=taxonomy, pretrained=False, weights_path=None)
        net.load_state_dict(weights)
        net.config = config.model
    net.part_loss = PartLoss(config.part_class_balance, config.part_lovasz_weight)
    net.to(device)
    ema = WeightEMA(net, config.ema_decay, config.ema_tau_steps) if config.ema_decay > 0 else None
    optimizer = build_optimizer(net, config)
    scheduler = build_scheduler(optimizer, config, total_steps)
    scaler = torch.amp.GradScaler("cuda", enabled=config.amp and device.type == "cuda")
    return Training(net, optimizer, scheduler, scaler, ema)
