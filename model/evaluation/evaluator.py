"""The evaluator protocol (detectron2's ``DatasetEvaluator``): every score of label maps is computed the same way.

An evaluator accumulates over the images of one pass and then turns what it holds into numbers::

    evaluator.reset()                                   # forget any earlier pass
    for prediction, ground_truth in pairs:              # monitorgen.labels.LabelMap, same size
        evaluator.process(prediction, ground_truth)
    scores = evaluator.summarize()                      # a dict of plain numbers (None: nothing to score)

The evaluators: :class:`model.evaluation.partpq.PartPQ` (PartPQ and PQ, per class and total) and
:class:`model.evaluation.val_scores.ValScores` (the training's validation scores). The network's pass over a
dataset that feeds one is :func:`model.evaluation.inference.inference_on_dataset`. Owns the protocol only.
"""

from __future__ import annotations

import abc

from monitorgen.labels import LabelMap


class DatasetEvaluator(abc.ABC):
    """Accumulates scores over (prediction, ground truth) label-map pairs; see the module docstring."""

    @abc.abstractmethod
    def reset(self) -> None:
        """Start a new pass: drop everything accumulated so far."""

    @abc.abstractmethod
    def process(self, prediction: LabelMap, ground_truth: LabelMap) -> None:
        """Add one image's prediction and its ground truth."""

    @abc.abstractmethod
    def summarize(self) -> dict:
        """The scores of the images processed since the last :meth:`reset`."""
