"""Top-k per-pixel cross-entropy and the dense targets."""

import torch
import torch.nn.functional as F

from model.losses import IGNORE_INDEX, dense_targets, top_k_cross_entropy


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
