"""Evaluation: the scores of label maps, one evaluator protocol for all of them (detectron2's evaluation room).

* :mod:`~model.evaluation.evaluator`: the protocol, ``reset`` / ``process(prediction, ground_truth)`` /
  ``summarize``;
* :mod:`~model.evaluation.partpq`: PartPQ and PQ (pure numpy), the metric of the paper's Table 1;
* :mod:`~model.evaluation.val_scores`: the training's validation scores (IoU per class and part, instances
  matched, PartPQ and PQ);
* :mod:`~model.evaluation.inference`: the network's pass over a dataset into an evaluator (the validation);
* :mod:`~model.evaluation.official`: the one runner of the Panoptic Parts toolkit's own PartPQ;
* :mod:`~model.evaluation.seed_table`: several training seeds' test-set scores (``monitorgen seeds``).
* :mod:`~model.evaluation.breakdown`: each ground-truth instance's fate (matched, wrong parts, missed, wrong
  class, merged, split, poor mask) and the PartPQ points each fate costs, as an evaluator;
* :mod:`~model.evaluation.breakdown_runs`: that breakdown over stored predictions of several runs
  (``monitorgen breakdown``).

The job that scores test sets and writes ``results.md`` and Figure 7 is :mod:`monitorgen.evaluate`, with the
other jobs. Must not import the training engine, the export or anything of monitorgen but its ground floor
and formats.
"""
