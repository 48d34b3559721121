"""Separable convolutions and the norm choice."""

import pytest
import torch

from model.layers import SeparableConv, norm_layer


def test_separable_conv_has_the_separable_parameter_count_and_keeps_size_with_dilation():
    conv = SeparableConv(16, 32, 3, dilation=(6, 21))
    weights = sum(m.weight.numel() for m in conv if isinstance(m, torch.nn.Conv2d))
    assert weights == 16 * 9 + 16 * 32  # a standard 3x3 conv would have 16 * 32 * 9
    assert conv(torch.randn(1, 16, 20, 30)).shape == (1, 32, 20, 30)


def test_norm_choice():
    assert isinstance(norm_layer(24, "batch"), torch.nn.BatchNorm2d)
    gn = norm_layer(24, "group", 16)  # 24 is not divisible by 16: the nearest smaller divisor is used
    assert isinstance(gn, torch.nn.GroupNorm) and 24 % gn.num_groups == 0
    with pytest.raises(ValueError):
        norm_layer(8, "instance")
