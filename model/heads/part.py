"""The part segmentation head of EfficientPPS (section 2.1.2): the semantic head's architecture over part classes.

Part segmentation ignores instances, so it is a semantic segmentation task over the global part ids of
the taxonomy (0 = "no part", then the parts of each class with parts, in class order); the head is
:class:`model.heads.semantic.SemanticHead` with its own weights and ``num_classes = taxonomy.num_parts``.
"""

from __future__ import annotations

import torch
from torch import nn

from .semantic import SemanticHead, classify_trunk


class PartHead(SemanticHead):
    """``forward(pyramid) -> part logits (B, num_part_classes, H, W)``."""

    def __init__(
        self, in_channels: int, num_classes: int, channels: int = 64, norm: str = "batch", groups: int = 8,
        output_stride: int = 4,
    ) -> None:
        super().__init__(in_channels, num_classes, channels, norm, groups, output_stride)


class SharedPartClassifier(nn.Module):
    """The part logits from the semantic head's trunk (``part_head_shares_trunk``, the CPU default).

    ``forward(maps, size) -> part logits (B, num_classes, *size)``: a 1 x 1 conv over the maps of
    :meth:`model.heads.semantic.SemanticHead.trunk` (their concat, as :func:`~model.heads.semantic.classify_trunk`
    computes it) and the same single upsample. The two tasks share the head's trunk (LSFE, DPC, mismatch
    correction), which costs as much again as a separate head on a CPU.
    """

    def __init__(self, feature_channels: int, num_classes: int) -> None:
        super().__init__()
        self.num_classes = num_classes
        self.classifier = nn.Conv2d(feature_channels, num_classes, 1)

    def forward(self, maps: list[torch.Tensor], size: tuple[int, int]) -> torch.Tensor:
        return classify_trunk(self.classifier, maps, size)
