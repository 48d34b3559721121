"""The instance head: a Mask R-CNN variant assembled from torchvision's detection blocks.

* RPN: torchvision's ``AnchorGenerator`` and ``RegionProposalNetwork`` with a depthwise separable RPN head
  (EfficientPS replaces Mask R-CNN's standard convs by separable ones; a full 3 x 3 conv over the stride-4
  level would cost more than the backbone on CPU).
* RoI heads: torchvision's ``RoIHeads`` with ``MultiScaleRoIAlign`` over the four FPN levels (its backward on all
  intra-op threads in training, the same gradient: :mod:`model.heads.roi_align`), ``TwoMLPHead`` +
  ``FastRCNNPredictor`` for boxes, and a mask head of depthwise separable 3 x 3 convs at 14 x 14 feeding
  ``MaskRCNNPredictor`` (transposed conv x2, 1 x 1 conv -> 28 x 28 mask logits per class).
* Proposal and detection counts are sized for scenes with a few objects (see the config): torchvision's COCO
  defaults (2000/1000 proposals, 100 detections) spend most of a CPU second in the RoI heads.

Labels: the detector's classes are 1..T in the order of the taxonomy's ``thing_ids`` (0 = background);
:func:`to_detector_labels` / :func:`to_dataset_ids` convert, given those ids. In eval mode RoIHeads returns per-RoI mask
*probabilities*; :func:`mask_logits_from_probabilities` recovers logits (clamped at 1e-6) for the fusion.
This module owns the detection machinery only; fusion with the semantic head lives in :mod:`model.fusion`.
"""

from __future__ import annotations

from collections import OrderedDict

import torch
from torch import nn
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
from torchvision.models.detection.image_list import ImageList
from torchvision.models.detection.mask_rcnn import MaskRCNNPredictor
from torchvision.models.detection.roi_heads import RoIHeads

from ..layers import SeparableConv
from .roi_align import MultiScaleRoIAlign
from .rpn import TopKFirstRPN

LEVELS = ["0", "1", "2", "3"]


def to_detector_labels(dataset_ids: torch.Tensor, thing_ids: tuple[int, ...]) -> torch.Tensor:
    """Semantic ids of things -> detector classes 1..T (``thing_ids``: the taxonomy's, in order)."""
    table = torch.zeros(256, dtype=torch.long, device=dataset_ids.device)
    table[list(thing_ids)] = torch.arange(1, len(thing_ids) + 1, device=dataset_ids.device)
    return table[dataset_ids.long()]


def to_dataset_ids(detector_labels: torch.Tensor, thing_ids: tuple[int, ...]) -> torch.Tensor:
    """Detector classes 1..T -> semantic ids of things (0, background, stays 0)."""
    return torch.tensor([0, *thing_ids], dtype=torch.long, device=detector_labels.device)[detector_labels.long()]


def mask_logits_from_probabilities(probabilities: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    return torch.logit(probabilities, eps=eps)


class SeparableRPNHead(nn.Module):
    """torchvision's RPNHead interface (``forward(list) -> (objectness list, box deltas list)``) with a
    depthwise separable 3 x 3 conv (no norm, as torchvision's RPN head; weights shared across levels)."""

    def __init__(self, in_channels: int, num_anchors: int) -> None:
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv2d(in_channels, in_channels, 3, padding=1, groups=in_channels),
            nn.Conv2d(in_channels, in_channels, 1),
            nn.ReLU(inplace=True),
        )
        self.cls_logits = nn.Conv2d(in_channels, num_anchors, 1)
        self.bbox_pred = nn.Conv2d(in_channels, num_anchors * 4, 1)
        for layer in self.modules():
            if isinstance(layer, nn.Conv2d):
                nn.init.normal_(layer.weight, std=0.01)
                nn.init.zeros_(layer.bias)

    def forward(self, features: list[torch.Tensor]) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        objectness, deltas = [], []
        for f in features:
            t = self.conv(f)
            objectness.append(self.cls_logits(t))
            deltas.append(self.bbox_pred(t))
        return objectness, deltas


class SeparableMaskHead(nn.Sequential):
    """``layers`` depthwise separable 3 x 3 convs (norm + leaky ReLU) on the 14 x 14 RoI features."""

    def __init__(self, in_channels: int, channels: int = 96, layers: int = 4, norm: str = "batch", groups: int = 8) -> None:
        blocks = [SeparableConv(in_channels if i == 0 else channels, channels, 3, 1, norm, groups) for i in range(layers)]
        super().__init__(*blocks)


