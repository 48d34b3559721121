"""Candidate choice by the masks' own confidence (monitorgen.grasp.confidence, .candidate, .perceive, .trial)
and the failures by cause (.report): the cues on a real render's masks, a real tiny network's scores and part
probabilities through its forward hook, the rejection of a mask that spans two bags, a second look in a real
pick, and the trial outcomes counted per class."""

from __future__ import annotations

import numpy as np
import pytest

from monitorgen.realism import RealismConfig

pytestmark = pytest.mark.usefixtures("torch_one_thread")


@pytest.fixture(scope="module")
def cell():
    """Design B with a pouch just beyond its lug end, design A beside them, all face up, seen from 0.55 m (all
    in view); one real view of them."""
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.clutter import object_models
    from monitorgen.grasp.perceive import look
    from monitorgen.grasp.scene import GraspSceneConfig, build_grasp_scene
    from monitorgen.grasp.trial import PickRunner, TrialConfig
    from monitorgen.render import CameraRenderer

    bags, others = object_models("transfusion_bag")
    a = next(b for b in bags if b.name == "transfusion_bag")
    b = next(b for b in bags if b.name == "transfusion_bag_b")
    pouch = next(o for o in others if o.name == "medical_bag_pouch")
    scene = build_grasp_scene(GraspSceneConfig(image_size=160, surface="wood"), objects=(pouch, b, a))
    renderer = CameraRenderer(scene.model, 160, 160)
    runner = PickRunner(scene, renderer, None, RealismConfig(enabled=False), TrialConfig(look_distance=0.55))
    poses = [BagPose(-0.112, 0.05, 0.0, True), BagPose(0.05, 0.05, 0.0, True), BagPose(0.0, -0.065, 0.0, True)]
    scene.place(runner.data, poses, runner.q_overview)
    runner.executor.settle(0.5)
    view = look(scene, runner.data, renderer, np.random.default_rng(0), RealismConfig(enabled=False))
    yield scene, runner, view
    renderer.close()


def _confidence(scores, seal, part_id, detections=None):
    """A confidence (as the network's) with these scores, the probability image ``seal`` of part ``part_id`` and
    the instance head's ``detections``."""
    from monitorgen.grasp.perceive import Confidence

    probs = np.zeros((4, *seal.shape), np.float32)
    probs[0] = 1 - seal
    probs[part_id] = seal
    return Confidence(scores, probs, seal.shape, detections)


def test_design_sizes_come_from_the_object_models():
    from monitorgen.grasp.confidence import ConfidenceConfig, design_sizes, size_fit

    sizes = dict(zip(("A", "B"), design_sizes("transfusion_bag")))
    assert abs(sizes["A"][0] - 0.1995) < 1e-4 and abs(sizes["B"][0] - 0.1675) < 1e-4
    assert 0.08 < sizes["B"][1] < sizes["A"][1] < 0.12
    designs, cfg = design_sizes("transfusion_bag"), ConfidenceConfig()
    assert size_fit(0.2, 0.11, designs, cfg) == (True, 1.0)  # design A
    assert size_fit(0.2, 0.135, designs, cfg)[0] is False  # A's length, but bled sideways
    whole, f = size_fit(0.12, 0.09, designs, cfg)  # partly hidden: short, trusted less
    assert not whole and abs(f - 0.12 / 0.1675) < 1e-9


def test_exact_masks_give_trusted_whole_bags(cell):
    scene, runner, view = cell
    cands = runner._candidates(view, view.ground_truth, np.random.default_rng(1))
    assert len(cands) == 2
    for c in cands:
        assert c.cues is not None and c.cues.trusted and c.cues.whole and not c.cues.doubtful, c.cues
        assert c.cues.score == 1.0 and c.cues.end_share > 0.95 and c.cues.rejected is None
    assert np.allclose(sorted(c.cues.length for c in cands), [0.1675, 0.1995], atol=0.015)  # B and A


