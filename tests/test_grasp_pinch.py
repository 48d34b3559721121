"""The pinch's own checks (monitorgen.grasp.pinch, trial): the 2F-85's finger position read as the object's width
(a close narrower than the lug is not lifted), and a descent stopped above the lug re-planned on the same view;
on real renders and the real physics."""

from __future__ import annotations

import numpy as np
import pytest

from monitorgen.realism import RealismConfig


@pytest.fixture(scope="module")
def lone():
    """Design A alone, flat on the wood table."""
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.perceive import OraclePerception
    from monitorgen.grasp.scene import GraspSceneConfig, build_grasp_scene
    from monitorgen.grasp.trial import PickRunner
    from monitorgen.render import CameraRenderer

    scene = build_grasp_scene(GraspSceneConfig(image_size=240, surface="wood"))
    renderer = CameraRenderer(scene.model, 240, 240)
    runner = PickRunner(scene, renderer, OraclePerception(scene.taxonomy), RealismConfig(enabled=False))
    yield scene, renderer, runner, [BagPose(0.0, 0.05, 0.3, True)]
    renderer.close()


@pytest.mark.parametrize("lug_width, lifted", [(0.042, True), (0.2, False)])
def test_a_close_narrower_than_the_lug_is_not_lifted(lone, lug_width, lifted):
    """The fingers close on the lug's two ends, 39-42 mm apart: read against the lug's width (42 mm) that is a
    pinch by its ends and the bag is lifted; against a lug said to be 200 mm wide, 70 % of it is not reached,
    so the close counts as narrower than the lug and nothing is lifted."""
    from monitorgen.grasp import pinch as P
    from monitorgen.grasp.perceive import look

    scene, renderer, runner, poses = lone
    scene.place(runner.data, poses, runner.q_overview)
    runner.executor.settle(0.5)
    view = look(scene, runner.data, renderer, np.random.default_rng(0), RealismConfig(enabled=False))
    best = runner._candidates(view, view.ground_truth, np.random.default_rng(1))[0]
    info, _ = P.pinch(runner.planner, runner.executor, best.pinch.point, best.pinch.closing, best.support_z,
                      runner.motion, runner.cfg.pinch, None, lug_width)
    gap = P.FINGER_SPAN - sum(info["fingers_mm"]) / 1000
    assert info["object_detected"] and 0.036 < gap < 0.044, info
    assert info["narrow"] is (not lifted) and info["lifted"] is lifted
    assert (scene.bag_lowest_z(runner.data, scene.bags[0]) > 0.06) is lifted


BOTTLE_AT_LUG = (-0.085, 0.151, np.pi / 2)
"""A bottle on its side across the bag, its base 11 mm beside the lug: the pad on that side comes down on it."""


def test_a_descent_stopped_above_the_lug_is_replanned_on_the_same_view(monkeypatch):
    """The bottle beside design A's lug, hidden from the sensor and the labels (as a clear film seen through would
    be), design B free beside it: A's pinch fits the depth and is tried first (the longer bag), its pad lands on
    the bottle, the pinch is given up before closing; chosen again on the same view with the landing marked, no
    pinch of A fits any more, B's does, and B is held in the same trial."""
    from dataclasses import replace as dc_replace

    from monitorgen.grasp import trial as T
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.clutter import object_models
    from monitorgen.grasp.perceive import OraclePerception
    from monitorgen.grasp.scene import GraspSceneConfig, build_grasp_scene
    from monitorgen.render import CameraRenderer

    bags, others = object_models("transfusion_bag")
    a = next(b for b in bags if b.name == "transfusion_bag")
    b = next(b for b in bags if b.name == "transfusion_bag_b")
    bottle = next(o for o in others if o.name == "bottle")
    scene = build_grasp_scene(GraspSceneConfig(image_size=240, surface="wood"), objects=(bottle, a, b))
    seen = T.look

    def blind(*args, **kwargs):  # the bottle as the table: no label, no return
        view = seen(*args, **kwargs)
        gt = view.ground_truth
        hide = gt.instance == 1
        semantic, instance, part = gt.semantic.copy(), gt.instance.copy(), gt.part.copy()
        semantic[hide], instance[hide], part[hide] = np.bincount(gt.semantic[gt.instance == 0]).argmax(), 0, 0
        depth = view.sensor_depth.copy()
        depth[hide] = 0.0
        return dc_replace(view, ground_truth=dc_replace(gt, semantic=semantic, instance=instance, part=part),
                          sensor_depth=depth)

    monkeypatch.setattr(T, "look", blind)
    renderer = CameraRenderer(scene.model, 240, 240)
    try:
        runner = T.PickRunner(scene, renderer, OraclePerception(scene.taxonomy), RealismConfig(enabled=False),
                              T.TrialConfig(max_trials=1))
        poses = [BagPose(*BOTTLE_AT_LUG, True), BagPose(0.0, 0.05, 0.0, True), BagPose(0.02, -0.055, 0.0, True)]
        picks, _ = runner.run_scene(poses, np.random.default_rng(2), max_picks=1)
    finally:
        renderer.close()
    first = picks[0]["trial_log"][0]
    stops = first.get("blocked_descents", [])
    assert len(stops) == 1 and stops[0]["target"] == 1 and "object 0" in stops[0]["pads_touch"], first
    assert stops[0]["contact_z"] - stops[0]["expected_z"] > 0.02  # on the bottle's 49 mm, not beside the lug
    assert first["outcome"] == "held" and picks[0]["picked"] == 2, first
