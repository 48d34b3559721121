"""The training step's exact speed-ups compute what the former paths computed (benchmarks.legacy_step): the
same losses and gradients to float tolerance, on real forwards and backwards of small inputs."""

from collections import OrderedDict

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch.profiler import profile

from benchmarks.legacy_step import (cloned_dense_targets, concat_classify_trunk, float_sort_descending,
                                    indexed_top_k_mean, legacy)
from model.backbone import Backbone, NormFoldedConv2d, batch_norms
from model.efficientpps import EfficientPPS
from model.heads.semantic import SemanticHead, classify_trunk
from model.losses import (IGNORE_INDEX, PartLoss, _top_k_mean, class_balance_weights, dense_targets, lovasz_softmax,
                          sort_descending)
from model.synthetic import synthetic_scene
from model.targets import targets_from_label_map
from tiny_nets import step_losses_and_gradients

pytestmark = pytest.mark.usefixtures("torch_one_thread")


def _scenes(n=2, size=48, seed=0):
    rng = np.random.default_rng(seed)
    scenes = [synthetic_scene(rng, size, size) for _ in range(n)]
    return [s[0] for s in scenes], [targets_from_label_map(s[1]) for s in scenes]


def _grads(f, *leaves):
    value = f()
    return value.detach(), torch.autograd.grad(value, leaves, allow_unused=True)


def _same(grads_a, grads_b, rtol, atol):
    return all((a is None and b is None) or (a is not None and b is not None and torch.allclose(a, b, rtol, atol))
               for a, b in zip(grads_a, grads_b))


def test_top_k_mean_over_masked_rows_equals_the_gather_with_its_gradient():
    _, targets = _scenes(3)
    semantic = torch.stack([t["semantic"] for t in targets])
    part = torch.stack([t["part"] for t in targets])
    semantic[1, :, 30:] = IGNORE_INDEX  # padding
    semantic[0, :8, :8] = 0  # void
    semantic[2] = IGNORE_INDEX  # an image without a valid pixel
    semantic_t, part_t = dense_targets(semantic, part)
    g = torch.Generator().manual_seed(0)
    for target, classes in ((semantic_t, 5), (part_t, 4)):
        logits = torch.randn(3, classes, 48, 48, generator=g, requires_grad=True)
        weight = class_balance_weights(target, classes, 0.5)[target.clamp(max=classes - 1)].flatten(1)
        valid = (target != IGNORE_INDEX).flatten(1)

        def per_pixel():
            per = F.cross_entropy(logits, target, ignore_index=IGNORE_INDEX, reduction="none").flatten(1)
            return per * weight

        for fraction in (0.25, 1.0):
            new, new_grad = _grads(lambda: _top_k_mean(per_pixel(), valid, fraction), logits)
            old, old_grad = _grads(lambda: indexed_top_k_mean(per_pixel(), valid, fraction), logits)
            assert torch.allclose(new, old, rtol=1e-6, atol=0)
            assert torch.allclose(new_grad[0], old_grad[0], rtol=1e-6, atol=1e-9)
            assert float(new_grad[0][2].abs().sum()) == 0.0


def test_dense_targets_by_masked_fill_equal_the_clone_and_assignment():
    _, targets = _scenes(2, seed=1)
    semantic = torch.stack([t["semantic"] for t in targets])
    part = torch.stack([t["part"] for t in targets])
    semantic[0, 40:] = IGNORE_INDEX  # padding
    semantic[1, :8, :8] = 0  # void (the synthetic scenes have none)
    for void_ignored in (True, False):
        before = semantic.clone(), part.clone()
        new, old = dense_targets(semantic, part, void_ignored), cloned_dense_targets(semantic, part, void_ignored)
        assert all(torch.equal(a, b) for a, b in zip(new, old))
        assert torch.equal(semantic, before[0]) and torch.equal(part, before[1])  # inputs untouched


