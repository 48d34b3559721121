"""Multi-level RoIAlign with torchvision's forward and a faster backward on the CPU, torchvision's gradient.

RoIAlign is linear in the features: with the features of level ``l`` as rows ``F`` (one row of C channels per
pixel of the B x H x W map, channels-last) and the output as rows ``Y`` (one per RoI and bin),

    Y = A F,   A[(k, i, j), (b_k, y, x)] = sum over the bin's S x S samples s of  w_s(y, x) / S^2,

where ``w_s`` are the four bilinear weights of sample ``s`` at its four neighbouring pixels (a sample more than
one pixel outside the map has none; one at or past the last pixel is clamped to it: torchvision's
``bilinear_interpolate_gradient``). The feature gradient is ``dL/dF = A^T dL/dY``. torchvision computes it in
one serial loop over (RoI, channel, bin, sample), recomputing the sample's weights for every channel. Two
backwards here give the same gradient:

* ``"sparse"``: the weights once per (RoI, bin, sample, corner), as a CSR matrix ``A^T`` whose entries in each
  row (pixel) keep torchvision's order (a stable sort by pixel of the (RoI, bin, sample, corner) list), times
  the gradient rows (one sparse-dense product over all channels, on the intra-op threads). Each gradient
  element is the sum of the same products in the same order as torchvision's loop: on the tests' and the
  benchmark's inputs it equals torchvision's to the bit (tests/test_roi_align.py).
* ``"channels"``: ``torch.ops.torchvision._roi_align_backward`` itself on ``n`` channel slices at once (the
  calling thread and ``n - 1`` pool threads, ``n`` = torch's intra-op threads; the op releases the GIL). The
  loop for channel ``c`` touches only channel ``c``, in the same order whatever lies beside it: torchvision's
  gradient by construction.
* ``"torchvision"``: torchvision's own autograd.

Both orders are fixed, so training stays bit-reproducible for a seed. With either, the forward op runs on
channel slices in parallel threads too (``split_forward``): torchvision's forward loop computes each output
channel from its input channel alone, so the result is torchvision's to the bit as well. :class:`MultiScaleRoIAlign` is
torchvision's module (level assignment, scales and the forward op unchanged) with the backward its
``backward`` attribute names; in eval, without autograd, when tracing for export or off the CPU it is
torchvision's module as it is. ``"channels"`` at one intra-op thread, and ``"sparse"`` for an adaptive
sampling ratio (``sampling_ratio <= 0``), fall back to torchvision's backward.
"""

from __future__ import annotations

import warnings
from concurrent.futures import ThreadPoolExecutor

import torch
import torchvision
from torch import Tensor
from torchvision.ops import MultiScaleRoIAlign as TorchvisionMultiScaleRoIAlign
from torchvision.ops import roi_align as torchvision_roi_align
from torchvision.ops.poolers import _convert_to_roi_format, _filter_input, _setup_scales

BACKWARDS = ("sparse", "channels", "torchvision")

_pool: ThreadPoolExecutor | None = None


def _workers(n: int) -> ThreadPoolExecutor:
    """A pool of at least ``n`` threads (created on first use, grown when torch's thread count grows)."""
    global _pool
    if _pool is None or _pool._max_workers < n:
        _pool = ThreadPoolExecutor(max_workers=n, thread_name_prefix="roi_align_backward")
    return _pool


def channel_slices(channels: int, parts: int) -> list[slice]:
    """``parts`` contiguous channel ranges of near-equal size (the first ``channels % parts`` one longer)."""
    parts = max(1, min(parts, channels))
    size, extra = divmod(channels, parts)
    bounds = [0]
    for i in range(parts):
        bounds.append(bounds[-1] + size + (i < extra))
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


def _axis(start: Tensor, end: Tensor, pooled: int, samples: int, size: int, aligned: bool):
    """Along one axis, per (RoI, bin, sample): in the map, low and high pixel, and their weights (K, pooled, S)."""
    length = end - start if aligned else torch.clamp(end - start, min=1.0)
    step = length / pooled
    bins = torch.arange(pooled, dtype=start.dtype, device=start.device)[None, :, None]
    offsets = torch.arange(samples, dtype=start.dtype, device=start.device)[None, None, :] + 0.5
    v = start[:, None, None] + bins * step[:, None, None] + offsets * step[:, None, None] / samples
    inside = (v >= -1.0) & (v <= size)
    v = v.clamp(min=0.0)
    low = v.long()
    last = low >= size - 1
    low = torch.where(last, size - 1, low)
    high = torch.where(last, size - 1, low + 1)
    frac = torch.where(last, low.to(v.dtype), v) - low
    return inside, low, high, frac, 1.0 - frac


