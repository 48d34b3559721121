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

The concat is never built in :meth:`SemanticHead.forward`: the 1 x 1 classifier commutes with the bilinear
upsampling, so it runs on each map first and the few-channel logits are upsampled and summed
(:func:`classify_trunk`; :meth:`SemanticHead.features` builds the concat itself, the formula above).

The MC modules sit where context features (DPC) meet detail features, i.e. between 32->16 and 16->8, as
in EfficientPS's figure; 8->4 joins two LSFE outputs and is a plain bilinear upsample. The output has the
pyramid's input resolution (4 x P4). Owns the head only; losses live in :mod:`model.losses`.

Output stride 8 (``output_stride=8``, ``head_output_stride`` of :class:`model.config.EfficientPPSConfig`): no LSFE on P4;
the aggregation and the 1 x 1 classifier run at 1/8 and one bilinear x8 upsample of the logits ends the head::

    logits = up8( 1x1( concat[up4(D32), up2(D16), L8] ) )

At 480 x 480 the stride-4 branch (LSFE on 120 x 120, the 4-map concat and the classifier at 1/4) is more than
half of the head's time on a CPU; thing boundaries come from the instance head's masks in the fusion, and the
parts' from the bilinear upsampling of the 1/8 logits. Not the default: on the 96 px overfit of
tests/test_efficientpps.py it labels 0.65-0.79 of the pixels right where stride 4 labels 0.81-0.91
(docs/scale.md, "Inference speed").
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


OUTPUT_STRIDES = (4, 8)
"""Resolutions the head can aggregate and classify at: 4 (EfficientPS) or 8 (module docstring)."""


class SemanticHead(nn.Module):
    """``forward(pyramid) -> logits (B, num_classes, 4 H4, 4 W4)`` from the FPN dict ``"0".."3"`` (strides 4..32)."""

    def __init__(
        self, in_channels: int, num_classes: int, channels: int = 64, norm: str = "batch", groups: int = 8,
        output_stride: int = 4,
    ) -> None:
        super().__init__()
        if output_stride not in OUTPUT_STRIDES:
            raise ValueError(f"output_stride must be one of {OUTPUT_STRIDES}, got {output_stride!r}")
        self.num_classes = num_classes
        self.output_stride = output_stride
        if output_stride == 4:  # absent at stride 8: its weights are not in such a network's state dict
            self.lsfe4 = LSFE(in_channels, channels, norm, groups)
        self.lsfe8 = LSFE(in_channels, channels, norm, groups)
        self.dpc16 = DPC(in_channels, channels, norm, groups)
        self.dpc32 = DPC(in_channels, channels, norm, groups)
        self.mc32 = MismatchCorrection(channels, norm, groups)
        self.mc16 = MismatchCorrection(channels, norm, groups)
        self.classifier = nn.Conv2d((4 if output_stride == 4 else 3) * channels, num_classes, 1)

    @property
    def feature_channels(self) -> int:
        """Channels of :meth:`features` (the classifier's input)."""
        return self.classifier.in_channels

    def trunk(self, pyramid: "OrderedDict[str, torch.Tensor]") -> tuple[list[torch.Tensor], tuple[int, int]]:
        """The maps the classifier reads, each before its upsampling to 1/``output_stride`` (the last one is
        at that resolution), and the output size (4 x P4): ``[D32, D16, up2(L8), L4]`` (stride 8: ``[D32,
        D16, L8]``). ``up2(L8)`` is computed once, for ``L4`` and for the classifier."""
        p4, p8, p16, p32 = (pyramid[k] for k in ("0", "1", "2", "3"))
        s4, s8, s16 = p4.shape[-2:], p8.shape[-2:], p16.shape[-2:]
        d32 = self.dpc32(p32)
        d16 = self.dpc16(p16) + self.mc32(d32, s16)
        l8 = self.lsfe8(p8) + self.mc16(d16, s8)
        size = (4 * s4[0], 4 * s4[1])
        if self.output_stride == 8:
            return [d32, d16, l8], size
        up_l8 = _up(l8, s4)
        return [d32, d16, up_l8, self.lsfe4(p4) + up_l8], size

    def features(self, pyramid: "OrderedDict[str, torch.Tensor]") -> tuple[torch.Tensor, tuple[int, int]]:
        """The aggregated features (the concat of the module docstring, at 1/``output_stride``) and the output
        size; :func:`classify` of them equals :func:`classify_trunk` of :meth:`trunk`."""
        maps, size = self.trunk(pyramid)
        return concat_trunk(maps), size

    def forward(self, pyramid: "OrderedDict[str, torch.Tensor]") -> torch.Tensor:
        return classify_trunk(self.classifier, *self.trunk(pyramid))


def concat_trunk(maps: list[torch.Tensor]) -> torch.Tensor:
    """The maps of :meth:`SemanticHead.trunk` upsampled to the last one's resolution and concatenated."""
    at = maps[-1].shape[-2:]
    return torch.cat([m if m.shape[-2:] == at else _up(m, at) for m in maps], dim=1)


def classify(classifier: nn.Module, features: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """1 x 1 classifier, then one bilinear upsample of the logits to ``size``."""
    # NCHW for the few-channel logits: the fusion reads them class by class (channels_last would stride).
    return _up(classifier(features).contiguous(), size)


def classify_trunk(classifier: nn.Conv2d, maps: list[torch.Tensor], size: tuple[int, int]) -> torch.Tensor:
    """:func:`classify` of the concat of ``maps`` upsampled to the last one's resolution, without the concat.

    A 1 x 1 conv is a per-pixel linear map and bilinear upsampling a per-channel one with weights that sum to
    1, so they commute: ``W concat[up(m_i)] + b = sum_i up(W_i m_i) + b``, with ``W_i`` the classifier's input
    columns of ``m_i``. Each coarse map is upsampled with the classes' few channels instead of the head's 64,
    and the 4 x 64-channel concat at 1/4 (and its backward's strided copies) is never made.
    """
    at = maps[-1].shape[-2:]
    logits, start = None, 0
    for m in maps:
        w = classifier.weight[:, start:start + m.shape[1]]
        start += m.shape[1]
        part = F.conv2d(m, w)
        part = part if part.shape[-2:] == at else _up(part, at)
        logits = part if logits is None else logits + part
    if start != classifier.in_channels:
        raise ValueError(f"the classifier reads {classifier.in_channels} channels, the maps have {start}")
    if classifier.bias is not None:
        logits = logits + classifier.bias.view(1, -1, 1, 1)
    return _up(logits.contiguous(), size)
