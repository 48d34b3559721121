"""PartPQ / PQ on hand-computed cases, and agreement with the Panoptic Parts toolkit's own evaluator."""

from types import SimpleNamespace

import numpy as np
import pytest

from model.evaluation.official import load_toolkit
from model.evaluation.partpq import PartPQ
from monitorgen.labels import LabelMap
from monitorgen.taxonomy import VOID, default_taxonomy

T = default_taxonomy()
TABLE, TRANSFUSION_BAG, MEDICAL_BAG, BOTTLE = (T.class_id(n) for n in ("table", "transfusion_bag", "medical_bag", "bottle"))
SEAL, CENTER, OTHER = (T.part_id("transfusion_bag", n) for n in ("seal", "center", "other"))

H = W = 10


def scene():
    """A 10 x 10 all-table label map as three writable arrays."""
    return np.full((H, W), TABLE, np.uint8), np.zeros((H, W), np.uint8), np.zeros((H, W), np.uint8)


def lm(s, i, p):
    return LabelMap(s.copy(), i.copy(), p.copy())


def put(s, i, p, cls, iid, rows, cols, part=0):
    s[rows, cols], i[rows, cols], p[rows, cols] = cls, iid, part


def bag(s, i, p, cols=slice(2, 6), iid=1):
    """A 4 x 4 transfusion bag at rows 2-5: seal row 2, centre rows 3-4, other row 5."""
    put(s, i, p, TRANSFUSION_BAG, iid, slice(2, 6), cols)
    p[2, cols], p[3:5, cols], p[5, cols] = SEAL, CENTER, OTHER


def score(*pairs, **kw):
    m = PartPQ(T, **kw)
    for pred, gt in pairs:
        m.process(pred, gt)
    return m.summarize(), m.details()


def test_perfect_prediction_scores_100_for_every_class_present():
    s, i, p = scene()
    bag(s, i, p)
    put(s, i, p, MEDICAL_BAG, 2, slice(7, 9), slice(1, 4))
    put(s, i, p, BOTTLE, 3, slice(7, 10), slice(6, 9))
    r, d = score((lm(s, i, p), lm(s, i, p)))
    for metric in ("PartPQ", "PQ"):
        assert r[metric] == {"table": 100.0, "transfusion_bag": 100.0, "medical_bag": 100.0, "bottle": 100.0,
                             "total": 100.0}
    assert d["bottle"] == {"tp": 1, "fp": 0, "fn": 0, "iou_sum": 1.0, "part_iou_sum": 1.0} and d["images"] == 1


def test_a_shifted_mask_credits_its_iou_and_a_class_absent_from_both_is_none():
    s, i, p = scene()
    put(s, i, p, MEDICAL_BAG, 1, slice(2, 6), slice(2, 6))  # 16 px
    ps, pi, pp = scene()
    put(ps, pi, pp, MEDICAL_BAG, 1, slice(2, 6), slice(3, 7))  # one column right: 12 shared of 20
    r, _ = score((lm(ps, pi, pp), lm(s, i, p)))
    table = 100 * 80 / 88  # 84 px each, 4 lost on each side
    assert r["PQ"]["medical_bag"] == pytest.approx(60.0)
    assert r["PQ"]["table"] == pytest.approx(table)
    assert r["PartPQ"]["medical_bag"] == pytest.approx(60.0)  # no parts: PartPQ is PQ
    assert r["PQ"]["bottle"] is None and r["PQ"]["transfusion_bag"] is None
    assert r["PQ"]["total"] == pytest.approx((table + 60.0) / 2)  # the mean over the classes present


def test_a_mask_shifted_too_far_is_a_false_positive_and_a_false_negative():
    s, i, p = scene()
    put(s, i, p, MEDICAL_BAG, 1, slice(2, 6), slice(2, 6))
    ps, pi, pp = scene()
    put(ps, pi, pp, MEDICAL_BAG, 1, slice(2, 6), slice(4, 8))  # IoU 8 / 24
    r, d = score((lm(ps, pi, pp), lm(s, i, p)))
    assert d["medical_bag"]["tp"] == 0 and d["medical_bag"]["fp"] == 1 and d["medical_bag"]["fn"] == 1
    assert r["PQ"]["medical_bag"] == 0.0