def bilinear_transpose(rois: Tensor, shape: tuple[int, int, int], output_size: tuple[int, int], spatial_scale: float,
                       sampling_ratio: int, aligned: bool, dtype: torch.dtype) -> Tensor:
    """``A^T`` of the module docstring as a sparse CSR matrix (B*H*W, K*ph*pw); each row's entries in
    torchvision's order (RoI, bin row, bin column, sample row, sample column, corner)."""
    batch, height, width = shape
    (ph, pw), s = output_size, sampling_ratio
    boxes = rois.to(dtype)
    start = boxes[:, 1:3] * spatial_scale - (0.5 if aligned else 0.0)
    end = boxes[:, 3:5] * spatial_scale - (0.5 if aligned else 0.0)
    in_x, x_low, x_high, lx, hx = _axis(start[:, 0], end[:, 0], pw, s, width, aligned)
    in_y, y_low, y_high, ly, hy = _axis(start[:, 1], end[:, 1], ph, s, height, aligned)

    def grid(y: Tensor, x: Tensor) -> Tensor:  # (K, ph, S) x (K, pw, S) -> (K, ph, pw, S, S)
        return y[:, :, None, :, None] * x[:, None, :, None, :]

    base = boxes[:, 0].long()[:, None, None] * (height * width)
    row = lambda y: (base + y * width)[:, :, None, :, None]  # noqa: E731
    col = lambda x: x[:, None, :, None, :]  # noqa: E731
    pixel = torch.stack([row(y_low) + col(x_low), row(y_low) + col(x_high), row(y_high) + col(x_low),
                         row(y_high) + col(x_high)], -1).reshape(-1)
    weight = (torch.stack([grid(hy, hx), grid(hy, lx), grid(ly, hx), grid(ly, lx)], -1) / (s * s)).reshape(-1)
    column = torch.arange(len(rois) * ph * pw, device=rois.device).repeat_interleave(s * s * 4)
    keep = grid(in_y, in_x)[..., None].expand(-1, -1, -1, -1, -1, 4).reshape(-1)
    pixel, weight, column = pixel[keep], weight[keep], column[keep]
    order = torch.sort(pixel, stable=True).indices
    crow = torch.zeros(batch * height * width + 1, dtype=torch.long, device=rois.device)
    crow[1:] = torch.cumsum(torch.bincount(pixel, minlength=batch * height * width), 0)
    with warnings.catch_warnings():  # torch warns once that sparse CSR tensors are in beta
        warnings.filterwarnings("ignore", "Sparse CSR tensor support is in beta")
        return torch.sparse_csr_tensor(crow, column[order], weight[order], (batch * height * width, len(rois) * ph * pw),
                                       check_invariants=False)


def _in_threads(channels: int, part) -> None:
    """``part(s)`` for each of :func:`channel_slices` over torch's intra-op threads (this one and pool threads)."""
    def untracked(s: slice) -> None:  # grad mode is per thread: off in the pool's, as autograd has it here
        with torch.no_grad():
            part(s)

    first, *rest = channel_slices(channels, torch.get_num_threads())
    futures = [_workers(len(rest)).submit(untracked, s) for s in rest]
    part(first)
    for f in futures:
        f.result()


class _RoIAlign(torch.autograd.Function):
    """torchvision's RoIAlign forward (on channel slices in parallel threads with ``split_forward``); the backward
    ``"sparse"`` or ``"channels"`` (module docstring)."""

    @staticmethod
    def forward(ctx, features: Tensor, rois: Tensor, output_size: tuple[int, int], spatial_scale: float,
                sampling_ratio: int, aligned: bool, backward: str, split_forward: bool) -> Tensor:
        ctx.save_for_backward(rois)
        ctx.args = (features.shape, output_size, spatial_scale, sampling_ratio, aligned, backward)
        op = torch.ops.torchvision.roi_align
        if not split_forward or torch.get_num_threads() < 2 or features.shape[1] < 2:
            return op(features, rois, spatial_scale, output_size[0], output_size[1], sampling_ratio, aligned)
        out = features.new_empty((len(rois), features.shape[1], *output_size))

        def part(s: slice) -> None:
            out[:, s].copy_(op(features[:, s], rois, spatial_scale, output_size[0], output_size[1], sampling_ratio,
                               aligned))

        _in_threads(features.shape[1], part)
        return out

    @staticmethod
    def backward(ctx, grad: Tensor):
        (rois,) = ctx.saved_tensors
        shape, output_size, spatial_scale, sampling_ratio, aligned, backward = ctx.args
        fn = _sparse_backward if backward == "sparse" else _channels_backward
        return fn(grad, rois, shape, output_size, spatial_scale, sampling_ratio, aligned), \
            None, None, None, None, None, None, None


