"""The pick mechanics (monitorgen.grasp.fit, .pinch): the pads' footprints and path checked against a real
render's sensor depth, the turned / further-in pinch chosen where the straight one would land a pad on another
object, the force-controlled descent that stops where the pads meet something, the failure memory and the push
plan."""

from __future__ import annotations

import numpy as np
import pytest

from monitorgen.realism import RealismConfig

BOTTLE_NEAR_LUG = (-0.183, 0.11)
"""A bottle on its side (49 mm tall) parallel to the bag, its end 1.5 mm past the far edge of the straight
pinch's finger on one side: inside the footprint's margin, clear of a pinch turned by 4 degrees."""
BOTTLE_BESIDE_LUG = (-0.12, 0.11)
"""The bottle 63 mm further along: its shoulder beside the lug; the straight pinch's pad on that side comes down
on it, and no candidate pinch clears it."""


@pytest.fixture(scope="module")
def beside():
    """Design A flat on the wood table (lug at -x), a bottle beside its lug."""
    from monitorgen.grasp.clutter import object_models
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.scene import GraspSceneConfig, build_grasp_scene
    from monitorgen.render import CameraRenderer

    bags, others = object_models("transfusion_bag")
    a = next(b for b in bags if b.name == "transfusion_bag")
    bottle = next(o for o in others if o.name == "bottle")
    scene = build_grasp_scene(GraspSceneConfig(image_size=240, surface="wood"), objects=(bottle, a))
    renderer = CameraRenderer(scene.model, 240, 240)
    yield scene, renderer, lambda bottle_xy: [BagPose(*bottle_xy, 0.0, True), BagPose(0.0, 0.05, 0.0, True)]
    renderer.close()


def _first_look(scene, renderer, poses, runner):
    from monitorgen.grasp.perceive import look

    scene.place(runner.data, poses, runner.q_overview)
    runner.executor.settle(0.5)
    return look(scene, runner.data, renderer, np.random.default_rng(0), RealismConfig(enabled=False))


def test_footprint_check_rejects_the_straight_pinch_near_a_bottle_and_turns_or_insets(beside):
    from monitorgen.grasp import fit as F
    from monitorgen.grasp.perceive import OraclePerception
    from monitorgen.grasp.trial import PickRunner, TrialConfig

    scene, renderer, poses_of = beside
    poses = poses_of(BOTTLE_NEAR_LUG)
    runner = PickRunner(scene, renderer, None, RealismConfig(enabled=False))
    view = _first_look(scene, renderer, poses, runner)
    cands = runner._candidates(view, view.ground_truth, np.random.default_rng(1))
    bag = next(c for c in cands if c.point is not None)
    assert np.linalg.norm(bag.point[:2] - scene.lug_position(runner.data, scene.bags[0])[:2]) < 0.006
    # the straight pinch, checked against the sensor's depth: the finger towards the bottle lands on it
    hm = F.height_map(view.sensor_depth, view.ground_truth.instance, view.K, view.world_T_camera, np.zeros(3))
    lug_under = bag.point[2] - runner.motion.fingertip_clearance - bag.support_z
    straight = F.check(F.Pinch(bag.point, bag.result.closing), hm, bag.target.instance, lug_under)
    assert not straight.fits and straight.reason == "pad on another object"
    assert max(straight.high[:2]) > 10 and min(straight.high[:2]) < 3  # one side only: the bottle's
    # the chosen pinch is another candidate of the same bag, and it fits
    assert bag.fits and (abs(bag.pinch.turn) > 0 or bag.pinch.inset > 0)
    assert F.check(bag.pinch, hm, bag.target.instance, lug_under).fits
    assert bag.choice()["checked"] >= 2
    # and that pinch holds the bag by its lug on the first trial, without a push
    runner = PickRunner(scene, renderer, OraclePerception(scene.taxonomy), RealismConfig(enabled=False),
                        TrialConfig(max_trials=1))
    first = runner.run_scene(poses, np.random.default_rng(2), max_picks=1)[0][0]["trial_log"][0]
    assert first["outcome"] == "held" and "pushes" not in first, first
    assert first["fit"]["fits"] and (first["fit"]["turn_deg"] != 0 or first["fit"]["inset_mm"] > 0)


