"""Semantic, part and instance heads on small pyramids: shapes, the DPC layout, learning, detections."""

from collections import OrderedDict

import torch

from model.heads.part import PartHead
from model.heads.semantic import DPC, DPC_DILATIONS, SemanticHead
from model.losses import top_k_cross_entropy

C = 16


def _pyramid(size=64, batch=1, seed=0):
    g = torch.Generator().manual_seed(seed)
    return OrderedDict((k, torch.randn(batch, C, size // s, size // s, generator=g)) for k, s in zip("0123", (4, 8, 16, 32)))


def test_semantic_head_predicts_every_class_at_input_resolution():
    head = SemanticHead(C, num_classes=5, channels=8).eval()
    assert head(_pyramid(96, batch=2)).shape == (2, 5, 96, 96)


def test_dpc_uses_the_five_documented_dilations_and_sees_far_context():
    dpc = DPC(C, 8).eval()
    convs = [dpc.first, dpc.local, dpc.wide, dpc.far, dpc.far_refine]
    assert [tuple(block[0].dilation) for block in convs] == [tuple(d) for d in DPC_DILATIONS]
    x = torch.randn(1, C, 48, 48, requires_grad=True)
    dpc(x)[0, :, 0, 0].sum().backward()
    rows, cols = (x.grad.abs().sum(dim=(0, 1)) > 0).nonzero(as_tuple=True)
    assert int(rows.max()) >= 24 and int(cols.max()) >= 24  # far beyond a 3x3 stack's reach


def test_part_head_is_the_semantic_architecture_with_part_classes():
    part, semantic = PartHead(C, channels=8), SemanticHead(C, num_classes=4, channels=8)
    assert part.num_classes == 4
    assert [tuple(p.shape) for p in part.parameters()] == [tuple(p.shape) for p in semantic.parameters()]


def test_semantic_head_learns_a_pixel_labelling():
    torch.manual_seed(0)
    head = SemanticHead(C, num_classes=3, channels=8)
    pyramid = _pyramid(64, batch=2, seed=1)
    target = torch.zeros(2, 64, 64, dtype=torch.long)
    target[:, 10:40, 20:50] = 1
    target[1, 45:60, 5:25] = 2
    opt = torch.optim.Adam(head.parameters(), lr=1e-2)
    losses = []
    for _ in range(25):
        loss = top_k_cross_entropy(head(pyramid), target)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0]
