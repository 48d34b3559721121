"""The training step's former paths, which its exact speed-ups replaced: the A/B variants of
:mod:`benchmarks.bench_train_profile` run them (``bench.legacy=NAME[+NAME]``), and tests/test_train_exact.py
checks each new path against them (the same values and gradients to float tolerance).

* ``losses``: the top-k mean over a boolean gather of each image's valid pixels (a nonzero, an index and
  their scatter in the backward, and one count read per image), and the dense targets by clone and masked
  assignment (:mod:`model.losses` sets the ignored pixels to -inf and uses ``masked_fill``);
* ``heads``: the semantic and part classifiers on the concat of the trunk's maps upsampled to 1/4
  (:func:`model.heads.semantic.classify_trunk` classifies each map first and upsamples the few logits);
* ``activations``: the backbone's ReLU6 in place in training (autograd then copies each one's input first);
* ``roi_align``: torchvision's RoIAlign as it is, forward and backward each one serial loop
  (:mod:`model.heads.roi_align` computes the same gradient as one sparse-dense product and the same forward on
  channel slices in parallel threads);
* ``lovasz_sort``: the Lovasz term's comparison sort of the float errors, descending (:func:`model.losses.
  sort_descending` radix-sorts their bit patterns as int32 keys, ties in pixel order);
* ``bn_fold``: the backbone's frozen BatchNorms as their own passes after each conv (:mod:`model.backbone`
  folds them into the convs' weights at each call, training too).

Nothing here is used by training itself.
"""

from __future__ import annotations

import math
from contextlib import ExitStack, contextmanager
from typing import Iterator
from unittest import mock

import torch

import model.efficientpps
import model.heads.part
import model.heads.semantic
import model.losses
from model.backbone import fold_batch_norm_in_forward, set_inplace_activations, unfold_batch_norm_in_forward
from model.heads.roi_align import MultiScaleRoIAlign
from model.heads.semantic import classify, concat_trunk
from model.losses import IGNORE_INDEX

LEGACY_PATHS = ("losses", "heads", "activations", "roi_align", "lovasz_sort", "bn_fold")


def indexed_top_k_mean(per_pixel: torch.Tensor, valid: torch.Tensor, top_fraction: float) -> torch.Tensor:
    """The former :func:`model.losses._top_k_mean`: a top-k over each image's gathered valid pixels."""
    losses = []
    for loss_b, valid_b in zip(per_pixel, valid):
        n = int(valid_b.sum())
        if n == 0:
            losses.append(loss_b.sum() * 0.0)
            continue
        k = max(1, math.ceil(top_fraction * n))
        losses.append(loss_b[valid_b].topk(k, sorted=False).values.mean())
    return torch.stack(losses).mean()


def cloned_dense_targets(semantic: torch.Tensor, part: torch.Tensor, void_ignored: bool = True,
                         ignore_index: int = IGNORE_INDEX) -> tuple[torch.Tensor, torch.Tensor]:
    """The former :func:`model.losses.dense_targets`: clones, then masked assignment."""
    semantic = semantic.clone()
    part = part.clone()
    part[semantic == ignore_index] = ignore_index
    if void_ignored:
        void = semantic == 0
        semantic[void] = ignore_index
        part[void] = ignore_index
    return semantic, part


def concat_classify_trunk(classifier: torch.nn.Module, maps: list[torch.Tensor], size: tuple[int, int]) -> torch.Tensor:
    """The former classification: the maps upsampled to the last one's resolution, concatenated, classified."""
    return classify(classifier, concat_trunk(maps), size)


def float_sort_descending(errors: torch.Tensor) -> torch.Tensor:
    """The former order of the Lovasz term's errors: torch's comparison sort of the floats, descending."""
    return torch.sort(errors, descending=True).indices


def check_paths(names: list[str]) -> list[str]:
    bad = [n for n in names if n not in LEGACY_PATHS]
    if bad:
        raise ValueError(f"unknown legacy path {', '.join(bad)}; choose from {', '.join(LEGACY_PATHS)}")
    return names


@contextmanager
def legacy(net: torch.nn.Module, names: list[str]) -> Iterator[None]:
    """Run ``net``'s training step on the former paths ``names`` (of :data:`LEGACY_PATHS`) inside the block."""
    check_paths(names)
    with ExitStack() as stack:
        if "losses" in names:
            stack.enter_context(mock.patch.object(model.losses, "_top_k_mean", indexed_top_k_mean))
            stack.enter_context(mock.patch.object(model.efficientpps, "dense_targets", cloned_dense_targets))
        if "heads" in names:
            for module in (model.heads.semantic, model.heads.part, model.efficientpps):
                stack.enter_context(mock.patch.object(module, "classify_trunk", concat_classify_trunk))
        if "activations" in names:
            set_inplace_activations(net.backbone, True)
            stack.callback(net.backbone.train, net.backbone.training)
        if "roi_align" in names:
            for pool in (m for m in net.modules() if isinstance(m, MultiScaleRoIAlign)):
                stack.callback(setattr, pool, "backward", pool.backward)
                pool.backward = "torchvision"
        if "lovasz_sort" in names:
            stack.enter_context(mock.patch.object(model.losses, "sort_descending", float_sort_descending))
        if "bn_fold" in names:
            unfold_batch_norm_in_forward(net.backbone)
            stack.callback(fold_batch_norm_in_forward, net.backbone)
        yield