@pytest.mark.parametrize("stride", [4, 8])
def test_classifying_each_trunk_map_first_equals_the_concat_classifier_with_its_gradients(stride):
    torch.manual_seed(0)
    head = SemanticHead(16, num_classes=5, channels=8, norm="group", output_stride=stride)
    head = head.to(memory_format=torch.channels_last)
    g = torch.Generator().manual_seed(1)
    pyramid = OrderedDict((k, torch.randn(2, 16, 64 // s, 64 // s, generator=g).contiguous(
        memory_format=torch.channels_last).requires_grad_()) for k, s in zip("0123", (4, 8, 16, 32)))
    leaves = [*head.parameters(), *pyramid.values()]
    target = torch.randn(2, 5, 64, 64, generator=g)

    def run(classify):
        return lambda: (classify(head.classifier, *head.trunk(pyramid)) * target).sum()

    new, new_grads = _grads(run(classify_trunk), *leaves)
    old, old_grads = _grads(run(concat_classify_trunk), *leaves)
    assert torch.allclose(new, old, rtol=1e-5)
    assert _same(new_grads, old_grads, rtol=1e-4, atol=1e-5)
    assert head(pyramid).shape == (2, 5, 64, 64)


def _clones(net, x):
    with profile() as prof:
        net(x)[-1].sum().backward()
    return sum(e.name == "aten::clone" for e in prof.events())


def test_trained_backbone_stages_run_relu6_out_of_place_with_the_same_features_and_gradients():
    torch.manual_seed(0)
    net = Backbone(pretrained=False, freeze_at=1).train()
    inplace = {i: {m.inplace for m in s.modules() if hasattr(m, "inplace")} for i, s in enumerate(net.stages)}
    assert inplace == {0: {True}, 1: {False}, 2: {False}, 3: {False}}  # the frozen stage builds no graph
    x = torch.rand(1, 3, 64, 64)
    params = [p for p in net.parameters() if p.requires_grad]
    new, new_grads = _grads(lambda: sum(f.square().sum() for f in net(x)), *params)
    new_clones = _clones(net, x)
    with legacy(torch.nn.ModuleDict({"backbone": net}), ["activations"]):
        old, old_grads = _grads(lambda: sum(f.square().sum() for f in net(x)), *params)
        old_clones = _clones(net, x)
    assert torch.equal(new, old) and all(torch.equal(a, b) for a, b in zip(new_grads, old_grads))
    assert new_clones == 0 < old_clones  # in place, autograd copied each ReLU6's input
    assert {m.inplace for m in net.stages[1].modules() if hasattr(m, "inplace")} == {False}  # restored
    net.eval()
    assert {m.inplace for m in net.modules() if hasattr(m, "inplace")} == {True}


def test_a_training_step_on_the_new_paths_equals_the_former_paths_losses_and_gradients():
    images, targets = _scenes(2, size=64, seed=2)
    net, step = step_losses_and_gradients(images, targets)

    net.part_loss = PartLoss(0.5, 1.0)  # make train's part loss, its Lovasz term included
    new, new_grads = step()
    with legacy(net, ["losses", "heads", "activations", "lovasz_sort"]):
        old, old_grads = step()
    assert new.keys() == old.keys()
    for name in new:
        assert torch.allclose(new[name], old[name], rtol=1e-5, atol=1e-7), name
    assert _same(new_grads, old_grads, rtol=1e-3, atol=1e-6)
    with legacy(net, ["losses", "heads", "activations", "lovasz_sort", "bn_fold"]):
        old, old_grads = step()  # BN's own passes: rounding through 50 layers, 1e-5 of each gradient's scale
    for name in new:
        assert torch.allclose(new[name], old[name], rtol=1e-4, atol=1e-6), name
    assert all(float((a - b).abs().max()) <= 1e-4 * float(b.abs().max()) + 1e-7
               for a, b in zip(new_grads, old_grads) if b is not None)


def test_the_batch_is_built_in_the_networks_layout_with_the_same_values():
    images, _ = _scenes(2, size=48, seed=3)
    images[1] = images[1][:, :40]  # mixed sizes: padding
    for channels_last in (True, False):
        net = EfficientPPS(pretrained=False, input_size=None, fpn_channels=16, head_channels=8,
                           mask_head_channels=16, box_representation_size=32, channels_last=channels_last)
        batch = net.preprocess(images)[0].tensors
        layout = torch.channels_last if channels_last else torch.contiguous_format
        assert batch.is_contiguous(memory_format=layout)
        for b, x in zip(batch, images):
            h, w = x.shape[1:]
            assert torch.equal(b[:, :h, :w], (x - net.image_mean) / net.image_std)
            assert float(b[:, h:].abs().sum() + b[:, :, w:].abs().sum()) == 0.0