class InstanceHead(nn.Module):
    """RPN + RoI heads. ``forward(images, pyramid, targets) -> (detections, losses)`` as torchvision's parts.

    images: an ``ImageList`` of the normalised, padded batch with the unpadded sizes; pyramid: the FPN dict;
    targets (train mode): per image ``boxes`` (N, 4) float xyxy, ``labels`` (N,) *detector* classes,
    ``masks`` (N, H, W) uint8. Eval detections: ``boxes``, ``labels`` (detector classes), ``scores``,
    ``masks`` (N, 1, 28, 28) per-RoI probabilities of the detected class.
    """

    def __init__(
        self,
        in_channels: int,
        num_thing_classes: int,
        anchor_sizes: tuple[tuple[int, ...], ...] = ((32, 48), (64, 96), (128, 192), (256, 384)),
        anchor_aspect_ratios: tuple[float, ...] = (0.5, 1.0, 2.0),
        rpn_pre_nms_top_n_train: int = 200,
        rpn_pre_nms_top_n_test: int = 100,
        rpn_post_nms_top_n_train: int = 100,
        rpn_post_nms_top_n_test: int = 50,
        rpn_nms_thresh: float = 0.7,
        rpn_fg_iou_thresh: float = 0.7,
        rpn_bg_iou_thresh: float = 0.3,
        rpn_batch_size_per_image: int = 128,
        rpn_positive_fraction: float = 0.5,
        box_representation_size: int = 256,
        box_score_thresh: float = 0.05,
        box_nms_thresh: float = 0.5,
        box_fg_iou_thresh: float = 0.5,
        box_bg_iou_thresh: float = 0.5,
        box_batch_size_per_image: int = 128,
        box_positive_fraction: float = 0.25,
        box_detections_per_img: int = 20,
        mask_head_layers: int = 4,
        mask_head_channels: int = 96,
        norm: str = "batch",
        groups: int = 8,
    ) -> None:
        super().__init__()
        anchors = AnchorGenerator(
            sizes=tuple(tuple(s) for s in anchor_sizes), aspect_ratios=(tuple(anchor_aspect_ratios),) * len(anchor_sizes)
        )
        self.rpn = TopKFirstRPN(  # torchvision's RPN, decoding only the kept anchors at inference (.rpn)
            anchors,
            SeparableRPNHead(in_channels, anchors.num_anchors_per_location()[0]),
            fg_iou_thresh=rpn_fg_iou_thresh,
            bg_iou_thresh=rpn_bg_iou_thresh,
            batch_size_per_image=rpn_batch_size_per_image,
            positive_fraction=rpn_positive_fraction,
            pre_nms_top_n={"training": rpn_pre_nms_top_n_train, "testing": rpn_pre_nms_top_n_test},
            post_nms_top_n={"training": rpn_post_nms_top_n_train, "testing": rpn_post_nms_top_n_test},
            nms_thresh=rpn_nms_thresh,
        )
        box_pool = MultiScaleRoIAlign(featmap_names=LEVELS, output_size=7, sampling_ratio=2)
        mask_pool = MultiScaleRoIAlign(featmap_names=LEVELS, output_size=14, sampling_ratio=2)
        self.roi_heads = RoIHeads(
            box_roi_pool=box_pool,
            box_head=TwoMLPHead(in_channels * 7 * 7, box_representation_size),
            box_predictor=FastRCNNPredictor(box_representation_size, num_thing_classes + 1),
            fg_iou_thresh=box_fg_iou_thresh,
            bg_iou_thresh=box_bg_iou_thresh,
            batch_size_per_image=box_batch_size_per_image,
            positive_fraction=box_positive_fraction,
            bbox_reg_weights=None,
            score_thresh=box_score_thresh,
            nms_thresh=box_nms_thresh,
            detections_per_img=box_detections_per_img,
            mask_roi_pool=mask_pool,
            mask_head=SeparableMaskHead(in_channels, mask_head_channels, mask_head_layers, norm, groups),
            mask_predictor=MaskRCNNPredictor(mask_head_channels, mask_head_channels, num_thing_classes + 1),
        )

    def forward(
        self,
        images: ImageList,
        pyramid: "OrderedDict[str, torch.Tensor]",
        targets: list[dict[str, torch.Tensor]] | None = None,
    ) -> tuple[list[dict[str, torch.Tensor]], dict[str, torch.Tensor]]:
        proposals, rpn_losses = self.rpn(images, pyramid, targets)
        # RoIAlign's CPU kernel reads NCHW: one copy of each level here, not one per pooling (box, mask) and level
        rois = OrderedDict((k, v.contiguous()) for k, v in pyramid.items()) if not self.training else pyramid
        detections, roi_losses = self.roi_heads(rois, proposals, images.image_sizes, targets)
        return detections, {**rpn_losses, **roi_losses}
