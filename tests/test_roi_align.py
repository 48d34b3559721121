"""The multi-level RoIAlign of model.heads.roi_align, with either of its backwards (the sparse product, the
channel split), pools and back-propagates exactly what torchvision's MultiScaleRoIAlign does: the same result
and the same feature gradients to the bit, on real forwards and backwards of random pyramids."""

from collections import OrderedDict
from contextlib import contextmanager

import numpy as np
import pytest
import torch
import torchvision
from torchvision.ops import MultiScaleRoIAlign as TorchvisionMultiScaleRoIAlign

from benchmarks.legacy_step import legacy
from model.heads.roi_align import MultiScaleRoIAlign, bilinear_transpose, channel_slices
from model.synthetic import synthetic_scene
from model.targets import targets_from_label_map
from tiny_nets import step_losses_and_gradients

LEVELS = ["0", "1", "2", "3"]
SIZE = 512  # image side: levels of 128, 64, 32, 16 pixels


@contextmanager
def threads(n: int):
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _pyramid(channels: int, batch: int = 3, seed: int = 0) -> "OrderedDict[str, torch.Tensor]":
    g = torch.Generator().manual_seed(seed)
    return OrderedDict((k, torch.randn(batch, channels, SIZE // s, SIZE // s, generator=g).contiguous(
        memory_format=torch.channels_last).requires_grad_()) for k, s in zip(LEVELS, (4, 8, 16, 32)))


def _boxes(seed: int = 0) -> list[torch.Tensor]:
    """Image 0: boxes of 4-700 px (all four levels), some over the border or outside it; image 1: none;
    image 2: boxes along the borders and one of zero width."""
    g = torch.Generator().manual_seed(seed)
    side = torch.exp(torch.rand(40, 2, generator=g) * np.log(700 / 4)) * 4
    corner = torch.rand(40, 2, generator=g) * (SIZE + 40) - 40 - side / 4
    border = torch.tensor([[0.0, 0.0, 40.0, 30.0], [SIZE - 50.0, SIZE - 20.0, SIZE, SIZE], [-10.0, 100.0, 20.0, 180.0],
                           [200.0, -30.0, SIZE + 30.0, 10.0], [0.0, 0.0, SIZE, SIZE], [120.0, 40.0, 120.0, 90.0],
                           [SIZE - 1.0, 300.0, SIZE + 60.0, 400.0]])
    return [torch.cat([corner, corner + side], 1), torch.zeros(0, 4), border]


def _pool_and_grads(pool, pyramid, boxes, seed: int = 1):
    out = pool(pyramid, boxes, [(SIZE, SIZE)] * len(boxes))
    weight = torch.randn(out.shape, generator=torch.Generator().manual_seed(seed))
    grads = torch.autograd.grad((out * weight).sum(), list(pyramid.values()), allow_unused=True)
    return out.detach(), grads, out.grad_fn


def _graph_names(grad_fn) -> set[str]:
    names, todo = set(), [grad_fn]
    while todo:
        f = todo.pop()
        if f is not None and f.name() not in names:
            names.add(f.name())
            todo.extend(g for g, _ in f.next_functions)
    return names


def _equal(a, b) -> bool:
    return all((x is None and y is None) or (x is not None and y is not None and torch.equal(x, y)) for x, y in zip(a, b))


OURS = "_RoIAlignBackward"


@pytest.mark.parametrize("backward,output_size,channels,n_threads", [
    ("sparse", 7, 8, 1), ("sparse", 14, 8, 2), ("sparse", (7, 5), 5, 3),
    ("channels", 7, 8, 2), ("channels", 14, 8, 2), ("channels", 7, 5, 3)])
def test_each_backward_gives_torchvisions_gradient_to_the_bit(backward, output_size, channels, n_threads):
    pyramid, boxes = _pyramid(channels), _boxes()
    ours = MultiScaleRoIAlign(LEVELS, output_size, sampling_ratio=2).train()
    ours.backward = backward
    theirs = TorchvisionMultiScaleRoIAlign(LEVELS, output_size, sampling_ratio=2)
    with threads(n_threads):
        out, grads, grad_fn = _pool_and_grads(ours, pyramid, boxes)
        ref, ref_grads, _ = _pool_and_grads(theirs, pyramid, boxes)
    assert OURS in _graph_names(grad_fn)
    assert torch.bincount(ours.map_levels(boxes), minlength=4).min() > 0  # RoIs on every level
    assert torch.equal(out, ref)
    assert _equal(grads, ref_grads)
    assert all(float(g.abs().sum()) > 0 for g in grads)
    assert float(grads[0][1].abs().sum()) == 0.0  # the image without RoIs