def test_a_seal_split_between_both_ends_and_a_weak_instance_are_not_trusted(cell):
    """The seal's probability put on the lug end as well (as a mask that bleeds onto a neighbour's seal shows):
    the end share falls to about a half; a low score alone also leaves the bag untrusted (and doubtful)."""
    import cv2

    from monitorgen.grasp.perceive import project

    scene, runner, view = cell
    truth = view.ground_truth
    seal = (truth.part == scene.target_part_id).astype(np.float32)
    for bag in scene.bags:
        u, v = project(scene.lug_position(runner.data, bag)[None], view.K, view.world_T_camera)[0]
        disc = np.zeros(seal.shape, np.uint8)
        cv2.circle(disc, (int(round(u)), int(round(v))), 7, 1, -1)
        seal = np.maximum(seal, disc.astype(np.float32))
    ids = [int(i) for i in np.unique(truth.instance) if i > 0]
    sure = _confidence(dict.fromkeys(ids, 0.95), seal, scene.target_part_id)
    split = runner._candidates(view, truth, np.random.default_rng(1), None, sure)
    shares = [c.cues.end_share for c in split if c.cues is not None]
    assert shares and all(0.2 < s < 0.8 for s in shares), shares
    assert all(not c.cues.trusted and c.cues.doubtful for c in split if c.cues is not None)
    clean = (truth.part == scene.target_part_id).astype(np.float32)
    weak = runner._candidates(view, truth, np.random.default_rng(1), None,
                              _confidence(dict.fromkeys(ids, 0.3), clean, scene.target_part_id))
    assert all(c.cues.end_share > 0.95 and not c.cues.trusted and c.cues.doubtful for c in weak if c.cues is not None)


def test_a_mask_spanning_a_bag_and_its_neighbour_is_cut_back_to_the_bag(cell):
    """The bag's instance bled onto the pouch beyond its lug end: one mask 30 cm long, longer than any design.
    Without the cut it is rejected with that reason; with it (the default) the design's rectangle laid from its
    seal keeps the bag, whose grasp point lands on its lug; a cut bag is never whole (a second look is due), so
    the intact bag beside it still ranks first."""
    from dataclasses import replace

    from monitorgen.grasp import confidence as C
    from monitorgen.grasp.cut import CutConfig
    from monitorgen.labels import LabelMap

    scene, runner, view = cell
    truth = view.ground_truth
    pouch, bag_b = 1, 2  # the ground truth's instance ids are the object indices + 1
    assert (truth.semantic[truth.instance == bag_b] == scene.target_class_id).all()
    assert not (truth.semantic[truth.instance == pouch] == scene.target_class_id).any()
    merged = LabelMap(np.where(truth.instance == pouch, scene.target_class_id, truth.semantic).astype(np.uint8),
                      np.where(truth.instance == pouch, bag_b, truth.instance).astype(np.uint8), truth.part)
    cfg = runner.cfg
    try:
        runner.cfg = replace(cfg, cut=CutConfig(enabled=False))
        cands = {c.target.instance: c for c in runner._candidates(view, merged, np.random.default_rng(1))}
    finally:
        runner.cfg = cfg
    bled, other = cands[bag_b], cands[3]
    assert bled.cues is not None and bled.cues.length > 0.25 and bled.result.reason == C.LONGER, bled.cues
    assert bled.cues.doubtful and bled.pinch is None and bled.cues.end_share > 0.95
    assert other.cues.trusted and not other.cues.doubtful  # design A beside it is untouched
    assert list(cands.values())[0] is other  # ranked first
    ordered = runner._candidates(view, merged, np.random.default_rng(1))
    cut = next(c for c in ordered if c.target.instance == bag_b)
    lug = scene.lug_position(runner.data, scene.bags[0])
    assert cut.cut is not None and cut.cut.dropped > 0.3 and cut.cues.rejected is None, (cut.cut, cut.cues)
    assert abs(cut.cues.length - 0.1675) < 0.015 and cut.cues.doubtful and not cut.cues.whole
    assert np.linalg.norm(cut.point[:2] - lug[:2]) < 0.006, 1000 * np.linalg.norm(cut.point[:2] - lug[:2])
    assert not (cut.target.mask & (truth.instance == pouch)).any()
    assert ordered[0].target.instance == 3


