"""The training RoIAlign (bilinear sampling) against torchvision's roi_align: values and gradients."""

from collections import OrderedDict

import torch
from torchvision.ops import MultiScaleRoIAlign, roi_align

from model.heads.roi_align import SampledMultiScaleRoIAlign, roi_align_sampled


def _rois(g: torch.Generator, n: int, size: int, batch: int) -> torch.Tensor:
    xy = torch.rand(n, 2, generator=g) * size
    wh = torch.rand(n, 2, generator=g) * size * 0.6 + 0.2  # a few boxes under one level pixel
    boxes = torch.cat([xy, (xy + wh).clamp(max=size)], dim=1)
    boxes[0] = torch.tensor([0.0, 0.0, size, size])  # the whole image: samples on the last row and column
    return torch.cat([torch.randint(0, batch, (n, 1), generator=g).float(), boxes], dim=1)


def test_values_and_gradients_equal_torchvision():
    g = torch.Generator().manual_seed(0)
    feature = torch.randn(2, 5, 12, 9, generator=g).to(memory_format=torch.channels_last)
    rois = _rois(g, 40, 36, 2)
    for scale, out, ratio in ((0.25, (7, 7), 2), (0.25, (14, 14), 2), (0.5, (3, 4), 3)):
        a = feature.clone().requires_grad_(True)
        b = feature.clone().requires_grad_(True)
        ref = roi_align(a, rois, out, spatial_scale=scale, sampling_ratio=ratio)
        got = roi_align_sampled(b, rois, out, scale, ratio)
        assert torch.allclose(got, ref, atol=1e-5), (got - ref).abs().max()
        weights = torch.randn(ref.shape, generator=g)
        (ref * weights).sum().backward()
        (got * weights).sum().backward()
        assert torch.allclose(b.grad, a.grad, atol=1e-4), (b.grad - a.grad).abs().max()


def test_multiscale_pooler_equals_torchvision_in_training_and_is_torchvision_in_eval():
    g = torch.Generator().manual_seed(1)
    pyramid = OrderedDict((str(i), torch.randn(2, 4, 64 >> i, 48 >> i, generator=g)) for i in range(4))
    boxes = [_rois(g, 25, 190, 1)[:, 1:] for _ in range(2)]
    sizes = [(256, 192), (256, 192)]
    ours = SampledMultiScaleRoIAlign(["0", "1", "2", "3"], 7, 2).train()
    ref = MultiScaleRoIAlign(["0", "1", "2", "3"], 7, 2)
    expected = ref(pyramid, boxes, sizes)
    assert torch.allclose(ours(pyramid, boxes, sizes), expected, atol=3e-5)  # float32 rounding of the samples
    ours.eval()
    assert torch.equal(ours(pyramid, boxes, sizes), expected)
