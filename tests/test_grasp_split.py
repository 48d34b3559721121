"""The network's bag masks made one bag each (monitorgen.grasp.perceive.split_instances, .grasp_point's seal
end from its mass): on a real render of two bags side by side, an instance that ran over the neighbour is
shared out again by the detections' own mask probabilities, and a seal also put on a lug is told from the real
one by its mass at each end. (The cut of a mask bled beyond a bag's end: tests/test_grasp_confidence.py.)"""

from __future__ import annotations

import numpy as np
import pytest
from test_grasp_confidence import _confidence, cell  # noqa: F401  (its real view: design B, a pouch, design A)

pytestmark = pytest.mark.usefixtures("torch_one_thread")


def _lug_errors(scene, runner, cands):
    """Per candidate with a grasp point: the distance (mm, table plane) to the nearest true lug."""
    from monitorgen.grasp import grasp_point as G

    lugs = np.array([scene.lug_position(runner.data, b)[:2] for b in scene.bags])
    return [float(1000 * np.min(np.linalg.norm(lugs - c.point[:2], axis=1)))
            for c in cands if isinstance(c.result, G.GraspPoint)]


def test_a_merged_instance_is_shared_out_by_the_detections_masks(cell):
    """Bag B's instance runs over bag A (A's own detection dropped by the fusion, as it lay mostly under B's
    mask): one candidate for two bags; with the detections' masks (each bag's pixels
    0.9, its neighbour's 0.7, as a mask that bleeds), A comes back as an instance with its own score, and both
    bags get grasp points on their lugs."""
    from monitorgen.grasp.perceive import Detections, split_instances
    from monitorgen.labels import LabelMap

    scene, runner, view = cell
    truth = view.ground_truth
    bag_b, bag_a = 2, 3  # ground-truth instance ids: object index + 1
    cls = scene.target_class_id
    merged = LabelMap(truth.semantic, np.where(truth.instance == bag_a, bag_b, truth.instance).astype(truth.instance.dtype),
                      truth.part)
    seal = (truth.part == scene.target_part_id).astype(np.float32)
    both = (truth.instance == bag_a) | (truth.instance == bag_b)
    pouch = np.where(truth.instance == 1, 0.9, 0.05)[None]
    masks = np.stack([np.where(truth.instance == k, 0.9, np.where(both, 0.7, 0.05)) for k in (bag_b, bag_a)])
    other = int(truth.semantic[truth.instance == 1][0])
    # detections: the pouch (instance 1), bag B (instance 2), bag A (dropped)
    det = Detections(np.array([other, cls, cls]), np.array([0.95, 0.9, 0.8], np.float32),
                     np.concatenate([pouch, masks]).astype(np.float32), np.array([0, 1]))
    ids = {int(i): 0.95 for i in np.unique(merged.instance) if i > 0}
    conf = _confidence({**ids, bag_b: 0.9}, seal, scene.target_part_id, det)
    before = runner._candidates(view, merged, np.random.default_rng(1), None, conf)
    assert [c.target.instance for c in before] == [bag_b]
    split, conf2 = split_instances(merged, conf, cls)
    new = [int(i) for i in np.unique(split.instance) if i > 0 and i not in ids]
    assert len(new) == 1 and conf2.scores[new[0]] == pytest.approx(0.8)
    assert ((split.instance == new[0]) == (truth.instance == bag_a)).mean() > 0.999
    cands = runner._candidates(view, split, np.random.default_rng(1), None, conf2)
    errors = _lug_errors(scene, runner, cands)
    assert len(errors) == 2 and max(errors) < 8.0, errors
    assert all(c.cues.whole and not c.cues.rejected for c in cands if c.cues is not None)
    # a duplicate (its mask the kept one's) does not come back
    dup = Detections(det.labels, det.scores, np.concatenate([pouch, masks[:1], masks[:1]]).astype(np.float32),
                     det.index)
    again, _ = split_instances(merged, _confidence(ids, seal, scene.target_part_id, dup), cls)
    assert set(np.unique(again.instance)) == set(np.unique(merged.instance))


def test_the_seal_end_comes_from_its_mass_at_each_end(cell):
    """The part head also marks a seal on bag A's lug, in a blob larger than the real seal but less sure (0.35
    against 0.95): by the seal pixels' centroid the grasp goes to the wrong end or finds none; by the seal's
    probability mass at each end it lands on the lug."""
    import cv2

    from monitorgen.grasp.perceive import project
    from monitorgen.labels import LabelMap

    scene, runner, view = cell
    truth = view.ground_truth
    bag_a = 3
    own = truth.instance == bag_a
    real = own & (truth.part == scene.target_part_id)
    u, v = project(scene.lug_position(runner.data, scene.bags[1])[None], view.K, view.world_T_camera)[0]
    disc = np.zeros(real.shape, np.uint8)
    radius = int(np.ceil(np.sqrt(1.4 * real.sum() / np.pi)))
    cv2.circle(disc, (int(round(u)), int(round(v))), radius, 1, -1)
    fake = (disc > 0) & own & ~real
    assert fake.sum() > real.sum()
    part = np.where(fake, scene.target_part_id, truth.part).astype(truth.part.dtype)
    labels = LabelMap(truth.semantic, np.where(truth.instance == bag_a, bag_a, 0).astype(truth.instance.dtype), part)
    p = np.where(real, 0.95, np.where(fake, 0.35, 0.0)).astype(np.float32)
    conf = _confidence({bag_a: 0.95}, p, scene.target_part_id)
    cands = runner._candidates(view, labels, np.random.default_rng(1), None, conf)
    errors = _lug_errors(scene, runner, cands)
    assert len(errors) == 1 and errors[0] < 8.0, [(c.result, c.cues) for c in cands]
    # the former rule (the seal pixels' centroid, no seal probability given): no grasp point on this lug
    from monitorgen.grasp import grasp_point as G
    from monitorgen.grasp.candidate import Candidate, locate
    from monitorgen.grasp.perceive import target_masks

    t = target_masks(labels, runner.class_id, runner.part_id)[0]
    result, point, _ = locate(t, labels, view, view.sensor_depth, runner.stuff_ids, runner.cfg, 0.0,
                              np.random.default_rng(1))
    assert not isinstance(result, G.GraspPoint) or _lug_errors(scene, runner, [Candidate(t, result, point)])[0] > 30