def test_the_lovasz_order_by_integer_keys_is_the_stable_descending_sort_of_the_errors():
    g = torch.Generator().manual_seed(0)
    errors = torch.rand(70000, generator=g)  # above torch's grain size: the radix path
    errors[:500] = errors[500:1000]  # ties
    errors[2000:3000] = 0.0
    errors[3000] = 1.0
    order = sort_descending(errors)
    assert torch.equal(order, torch.sort(errors, descending=True, stable=True).indices)
    small = errors[:300]
    assert torch.equal(sort_descending(small), torch.sort(small, descending=True, stable=True).indices)


def test_the_lovasz_term_on_integer_keys_equals_the_float_sorts_loss_and_gradient():
    g = torch.Generator().manual_seed(1)
    logits = torch.randn(2, 4, 40, 40, generator=g).mul_(3).requires_grad_()
    target = torch.randint(0, 4, (2, 40, 40), generator=g)
    target[0, :5] = IGNORE_INDEX
    new, new_grad = _grads(lambda: lovasz_softmax(logits, target, background=0), logits)
    with legacy(torch.nn.Module(), ["lovasz_sort"]):
        old, old_grad = _grads(lambda: lovasz_softmax(logits, target, background=0), logits)
    assert float(new) > 0 and torch.allclose(new, old, rtol=1e-6, atol=0)
    assert torch.allclose(new_grad[0], old_grad[0], rtol=1e-5, atol=1e-8)
    assert torch.equal(float_sort_descending(small := torch.tensor([0.2, 0.7, 0.1])), sort_descending(small))


def _frozen_backbone(seed=0):
    torch.manual_seed(seed)
    net = Backbone(pretrained=False).train()
    g = torch.Generator().manual_seed(seed + 1)
    for bn in batch_norms(net):  # ImageNet-like statistics, not the identity map of a fresh BN
        bn.running_mean.copy_(torch.randn(bn.num_features, generator=g) * 0.3)
        bn.running_var.copy_(torch.rand(bn.num_features, generator=g) + 0.5)
        bn.weight.data.copy_(torch.rand(bn.num_features, generator=g) + 0.5)
        bn.bias.data.copy_(torch.randn(bn.num_features, generator=g) * 0.2)
    return net


def _batch_norm_ops(net, x):
    with profile() as prof:
        sum(f.square().sum() for f in net(x)).backward()
    return sum("batch_norm" in e.name for e in prof.events())


def test_the_frozen_batch_norm_folded_into_the_convs_gives_the_same_features_gradients_and_state_dict():
    net = _frozen_backbone()
    assert sum(isinstance(m, NormFoldedConv2d) for m in net.modules()) == 49  # every conv -> BN of Lite0
    keys = list(net.state_dict())
    x = torch.rand(1, 3, 64, 64)
    params = [p for p in net.parameters() if p.requires_grad]
    new, new_grads = _grads(lambda: sum(f.square().sum() for f in net(x)), *params)
    new_bn_ops = _batch_norm_ops(net, x)
    wrapper = torch.nn.ModuleDict({"backbone": net})
    with legacy(wrapper, ["bn_fold"]):
        assert list(net.state_dict()) == keys
        old, old_grads = _grads(lambda: sum(f.square().sum() for f in net(x)), *params)
        old_bn_ops = _batch_norm_ops(net, x)
    assert torch.allclose(new, old, rtol=1e-5)
    assert all(float((a - b).abs().max()) <= 1e-4 * float(b.abs().max()) for a, b in zip(new_grads, old_grads))
    assert new_bn_ops == 0 < old_bn_ops
    assert sum(isinstance(m, NormFoldedConv2d) for m in net.modules()) == 49  # folded again after the block
    state = {k: v.clone() for k, v in net.state_dict().items()}
    fresh = Backbone(pretrained=False)
    fresh.load_state_dict(state)
    fresh.train()
    assert all(torch.equal(a, b) for a, b in zip(fresh(x), net(x)))
