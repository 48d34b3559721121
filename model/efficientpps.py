"""EfficientPPS: the part-aware panoptic network (EfficientPPS section 2.1, on EfficientPS).

    images -> [resize, normalise, pad to 32] -> Backbone (EfficientNet) -> TwoWayFPN -> P4..P32
           -> SemanticHead (semantic logits) | PartHead (part logits) | InstanceHead (Mask R-CNN)
           -> fusion (M_B | M_C | M_T | M_P) -> semantic, instance, part label maps

Output contract (like torchvision's detection models)
-----------------------------------------------------
``net = EfficientPPS()`` builds the default network (:class:`model.config.EfficientPPSConfig`); keywords
override config fields: ``EfficientPPS(fpn_channels=32, pretrained=False)``. The classes come from a
:class:`monitorgen.taxonomy.Taxonomy` (``EfficientPPS(config, taxonomy=t)``; default: the project's default
set): the semantic head has ``t.num_semantic`` logits, the part head ``t.num_parts``, the detector one class
per thing class, and the fusion reads which classes have parts; ``net.taxonomy`` is kept in checkpoints.

The input to the model is a list of tensors, each of shape ``[3, H, W]``, float RGB in ``[0, 1]``, one per
image, of any (mixed) size. Inside, each image is scaled so that its longer side is ``config.input_size``
(None: kept), normalised as the backbone's ImageNet weights expect, and padded bottom/right to a multiple
of 32; outputs are mapped back to each input's own size.

During training (``net.train()``), ``net(images, targets)`` returns a ``dict[str, Tensor]`` of scalar losses
(``loss_semantic``, ``loss_part``, ``loss_objectness``, ``loss_rpn_box_reg``, ``loss_classifier``,
``loss_box_reg``, ``loss_mask``), each already multiplied by its ``config.loss_weights`` factor; the training
objective is their sum. ``targets`` has one dict per image, at the image's input size:

- ``semantic`` (``Int64[H, W]``): semantic ids (the taxonomy's; 0 void, 255 ignored)
- ``part`` (``Int64[H, W]``): global part ids (0 = no part; 255 ignored)
- ``boxes`` (``Float[N, 4]``): thing instances as ``[x1, y1, x2, y2]`` pixels
- ``labels`` (``Int64[N]``): semantic ids of the instances (things only: ``taxonomy.thing_ids``)
- ``masks`` (``UInt8[N, H, W]``): binary instance masks

:func:`model.targets.targets_from_label_map` builds them from a label PNG's :class:`~monitorgen.labels.LabelMap`.

During inference (``net.eval()``), ``net(images, fusion=None)`` returns a ``list[dict[str, Tensor]]``, one
per image, at that image's input size ``H x W``:

- ``semantic``, ``instance``, ``part`` (``Int64[H, W]``): the label maps of the chosen fusion variant (default
  ``config.fusion``; ``fusion="M_B" | "M_C" | "M_T" | "M_P"``): semantic ids, instance ids 1..K (0 for stuff
  and void), part ids; :func:`model.targets.to_label_map` turns them into the 3-channel label PNG
- ``instance_index`` (``Int64[K]``): for instance id ``k + 1``, its row in the detections below
- ``boxes`` (``Float[N, 4]``), ``labels`` (``Int64[N]``, semantic ids), ``scores`` (``Float[N]``), ``masks``
  (``Float[N, 1, H, W]``, probabilities pasted into the image): all detections above
  ``config.box_score_thresh``, as torchvision's Mask R-CNN returns them

For evaluation, ``net.predict_fusions(images, fusions=("M_B", "M_C", "M_T", "M_P"))`` returns, per image, a dict
``{fusion: output dict}`` as above, every variant from one backbone/head pass.

For inference only, ``net.fold_backbone_batch_norm()`` folds the frozen backbone BN into its convs (same
outputs, ~1.2x faster on CPU; a folded net cannot be saved). This module is the short meta-architecture only;
each part lives in its own module.
"""

from __future__ import annotations

import dataclasses
import math

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models.detection.image_list import ImageList
from torchvision.models.detection.roi_heads import paste_masks_in_image

from monitorgen.taxonomy import Taxonomy, default_taxonomy

from .backbone import Backbone, fold_batch_norm
from .config import FUSIONS, EfficientPPSConfig, check_counts, check_fusion
from .fpn import TwoWayFPN
from .fusion import fuse
from .heads.instance import InstanceHead, mask_logits_from_probabilities, to_dataset_ids, to_detector_labels
from .heads.part import PartHead, SharedPartClassifier
from .heads.semantic import SemanticHead, classify_trunk
from .losses import IGNORE_INDEX, PartLoss, dense_targets, part_loss, top_k_cross_entropy