def test_a_wrong_part_lowers_partpq_but_not_pq():
    s, i, p = scene()
    bag(s, i, p)
    ps, pi, pp = s.copy(), i.copy(), p.copy()
    pp[2, 2:6] = OTHER  # the seal row predicted as "other"
    r, _ = score((lm(ps, pi, pp), lm(s, i, p)))
    # Labels over the image: 0 (84 px, outside the bag) IoU 1; seal 0/4; centre 8/8; other 4/8.
    assert r["PartPQ"]["transfusion_bag"] == pytest.approx(100 * (1 + 0 + 1 + 0.5) / 4)
    assert r["PQ"]["transfusion_bag"] == 100.0
    # Without the toolkit's background label: the mean over the three parts only.
    r, _ = score((lm(ps, pi, pp), lm(s, i, p)), part_background=False)
    assert r["PartPQ"]["transfusion_bag"] == pytest.approx(100 * (0 + 1 + 0.5) / 3)


def test_part_iou_of_a_shifted_bag_counts_the_parts_outside_the_ground_truth():
    s, i, p = scene()
    bag(s, i, p)
    ps, pi, pp = scene()
    bag(ps, pi, pp, cols=slice(3, 7))  # one column right: segment IoU 12/20
    r, _ = score((lm(ps, pi, pp), lm(s, i, p)))
    # y_g / y_p: label 0 has 84 px each, 80 shared (IoU 80/88); each part row 3 of 5 px (3/5, centre 6/10).
    expected = (80 / 88 + 3 / 5 + 6 / 10 + 3 / 5) / 4
    assert r["PartPQ"]["transfusion_bag"] == pytest.approx(100 * expected)
    assert r["PQ"]["transfusion_bag"] == pytest.approx(60.0)


def test_a_false_positive_and_a_missed_object():
    s, i, p = scene()
    ps, pi, pp = scene()
    put(ps, pi, pp, BOTTLE, 1, slice(0, 2), slice(0, 2))  # a bottle where there is table
    r, d = score((lm(ps, pi, pp), lm(s, i, p)))
    assert d["bottle"]["fp"] == 1 and r["PQ"]["bottle"] == 0.0
    assert r["PQ"]["table"] == pytest.approx(96.0)
    assert r["PQ"]["total"] == pytest.approx(48.0)
    # The other way round: the ground truth's bottle predicted as table.
    r, d = score((lm(s, i, p), lm(ps, pi, pp)))
    assert d["bottle"]["fn"] == 1 and d["bottle"]["fp"] == 0 and r["PartPQ"]["bottle"] == 0.0
    assert r["PQ"]["table"] == pytest.approx(96.0)


def test_void_ground_truth_pixels_are_ignored():
    s, i, p = scene()
    put(s, i, p, MEDICAL_BAG, 1, slice(2, 6), slice(2, 6))
    s[2:6, 6] = VOID  # an unlabelled column beside the bag
    ps, pi, pp = scene()
    put(ps, pi, pp, MEDICAL_BAG, 1, slice(2, 6), slice(2, 7))  # the prediction also covers the void column
    r, _ = score((lm(ps, pi, pp), lm(s, i, p)))
    assert r["PQ"]["medical_bag"] == 100.0 and r["PQ"]["table"] == 100.0


def test_a_prediction_mostly_in_void_is_not_a_false_positive_but_one_mostly_outside_is():
    s, i, p = scene()
    s[0:3, 0:3] = VOID
    ps, pi, pp = scene()
    put(ps, pi, pp, BOTTLE, 1, slice(0, 3), slice(0, 3))
    ps[3, 0], pi[3, 0] = BOTTLE, 1  # 9 of its 10 px in void
    _, d = score((lm(ps, pi, pp), lm(s, i, p)))
    assert d["bottle"] == {"tp": 0, "fp": 0, "fn": 0, "iou_sum": 0.0, "part_iou_sum": 0.0}
    put(ps, pi, pp, BOTTLE, 1, slice(3, 5), slice(0, 6))  # now 9 of 21
    _, d = score((lm(ps, pi, pp), lm(s, i, p)))
    assert d["bottle"]["fp"] == 1


