"""A 2-D convolution with its ReLU6 in one oneDNN primitive (the activation as the conv's post-op), forward and
backward, on the CPU.

``y = min(max(conv(x, W) + b, 0), 6)``. The forward writes ``y`` once instead of the conv's output and then
the clamp's; the backward needs only ``y``: ReLU6's derivative is 1 where ``0 < conv(x) + b < 6`` and 0
elsewhere, and ``0 < y < 6`` holds exactly there, so ``dL/d(conv) = hardtanh_backward(dL/dy, y)`` is the
same mask, and the conv's backward is aten's own (``convolution_backward``, the op autograd runs for a
conv). The values are aten's conv then clamp to the bit where oneDNN's post-op rounds as the separate op
(tests/test_train_exact.py). :func:`conv_relu6` falls back to the two ops where oneDNN cannot run it (no
mkldnn build, a non-CPU or non-float32 tensor). This module owns only that fused op.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

RELU6 = (0.0, 6.0)


def fused_available(x: torch.Tensor, weight: torch.Tensor) -> bool:
    return (x.device.type == "cpu" and x.dtype == torch.float32 and weight.dtype == torch.float32
            and torch.backends.mkldnn.is_available() and hasattr(torch.ops.mkldnn, "_convolution_pointwise"))


def _fused(x, weight, bias, stride, padding, dilation, groups) -> torch.Tensor:
    return torch.ops.mkldnn._convolution_pointwise(x, weight, bias, list(padding), list(stride), list(dilation),
                                                   groups, "hardtanh", list(RELU6), "")


class _ConvReLU6(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, weight, bias, stride, padding, dilation, groups):
        y = _fused(x, weight, bias, stride, padding, dilation, groups)
        ctx.save_for_backward(x, weight, y)
        ctx.conv = (list(stride), list(padding), list(dilation), groups, bias is not None)
        return y

    @staticmethod
    def backward(ctx, grad_y):
        x, weight, y = ctx.saved_tensors
        stride, padding, dilation, groups, has_bias = ctx.conv
        grad = torch.ops.aten.hardtanh_backward(grad_y, y, *RELU6)
        mask = [ctx.needs_input_grad[0], ctx.needs_input_grad[1], has_bias and ctx.needs_input_grad[2]]
        gx, gw, gb = torch.ops.aten.convolution_backward(
            grad, x, weight, [weight.shape[0]] if has_bias else None, stride, padding, dilation, False, [0, 0],
            groups, mask)
        return gx, gw, gb if mask[2] else None, None, None, None, None


def conv_relu6(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None, stride, padding, dilation,
               groups: int) -> torch.Tensor:
    """``relu6(conv2d(x, weight, bias, ...))`` as one oneDNN primitive (module docstring)."""
    if not fused_available(x, weight):
        return F.hardtanh(F.conv2d(x, weight, bias, stride, padding, dilation, groups), *RELU6)
    if torch.is_grad_enabled() and (x.requires_grad or weight.requires_grad or (bias is not None and bias.requires_grad)):
        return _ConvReLU6.apply(x, weight, bias, stride, padding, dilation, groups)
    return _fused(x, weight, bias, stride, padding, dilation, groups)
