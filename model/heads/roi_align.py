"""RoIAlign for training as bilinear sampling: the same numbers as torchvision's ``roi_align``, a faster backward.

torchvision's ``roi_align`` (``aligned=False``, ``sampling_ratio`` r > 0) averages, for each of the P_h x P_w
bins of a box scaled to the level (x1 s, y1 s, x2 s, y2 s), r x r bilinear samples at

    x = x1 s + b_w (j + (u + 1/2) / r),   b_w = max(x2 s - x1 s, 1) / P_w,   j < P_w, u < r    (y likewise)

where a sample outside [-1, W] x [-1, H] counts as 0 and one inside is clamped to [0, W - 1] x [0, H - 1]
before the interpolation. ``grid_sample(..., align_corners=True, padding_mode="border")`` interpolates
exactly so (pixel k sits at normalised 2 k / (W - 1) - 1; border clamps), so RoIAlign is: build the sample
grid of every box, sample, zero the samples outside, average each r x r block (the sum divided by r^2, as
torchvision divides). Forward values agree with torchvision to float rounding; the gain is the backward:
torchvision's CPU backward scatters one box at a time on one thread, grid_sample's is vectorised.

:class:`SampledMultiScaleRoIAlign` is torchvision's ``MultiScaleRoIAlign`` (same level mapping, same scales)
that pools this way while autograd records (training); in inference and ONNX export it is torchvision's own
op, so predictions and exported graphs do not change. This module owns only the pooling.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor
from torchvision.ops import MultiScaleRoIAlign
from torchvision.ops.poolers import _convert_to_roi_format, _filter_input, _setup_scales


def roi_align_sampled(feature: Tensor, rois: Tensor, output_size: tuple[int, int], spatial_scale: float,
                      sampling_ratio: int) -> Tensor:
    """``torchvision.ops.roi_align(feature, rois, output_size, spatial_scale, sampling_ratio)`` by sampling.

    feature: (B, C, H, W); rois: (K, 5) rows ``(batch index, x1, y1, x2, y2)`` in image pixels. Returns
    (K, C, P_h, P_w). ``sampling_ratio`` must be positive (the adaptive count of torchvision's 0 varies per box).
    """
    if sampling_ratio <= 0:
        raise ValueError("roi_align_sampled needs a fixed sampling_ratio > 0")
    ph, pw = output_size
    r = sampling_ratio
    _, channels, height, width = feature.shape
    out = feature.new_zeros((rois.shape[0], channels, ph, pw))
    if rois.shape[0] == 0:
        return out
    rois = rois.detach().double()  # sample positions in float64: float32 at a 100 px level rounds by ~1e-5 px
    x1, y1 = rois[:, 1] * spatial_scale, rois[:, 2] * spatial_scale
    roi_w = (rois[:, 3] * spatial_scale - x1).clamp(min=1.0)
    roi_h = (rois[:, 4] * spatial_scale - y1).clamp(min=1.0)
    tw = (torch.arange(pw * r, device=rois.device, dtype=rois.dtype) + 0.5) / r  # j + (u + 1/2) / r
    th = (torch.arange(ph * r, device=rois.device, dtype=rois.dtype) + 0.5) / r
    xs = x1[:, None] + tw[None, :] * (roi_w / pw)[:, None]  # (K, P_w r)
    ys = y1[:, None] + th[None, :] * (roi_h / ph)[:, None]  # (K, P_h r)
    inside = ((ys >= -1) & (ys <= height))[:, :, None] & ((xs >= -1) & (xs <= width))[:, None, :]
    gx = xs * (2.0 / max(width - 1, 1)) - 1.0
    gy = ys * (2.0 / max(height - 1, 1)) - 1.0
    batch = rois[:, 0].long()
    for b in torch.unique(batch).tolist():
        idx = torch.where(batch == b)[0]
        k = idx.numel()
        grid = torch.stack(torch.broadcast_tensors(gx[idx][:, None, :], gy[idx][:, :, None]), dim=-1)
        grid = grid.reshape(1, k * ph * r, pw * r, 2).to(feature.dtype)
        samples = F.grid_sample(feature[b:b + 1], grid, mode="bilinear", padding_mode="border", align_corners=True)
        samples = samples.reshape(channels, k, ph * r, pw * r) * inside[idx].to(feature.dtype)[None]
        pooled = samples.reshape(channels, k, ph, r, pw, r).sum(dim=(3, 5)) / (r * r)
        out = out.index_copy(0, idx, pooled.permute(1, 0, 2, 3))
    return out


class SampledMultiScaleRoIAlign(MultiScaleRoIAlign):
    """torchvision's ``MultiScaleRoIAlign``, pooling with :func:`roi_align_sampled` while autograd records."""

    def forward(self, x: dict[str, Tensor], boxes: list[Tensor], image_shapes: list[tuple[int, int]]) -> Tensor:
        if not (torch.is_grad_enabled() and self.training) or torch.jit.is_scripting() or torch.onnx.is_in_onnx_export():
            return super().forward(x, boxes, image_shapes)
        features = _filter_input(x, self.featmap_names)
        if self.scales is None or self.map_levels is None:
            self.scales, self.map_levels = _setup_scales(features, image_shapes, self.canonical_scale, self.canonical_level)
        rois = _convert_to_roi_format(boxes)
        levels = self.map_levels(boxes) if len(features) > 1 else torch.zeros(len(rois), dtype=torch.int64)
        result = features[0].new_zeros((len(rois), features[0].shape[1], *self.output_size))
        for level, (feature, scale) in enumerate(zip(features, self.scales)):
            idx = torch.where(levels == level)[0]
            if idx.numel():
                pooled = roi_align_sampled(feature, rois[idx], self.output_size, scale, self.sampling_ratio)
                result = result.index_copy(0, idx, pooled.to(result.dtype))
        return result