@pytest.mark.parametrize("backward", ["sparse", "channels"])
def test_no_rois_at_all_give_zero_gradients_of_the_features_shape(backward):
    pyramid = _pyramid(6, batch=2)
    pool = MultiScaleRoIAlign(LEVELS, 7, sampling_ratio=2).train()
    pool.backward = backward
    with threads(2):
        out, grads, _ = _pool_and_grads(pool, pyramid, [torch.zeros(0, 4), torch.zeros(0, 4)])
        ref, ref_grads, _ = _pool_and_grads(TorchvisionMultiScaleRoIAlign(LEVELS, 7, 2), pyramid,
                                            [torch.zeros(0, 4), torch.zeros(0, 4)])
    assert out.shape == ref.shape == (0, 6, 7, 7)
    assert _equal(grads, ref_grads)
    assert all(g is None or float(g.abs().sum()) == 0.0 for g in grads)


def test_the_fallbacks_run_torchvisions_own_backward():
    pyramid, boxes = _pyramid(4), _boxes()
    pool = MultiScaleRoIAlign(LEVELS, 7, sampling_ratio=2).train()
    graph = lambda p: _graph_names(_pool_and_grads(p, pyramid, boxes)[2])  # noqa: E731
    with threads(1):
        assert OURS in graph(pool)  # the sparse product needs no second thread
        pool.backward = "channels"
        assert OURS not in graph(pool)
    with threads(2):
        assert OURS in graph(pool)
        pool.backward = "torchvision"
        assert OURS not in graph(pool)
        pool.backward = "sparse"
        adaptive = MultiScaleRoIAlign(LEVELS, 7, sampling_ratio=-1).train()
        assert OURS not in graph(adaptive)
        with torch.no_grad():
            assert pool(pyramid, boxes, [(SIZE, SIZE)] * 3).grad_fn is None
        pool.eval()
        assert OURS not in graph(pool)


def test_the_sparse_matrix_is_the_pooling_itself_aligned_or_not():
    g = torch.Generator().manual_seed(2)
    features = torch.randn(2, 3, 20, 24, generator=g, dtype=torch.float64)
    rois = torch.tensor([[0, -3.0, -2.0, 30.0, 8.0], [1, 10.0, 5.0, 10.5, 19.9], [1, 0.0, 0.0, 24.0, 20.0],
                         [0, 22.5, 18.5, 40.0, 30.0]], dtype=torch.float64)
    rows = features.permute(0, 2, 3, 1).reshape(-1, 3)
    for aligned in (False, True):
        a_t = bilinear_transpose(rois, (2, 20, 24), (4, 3), 1.0, 2, aligned, torch.float64)
        pooled = (a_t.to_dense().T @ rows).view(4, 4, 3, 3).permute(0, 3, 1, 2)
        ref = torchvision.ops.roi_align(features, rois, (4, 3), 1.0, 2, aligned)
        assert torch.allclose(pooled, ref, rtol=0, atol=1e-12)


def test_channel_slices_cover_every_channel_once_in_order():
    for channels, parts in ((96, 2), (5, 3), (2, 4), (7, 1)):
        slices = channel_slices(channels, parts)
        assert [c for s in slices for c in range(channels)[s]] == list(range(channels))
        assert len(slices) == min(channels, parts)
        assert max(s.stop - s.start for s in slices) - min(s.stop - s.start for s in slices) <= 1


def test_a_training_step_gives_the_same_losses_and_gradients_as_torchvisions_backward():
    rng = np.random.default_rng(4)
    scenes = [synthetic_scene(rng, 64, 64) for _ in range(2)]
    images, targets = [s[0] for s in scenes], [targets_from_label_map(s[1]) for s in scenes]
    net, step = step_losses_and_gradients(images, targets)

    with threads(2):
        new, new_grads = step()
        with legacy(net, ["roi_align"]):
            assert net.instance_head.roi_heads.box_roi_pool.backward == "torchvision"
            old, old_grads = step()
    assert net.instance_head.roi_heads.mask_roi_pool.backward == "sparse"  # restored
    assert new.keys() == old.keys() and all(torch.equal(new[k], old[k]) for k in new)
    assert _equal(new_grads, old_grads)