def test_a_tiny_network_gives_scores_of_its_instances_and_part_probabilities(cell, tmp_path):
    """A real forward of a tiny EfficientPPS (random weights) through the grasp's network perception: one pass
    gives the label map and, from the part head's hook, probabilities that sum to one, at the image's size."""
    import torch

    from model import EfficientPPS
    from model.export import checkpoint
    from monitorgen.grasp.perceive import OraclePerception, load_network, perceive

    scene, _, view = cell
    torch.manual_seed(0)
    net = EfficientPPS(pretrained=False, fpn_channels=16, head_channels=16, input_size=64, mask_head_channels=16,
                       box_representation_size=32, instance_score_thresh=0.0, box_score_thresh=0.0).eval()
    checkpoint.save(tmp_path / "tiny.pt", net)
    labels, conf = perceive(load_network(tmp_path / "tiny.pt"), view)
    assert conf.part_probs.shape[1:] == (64, 64) and np.allclose(conf.part_probs.sum(axis=0), 1.0, atol=1e-4)
    seal = conf.part_probability(scene.target_part_id)
    assert seal.shape == view.rgb.shape[:2] and 0.0 <= seal.min() <= seal.max() <= 1.0
    present = {int(i) for i in np.unique(labels.instance) if i > 0}
    assert present <= set(conf.scores) and all(0.0 <= s <= 1.0 for s in conf.scores.values())
    truth, none = perceive(OraclePerception(scene.taxonomy), view)
    assert none is None and truth is view.ground_truth


def test_the_second_look_keeps_the_more_trusted_view_and_the_pick_succeeds():
    """A perception whose first look is weak (a low score) and whose later looks are sure: the chosen bag is
    looked at again from another view within the trial, that view's bag is kept, and the pick holds it."""
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.perceive import OraclePerception
    from monitorgen.grasp.report import HELD, failure_class, summary
    from monitorgen.grasp.scene import GraspSceneConfig, build_grasp_scene
    from monitorgen.grasp.trial import PoseRunner
    from monitorgen.render import CameraRenderer

    scene = build_grasp_scene(GraspSceneConfig(image_size=128))

    class SureSecond(OraclePerception):
        calls = 0

        def perceive(self, view):
            truth = self(view)
            self.calls += 1
            ids = {int(i): (0.3 if self.calls == 1 else 0.95) for i in np.unique(truth.instance) if i > 0}
            return truth, _confidence(ids, (truth.part == scene.target_part_id).astype(np.float32),
                                      scene.target_part_id)

    perception = SureSecond(scene.taxonomy)
    with CameraRenderer(scene.model, 128, 128) as renderer:
        record, _ = PoseRunner(scene, renderer, perception, RealismConfig(enabled=False)).run(
            BagPose(-0.02, 0.04, 0.9, True), np.random.default_rng(3))
    first = record["trial_log"][0]
    assert first["second_look"]["kept"] == "second" and first["looks"] >= 2, first.get("second_look")
    assert first["second_look"]["first"]["score"] == 0.3 and first["second_look"]["second"]["trusted"]
    assert record["success"] and failure_class(first) == HELD and first["cues"]["score"] == 0.95
    s = summary([{"index": 0, "bags": [0], "picks": [record], "scene": {"objects": []}}])
    assert s["second_looks"] == 1 and s["second_looks_kept"] == 1 and s["failure_classes"][HELD] == 1