def test_where_no_pinch_fits_the_least_blocked_is_tried_and_a_push_frees_the_bag(beside):
    """Beside the bottle's shoulder the straight pinch (no check) comes down on the bottle; checked, no
    candidate fits, the least blocked one is tried instead; and a push slides the bag away from the bottle, after
    which the straight pinch fits."""
    from monitorgen.grasp.motion import Segment
    from monitorgen.grasp.perceive import OraclePerception, look
    from monitorgen.grasp.pinch import LANDED_HIGH
    from monitorgen.grasp.trial import PickRunner, TrialConfig

    scene, renderer, poses_of = beside
    poses = poses_of(BOTTLE_BESIDE_LUG)
    outcomes = {}
    for check in (True, False):
        runner = PickRunner(scene, renderer, OraclePerception(scene.taxonomy), RealismConfig(enabled=False),
                            TrialConfig(check_fit=check, max_trials=1))
        picks, _ = runner.run_scene(poses, np.random.default_rng(2), max_picks=1)
        outcomes[check] = picks[0]["trial_log"][0]
    unchecked = outcomes[False]
    assert unchecked["outcome"] == LANDED_HIGH and unchecked["descent"]["contact"]
    assert unchecked["descent"]["contact_z"] > 0.035 and "object 0" in unchecked["descent"]["pads_touch"]
    fit = outcomes[True]["fit"]
    assert not fit["fits"] and fit["why_not"] == "pad on another object" and fit["checked"] > 10
    assert outcomes[True]["descent"]["contact_z"] < 0.01  # the least blocked pinch comes down beside the bottle
    # the push: pressed on the bag's first chamber, slid away from the bottle (-y), the bag follows
    runner = PickRunner(scene, renderer, OraclePerception(scene.taxonomy), RealismConfig(enabled=False))
    view = _first_look(scene, renderer, poses, runner)
    bag = runner._candidates(view, view.ground_truth, np.random.default_rng(1))[0]
    lug = scene.lug_position(runner.data, scene.bags[0])
    runner._step = None
    push = runner._push(bag)
    moved = scene.lug_position(runner.data, scene.bags[0]) - lug
    assert push["pushed"] and push["contact"] and push["direction"][1] < -0.5
    assert moved[1] < -0.01 and abs(moved[2]) < 0.01
    runner.executor.run([Segment(runner.q_overview, 0.8, 0.0, "look")])
    view = look(scene, runner.data, renderer, np.random.default_rng(0), RealismConfig(enabled=False))
    after = runner._candidates(view, view.ground_truth, np.random.default_rng(1))[0]
    assert after.fits and after.pinch.change < bag.fallback.change + 1e-9


