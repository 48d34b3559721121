"""The 2-way FPN: shapes, and information flowing both ways (coarse -> fine and fine -> coarse)."""

import torch

from model.fpn import LEVEL_NAMES, TwoWayFPN

CHANNELS = (24, 40, 112, 1280)


def _features(size=64, batch=1):
    return [torch.randn(batch, c, size // s, size // s, requires_grad=True) for c, s in zip(CHANNELS, (4, 8, 16, 32))]


def test_pyramid_levels_keep_strides_and_take_the_configured_width():
    fpn = TwoWayFPN(CHANNELS, out_channels=32).eval()
    pyramid = fpn(_features(128, batch=2))
    assert list(pyramid) == list(LEVEL_NAMES)
    assert [tuple(p.shape) for p in pyramid.values()] == [(2, 32, 128 // s, 128 // s) for s in (4, 8, 16, 32)]


def _grad_norm(output, source):
    (grad,) = torch.autograd.grad(output.sum(), source, retain_graph=True, allow_unused=True)
    return 0.0 if grad is None else float(grad.abs().sum())


def test_top_down_branch_carries_coarse_features_to_the_finest_level():
    fpn = TwoWayFPN(CHANNELS, out_channels=16).eval()
    feats = _features()
    assert _grad_norm(fpn(feats)["0"], feats[3]) > 0
    for lateral in fpn.top_down_laterals:  # without the top-down branch, P4 cannot see C32
        torch.nn.init.zeros_(lateral[0].weight)
    assert _grad_norm(fpn(feats)["0"], feats[3]) == 0


def test_bottom_up_branch_carries_fine_features_to_the_coarsest_level():
    fpn = TwoWayFPN(CHANNELS, out_channels=16).eval()
    feats = _features()
    assert _grad_norm(fpn(feats)["3"], feats[0]) > 0
    for lateral in fpn.bottom_up_laterals:
        torch.nn.init.zeros_(lateral[0].weight)
    assert _grad_norm(fpn(feats)["3"], feats[0]) == 0


def test_output_convs_are_depthwise_separable():
    fpn = TwoWayFPN(CHANNELS, out_channels=16)
    for block in fpn.outputs:
        depthwise, pointwise = block[0], block[1]
        assert depthwise.groups == depthwise.in_channels == 16 and depthwise.kernel_size == (3, 3)
        assert pointwise.kernel_size == (1, 1)