def test_part_iou_leaves_out_void_and_unannotated_part_pixels():
    s, i, p = scene()
    bag(s, i, p)
    p[5, 2:6] = 0  # the bottom row of the bag has no part label in the ground truth
    ps, pi, pp = scene()
    bag(ps, pi, pp)
    pp[5, 2:6] = SEAL  # whatever is predicted there does not count
    r, _ = score((lm(ps, pi, pp), lm(s, i, p)))
    assert r["PartPQ"]["transfusion_bag"] == 100.0


def test_stuff_is_one_segment_per_class_and_a_thing_without_instance_is_crowd():
    s, i, p = scene()
    ps, pi, pp = scene()
    pi[6:, :] = 1  # the predicted table split into two segments: instance 0 (60 px) and 1 (40 px)
    r, d = score((lm(ps, pi, pp), lm(s, i, p)))
    assert d["table"]["tp"] == 1 and d["table"]["fp"] == 1
    assert r["PQ"]["table"] == pytest.approx(100 * 0.6 / 1.5)
    # A ground-truth bottle with instance 0 (a crowd region) is no segment; a prediction on it is no FP.
    put(s, i, p, BOTTLE, 0, slice(0, 3), slice(0, 3))
    ps, pi, pp = scene()
    put(ps, pi, pp, BOTTLE, 1, slice(0, 3), slice(0, 3))
    _, d = score((lm(ps, pi, pp), lm(s, i, p)))
    assert (d["bottle"]["tp"], d["bottle"]["fp"], d["bottle"]["fn"]) == (0, 0, 0)
    # A ground-truth transfusion bag without any part label is crowd as well (it cannot be scored on parts).
    s, i, p = scene()
    put(s, i, p, TRANSFUSION_BAG, 1, slice(0, 3), slice(0, 3))
    _, d = score((lm(s, i, p), lm(s, i, p)))
    assert (d["transfusion_bag"]["tp"], d["transfusion_bag"]["fp"], d["transfusion_bag"]["fn"]) == (0, 0, 0)


def test_counts_are_summed_over_images_before_the_division():
    s, i, p = scene()
    put(s, i, p, MEDICAL_BAG, 1, slice(2, 6), slice(2, 6))
    empty = lm(*scene())
    r, _ = score((lm(s, i, p), lm(s, i, p)), (empty, lm(s, i, p)))  # found once, missed once
    assert r["PQ"]["medical_bag"] == pytest.approx(100 * 1 / 1.5)  # not the mean of 100 and 0


def test_nothing_to_score_gives_none_and_sizes_must_agree():
    assert PartPQ(T).summarize()["PartPQ"]["total"] is None
    with pytest.raises(ValueError, match="differ in size"):
        PartPQ(T).process(lm(*scene()), LabelMap(*(np.zeros((4, 4), np.uint8),) * 3))


# --- agreement with the Panoptic Parts toolkit (panoptic-parts 2.0rc6, the test extra) ---------------------

CLASSES = ("table", "transfusion_bag", "medical_bag", "bottle")


