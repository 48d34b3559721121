"""EfficientPS's semantic head: LSFE on P4/P8, DPC on P16/P32, mismatch correction, concat at 1/4, 1 x 1 conv.

Modules (all convs depthwise separable, each followed by norm + leaky ReLU)::

    LSFE(x)  = Sep3x3(Sep3x3(x))                     large-scale feature extractor (fine levels: detail)
    DPC(x)   = 1x1( concat[a, Sep_{1,1}(a), Sep_{6,21}(a), c, Sep_{6,3}(c)] ),
               a = Sep_{1,6}(x), c = Sep_{18,15}(a)   dense prediction cell (coarse levels: context);
               subscripts are (row, column) dilation rates, arranged as DeepLab's searched DPC
    MC(x)    = up2(Sep3x3(Sep3x3(x)))                mismatch correction before adding coarse to fine

Aggregation (coarse to fine)::

    D32 = DPC(P32);  D16 = DPC(P16) + MC(D32);  L8 = LSFE(P8) + MC(D16);  L4 = LSFE(P4) + up2(L8)
    logits = up4( 1x1( concat[up8(D32), up4(D16), up2(L8), L4] ) )

The MC modules sit where context features (DPC) meet detail features, i.e. between 32->16 and 16->8, as
in EfficientPS's figure; 8->4 joins two LSFE outputs and is a plain bilinear upsample. The output has the
pyramid's input resolution (4 x P4). Owns the head only; losses live in :mod:`model.losses`.
"""

from __future__ import annotations

from collections import OrderedDict

import torch
import torch.nn.functional as F
from torch import nn

from ..layers import LEAKY_SLOPE, SeparableConv, norm_layer

DPC_DILATIONS = ((1, 6), (1, 1), (6, 21), (18, 15), (6, 3))
"""Dilation rates (row, column) of DPC's five separable convs: a, and then from a, from a, from a, from c."""


def _up(x: torch.Tensor, size) -> torch.Tensor:
    return F.interpolate(x, size=size, mode="bilinear", align_corners=False)


class LSFE(nn.Sequential):
    def __init__(self, in_channels: int, channels: int, norm: str = "batch", groups: int = 8) -> None:
        super().__init__(SeparableConv(in_channels, channels, 3, 1, norm, groups), SeparableConv(channels, channels, 3, 1, norm, groups))


class DPC(nn.Module):
    def __init__(self, in_channels: int, channels: int, norm: str = "batch", groups: int = 8) -> None:
        super().__init__()
        d = DPC_DILATIONS
        self.first = SeparableConv(in_channels, channels, 3, d[0], norm, groups)
        self.local = SeparableConv(channels, channels, 3, d[1], norm, groups)
        self.wide = SeparableConv(channels, channels, 3, d[2], norm, groups)
        self.far = SeparableConv(channels, channels, 3, d[3], norm, groups)
        self.far_refine = SeparableConv(channels, channels, 3, d[4], norm, groups)
        self.project = nn.Sequential(
            nn.Conv2d(5 * channels, channels, 1, bias=False),
            norm_layer(channels, norm, groups),
            nn.LeakyReLU(LEAKY_SLOPE, inplace=True),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a = self.first(x)
        c = self.far(a)
        return self.project(torch.cat([a, self.local(a), self.wide(a), c, self.far_refine(c)], dim=1))


class MismatchCorrection(nn.Module):
    def __init__(self, channels: int, norm: str = "batch", groups: int = 8) -> None:
        super().__init__()
        self.convs = nn.Sequential(SeparableConv(channels, channels, 3, 1, norm, groups), SeparableConv(channels, channels, 3, 1, norm, groups))

    def forward(self, x: torch.Tensor, size) -> torch.Tensor:
        return _up(self.convs(x), size)


class SemanticHead(nn.Module):
    """``forward(pyramid) -> logits (B, num_classes, 4 H4, 4 W4)`` from the FPN dict ``"0".."3"`` (strides 4..32)."""

    def __init__(
        self, in_channels: int, num_classes: int, channels: int = 64, norm: str = "batch", groups: int = 8
    ) -> None:
        super().__init__()
        self.num_classes = num_classes
        self.lsfe4 = LSFE(in_channels, channels, norm, groups)
        self.lsfe8 = LSFE(in_channels, channels, norm, groups)
        self.dpc16 = DPC(in_channels, channels, norm, groups)
        self.dpc32 = DPC(in_channels, channels, norm, groups)
        self.mc32 = MismatchCorrection(channels, norm, groups)
        self.mc16 = MismatchCorrection(channels, norm, groups)
        self.classifier = nn.Conv2d(4 * channels, num_classes, 1)

    def forward(self, pyramid: "OrderedDict[str, torch.Tensor]") -> torch.Tensor:
        p4, p8, p16, p32 = (pyramid[k] for k in ("0", "1", "2", "3"))
        s4, s8, s16 = p4.shape[-2:], p8.shape[-2:], p16.shape[-2:]
        d32 = self.dpc32(p32)
        d16 = self.dpc16(p16) + self.mc32(d32, s16)
        l8 = self.lsfe8(p8) + self.mc16(d16, s8)
        l4 = self.lsfe4(p4) + _up(l8, s4)
        fused = torch.cat([_up(d32, s4), _up(d16, s4), _up(l8, s4), l4], dim=1)
        # NCHW for the few-channel logits: the fusion reads them class by class (channels_last would stride).
        logits = self.classifier(fused).contiguous()
        return _up(logits, (4 * s4[0], 4 * s4[1]))
