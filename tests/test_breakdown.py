"""The error breakdown (model.evaluation.breakdown, `monitorgen breakdown`): hand-made label maps whose every
fate is known, its agreement with PartPQ's counts, and a real rendered test set (D2, 96 px, 2 images) with
degraded copies of its labels as stored predictions."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from model.evaluation.breakdown import FATES, BreakdownConfig, ErrorBreakdown, occlusion_bin
from model.evaluation.partpq import PartPQ
from monitorgen.cli import main
from monitorgen.labels import LabelMap
from monitorgen.taxonomy import default_taxonomy
from monitorgen import testsets as TS

T = default_taxonomy()
TABLE, BAG, MED, BOTTLE = (T.class_id(c) for c in ("table", "transfusion_bag", "medical_bag", "bottle"))
SEAL, CENTER, OTHER = (T.part_id("transfusion_bag", p) for p in ("seal", "center", "other"))


def _blank(h=60, w=100):
    return LabelMap(np.full((h, w), TABLE, np.int64), np.zeros((h, w), np.int64), np.zeros((h, w), np.int64))


def _box(m, cls, inst, y0, y1, x0, x1, part=0):
    m.semantic[y0:y1, x0:x1], m.instance[y0:y1, x0:x1], m.part[y0:y1, x0:x1] = cls, inst, part


def _scene():
    """Ground truth and prediction with one instance of each fate (instance id -> fate) and known FPs."""
    gt, pr = _blank(), _blank()
    _box(gt, BOTTLE, 1, 0, 10, 0, 10); _box(pr, BOTTLE, 1, 0, 10, 0, 10)                  # matched
    _box(gt, BAG, 2, 0, 10, 15, 25, CENTER); _box(gt, BAG, 2, 0, 3, 15, 25, SEAL)         # wrong parts:
    _box(pr, BAG, 2, 0, 10, 15, 25, OTHER)                                                  # all "other"
    _box(gt, MED, 3, 0, 10, 30, 40)                                                         # missed
    _box(gt, BOTTLE, 4, 0, 10, 45, 55); _box(pr, MED, 4, 0, 10, 45, 55)                    # wrong class
    _box(gt, MED, 5, 15, 25, 0, 10); _box(gt, MED, 6, 15, 25, 10, 20)                      # merged (both):
    _box(pr, MED, 5, 15, 25, 0, 20)                                                         # one mask, IoU 0.5
    _box(gt, MED, 7, 15, 25, 25, 35); _box(pr, MED, 7, 15, 20, 25, 35); _box(pr, MED, 8, 20, 25, 25, 35)  # split
    _box(gt, BOTTLE, 9, 15, 25, 40, 50); _box(pr, BOTTLE, 9, 15, 19, 40, 50)               # poor mask (40 %)
    _box(gt, BOTTLE, 10, 30, 42, 0, 12); _box(gt, BOTTLE, 11, 30, 33, 12, 15)              # 11 annexed by 10's
    _box(pr, BOTTLE, 10, 30, 42, 0, 15)                                                     # matched mask
    _box(pr, BOTTLE, 12, 45, 55, 80, 90)                                                    # FP on the table
    gt.semantic[50:, :20] = 0                                                               # void corner:
    _box(pr, MED, 13, 50, 60, 0, 10)                                                        # no FP there
    fates = {1: "matched", 2: "wrong_parts", 3: "missed", 4: "wrong_class", 5: "merged", 6: "merged",
             7: "split", 9: "poor_mask", 10: "matched", 11: "merged"}
    return gt, pr, fates


def test_every_fate_of_hand_made_label_maps_and_the_false_positives():
    gt, pr, fates = _scene()
    records = [{"instance": 3, "occluded_share": 0.8, "unseen": True, "touches_border": True},
               {"instance": 1, "occluded_share": 0.0, "unseen": False, "touches_border": False}]
    ev = ErrorBreakdown(T)
    ev.process(pr, gt, records, "a")
    got = {f.instance: f.fate for f in ev.instances}
    assert got == fates and set(FATES) <= set(got.values())
    by_id = {f.instance: f for f in ev.instances}
    assert by_id[2].part_iou == 0.0 and by_id[2].credited == pytest.approx(PartPQ(T)._part_iou(
        gt.instance == 2, pr.instance == 2, gt.part.astype(np.int64), pr.part.astype(np.int64), gt.semantic == 0))
    assert by_id[11].dominant_matched and not by_id[5].dominant_matched and by_id[9].cover == pytest.approx(0.4)
    assert (by_id[3].occlusion, by_id[3].design, by_id[3].frame) == ("75-100%", "unseen", "cut")
    assert (by_id[1].occlusion, by_id[1].design, by_id[4].design) == ("0-5%", "seen", "unknown")
    fps = sorted((fp.cls, fp.lies_on) for fp in ev.false_positives)
    assert fps == [("bottle", "own_class_object"), ("bottle", "table"), ("medical_bag", "other_class_object"), ("medical_bag", "own_class_object"),
                   ("medical_bag", "own_class_object"), ("medical_bag", "own_class_object")]
    s = ev.summarize()
    assert s["classes"]["medical_bag"]["fates"]["merged"] == 2 and s["classes"]["bottle"]["detail"] == {
        "merged_into_a_match": 1, "poor_mask_under_half_covered": 1}
    assert s["by"]["occlusion"]["75-100%"]["missed"] == 1 and s["by"]["design"]["unseen"]["missed"] == 1


def test_counts_agree_with_partpq_and_the_points_lost_add_up_to_what_partpq_misses():
    gt, pr, _ = _scene()
    rng = np.random.default_rng(0)
    ev, ref = ErrorBreakdown(T), PartPQ(T)
    for k in range(3):  # the scene, then copies with shifted predictions
        shifted = LabelMap(*(np.roll(a, int(rng.integers(-4, 5)), axis=1) for a in (pr.semantic, pr.instance, pr.part)))
        for m in (ev, ref):
            m.process(pr if k == 0 else shifted, gt)
    s, details, scores = ev.summarize(), ref.details(), ref.summarize()["PartPQ"]
    for c in ("transfusion_bag", "medical_bag", "bottle"):
        f = s["classes"][c]["fates"]
        assert f["matched"] + f["wrong_parts"] == details[c]["tp"]
        assert sum(f[x] for x in FATES[2:]) == details[c]["fn"]
        assert sum(s["classes"][c]["false_positives"].values()) == details[c]["fp"]
        assert s["classes"][c]["PartPQ"] == pytest.approx(scores[c])
        assert sum(s["classes"][c]["lost"].values()) == pytest.approx(100.0 - scores[c])
    assert sum(s["classes"]["table"]["lost"].values()) == pytest.approx(100.0 - scores["table"])


def test_bins_and_bad_thresholds():
    assert [occlusion_bin(v) for v in (0.0, 0.05, 0.06, 0.5, 0.99)] == ["0-5%", "0-5%", "5-25%", "25-50%", "75-100%"]
    with pytest.raises(ValueError, match="part_iou"):
        BreakdownConfig(part_iou=1.5)


# --- a real rendered test set ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def real_d2(tmp_path_factory):
    """D2 rendered at 96 px (2 images), and an evaluation folder whose M_P 'predictions' are its labels with the
    largest object of each image painted as table (that object: missed; the rest: matched)."""
    root = tmp_path_factory.mktemp("breakdown") / "testsets"
    TS.run_testsets(TS.TestSetsConfig(out=root, images=2, size=96, seed=0, sets=("D2",), progress=False))
    pred_dir = root.parent / "seeds" / "cut_s0" / "eval" / "predictions" / "M_P" / "D2"
    removed = {}
    meta = json.loads((root / "D2" / "dataset.json").read_text())
    for record in meta["images"]:
        truth = LabelMap.read(root / "D2" / record["label"])
        ids, areas = np.unique(truth.instance[truth.instance > 0], return_counts=True)
        largest = int(ids[np.argmax(areas)])
        gone = truth.instance == largest
        LabelMap(np.where(gone, TABLE, truth.semantic), np.where(gone, 0, truth.instance),
                 np.where(gone, 0, truth.part)).write(pred_dir / f"{record['pose']}.png")
        removed[record["pose"]] = largest
    return root, pred_dir.parents[2], removed, meta


def test_a_real_test_set_with_one_object_removed_per_image(real_d2, tmp_path):
    root, eval_dir, removed, meta = real_d2
    out = tmp_path / "bd"
    r = CliRunner().invoke(main, ["breakdown", str(eval_dir), "--testset", str(root), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert (out / "breakdown.md").read_text() == r.output and "### D2" in r.output
    report = json.loads((out / "breakdown.json").read_text())
    instances = report["runs"]["cut_s0"]["D2"]["instances"]
    visible = [(im["pose"], o) for im in meta["images"] for o in im["objects"] if o["visible_px"] > 0]
    assert len(instances) == len(visible)
    for inst in instances:
        record = next(o for pose, o in visible if pose == inst["image"] and o["instance"] == inst["instance"])
        assert inst["occluded_share"] == record["occluded_share"] and inst["unseen"] == record["unseen"]
        assert inst["fate"] == ("missed" if removed[inst["image"]] == inst["instance"] else "matched")
    stats = report["groups"]["cut"]["sets"]["D2"]
    assert stats["fates"]["missed"][0] == pytest.approx(100.0 * 2 / len(instances))
    assert sum(v[0] for v in stats["total_lost"].values()) == pytest.approx(100.0 - stats["total"][0])


@pytest.mark.parametrize("case, message", [
    ("root", "not a test-set root"), ("set", "unknown test set 'D9'"), ("missing", "prediction not found (1 of 2"),
    ("fusion", "no predictions of fusion M_B")])
def test_bad_input_is_one_line_exit_2(real_d2, tmp_path, case, message):
    root, eval_dir, _, _ = real_d2
    args = [str(eval_dir), "--testset", str(root)]
    if case == "root":
        args = [str(eval_dir), "--testset", str(root / "D2")]
    elif case == "set":
        args += ["--sets", "D9"]
    elif case == "fusion":
        args += ["--fusion", "M_B"]
    elif case == "missing":
        partial = tmp_path / "partial"
        (partial / "D2").mkdir(parents=True)
        first = sorted((eval_dir / "predictions" / "M_P" / "D2").iterdir())[0]
        (partial / "D2" / first.name).write_bytes(first.read_bytes())
        args = [str(partial), "--testset", str(root)]
    r = CliRunner().invoke(main, ["breakdown", *args, "--out", str(tmp_path / "bd")])
    lines = [line for line in r.output.splitlines() if line.strip()]
    assert r.exit_code == 2 and len(lines) == 1 and lines[0].startswith("Error:") and message in lines[0], r.output
    assert not (tmp_path / "bd").exists()
