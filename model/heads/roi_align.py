"""Multi-level RoIAlign whose backward runs on all of torch's intra-op threads, with torchvision's gradient.

torchvision's RoIAlign backward on the CPU is one serial loop over (RoI, channel, bin, sample), adding each
sample's four bilinear weights times the bin's gradient into the feature gradient. The loop for channel ``c``
touches only channel ``c`` of the feature gradient, and within it runs in the same (RoI, bin, sample) order
whatever channels lie beside it. So the backward is split by channels: with ``n`` intra-op threads,
``torch.ops.torchvision._roi_align_backward`` runs on ``n`` channel slices of the output gradient at once
(the calling thread and ``n - 1`` pool threads; the op releases the GIL), each writing its slice of one
preallocated feature gradient. Every element is the same sum in the same order as torchvision's: the gradient
equals torchvision's to the bit, and training stays bit-reproducible for a seed.

:class:`MultiScaleRoIAlign` is torchvision's module (FPN level assignment, scales, the forward
``torchvision.ops.roi_align`` unchanged) with that backward in training; in eval, without autograd, when
tracing for export, off the CPU or at one intra-op thread it is torchvision's module as it is
(``parallel_backward = False`` forces that too).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import torch
import torchvision
from torch import Tensor
from torchvision.ops import MultiScaleRoIAlign as TorchvisionMultiScaleRoIAlign
from torchvision.ops import roi_align as torchvision_roi_align
from torchvision.ops.poolers import _convert_to_roi_format, _filter_input, _setup_scales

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


class _ChannelSplitRoIAlign(torch.autograd.Function):
    """torchvision's RoIAlign forward; its backward op on channel slices in parallel threads."""

    @staticmethod
    def forward(ctx, features: Tensor, rois: Tensor, output_size: tuple[int, int], spatial_scale: float,
                sampling_ratio: int, aligned: bool, threads: int) -> Tensor:
        ctx.save_for_backward(rois)
        ctx.args = (features.shape, output_size, spatial_scale, sampling_ratio, aligned, threads)
        return torch.ops.torchvision.roi_align(features, rois, spatial_scale, output_size[0], output_size[1],
                                               sampling_ratio, aligned)

    @staticmethod
    def backward(ctx, grad: Tensor):
        (rois,) = ctx.saved_tensors
        (batch, channels, height, width), output_size, spatial_scale, sampling_ratio, aligned, threads = ctx.args
        out = grad.new_empty((batch, channels, height, width))

        def part(s: slice) -> None:
            out[:, s].copy_(torch.ops.torchvision._roi_align_backward(
                grad[:, s], rois, spatial_scale, output_size[0], output_size[1], batch, s.stop - s.start,
                height, width, sampling_ratio, aligned))

        first, *rest = channel_slices(channels, threads)
        futures = [_workers(len(rest)).submit(part, s) for s in rest]
        part(first)
        for f in futures:
            f.result()
        return out, None, None, None, None, None, None


def roi_align(features: Tensor, rois: Tensor, output_size: tuple[int, int], spatial_scale: float,
              sampling_ratio: int, aligned: bool = False) -> Tensor:
    """``torchvision.ops.roi_align(features, rois, ...)`` (``rois``: K x 5, batch index first), its backward
    split by channels over torch's intra-op threads when autograd needs it on the CPU."""
    threads = torch.get_num_threads()
    if (threads < 2 or not features.requires_grad or not torch.is_grad_enabled() or features.device.type != "cpu"
            or features.shape[1] < 2 or torchvision._is_tracing()):
        return torchvision_roi_align(features, rois, output_size, spatial_scale, sampling_ratio, aligned)
    return _ChannelSplitRoIAlign.apply(features, rois, tuple(output_size), float(spatial_scale), sampling_ratio,
                                       aligned, threads)


class MultiScaleRoIAlign(TorchvisionMultiScaleRoIAlign):
    """torchvision's ``MultiScaleRoIAlign`` (same arguments and result) with :func:`roi_align`'s backward.

    Each RoI is pooled from the level torchvision's level mapper assigns it, at that level's scale, into its
    row of the result, as torchvision's pooling does; only the per-level op's backward differs (the same
    values, computed on all intra-op threads)."""

    parallel_backward: bool = True

    def forward(self, x: dict[str, Tensor], boxes: list[Tensor], image_shapes: list[tuple[int, int]]) -> Tensor:
        if not (self.parallel_backward and self.training and torch.is_grad_enabled()) or torchvision._is_tracing():
            return super().forward(x, boxes, image_shapes)
        features = _filter_input(x, self.featmap_names)
        if self.scales is None or self.map_levels is None:
            self.scales, self.map_levels = _setup_scales(features, image_shapes, self.canonical_scale,
                                                         self.canonical_level)
        rois = _convert_to_roi_format(boxes)
        if len(features) == 1:
            return roi_align(features[0], rois, self.output_size, self.scales[0], self.sampling_ratio)
        levels = self.map_levels(boxes)
        result = features[0].new_zeros((len(rois), features[0].shape[1], *self.output_size))
        for level, (feature, scale) in enumerate(zip(features, self.scales)):
            index = torch.where(levels == level)[0]
            result[index] = roi_align(feature, rois[index], self.output_size, scale, self.sampling_ratio).to(
                result.dtype)
        return result