def test_force_controlled_descent_stops_where_the_pads_meet_the_bottle_and_the_table():
    """The descent is commanded 2 cm below the bottle's top (and below the table beside it): it stops on
    contact, within a few millimetres of the surface met, with the pads' force beyond the threshold."""
    from monitorgen.grasp.clutter import object_models
    from monitorgen.grasp.motion import Executor, MotionConfig, Planner, Segment
    from monitorgen.grasp.pinch import PinchConfig, guarded_down
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.scene import GraspSceneConfig, build_grasp_scene

    _, others = object_models("transfusion_bag")
    bottle = next(o for o in others if o.name == "bottle")
    scene = build_grasp_scene(GraspSceneConfig(image_size=96), objects=(bottle,))
    data = scene.make_data()
    planner, motion, cfg = Planner(scene), MotionConfig(), PinchConfig()
    q0 = planner.look(np.array([0.0, 0.05, 0.0]), 0.42, np.pi / 2, 0.0)
    scene.place(data, [BagPose(0.0, 0.05, 0.0, True)], q0)
    ex = Executor(scene, data)
    ex.settle(0.5)
    top = max(data.geom_xpos[g][2] + scene.model.geom_size[g][2] for g in scene.others[0].collision_geoms)
    assert 0.045 < top < 0.052
    for xy, surface in (((0.0, 0.05), top), ((0.0, 0.13), 0.0)):  # on the bottle's side; on the table
        point = np.array([*xy, surface + 0.01])
        n, q_above = planner.above(point, np.array([1.0, 0.0]), data.qpos[scene.arm_qpos_adr].copy(), 0.08)
        ex.run([Segment(q_above, motion.move_time, 0.0, "approach")])
        info = guarded_down(planner, ex, point, surface - 0.02, n, 0.0, motion.descend_time, cfg, None)
        assert info["contact"], info
        assert abs(info["contact_z"] - surface) < 0.004, (surface, info)
        assert info["contact_force_n"][2] > cfg.contact_force
        ex.run([Segment(q_above, motion.move_time, 0.0, "up")])


def test_failure_memory_excludes_the_failed_pinch_and_moves_a_slipped_one_further_in():
    from monitorgen.grasp import fit as F

    memory = F.FailureMemory()
    p = F.Pinch(np.array([0.0, 0.05, 0.01]), np.array([0.0, 1.0]))
    memory.learn(p, [True, False])  # only one pad on the bag after the lift: it slipped
    assert memory.excluded(p) and memory.excluded(F.Pinch(p.point + 0.002, -p.closing))  # a half turn is the same
    assert not memory.excluded(F.Pinch(p.point + np.array([0.01, 0.0, 0.0]), p.closing))
    assert not memory.excluded(F.Pinch(p.point, np.array([np.sin(0.3), np.cos(0.3)])))
    axis = np.array([-1.0, 0.0])
    first = F.variants(p.point, p.closing, axis, first_inset=memory.first_inset(p.point))[0]
    assert first.inset == pytest.approx(F.FitConfig().insets[0]) and first.point[0] > p.point[0]  # towards the seal
    # a pad that came down on something 15 mm up (the right one, on +closing) marks it for the next checks:
    # the straight pinch is then blocked on that side, and of the candidates the one tried moves away from it
    xy = np.random.default_rng(0).uniform(-0.1, 0.1, (4000, 2)) + p.point[:2]
    hm = F.HeightMap(xy, np.zeros(len(xy)), np.zeros(len(xy), np.int64), np.ones(len(xy), bool))
    assert F.check(p, hm, 7, 0.0).fits
    memory = F.FailureMemory()
    memory.landed(p, np.array([0.0, 1.0]), [None, "object 3"], 0.015)
    seen = memory.with_landings(hm)
    blocked = F.check(p, seen, 7, 0.0)
    assert not blocked.fits and blocked.high[1] > 3 and blocked.high[0] == 0
    pinch, verdict, tried, fallback = F.choose(p.point, p.closing, axis, hm, 7, 0.0, memory)
    assert pinch is None and not verdict.fits and tried > 10
    assert fallback.shift < 0 and sum(F.check(fallback, seen, 7, 0.0).high) < sum(blocked.high)
    # a push goes away from what blocks the pads, pressed on the bag's first chamber
    press, direction = F.push_plan(np.array([-0.09, 0.05]), axis, np.array([[-0.09, 0.10], [-0.08, 0.10]]))
    assert direction[1] < -0.9 and press[0] == pytest.approx(-0.09 + F.FitConfig().push_in)


BOTTLE_ON_LUG = (-0.056, 0.05, np.pi / 2, True, 0.025)
"""The bottle dropped across the bag's lug end (its length across the bag): both pads' footprints lie on it."""


