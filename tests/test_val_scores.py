"""The training's validation scores (model.evaluation.val_scores) on hand-computed label maps, and the evaluator
protocol's reset."""

import numpy as np

from model.evaluation.evaluator import DatasetEvaluator
from model.evaluation.val_scores import ValScores, part_names, val_keys
from monitorgen.labels import LabelMap
from monitorgen.taxonomy import Taxonomy, default_taxonomy

T = default_taxonomy()
TABLE, BAG, BOTTLE = (T.class_id(n) for n in ("table", "transfusion_bag", "bottle"))
SEAL, CENTER = (T.part_id("transfusion_bag", n) for n in ("seal", "center"))


def pair():
    """Ground truth: a 10 x 10 table, a 4 x 4 bag (seal row 2, centre rows 3-5) and a 2 x 5 bottle; the prediction
    has the bag one column to the right (seal all right) and misses the bottle (called table)."""
    s, i, p = np.full((10, 10), TABLE, np.uint8), np.zeros((10, 10), np.uint8), np.zeros((10, 10), np.uint8)
    s[2:6, 2:6], i[2:6, 2:6], p[2, 2:6], p[3:6, 2:6] = BAG, 1, SEAL, CENTER
    s[8:10, 0:5], i[8:10, 0:5] = BOTTLE, 2
    gt = LabelMap(s.copy(), i.copy(), p.copy())
    ps, pi, pp = np.full((10, 10), TABLE, np.uint8), np.zeros((10, 10), np.uint8), np.zeros((10, 10), np.uint8)
    ps[2:6, 3:7], pi[2:6, 3:7], pp[2, 3:7], pp[3:6, 3:7] = BAG, 1, SEAL, CENTER
    return LabelMap(ps, pi, pp), gt


def test_ious_instances_and_partpq_of_a_shifted_bag_and_a_missed_bottle():
    pred, gt = pair()
    v = ValScores(T)
    assert isinstance(v, DatasetEvaluator)
    v.process(pred, gt)
    r = v.summarize()
    assert set(r) == set(val_keys(T))
    assert r["iou_transfusion_bag"] == 100 * 12 / 20  # 16 px each, 12 shared
    assert r["iou_bottle"] == 0.0 and r["iou_medical_bag"] is None  # missed; in neither
    table = 100 * 70 / (74 + 84 - 70)  # gt table 74 px, predicted 84, 70 shared (outside both bags and the bottle)
    assert r["iou_table"] == table and r["mIoU"] == (table + 60 + 0) / 3
    assert r["iou_seal"] == 100 * 3 / 5 and r["iou_center"] == 100 * 9 / 15
    assert r["instances_recall"] == 50.0 and r["instances_precision"] == 100.0  # the bag matched (IoU 0.6)
    assert r["PartPQ_bottle"] == 0.0 and r["PartPQ_medical_bag"] is None and r["PartPQ"] is not None


def test_reset_gives_a_fresh_pass():
    pred, gt = pair()
    v = ValScores(T)
    v.process(gt, gt)
    v.process(gt, gt)
    v.reset()
    v.process(pred, gt)
    fresh = ValScores(T)
    fresh.process(pred, gt)
    assert v.summarize() == fresh.summarize()


def test_part_names_are_short_unless_two_classes_share_one():
    t = Taxonomy(("floor",), ("vial", "syringe"), (("vial", ("body", "cap")), ("syringe", ("barrel", "cap"))), "x")
    assert sorted(part_names(t).values()) == ["barrel", "body", "syringe_cap", "vial_cap"]
