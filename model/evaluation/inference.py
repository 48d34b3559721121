"""The network's pass over a dataset into an evaluator (detectron2's ``inference_on_dataset``).

``inference_on_dataset(net, evalset, evaluator, device, fusion, max_images)``: the network in eval mode (put
back as it was afterwards), each of the first ``max_images`` images of an :class:`model.data.EvalSet` through
it with one fusion variant, its output as a label map (:func:`model.targets.to_label_map`) into
``evaluator.process`` with the image's ground truth, then ``evaluator.summarize()``. This is the training's
validation (:class:`model.evaluation.val_scores.ValScores`, called by :mod:`model.engine.loop`). Owns the pass only;
draws no random numbers itself.
"""

from __future__ import annotations

import sys

import torch
from tqdm import tqdm

from ..data import EvalSet
from ..targets import to_label_map
from .evaluator import DatasetEvaluator


@torch.no_grad()
def inference_on_dataset(net: torch.nn.Module, evalset: EvalSet, evaluator: DatasetEvaluator, device: torch.device,
                         fusion: str = "M_P", max_images: int | None = None, progress: bool = False) -> dict:
    """``evaluator``'s summary of ``net`` on ``evalset`` (module docstring); ``net`` is in eval mode during the call."""
    was_training = net.training
    net.eval()
    evaluator.reset()
    n = len(evalset) if max_images is None else min(max_images, len(evalset))
    try:
        for i in tqdm(range(n), desc="val", unit="img", file=sys.stderr, disable=not progress, leave=False):
            image, gt = evalset[i]
            (output,) = net([image.to(device)], fusion=fusion)
            evaluator.process(to_label_map({k: v.cpu() for k, v in output.items()}), gt)
    finally:
        net.train(was_training)
    return evaluator.summarize()
