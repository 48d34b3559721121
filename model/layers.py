"""Building blocks shared by the FPN and the heads: normalisation choice and depthwise separable convolutions.

EfficientPS replaces standard convolutions by depthwise separable ones throughout (and iABN-sync + leaky ReLU
for normalisation); here iABN is replaced by plain BatchNorm or GroupNorm followed by leaky ReLU
(see :class:`model.config.EfficientPPSConfig` for the choice). No knowledge of any head lives here.
"""

from __future__ import annotations

from torch import nn

LEAKY_SLOPE = 0.01  # iABN's default leaky ReLU slope in EfficientPS


def norm_layer(channels: int, norm: str = "batch", groups: int = 8) -> nn.Module:
    """BatchNorm2d, or GroupNorm with ``groups`` groups (fewer when ``channels`` is not divisible)."""
    if norm == "batch":
        return nn.BatchNorm2d(channels)
    if norm == "group":
        g = groups
        while channels % g:
            g -= 1
        return nn.GroupNorm(g, channels)
    raise ValueError(f"norm must be 'batch' or 'group', got {norm!r}")


class SeparableConv(nn.Sequential):
    """Depthwise k x k (optionally dilated, per-axis) conv, pointwise 1 x 1 conv, norm, leaky ReLU.

    Parameters: ``in * k * k + in * out`` (+ norm), against ``in * out * k * k`` for a standard conv. One norm
    after the pair (as EfficientPS's iABN) rather than after each conv: fewer kernels on CPU.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        kernel_size: int = 3,
        dilation: int | tuple[int, int] = 1,
        norm: str = "batch",
        groups: int = 8,
        stride: int = 1,
    ) -> None:
        d = (dilation, dilation) if isinstance(dilation, int) else tuple(dilation)
        padding = (d[0] * (kernel_size - 1) // 2, d[1] * (kernel_size - 1) // 2)
        super().__init__(
            nn.Conv2d(in_channels, in_channels, kernel_size, stride, padding, d, groups=in_channels, bias=False),
            nn.Conv2d(in_channels, out_channels, 1, bias=False),
            norm_layer(out_channels, norm, groups),
            nn.LeakyReLU(LEAKY_SLOPE, inplace=True),
        )


def conv1x1_norm(in_channels: int, out_channels: int, norm: str = "batch", groups: int = 8) -> nn.Sequential:
    """1 x 1 conv + norm (a lateral connection; no activation, as in FPN laterals)."""
    return nn.Sequential(nn.Conv2d(in_channels, out_channels, 1, bias=False), norm_layer(out_channels, norm, groups))