def test_failures_by_cause_count_every_class_per_run():
    from monitorgen.grasp import report as R

    def trial(outcome, **kw):
        return {"outcome": outcome, **kw}

    trials = [
        trial("held"), trial("no bag seen"), trial("mask longer than any bag design"), trial("no seal seen"),
        trial("seal not at an end"),
        trial("not held after the lift", grasp_error_mm=160.0, seal_error_mm=8.0),  # pinched at the seal's end
        trial("not held after the lift", grasp_error_mm=3.0, seal_error_mm=180.0),
        trial("pad landed above the lug", target=2, descent={"pads_touch": ["object 4", None]}),
        trial("pad landed above the lug", target=2, descent={"pads_touch": ["object 2", "table"]}),
        trial("grasp point out of reach"), trial("closed on nothing"), trial("lug at the image border"),
        trial("held, but not by the lug", grasp_error_mm=40.0, seal_error_mm=90.0),
    ]
    assert [R.failure_class(t) for t in trials] == [
        R.HELD, R.NO_BAG, R.NO_BAG, R.NO_SEAL, R.WRONG_END, R.WRONG_END, R.SLIPPED, R.ON_OTHER, R.COLLISION, R.IK,
        R.MISSED, R.OUT_OF_VIEW, R.NOT_BY_LUG]
    pick = {"trial_log": trials, "trials": len(trials), "success": True, "picked": 0, "grasp_error_mm": 3.0,
            "seal_iou": None, "time_per_trial_s": 1.0, "pick": 0}
    runs = {"network": [{"index": 0, "bags": [0], "picks": [pick], "scene": {"objects": []}}]}
    s = R.summary(runs["network"])
    assert set(s["failure_classes"]) == set(R.FAILURE_CLASSES) and sum(s["failure_classes"].values()) == len(trials)
    assert s["failure_classes"][R.WRONG_END] == 2 and s["first_trial_failure_classes"][R.HELD] == 1
    table = R.outcome_table(runs)
    assert "by cause" in table and all(k in table for k in R.FAILURE_CLASSES)


def test_only_a_surer_second_look_replaces_the_first():
    from monitorgen.grasp import grasp_point as G
    from monitorgen.grasp.candidate import Candidate, second_choice
    from monitorgen.grasp.confidence import Cues

    def cand(centre, score, share, ok=True):
        cues = Cues(score, 100.0, share, 0.2, 0.1, True, score * share, score >= 0.7 and share >= 0.8, None)
        result = G.GraspPoint(np.zeros(2), np.array([1.0, 0]), np.array([0, 1.0]), 0.0, 0.2, np.zeros(2),
                              np.zeros(2), np.zeros(2)) if ok else G.NoGrasp(G.SEAL_NOT_AT_END)
        return Candidate(None, result, np.zeros(3), cues=cues, centre=np.array(centre, float))

    sure_first, unsure_first = cand((0, 0), 0.9, 0.9), cand((0, 0), 0.9, 0.5)
    sure_there, unsure_there = cand((0.01, 0), 0.9, 0.95), cand((0.01, 0), 0.9, 0.6)
    elsewhere = cand((0.2, 0), 0.95, 0.95)
    assert second_choice(unsure_first, [elsewhere, sure_there], 0.04) is sure_there  # the same bag, surer
    assert second_choice(sure_first, [unsure_there], 0.04) is None  # less sure: the first stays
    assert second_choice(cand((0, 0), 0.9, 0.9, ok=False), [unsure_there], 0.04) is None  # a guess is no better
    assert second_choice(cand((0, 0), 0.9, 0.9, ok=False), [elsewhere], 0.04) is elsewhere  # not found again
    from monitorgen.grasp.fit import Pinch

    fitting = cand((0.01, 0), 0.9, 0.85)
    fitting.pinch, fitting.clear = Pinch(np.zeros(3), np.array([0.0, 1.0])), True
    untrusted = cand((0.01, 0), 0.5, 0.85)
    untrusted.pinch, untrusted.clear = fitting.pinch, True
    assert second_choice(sure_first, [unsure_there, fitting], 0.04) is fitting  # its pinch is clear, the first's not
    assert second_choice(sure_first, [untrusted], 0.04) is None  # clear, but not trusted
    # the ranking: a clear pinch (even of an untrusted bag) before a trusted bag's blocked one
    assert sorted([sure_first, untrusted], key=Candidate.key)[0] is untrusted
    sure_first.pinch, sure_first.clear = fitting.pinch, True
    assert second_choice(sure_first, [fitting], 0.04) is None  # the first is clear too: it stays
    assert sorted([untrusted, sure_first], key=Candidate.key)[0] is sure_first  # both clear: the trusted first
