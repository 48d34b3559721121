"""The training's weight average: an exponential moving average of the network's weights (ultralytics'
``ModelEMA``, detectron2's model EMA).

After optimiser step t = 1, 2, ... every floating-point parameter and buffer w of the network moves its average

    w_ema <- d_t w_ema + (1 - d_t) w,        d_t = d (1 - exp(-t / tau))

so the average starts at the current weights (d_t ~ 0 while t << tau) and ends as a window of about
1 / (1 - d) steps; integer buffers are copied. A few hundred CPU steps end on a noisy last step: the average
lies nearer the minimum than any one step does, which is why validation, ``checkpoint_best.pt`` and the final
network use it (:meth:`WeightEMA.applied`), and ``checkpoint_last.pt`` stores it for an exact resume.
This module owns the average only; the loop (:mod:`model.engine.loop`) decides when to update and apply it.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator

import torch
from torch import nn


class WeightEMA:
    """The moving average of ``net``'s state (the tensors of ``net.state_dict()``), updated in place."""

    def __init__(self, net: nn.Module, decay: float, tau_steps: float) -> None:
        if not 0.0 < decay < 1.0:
            raise ValueError(f"ema decay must lie in (0, 1), got {decay}")
        if tau_steps <= 0:
            raise ValueError(f"ema tau_steps must be > 0, got {tau_steps}")
        self.net, self.decay, self.tau = net, decay, tau_steps
        self.average = {k: v.detach().clone() for k, v in net.state_dict().items()}

    def factor(self, step: int) -> float:
        """d_t of the module docstring."""
        return self.decay * (1.0 - math.exp(-step / self.tau))

    @torch.no_grad()
    def update(self, step: int) -> None:
        d = self.factor(step)
        current = self.net.state_dict()
        floats = [k for k, v in self.average.items() if v.is_floating_point()]
        torch._foreach_lerp_([self.average[k] for k in floats], [current[k].detach() for k in floats], 1.0 - d)
        for k, v in self.average.items():
            if not v.is_floating_point():
                v.copy_(current[k])

    def state_dict(self) -> dict[str, torch.Tensor]:
        return self.average

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        missing = set(self.average) ^ set(state)
        if missing:
            raise ValueError(f"ema state does not fit the network: {sorted(missing)[:3]}")
        for k, v in state.items():
            self.average[k].copy_(v)

    @contextlib.contextmanager
    def applied(self) -> Iterator[None]:
        """The network holds the averaged weights inside the block, its own outside (restored exactly)."""
        own = {k: v.detach().clone() for k, v in self.net.state_dict().items()}
        self.net.load_state_dict(self.average)
        try:
            yield
        finally:
            self.net.load_state_dict(own)