def random_pair(rng, h=48, w=64):
    """A random ground truth (table, void band, 1-5 objects that occlude each other, a crowd now and then) and a
    perturbed prediction (shifts, part errors, a class swap, a dropped object, spurious segments)."""
    gs, gi, gp = np.full((h, w), TABLE, np.uint8), np.zeros((h, w), np.uint8), np.zeros((h, w), np.uint8)
    ps, pi, pp = gs.copy(), gi.copy(), gp.copy()
    if rng.random() < 0.5:
        gs[: int(rng.integers(1, 8)), :] = VOID
    n = int(rng.integers(1, 6))
    for k in range(1, n + 1):
        cls = int(rng.choice([TRANSFUSION_BAG, TRANSFUSION_BAG, MEDICAL_BAG, BOTTLE]))
        bh, bw = int(rng.integers(6, 20)), int(rng.integers(6, 20))
        y, x = int(rng.integers(-3, h - 4)), int(rng.integers(-3, w - 4))
        iid = 0 if (cls != TRANSFUSION_BAG and rng.random() < 0.1) else k  # occasionally crowd
        rows, cols = slice(max(0, y), y + bh), slice(max(0, x), x + bw)
        gs[rows, cols], gi[rows, cols], gp[rows, cols] = cls, iid, 0
        if cls == TRANSFUSION_BAG:
            gp[rows, cols] = OTHER
            gp[max(0, y) : max(0, y) + 2, cols] = SEAL
            gp[y + bh // 3 : y + 2 * bh // 3, cols] = CENTER
            if rng.random() < 0.3:
                gp[rows, cols][:, :2] = 0  # an unannotated strip
        if rng.random() < 0.15:
            continue  # missed
        dy, dx = (int(v) for v in rng.integers(-4, 5, 2))
        prow, pcol = slice(max(0, y + dy), y + dy + bh), slice(max(0, x + dx), x + dx + bw)
        pcls = cls if rng.random() > 0.1 else int(rng.choice([MEDICAL_BAG, BOTTLE]))
        ps[prow, pcol], pi[prow, pcol], pp[prow, pcol] = pcls, k, 0
        if pcls == TRANSFUSION_BAG:
            pp[prow, pcol] = rng.choice([OTHER, CENTER])
            pp[max(0, y + dy) : max(0, y + dy) + int(rng.integers(1, 4)), pcol] = SEAL
    for _ in range(int(rng.integers(0, 3))):  # spurious segments, some over void
        y, x = int(rng.integers(0, h - 3)), int(rng.integers(0, w - 3))
        ps[y : y + 4, x : x + 4], pi[y : y + 4, x : x + 4] = int(rng.choice([MEDICAL_BAG, BOTTLE])), 50 + _
    if rng.random() < 0.2:
        ps[-5:, -5:] = VOID
    return LabelMap(ps, pi, pp), LabelMap(gs, gi, gp)


def toolkit_counts(ev, pairs, with_parts):
    """Run the toolkit's per-image steps (as its evaluate_single_core does) on our pairs; per-class counts."""
    parts = [1, 2, 3] if with_parts else [1]
    cat_definition = {"num_cats": 4, "cat_def": [
        {"sem_cls": [TABLE], "parts_cls": [1]}, {"sem_cls": [TRANSFUSION_BAG], "parts_cls": parts},
        {"sem_cls": [MEDICAL_BAG], "parts_cls": [1]}, {"sem_cls": [BOTTLE], "parts_cls": [1]}]}
    spec = SimpleNamespace(cat_definition=cat_definition, _dspec=None, dataset_sid_pid2eval_sid_pid={},
                           eval_sid_total=[1, 2, 3, 4], eval_sid_things=[2, 3, 4], ignore_label=255)
    total = ev.PQStat()
    for pred, gt in pairs:
        s, i, p = (a.astype(np.int32) for a in (gt.semantic, gt.instance, gt.part))
        # The toolkit's ground-truth uids: sid (stuff, void 0, crowd), sid_iid (5 digits), sid_iid_pid (7 digits).
        uids = np.where(i == 0, s, np.where(p == 0, s * 1000 + i, s * 100_000 + i * 100 + p)).astype(np.int32)
        gt_dict, ignore_extra = ev.annotation_parsing(spec, uids)
        pred_dict = ev.prediction_parsing(cat_definition, pred.semantic, pred.instance, pred.part)
        ignore = ev.generate_ignore_info_tiff(uids, spec)
        ignore[ignore_extra != 0] = ignore_extra[ignore_extra != 0]
        total += ev.pq_part(pred_dict, gt_dict, ev.ignore_img_parsing(ignore, cat_definition), cat_definition, 255)
    return {name: total[k] for k, name in enumerate(CLASSES)}


def test_agrees_with_the_panoptic_parts_toolkit_on_random_pairs():
    ev = load_toolkit()[0]  # the toolkit, under model.evaluation.official's Python-version patch
    rng = np.random.default_rng(7)
    pairs = [random_pair(rng) for _ in range(24)]
    ours = PartPQ(T)
    for pred, gt in pairs:
        ours.process(pred, gt)
    result, details = ours.summarize(), ours.details()
    for metric, with_parts in (("PartPQ", True), ("PQ", False)):
        theirs = toolkit_counts(ev, pairs, with_parts)
        for name in CLASSES:
            t, o = theirs[name], details[name]
            assert (o["tp"], o["fp"], o["fn"]) == (t.tp, t.fp, t.fn), (metric, name)
            assert (o["part_iou_sum"] if with_parts else o["iou_sum"]) == pytest.approx(t.iou, abs=1e-9)
            n = t.tp + 0.5 * t.fp + 0.5 * t.fn
            assert result[metric][name] == pytest.approx(100 * t.iou / n, abs=0.1)
    # The pairs exercise every rule: matches, misses, spurious segments, parts, void and crowd.
    bag = details["transfusion_bag"]
    assert bag["tp"] > 5 and bag["part_iou_sum"] < bag["iou_sum"]
    assert all(details[c]["fp"] > 0 and details[c]["fn"] > 0 for c in ("medical_bag", "bottle"))


def test_another_taxonomy_scores_its_own_classes_with_parts_by_name():
    from monitorgen.taxonomy import Taxonomy

    t = Taxonomy(("floor", "wall"), ("vial", "swab", "syringe"),
                 (("vial", ("body", "cap")), ("syringe", ("barrel", "plunger", "cap"))), "other")
    floor, wall, vial, swab = (t.class_id(n) for n in ("floor", "wall", "vial", "swab"))
    body, cap = t.part_id("vial", "body"), t.part_id("vial", "cap")
    s, i, p = np.full((H, W), floor, np.uint8), np.zeros((H, W), np.uint8), np.zeros((H, W), np.uint8)
    s[5:] = wall
    put(s, i, p, vial, 1, slice(1, 5), slice(1, 5), body)
    p[1, 1:5] = cap
    put(s, i, p, swab, 2, slice(6, 9), slice(6, 9))
    gt = lm(s, i, p)
    p[2, 1:5] = cap  # the cap predicted one row too long
    m = PartPQ(t)
    m.process(lm(s, i, p), gt)
    r = m.summarize()
    assert list(r["PartPQ"]) == ["floor", "wall", "vial", "swab", "syringe", "total"]
    # vial parts over the image: background 84/84, cap 4/8, body 8/12
    assert r["PartPQ"]["vial"] == pytest.approx(100 * (1 + 0.5 + 2 / 3) / 3) and r["PQ"]["vial"] == 100
    assert r["PartPQ"]["swab"] == r["PartPQ"]["floor"] == r["PartPQ"]["wall"] == 100
    assert r["PartPQ"]["syringe"] is None
    assert r["PartPQ"]["total"] == pytest.approx((300 + 100 * (1 + 0.5 + 2 / 3) / 3) / 4)
    # the same maps under the default taxonomy would score other classes: ids 1-4 there are table and things
    assert list(PartPQ(T).summarize()["PartPQ"]) == ["table", "transfusion_bag", "medical_bag", "bottle", "total"]


def test_reset_forgets_every_image_processed_before():
    s, i, p = scene()
    bag(s, i, p)
    good, empty = lm(s, i, p), lm(*scene())
    m = PartPQ(T)
    m.process(empty, good)  # a missed bag: FN
    assert m.summarize()["PartPQ"]["transfusion_bag"] == 0.0
    m.reset()
    m.process(good, good)
    assert (m.summarize(), m.details()) == score((good, good))


# --- foreign parts: two classes with parts, scored by the toolkit from the files it reads ------------------------

def two_part_taxonomy():
    from monitorgen.taxonomy import Taxonomy

    return Taxonomy(("floor",), ("vial", "syringe", "swab"),
                    (("vial", ("body", "cap")), ("syringe", ("barrel", "plunger", "needle_cap"))), "two_with_parts")


def ours_and_toolkit(t, pairs, tmp_path):
    """Our PartPQ and the toolkit's (its spec files, ground-truth TIFFs and prediction PNGs, as ``evaluate
    --official`` writes them) on the same pairs."""
    from model.evaluation.official import set_specs, toolkit_scores

    ours = PartPQ(t)
    for pred, gt in pairs:
        ours.process(pred, gt)
    names = {f"img_{k:05d}": pair for k, pair in enumerate(pairs)}
    with set_specs(tmp_path, t) as (specs, _):
        theirs = toolkit_scores(t, specs, {n: gt for n, (_, gt) in names.items()},
                                {n: pred for n, (pred, _) in names.items()})
    return ours.summarize()["PartPQ"], {**theirs["classes"], "total": theirs["PartPQ"]}


def test_a_foreign_part_is_an_unknown_part_for_us_and_for_the_toolkit(tmp_path):
    t = two_part_taxonomy()
    floor, vial = t.class_id("floor"), t.class_id("vial")
    body, cap, barrel = t.part_id("vial", "body"), t.part_id("vial", "cap"), t.part_id("syringe", "barrel")
    s, i, p = np.full((H, W), floor, np.uint8), np.zeros((H, W), np.uint8), np.zeros((H, W), np.uint8)
    put(s, i, p, vial, 1, slice(1, 5), slice(1, 5), body)
    p[1, 1:5] = cap
    gt = lm(s, i, p)
    p[1, 1:5] = barrel  # the vial's cap row carries the syringe's barrel (global id 3; the syringe's pid 1)
    ours, theirs = ours_and_toolkit(t, [(lm(s, i, p), gt)], tmp_path)
    # background 84/84, body 12/12, cap 0/4; the unknown part is no label of the mean. (A label of its own would
    # give (1 + 1 + 0 + 0) / 4; read as the vial's pid 1, body, it would give (1 + 12/16 + 0) / 3.)
    assert ours["vial"] == pytest.approx(100 * 2 / 3, abs=1e-9)
    assert theirs["vial"] == pytest.approx(ours["vial"], abs=1e-9)


def random_two_part_pair(rng, t, h=40, w=48):
    """Random vials, syringes and swabs on a floor, and a prediction that shifts them and, on some objects, gives a
    band of pixels another class's part (a semantic-part conflict), the unknown part 255 or no part."""
    floor = t.class_id("floor")
    gs, gi, gp = np.full((h, w), floor, np.uint8), np.zeros((h, w), np.uint8), np.zeros((h, w), np.uint8)
    ps, pi, pp = gs.copy(), gi.copy(), gp.copy()
    all_parts = [g for g in range(1, t.num_parts)]
    for k in range(1, int(rng.integers(2, 5)) + 1):
        name = str(rng.choice(["vial", "syringe", "syringe", "swab"]))
        c, own = t.class_id(name), t.parts_of[t.class_id(name)]
        bh, bw = int(rng.integers(8, 18)), int(rng.integers(8, 18))
        y, x = int(rng.integers(0, h - 6)), int(rng.integers(0, w - 6))
        rows, cols = slice(y, y + bh), slice(x, x + bw)
        gs[rows, cols], gi[rows, cols], gp[rows, cols] = c, k, own[0] if own else 0
        for j, part in enumerate(own[1:], start=1):
            gp[y + j * bh // len(own): y + (j + 1) * bh // len(own), cols] = part
        dy, dx = (int(v) for v in rng.integers(-2, 3, 2))
        prow, pcol = slice(max(0, y + dy), y + dy + bh), slice(max(0, x + dx), x + dx + bw)
        ps[prow, pcol], pi[prow, pcol] = c, k
        pp[prow, pcol] = np.roll(gp, (dy, dx), (0, 1))[prow, pcol] if own else 0
        if own and rng.random() < 0.7:  # a band of conflicting parts
            band = slice(max(0, y + dy) + int(rng.integers(0, bh // 2)), None)
            pp[band, pcol][: int(rng.integers(2, 5))] = rng.choice([*(g for g in all_parts if g not in own), 255, 0])
    return LabelMap(ps, pi, pp), LabelMap(gs, gi, gp)


def test_agrees_with_the_toolkit_on_two_classes_with_parts_and_foreign_parts(tmp_path):
    t = two_part_taxonomy()
    rng = np.random.default_rng(11)
    pairs = [random_two_part_pair(rng, t) for _ in range(6)]
    foreign = sum(int(np.sum(np.isin(pred.part, [g for g in range(1, t.num_parts) if t.part_parent[g] != c])
                             & (pred.semantic == c))) for pred, _ in pairs for c in t.classes_with_parts)
    assert foreign > 50  # the pairs carry semantic-part conflicts
    ours, theirs = ours_and_toolkit(t, pairs, tmp_path)
    assert set(ours) == set(theirs)
    for name in ours:
        assert (ours[name] is None) == (theirs[name] is None), name
        if ours[name] is not None:
            assert ours[name] == pytest.approx(theirs[name], abs=1e-9), name
    assert 0 < ours["vial"] < 100 and 0 < ours["syringe"] < 100
