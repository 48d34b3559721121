"""Top-k per-pixel cross-entropy and the dense targets."""

import pytest
import torch
import torch.nn.functional as F

from model.losses import (IGNORE_INDEX, PartLoss, class_balance_weights, dense_targets, lovasz_softmax, part_loss,
                          top_k_cross_entropy)


def _case(seed=0):
    g = torch.Generator().manual_seed(seed)
    logits = torch.randn(2, 5, 8, 8, generator=g, requires_grad=True)
    target = torch.randint(0, 5, (2, 8, 8), generator=g)
    target[:, :2] = IGNORE_INDEX
    return logits, target


def test_full_fraction_is_the_plain_mean_over_valid_pixels_and_smaller_fractions_focus_on_hard_pixels():
    logits, target = _case()
    full = top_k_cross_entropy(logits, target, top_fraction=1.0)
    reference = torch.stack([F.cross_entropy(logits[i : i + 1], target[i : i + 1], ignore_index=IGNORE_INDEX) for i in range(2)]).mean()
    assert torch.allclose(full, reference)
    quarter = top_k_cross_entropy(logits, target, top_fraction=0.25)
    assert quarter > full
    # exactly the mean of the worst 12 of 48 valid pixels of each image
    per = F.cross_entropy(logits, target, ignore_index=IGNORE_INDEX, reduction="none").flatten(1)
    manual = torch.stack([per[i][target[i].flatten() != IGNORE_INDEX].sort(descending=True).values[:12].mean() for i in range(2)]).mean()
    assert torch.allclose(quarter, manual)


def test_ignored_pixels_do_not_matter_and_an_empty_image_gives_zero_with_a_gradient():
    logits, target = _case(1)
    base = top_k_cross_entropy(logits, target)
    changed = logits.detach().clone()
    changed[:, :, :2] += 100.0
    assert torch.allclose(top_k_cross_entropy(changed, target), base)
    empty = torch.full_like(target, IGNORE_INDEX)
    loss = top_k_cross_entropy(logits, empty)
    loss.backward()
    assert float(loss.detach()) == 0.0 and logits.grad is not None


def test_void_is_ignored_by_both_heads_and_padding_propagates_to_parts():
    semantic = torch.tensor([[0, 1, 2, IGNORE_INDEX]])
    part = torch.tensor([[0, 0, 1, 0]])
    s, p = dense_targets(semantic, part, void_ignored=True)
    assert s.tolist() == [[IGNORE_INDEX, 1, 2, IGNORE_INDEX]] and p.tolist() == [[IGNORE_INDEX, 0, 1, IGNORE_INDEX]]
    s, p = dense_targets(semantic, part, void_ignored=False)
    assert s.tolist() == [[0, 1, 2, IGNORE_INDEX]] and p.tolist() == [[0, 0, 1, IGNORE_INDEX]]


# --- the part loss's seal terms -----------------------------------------------------------------------



def test_part_loss_default_is_plain_top_k():
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(2, 4, 12, 12, generator=g)
    target = torch.randint(0, 4, (2, 12, 12), generator=g)
    target[0, :3] = IGNORE_INDEX
    assert torch.equal(part_loss(logits, target, 0.25), top_k_cross_entropy(logits, target, 0.25))


def test_class_balance_weights_average_one_and_favour_the_rare_class():
    target = torch.zeros(1, 10, 10, dtype=torch.long)
    target[0, 0, :4] = 1  # 4 % of the pixels
    target[0, 9, :] = IGNORE_INDEX
    w = class_balance_weights(target, 4, 0.5)
    t = target[target != IGNORE_INDEX]
    assert torch.isclose(w[t].mean(), torch.tensor(1.0))
    assert w[1] > 4 * w[0]
    assert w[2] == 0 and w[3] == 0  # absent classes
    flat = class_balance_weights(target, 4, 1.0)  # beta 1: every present class the same total weight
    assert torch.isclose(flat[1] * 4, flat[0] * (len(t) - 4))


def test_lovasz_softmax_is_zero_when_perfect_and_tracks_iou():
    target = torch.zeros(1, 8, 8, dtype=torch.long)
    target[0, 2:4, 2:6] = 1
    perfect = torch.nn.functional.one_hot(target, 2).permute(0, 3, 1, 2).float() * 40.0
    assert float(lovasz_softmax(perfect, target)) < 1e-6
    # hard predictions: the Lovasz extension equals 1 - IoU, averaged over the present classes
    wrong = target.clone()
    wrong[0, 2:4, 2:4] = 0  # half the small class missed
    hard = torch.nn.functional.one_hot(wrong, 2).permute(0, 3, 1, 2).float() * 40.0
    iou1 = 4 / 8
    iou0 = 56 / 60
    assert abs(float(lovasz_softmax(hard, target)) - ((1 - iou0) + (1 - iou1)) / 2) < 1e-4


def test_seal_terms_raise_the_rare_part_gradient_and_backpropagate():
    g = torch.Generator().manual_seed(1)
    target = torch.zeros(2, 16, 16, dtype=torch.long)
    target[:, 4:6, 4:8] = 1  # a thin rare part
    target[:, 8:14, 2:14] = 2
    base = torch.randn(2, 3, 16, 16, generator=g)

    def rare_grad(config):
        logits = base.clone().requires_grad_(True)
        part_loss(logits, target, 0.25, config).backward()
        return float(logits.grad[:, :, 4:6, 4:8].abs().sum() / logits.grad.abs().sum())

    plain = rare_grad(PartLoss())
    assert rare_grad(PartLoss(class_balance=0.5)) > plain
    assert rare_grad(PartLoss(class_balance=0.5, lovasz_weight=1.0)) > plain


def test_part_loss_config_rejects_bad_values():
    with pytest.raises(ValueError):
        PartLoss(class_balance=1.5)
    with pytest.raises(ValueError):
        PartLoss(lovasz_weight=-1.0)