class EfficientPPS(nn.Module):
    """EfficientPPS part-aware panoptic segmentation (see the module docstring for the contract)."""

    def __init__(self, config: EfficientPPSConfig | None = None, taxonomy: Taxonomy | None = None, **overrides) -> None:
        super().__init__()
        config = dataclasses.replace(config or EfficientPPSConfig(), **overrides)
        self.taxonomy = taxonomy = taxonomy or default_taxonomy()
        check_counts(config, taxonomy)
        self.config = config
        c = config
        self.backbone = Backbone(c.backbone, c.pretrained, c.weights_path, c.frozen_backbone_bn, c.freeze_at)
        self.fpn = TwoWayFPN(self.backbone.out_channels, c.fpn_channels, c.norm, c.group_norm_groups)
        self.semantic_head = SemanticHead(c.fpn_channels, taxonomy.num_semantic, c.head_channels, c.norm, c.group_norm_groups, c.head_output_stride)
        if c.part_head_shares_trunk:  # one trunk, two classifiers (model.heads.part.SharedPartClassifier)
            self.part_head = SharedPartClassifier(self.semantic_head.feature_channels, taxonomy.num_parts)
        else:
            self.part_head = PartHead(c.fpn_channels, taxonomy.num_parts, c.head_channels, c.norm, c.group_norm_groups, c.head_output_stride)
        self.instance_head = InstanceHead(
            c.fpn_channels,
            len(taxonomy.thing_ids),
            anchor_sizes=c.anchor_sizes,
            anchor_aspect_ratios=c.anchor_aspect_ratios,
            rpn_pre_nms_top_n_train=c.rpn_pre_nms_top_n_train,
            rpn_pre_nms_top_n_test=c.rpn_pre_nms_top_n_test,
            rpn_post_nms_top_n_train=c.rpn_post_nms_top_n_train,
            rpn_post_nms_top_n_test=c.rpn_post_nms_top_n_test,
            rpn_nms_thresh=c.rpn_nms_thresh,
            rpn_fg_iou_thresh=c.rpn_fg_iou_thresh,
            rpn_bg_iou_thresh=c.rpn_bg_iou_thresh,
            rpn_batch_size_per_image=c.rpn_batch_size_per_image,
            rpn_positive_fraction=c.rpn_positive_fraction,
            box_representation_size=c.box_representation_size,
            box_score_thresh=c.box_score_thresh,
            box_nms_thresh=c.box_nms_thresh,
            box_fg_iou_thresh=c.box_fg_iou_thresh,
            box_bg_iou_thresh=c.box_bg_iou_thresh,
            box_batch_size_per_image=c.box_batch_size_per_image,
            box_positive_fraction=c.box_positive_fraction,
            box_detections_per_img=c.box_detections_per_img,
            mask_head_layers=c.mask_head_layers,
            mask_head_channels=c.mask_head_channels,
            norm=c.norm,
            groups=c.group_norm_groups,
        )
        self.register_buffer("image_mean", torch.tensor(self.backbone.image_mean).view(3, 1, 1), persistent=False)
        self.register_buffer("image_std", torch.tensor(self.backbone.image_std).view(3, 1, 1), persistent=False)
        self.backbone_folded = False
        self.part_loss = PartLoss()  # the part head's loss terms (training only; the engine sets the run's)
        if c.channels_last:
            self.to(memory_format=torch.channels_last)
        if c.compile:
            self.compile_dense()

    def compile_dense(self) -> None:
        """``torch.compile`` the backbone, FPN, semantic and part heads in place (their state-dict keys kept):
        ``config.compile``."""
        for m in (self.backbone, self.fpn, self.semantic_head, self.part_head):
            m.compile(dynamic=False)

    def fold_backbone_batch_norm(self) -> "EfficientPPS":
        """Inference speed-up: fold the backbone's frozen BatchNorms into its convs (in place, same outputs).

        The folded network has other parameter names, so it cannot be saved as a checkpoint; load, fold,
        predict. Needs ``frozen_backbone_bn`` (trainable BN statistics cannot be folded while training).
        """
        if not self.config.frozen_backbone_bn:
            raise ValueError("only a frozen-BN backbone can be folded (config.frozen_backbone_bn)")
        if not self.backbone_folded:
            fold_batch_norm(self.backbone)
            self.backbone_folded = True
        return self

    # --- input ----------------------------------------------------------------------------------------------

    def _scale(self, h: int, w: int) -> float:
        return 1.0 if self.config.input_size is None else self.config.input_size / max(h, w)

    def preprocess(
        self, images: list[torch.Tensor], targets: list[dict[str, torch.Tensor]] | None = None
    ) -> tuple[ImageList, list[dict[str, torch.Tensor]] | None, list[tuple[int, int]]]:
        """Resize, normalise and pad a batch; scale targets the same way. Returns (batch, targets, input sizes)."""
        if not isinstance(images, (list, tuple)) or not images:
            raise ValueError("images must be a non-empty list of [3, H, W] float tensors in [0, 1]")
        original_sizes, resized, new_targets = [], [], []
        for i, image in enumerate(images):
            if image.ndim != 3 or image.shape[0] != 3 or not image.is_floating_point():
                raise ValueError(f"image {i}: expected a [3, H, W] float tensor, got {tuple(image.shape)} {image.dtype}")
            h, w = image.shape[-2:]
            original_sizes.append((h, w))
            s = self._scale(h, w)
            size = (max(1, round(h * s)), max(1, round(w * s)))
            x = image if size == (h, w) else F.interpolate(image[None], size=size, mode="bilinear", align_corners=False, antialias=s < 1)[0]
            resized.append((x - self.image_mean) / self.image_std)
            if targets is not None:
                new_targets.append(self._resize_target(targets[i], (h, w), size))
        d = self.config.size_divisible
        ph = int(math.ceil(max(x.shape[1] for x in resized) / d) * d)
        pw = int(math.ceil(max(x.shape[2] for x in resized) / d) * d)
        # allocated in the network's layout, so the images are copied into it once (no layout copy after)
        layout = torch.channels_last if self.config.channels_last else torch.contiguous_format
        batch = torch.empty((len(resized), 3, ph, pw), dtype=resized[0].dtype, device=resized[0].device,
                            memory_format=layout).zero_()
        for b, x in zip(batch, resized):
            b[:, : x.shape[1], : x.shape[2]].copy_(x)
        sizes = [(x.shape[1], x.shape[2]) for x in resized]
        if targets is not None:
            for t in new_targets:
                t["semantic"] = _pad(t["semantic"], (ph, pw), IGNORE_INDEX)
                t["part"] = _pad(t["part"], (ph, pw), IGNORE_INDEX)
                t["masks"] = _pad(t["masks"], (ph, pw), 0)
        return ImageList(batch, sizes), (new_targets if targets is not None else None), original_sizes

    def _resize_target(self, t: dict[str, torch.Tensor], old: tuple[int, int], new: tuple[int, int]) -> dict[str, torch.Tensor]:
        for key in ("semantic", "part", "boxes", "labels", "masks"):
            if key not in t:
                raise ValueError(f"a target needs {key!r} (see model.efficientpps)")
        if tuple(t["semantic"].shape) != tuple(old) or tuple(t["part"].shape) != tuple(old):
            raise ValueError(f"target maps must match the image size {tuple(old)}, got {tuple(t['semantic'].shape)}")
        things = self.taxonomy.thing_ids
        bad = [int(v) for v in t["labels"].flatten() if int(v) not in things]
        if bad:
            raise ValueError(f"instance labels must be thing ids {things}, got {sorted(set(bad))}")
        sy, sx = new[0] / old[0], new[1] / old[1]
        boxes = t["boxes"].to(torch.float32).reshape(-1, 4) * torch.tensor([sx, sy, sx, sy], device=t["boxes"].device)
        masks = t["masks"].to(torch.uint8).reshape(-1, *old)
        return {
            "semantic": _resize_nearest(t["semantic"].long(), new),
            "part": _resize_nearest(t["part"].long(), new),
            "boxes": boxes,
            "labels": to_detector_labels(t["labels"], things),
            "masks": _resize_nearest(masks, new),
        }

    # --- forward --------------------------------------------------------------------------------------------

    def forward(
        self,
        images: list[torch.Tensor],
        targets: list[dict[str, torch.Tensor]] | None = None,
        fusion: str | None = None,
    ):
        if self.training and targets is None:
            raise ValueError("in training mode, targets are required (call net.eval() for predictions)")
        batch, targets, original_sizes = self.preprocess(images, targets if self.training else None)
        semantic_logits, part_logits, detections, instance_losses = self._heads(batch, targets if self.training else None)
        if self.training:
            return self._losses(semantic_logits, part_logits, targets, instance_losses)
        return self.postprocess(semantic_logits, part_logits, detections, batch.image_sizes, original_sizes, fusion)

    def _heads(self, batch: ImageList, targets=None):
        """One backbone/FPN pass and the three heads: (semantic logits, part logits, detections, instance losses)."""
        pyramid = self.fpn(self.backbone(batch.tensors))
        if self.config.part_head_shares_trunk:
            maps, size = self.semantic_head.trunk(pyramid)
            semantic_logits = classify_trunk(self.semantic_head.classifier, maps, size)
            part_logits = self.part_head(maps, size)
        else:
            semantic_logits = self.semantic_head(pyramid)
            part_logits = self.part_head(pyramid)
        detections, instance_losses = self.instance_head(batch, pyramid, targets)
        return semantic_logits, part_logits, detections, instance_losses

    @torch.no_grad()
    def predict_fusions(
        self, images: list[torch.Tensor], fusions: tuple[str, ...] = FUSIONS
    ) -> list[dict[str, dict[str, torch.Tensor]]]:
        """Every fusion variant from one backbone/head pass (for evaluation, Table 1 of the paper).

        Returns one dict per image, ``{fusion: output dict}``, each output dict exactly what
        ``net(images, fusion=fusion)`` returns for that image (see the module docstring). The detections
        (``boxes``, ``labels``, ``scores``, ``masks``) are fusion-independent and shared between the variants.
        """
        if self.training:
            raise ValueError("predict_fusions needs eval mode (call net.eval())")
        fusions = tuple(check_fusion(f) for f in fusions)
        if not fusions:
            raise ValueError("predict_fusions needs at least one fusion")
        batch, _, original_sizes = self.preprocess(images)
        semantic_logits, part_logits, detections, _ = self._heads(batch)
        return self._postprocess(semantic_logits, part_logits, detections, batch.image_sizes, original_sizes, fusions)

    def _losses(self, semantic_logits, part_logits, targets, instance_losses) -> dict[str, torch.Tensor]:
        semantic_t, part_t = dense_targets(
            torch.stack([t["semantic"] for t in targets]), torch.stack([t["part"] for t in targets]), self.config.void_ignored
        )
        k = self.config.semantic_top_fraction
        losses = {
            "loss_semantic": top_k_cross_entropy(semantic_logits, semantic_t, k),
            "loss_part": part_loss(part_logits, part_t, k, self.part_loss),
            **instance_losses,
        }
        return {name: value * self.config.loss_weight(name) for name, value in losses.items()}

    @torch.no_grad()
    def postprocess(self, semantic_logits, part_logits, detections, sizes, original_sizes, fusion=None) -> list[dict[str, torch.Tensor]]:
        """Fuse each image at network resolution, then map labels, boxes and masks back to its input size."""
        fusion = check_fusion(fusion or self.config.fusion)
        outputs = self._postprocess(semantic_logits, part_logits, detections, sizes, original_sizes, (fusion,))
        return [o[fusion] for o in outputs]

    def _postprocess(self, semantic_logits, part_logits, detections, sizes, original_sizes, fusions) -> list[dict[str, dict[str, torch.Tensor]]]:
        """Per image ``{fusion: output}``; the fusion-independent detections are mapped back once per image."""
        c = self.config
        outputs = []
        for b, ((h, w), (H, W), det) in enumerate(zip(sizes, original_sizes, detections)):
            labels = to_dataset_ids(det["labels"], self.taxonomy.thing_ids)
            semantic_b = semantic_logits[b, :, :h, :w].float().contiguous()
            part_b = part_logits[b, :, :h, :w].float().contiguous()
            mask_logits = mask_logits_from_probabilities(det["masks"][:, 0])
            sx, sy = W / w, H / h
            boxes = det["boxes"] * torch.tensor([sx, sy, sx, sy], device=det["boxes"].device)
            masks = paste_masks_in_image(det["masks"], boxes, (H, W))
            per_fusion = {}
            for fusion in fusions:
                fused = fuse(
                    semantic_b,
                    part_b,
                    det["boxes"],
                    labels,
                    det["scores"],
                    mask_logits,
                    fusion=fusion,
                    taxonomy=self.taxonomy,
                    agreement=c.part_agreement,
                    score_thresh=c.instance_score_thresh,
                    overlap_thresh=c.instance_overlap_thresh,
                    min_stuff_area=c.min_stuff_area,
                )
                per_fusion[fusion] = {
                    "semantic": _resize_nearest(fused["semantic"], (H, W)),
                    "instance": _resize_nearest(fused["instance"], (H, W)),
                    "part": _resize_nearest(fused["part"], (H, W)),
                    "instance_index": fused["instance_index"],
                    "boxes": boxes,
                    "labels": labels,
                    "scores": det["scores"],
                    "masks": masks,
                }
            outputs.append(per_fusion)
        return outputs


def _resize_nearest(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Nearest-neighbour resize of an integer map (H, W) or stack (N, H, W), dtype kept."""
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    squeeze = x.ndim == 2
    y = x[None] if squeeze else x
    if y.shape[0] == 0:
        return y.new_zeros((0, *size))
    y = F.interpolate(y[None].float(), size=size, mode="nearest-exact")[0].to(x.dtype)
    return y[0] if squeeze else y


def _pad(x: torch.Tensor, size: tuple[int, int], value: int) -> torch.Tensor:
    """Pad an (H, W) or (N, H, W) map bottom/right to ``size``."""
    return F.pad(x, (0, size[1] - x.shape[-1], 0, size[0] - x.shape[-2]), value=value)