def test_a_pinch_whose_fingers_come_down_well_onto_another_object_is_hopeless_and_pushed_first(beside):
    """The bottle lies across the lug: no candidate fits and even the least blocked one has a finger with more
    than 40 % of its footprint on the bottle (hopeless); the trial pushes the bag before trying that pinch."""
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.perceive import OraclePerception
    from monitorgen.grasp.trial import PickRunner, TrialConfig

    scene, renderer, _ = beside
    poses = [BagPose(*BOTTLE_ON_LUG), BagPose(0.0, 0.05, 0.0, True)]
    runner = PickRunner(scene, renderer, OraclePerception(scene.taxonomy), RealismConfig(enabled=False),
                        TrialConfig(max_trials=1))
    view = _first_look(scene, renderer, poses, runner)
    bag = runner._candidates(view, view.ground_truth, np.random.default_rng(1))[0]
    assert not bag.fits and bag.verdict.share >= runner.cfg.fit.hopeless_share and runner._hopeless(bag)
    first = runner.run_scene(poses, np.random.default_rng(2), max_picks=1)[0][0]["trial_log"][0]
    assert first["fit"]["hopeless"] and first["pushes"][0]["pushed"], first


def test_a_rigid_objects_pixels_take_its_top_where_the_sensor_sees_through_its_edge():
    """A clear pouch (one rigid body) beside the lug: where the sensor returns nothing near its edge, its local
    returns say nothing of its height; taken as a rigid object, its pixels there take its top (the syringe's and
    the film's returns elsewhere) and the straight pinch's finger over its edge is blocked."""
    from monitorgen.grasp import fit as F
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.clutter import object_models
    from monitorgen.grasp.scene import GraspSceneConfig, build_grasp_scene
    from monitorgen.grasp.trial import PickRunner
    from monitorgen.render import CameraRenderer

    bags, others = object_models("transfusion_bag")
    a = next(b for b in bags if b.name == "transfusion_bag")
    pouch = next(o for o in others if o.name == "medical_bag_pouch")
    scene = build_grasp_scene(GraspSceneConfig(image_size=240, surface="wood"), objects=(pouch, a))
    renderer = CameraRenderer(scene.model, 240, 240)
    try:
        runner = PickRunner(scene, renderer, None, RealismConfig(enabled=False))
        view = _first_look(scene, renderer, [BagPose(-0.121, 0.12, 0.0, True), BagPose(0.0, 0.05, 0.0, True)], runner)
        bag = next(c for c in runner._candidates(view, view.ground_truth, np.random.default_rng(1))
                   if c.point is not None)
    finally:
        renderer.close()
    lug_under = bag.point[2] - runner.motion.fingertip_clearance - bag.support_z
    straight = F.Pinch(bag.point, bag.result.closing)
    truth = view.ground_truth.instance
    depth = view.sensor_depth.copy()
    hm = F.height_map(depth, truth, view.K, view.world_T_camera, np.zeros(3))
    pouch_id = 1
    near = np.abs(hm.xy - bag.point[:2]).max(axis=1) < 0.085
    assert np.quantile(hm.h[(hm.instance == pouch_id) & hm.valid], 0.9) > lug_under + 0.01  # its top, seen
    # the sensor sees through the pouch's film near the lug (no returns there)
    rows, cols = np.mgrid[0:depth.shape[0]:2, 0:depth.shape[1]:2]
    hidden = near & (hm.instance == pouch_id)
    depth[rows.ravel()[hidden], cols.ravel()[hidden]] = 0.0
    verdicts = [F.check(straight, F.height_map(depth, truth, view.K, view.world_T_camera, np.zeros(3), 2, rigid),
                        bag.target.instance, lug_under) for rigid in (frozenset(), frozenset({pouch_id}))]
    assert verdicts[0].fits
    assert not verdicts[1].fits and verdicts[1].reason == "pad on another object" and verdicts[1].high[0] + \
        verdicts[1].high[1] > 10
