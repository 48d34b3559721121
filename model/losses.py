"""Losses of the dense heads: per-pixel cross-entropy over the worst fraction of pixels (EfficientPS's
"weighted per-pixel log-loss", top-k with k = 25 % of the valid pixels per image), and the target maps
that the semantic and part heads learn from. The instance head's losses are torchvision's (RPN and RoI heads).

Given per-pixel losses l_ij of one image over its valid (not ignored) pixels V,

    L = (1 / K) * sum of the K largest l_ij,  K = ceil(top_fraction * |V|)

which spends the gradient on hard pixels (object borders, rare classes) instead of the easy table.

The part head's loss (:func:`part_loss`, :class:`PartLoss`) may add two terms for small parts such as the
bag's seal (0.35 % of make train's pixels, 7 % of a bag's; see docs/training.md, "The seal"):

* class balance: each pixel's cross-entropy is weighted by ``w_c = f_c ** -beta / sum_k f_k ** (1 - beta)``
  before the top-k, with ``f_c`` the share of class ``c`` among the batch's valid pixels (so the weights
  average 1 over the pixels; ``beta = 0`` is the plain loss, ``beta = 1`` gives every present class the
  same total weight);
* Lovasz-softmax (Berman, Rannen Triki and Blaschko 2018): the convex Lovasz extension of the Jaccard loss
  ``1 - IoU_c`` of each class present in the batch, pixels pooled over the batch (as the seal IoU is scored),
  averaged over those classes. With ``m_i = |[y_i = c] - p_i(c)|`` sorted decreasingly, it is
  ``sum_i m_(i) g_i`` where ``g_i`` is the increment of ``1 - IoU`` when the ``i``-th worst pixel is
  counted wrong. A small class weighs as much as a large one here, since IoU is per class. The part loss
  scores the part classes only (not "no part", which the cross-entropy handles), over the pixels that are a
  part in the target or in the prediction.

    L_part = top_k_CE(w) + lovasz_weight * Lovasz
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

IGNORE_INDEX = 255


def _top_k_mean(per_pixel: torch.Tensor, valid: torch.Tensor, top_fraction: float) -> torch.Tensor:
    """Mean over images of the mean of each image's largest ``top_fraction`` of valid per-pixel losses (B, N);
    an image without valid pixels contributes zero, with a gradient path.

    The ignored pixels are set to -inf rather than cut out (``K <= |V|``, so the K largest are valid pixels):
    the same values and gradients as a top-k over the valid pixels alone, without a boolean gather (a nonzero
    and an index per image, and their scatter in the backward); the counts are read in one call.
    """
    counts = valid.sum(1).tolist()
    masked = per_pixel.masked_fill(~valid, float("-inf"))
    losses = []
    for loss_b, masked_b, n in zip(per_pixel, masked, counts):
        if n == 0:
            losses.append(loss_b.sum() * 0.0)
            continue
        k = max(1, math.ceil(top_fraction * n))
        losses.append(masked_b.topk(k, sorted=False).values.mean())
    return torch.stack(losses).mean()


def top_k_cross_entropy(
    logits: torch.Tensor, target: torch.Tensor, top_fraction: float = 0.25, ignore_index: int = IGNORE_INDEX
) -> torch.Tensor:
    """Mean over images of the mean cross-entropy of each image's worst ``top_fraction`` of valid pixels.

    logits: (B, C, H, W); target: (B, H, W) long with ``ignore_index`` for pixels without a label.
    An image without valid pixels contributes zero (with a gradient path, so backward always works).
    """
    per_pixel = F.cross_entropy(logits, target, ignore_index=ignore_index, reduction="none").flatten(1)
    return _top_k_mean(per_pixel, (target != ignore_index).flatten(1), top_fraction)


def dense_targets(
    semantic: torch.Tensor, part: torch.Tensor, void_ignored: bool = True, ignore_index: int = IGNORE_INDEX
) -> tuple[torch.Tensor, torch.Tensor]:
    """Semantic and part training targets from dataset-id maps (padding already ``ignore_index``).

    With ``void_ignored`` the void pixels (semantic 0) are ignored by both heads: void marks "unknown", so
    the part head is not taught "no part" there either.
    """
    dropped = semantic == ignore_index
    if void_ignored:
        void = semantic == 0
        dropped = dropped | void
        semantic = semantic.masked_fill(void, ignore_index)
    return semantic, part.masked_fill(dropped, ignore_index)


@dataclass(frozen=True)
class PartLoss:
    """The part head's loss terms (module docstring); the defaults are the plain top-k cross-entropy.

    Attributes:
        class_balance: ``beta``, the exponent of the inverse class-frequency weights (0: off; 0.5: square root).
        lovasz_weight: factor of the Lovasz-softmax term (0: off).
    """

    class_balance: float = 0.0
    lovasz_weight: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.class_balance <= 1.0:
            raise ValueError(f"part class_balance must lie in [0, 1], got {self.class_balance}")
        if self.lovasz_weight < 0.0:
            raise ValueError(f"part lovasz_weight must be >= 0, got {self.lovasz_weight}")


def class_balance_weights(target: torch.Tensor, num_classes: int, beta: float,
                          ignore_index: int = IGNORE_INDEX) -> torch.Tensor:
    """Per-class weights ``f_c ** -beta / sum_k f_k ** (1 - beta)`` over the batch's valid pixels (module doc);
    absent classes get 0 (they have no pixel to weigh). Their pixel mean is 1."""
    t = target[target != ignore_index]
    counts = torch.bincount(t.flatten(), minlength=num_classes)[:num_classes].to(torch.float32)
    if counts.sum() == 0:
        return torch.ones(num_classes, device=target.device)
    f = counts / counts.sum()
    present = f > 0
    w = torch.zeros_like(f)
    w[present] = f[present] ** -beta
    return w / (f[present] ** (1.0 - beta)).sum()


def weighted_top_k_cross_entropy(logits: torch.Tensor, target: torch.Tensor, weight: torch.Tensor,
                                 top_fraction: float = 0.25, ignore_index: int = IGNORE_INDEX) -> torch.Tensor:
    """:func:`top_k_cross_entropy` of the per-pixel losses times ``weight[target]``."""
    per_pixel = F.cross_entropy(logits, target, ignore_index=ignore_index, reduction="none")
    safe = torch.where(target == ignore_index, torch.zeros_like(target), target)
    per_pixel = (per_pixel * weight.to(per_pixel.dtype)[safe]).flatten(1)
    return _top_k_mean(per_pixel, (target != ignore_index).flatten(1), top_fraction)


def sort_descending(errors: torch.Tensor) -> torch.Tensor:
    """The order of a stable descending sort of ``errors`` (1-D float32, >= 0, no NaN): ties keep pixel order.

    A non-negative float32 orders as its bit pattern read as an int32, so ``INT32_MAX - bits`` sorts ascending
    as the errors sort descending; torch sorts long 1-D integer keys by a parallel radix sort, some eight times
    faster on the CPU than its comparison sort of the floats.
    """
    keys = torch.iinfo(torch.int32).max - errors.detach().contiguous().view(torch.int32)
    return torch.sort(keys, stable=True).indices


def _lovasz_grad(fg_sorted: torch.Tensor) -> torch.Tensor:
    """Increments of ``1 - IoU`` along the pixels sorted by decreasing error (Berman et al., Alg. 1)."""
    total = fg_sorted.sum()
    intersection = total - fg_sorted.cumsum(0)
    union = total + (1.0 - fg_sorted).cumsum(0)
    jaccard = 1.0 - intersection / union
    jaccard[1:] = jaccard[1:] - jaccard[:-1]
    return jaccard


def lovasz_softmax(logits: torch.Tensor, target: torch.Tensor, ignore_index: int = IGNORE_INDEX,
                   background: int | None = None) -> torch.Tensor:
    """Mean over the classes present in the batch of the Lovasz extension of ``1 - IoU_c`` (pixels pooled).

    logits: (B, C, H, W); target: (B, H, W). ``background``: a class left to the cross-entropy (the part
    head's "no part", id 0): it is not scored, and only the pixels where the target or the argmax is another
    class enter (the rest are right "no part" pixels, whose errors ``p_c`` are small and sort last; leaving
    them out makes the sort some ten times shorter). No valid pixel: zero with a gradient path.
    """
    c = logits.shape[1]
    valid = target != ignore_index
    if background is not None:
        others = torch.cat([logits[:, :background], logits[:, background + 1:]], 1)
        valid &= (target != background) | (others.detach().amax(1) > logits[:, background].detach())
    if not bool(valid.any()):
        return logits.sum() * 0.0
    probs = logits.float().permute(0, 2, 3, 1)[valid].softmax(1)
    t = target[valid]
    losses = []
    for k in torch.unique(t).tolist():
        if k >= c or k == background:
            continue
        fg = (t == k).to(probs.dtype)
        errors = (fg - probs[:, k]).abs()
        order = sort_descending(errors)
        losses.append(torch.dot(errors.gather(0, order), _lovasz_grad(fg[order])))
    return torch.stack(losses).mean() if losses else logits.sum() * 0.0


def part_loss(logits: torch.Tensor, target: torch.Tensor, top_fraction: float = 0.25,
              config: PartLoss | None = None, ignore_index: int = IGNORE_INDEX) -> torch.Tensor:
    """The part head's loss: ``top_k_CE(w) + lovasz_weight * Lovasz`` (module docstring); with the default
    :class:`PartLoss` exactly :func:`top_k_cross_entropy`."""
    config = config or PartLoss()
    if config.class_balance > 0.0:
        weight = class_balance_weights(target, logits.shape[1], config.class_balance, ignore_index)
        loss = weighted_top_k_cross_entropy(logits, target, weight, top_fraction, ignore_index)
    else:
        loss = top_k_cross_entropy(logits, target, top_fraction, ignore_index)
    if config.lovasz_weight > 0.0:
        loss = loss + config.lovasz_weight * lovasz_softmax(logits, target, ignore_index, background=0)
    return loss
