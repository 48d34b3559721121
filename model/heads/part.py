"""The part segmentation head of EfficientPPS (section 2.1.2): the semantic head's architecture over part classes.

Part segmentation ignores instances, so it is a semantic segmentation task over the global part ids of
:mod:`monitorgen.labels` (0 = "no part", then transfusion_bag seal, center, other); the head is
:class:`model.heads.semantic.SemanticHead` with its own weights and ``num_classes = len(PART_CLASSES)``.
"""

from __future__ import annotations

from monitorgen.labels import PART_CLASSES

from .semantic import SemanticHead


class PartHead(SemanticHead):
    """``forward(pyramid) -> part logits (B, num_part_classes, H, W)``."""

    def __init__(
        self, in_channels: int, num_classes: int = len(PART_CLASSES), channels: int = 64, norm: str = "batch", groups: int = 8
    ) -> None:
        super().__init__(in_channels, num_classes, channels, norm, groups)