def _sparse_backward(grad, rois, shape, output_size, spatial_scale, sampling_ratio, aligned) -> Tensor:
    batch, channels, height, width = shape
    if len(rois) == 0:
        return grad.new_zeros(shape).contiguous(memory_format=torch.channels_last)
    a_t = bilinear_transpose(rois, (batch, height, width), output_size, spatial_scale, sampling_ratio, aligned,
                             grad.dtype)
    rows = grad.permute(0, 2, 3, 1).reshape(-1, channels)
    return (a_t @ rows).view(batch, height, width, channels).permute(0, 3, 1, 2)


def _channels_backward(grad, rois, shape, output_size, spatial_scale, sampling_ratio, aligned) -> Tensor:
    batch, channels, height, width = shape
    out = grad.new_empty(shape)

    def part(s: slice) -> None:
        out[:, s].copy_(torch.ops.torchvision._roi_align_backward(
            grad[:, s], rois, spatial_scale, output_size[0], output_size[1], batch, s.stop - s.start,
            height, width, sampling_ratio, aligned))

    _in_threads(channels, part)
    return out


def roi_align(features: Tensor, rois: Tensor, output_size: tuple[int, int], spatial_scale: float,
              sampling_ratio: int, aligned: bool = False, backward: str = "sparse", split_forward: bool = True) -> Tensor:
    """``torchvision.ops.roi_align(features, rois, ...)`` (``rois``: K x 5, batch index first) with the
    ``backward`` of the module docstring where autograd needs one on the CPU, and then (``split_forward``) its
    forward op on channel slices in parallel threads."""
    if backward not in BACKWARDS:
        raise ValueError(f"backward must be one of {', '.join(BACKWARDS)}, got {backward!r}")
    plain = (backward == "torchvision" or not features.requires_grad or not torch.is_grad_enabled()
             or features.device.type != "cpu" or torchvision._is_tracing()
             or (backward == "channels" and (torch.get_num_threads() < 2 or features.shape[1] < 2))
             or (backward == "sparse" and sampling_ratio <= 0))
    if plain:
        return torchvision_roi_align(features, rois, output_size, spatial_scale, sampling_ratio, aligned)
    return _RoIAlign.apply(features, rois, tuple(output_size), float(spatial_scale), sampling_ratio, aligned,
                           backward, split_forward)


class MultiScaleRoIAlign(TorchvisionMultiScaleRoIAlign):
    """torchvision's ``MultiScaleRoIAlign`` (same arguments and result) with :func:`roi_align`'s backward.

    Each RoI is pooled from the level torchvision's level mapper assigns it, at that level's scale, into its
    row of the result, as torchvision's pooling does; only the per-level op's backward differs (the same
    values, computed faster). ``backward``: one of :data:`BACKWARDS`; ``split_forward``: with a backward of its
    own, the forward op on channel slices in parallel threads."""

    backward: str = "sparse"
    split_forward: bool = True

    def forward(self, x: dict[str, Tensor], boxes: list[Tensor], image_shapes: list[tuple[int, int]]) -> Tensor:
        if self.backward == "torchvision" or not (self.training and torch.is_grad_enabled()) or torchvision._is_tracing():
            return super().forward(x, boxes, image_shapes)
        features = _filter_input(x, self.featmap_names)
        if self.scales is None or self.map_levels is None:
            self.scales, self.map_levels = _setup_scales(features, image_shapes, self.canonical_scale,
                                                         self.canonical_level)
        rois = _convert_to_roi_format(boxes)
        if len(features) == 1:
            return roi_align(features[0], rois, self.output_size, self.scales[0], self.sampling_ratio,
                             backward=self.backward, split_forward=self.split_forward)
        levels = self.map_levels(boxes)
        result = features[0].new_zeros((len(rois), features[0].shape[1], *self.output_size))
        for level, (feature, scale) in enumerate(zip(features, self.scales)):
            index = torch.where(levels == level)[0]
            result[index] = roi_align(feature, rois[index], self.output_size, scale, self.sampling_ratio,
                                      backward=self.backward, split_forward=self.split_forward).to(result.dtype)
        return result
