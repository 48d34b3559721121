"""Losses of the dense heads: per-pixel cross-entropy over the worst fraction of pixels (EfficientPS's
"weighted per-pixel log-loss", top-k with k = 25 % of the valid pixels per image), and the target maps
that the semantic and part heads learn from. The instance head's losses are torchvision's (RPN and RoI heads).

Given per-pixel losses l_ij of one image over its valid (not ignored) pixels V,

    L = (1 / K) * sum of the K largest l_ij,  K = ceil(top_fraction * |V|)

which spends the gradient on hard pixels (object borders, rare classes) instead of the easy table.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

IGNORE_INDEX = 255


def top_k_cross_entropy(
    logits: torch.Tensor, target: torch.Tensor, top_fraction: float = 0.25, ignore_index: int = IGNORE_INDEX
) -> torch.Tensor:
    """Mean over images of the mean cross-entropy of each image's worst ``top_fraction`` of valid pixels.

    logits: (B, C, H, W); target: (B, H, W) long with ``ignore_index`` for pixels without a label.
    An image without valid pixels contributes zero (with a gradient path, so backward always works).
    """
    per_pixel = F.cross_entropy(logits, target, ignore_index=ignore_index, reduction="none").flatten(1)
    valid = (target != ignore_index).flatten(1)
    losses = []
    for loss_b, valid_b in zip(per_pixel, valid):
        n = int(valid_b.sum())
        if n == 0:
            losses.append(loss_b.sum() * 0.0)
            continue
        k = max(1, math.ceil(top_fraction * n))
        losses.append(loss_b[valid_b].topk(k, sorted=False).values.mean())
    return torch.stack(losses).mean()


def dense_targets(
    semantic: torch.Tensor, part: torch.Tensor, void_ignored: bool = True, ignore_index: int = IGNORE_INDEX
) -> tuple[torch.Tensor, torch.Tensor]:
    """Semantic and part training targets from dataset-id maps (padding already ``ignore_index``).

    With ``void_ignored`` the void pixels (semantic 0) are ignored by both heads: void marks "unknown", so
    the part head is not taught "no part" there either.
    """
    semantic = semantic.clone()
    part = part.clone()
    part[semantic == ignore_index] = ignore_index
    if void_ignored:
        void = semantic == 0
        semantic[void] = ignore_index
        part[void] = ignore_index
    return semantic, part
