"""The 2-way feature pyramid of EfficientPS: a top-down and a bottom-up branch, summed per level.

Given backbone features C4, C8, C16, C32 (strides 4..32), with two independent sets of 1 x 1 laterals
``a_i`` (top-down) and ``b_i`` (bottom-up)::

    T32 = a32(C32),  T_i = a_i(C_i) + up2(T_2i)          (top-down, cumulative from coarse to fine)
    B4  = b4(C4),    B_i = b_i(C_i) + down2(B_i/2)       (bottom-up, cumulative from fine to coarse)
    P_i = SepConv3x3(T_i + B_i)

``up2`` is nearest-neighbour x2, ``down2`` a parameter-free 2 x 2 average pool (EfficientPS downsamples by a
factor 2 without parameters in the bottom-up path). The input size must be divisible by 32 (the network pads).
Owns only the pyramid; knows nothing of backbones or heads.
"""

from __future__ import annotations

from collections import OrderedDict

import torch
import torch.nn.functional as F
from torch import nn

from .layers import SeparableConv, conv1x1_norm

LEVEL_NAMES = ("0", "1", "2", "3")
"""Keys of the pyramid dict (strides 4, 8, 16, 32), the names torchvision's RoI pooling expects."""


class TwoWayFPN(nn.Module):
    """``forward([C4, C8, C16, C32]) -> OrderedDict("0": P4, "1": P8, "2": P16, "3": P32)``, each ``out_channels`` wide."""

    def __init__(self, in_channels: tuple[int, ...], out_channels: int = 96, norm: str = "batch", groups: int = 8) -> None:
        super().__init__()
        self.out_channels = out_channels
        self.top_down_laterals = nn.ModuleList(conv1x1_norm(c, out_channels, norm, groups) for c in in_channels)
        self.bottom_up_laterals = nn.ModuleList(conv1x1_norm(c, out_channels, norm, groups) for c in in_channels)
        self.outputs = nn.ModuleList(SeparableConv(out_channels, out_channels, 3, 1, norm, groups) for _ in in_channels)

    def forward(self, features: list[torch.Tensor]) -> "OrderedDict[str, torch.Tensor]":
        n = len(features)
        top_down: list[torch.Tensor] = [None] * n  # type: ignore[list-item]
        top_down[-1] = self.top_down_laterals[-1](features[-1])
        for i in range(n - 2, -1, -1):
            top_down[i] = self.top_down_laterals[i](features[i]) + F.interpolate(
                top_down[i + 1], size=features[i].shape[-2:], mode="nearest"
            )
        bottom_up = self.bottom_up_laterals[0](features[0])
        pyramid = OrderedDict()
        for i in range(n):
            if i > 0:
                bottom_up = self.bottom_up_laterals[i](features[i]) + F.avg_pool2d(bottom_up, 2, ceil_mode=True)
            pyramid[LEVEL_NAMES[i]] = self.outputs[i](top_down[i] + bottom_up)
        return pyramid
