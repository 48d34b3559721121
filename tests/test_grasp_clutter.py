"""Clutter picking (monitorgen.grasp.clutter, .scene, .perceive, .trial): scene draws, the two bag designs in one
compiled cell, the support plane and the grasp's 3-D point from the simulated RGB-D sensor, the arm that yields
to contacts, and a real two-bag pick run with the oracle."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from monitorgen.realism import RealismConfig


def _models():
    from monitorgen.grasp.clutter import object_models

    return object_models("transfusion_bag")


def test_scene_draws_are_seeded_hold_both_designs_and_pile_bags_last():
    from monitorgen.grasp.clutter import sample_scene

    bags, others = _models()
    assert {b.name for b in bags} == {"transfusion_bag", "transfusion_bag_b"} and len(others) >= 3
    scenes = [sample_scene(4, i, bags, others) for i in range(15)]
    assert sample_scene(4, 3, bags, others) == scenes[3] and sample_scene(5, 3, bags, others) != scenes[3]
    designs, stacked, surfaces = set(), 0, set()
    for sc in scenes:
        classes = [a.class_name for a in sc.objects]
        assert 3 <= len(classes) <= 6 and 1 <= classes.count("transfusion_bag") <= 3
        first_bag = classes.index("transfusion_bag")
        assert all(c == "transfusion_bag" for c in classes[first_bag:])  # nothing but bags lies on a bag
        if classes.count("transfusion_bag") >= 2:
            assert len({a.name for a in sc.objects if a.class_name == "transfusion_bag"}) == 2
        designs |= {a.name for a in sc.objects}
        stacked += sum(p.z > 0 for p in sc.poses)
        surfaces.add(sc.surface)
    assert {"transfusion_bag", "transfusion_bag_b"} <= designs and len({c for sc in scenes for c in
                                                                        (a.class_name for a in sc.objects)}) == 3
    assert stacked >= 10 and len(surfaces) >= 4


@pytest.fixture(scope="module")
def two_bags():
    """Design B flat on the table, design A dropped so that it lies partly on B's chambers, both face up."""
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.scene import GraspSceneConfig, build_grasp_scene
    from monitorgen.render import CameraRenderer

    bags, _ = _models()
    a = next(b for b in bags if b.name == "transfusion_bag")
    b = next(b for b in bags if b.name == "transfusion_bag_b")
    scene = build_grasp_scene(GraspSceneConfig(image_size=192, surface="wood"), objects=(b, a))
    poses = [BagPose(-0.01, 0.03, 0.3, True), BagPose(0.02, 0.1, -0.2, True, 0.018)]
    renderer = CameraRenderer(scene.model, 192, 192)
    yield scene, renderer, poses
    renderer.close()


def test_design_b_is_mirrored_and_both_bags_have_their_parts_in_the_ground_truth(two_bags):
    from monitorgen.grasp.perceive import look, target_masks
    from monitorgen.grasp.trial import PickRunner

    scene, renderer, poses = two_bags
    b, a = scene.bags
    assert b.layout.mirrored and not a.layout.mirrored
    assert b.layout.lug_x[0] < b.layout.bounds[0] < b.layout.bounds[-1] < b.layout.seal[1]
    assert abs(sum(scene.model.body_mass[x] for x in b.bodies) - 0.30) < 1e-6
    runner = PickRunner(scene, renderer, None, RealismConfig())
    scene.place(runner.data, poses, runner.q_overview)
    runner.executor.settle(0.8)
    assert runner.data.xpos[a.bodies][:, 2].max() > 0.008  # A rests partly on B (a panel lies on its chambers)
    view = look(scene, runner.data, renderer, np.random.default_rng(0), RealismConfig())
    targets = target_masks(view.ground_truth, scene.target_class_id, scene.target_part_id)
    assert len(targets) == 2 and targets[0].part.sum() > 100  # B's seal lies under A: seen once A is gone
    assert not (targets[0].mask & targets[1].mask).any()
    # the sensor sees through the clear bags: on them it often returns the surface behind or nothing
    on_bag = targets[0].mask | targets[1].mask
    sensed, clean = view.sensor_depth, view.depth
    off = (sensed == 0) | (np.abs(sensed - clean) > 0.004)
    assert off[on_bag].mean() > 0.3 and off[~on_bag].mean() < 0.1


def test_ransac_plane_ignores_clutter_and_rays_meet_their_height():
    from monitorgen.grasp.perceive import fit_plane, project, ray_to_height

    rng = np.random.default_rng(1)
    xy = rng.uniform(-0.2, 0.2, (600, 2))
    z = 0.02 * xy[:, 0] - 0.01 * xy[:, 1] + 0.003 + rng.normal(0, 0.0004, 600)
    z[:200] += rng.uniform(0.005, 0.05, 200)  # objects on the table
    coef = fit_plane(np.column_stack([xy, z]), np.random.default_rng(2))
    assert np.allclose(coef, [0.02, -0.01, 0.003], atol=[0.004, 0.004, 0.0005])
    assert fit_plane(np.zeros((5, 3)), rng) is None
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down
    T[:3, 3] = [0.05, 0.02, 0.4]
    points = np.array([[0.0, 0.0, 0.01], [0.1, -0.05, 0.01]])
    back = ray_to_height(project(points, K, T), K, T, 0.01)
    assert np.allclose(back, points, atol=1e-9)


def test_sensor_depth_grasp_point_lands_on_the_lug_of_a_bag_alone():
    from monitorgen.grasp import grasp_point as G
    from monitorgen.grasp.perceive import look, target_masks
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.scene import GraspSceneConfig, build_grasp_scene
    from monitorgen.grasp.trial import PickRunner, TrialConfig, locate
    from monitorgen.render import CameraRenderer

    scene = build_grasp_scene(GraspSceneConfig(image_size=240, surface="cloth"))
    with CameraRenderer(scene.model, 240, 240) as renderer:
        runner = PickRunner(scene, renderer, None, RealismConfig())
        scene.place_bag(runner.data, BagPose(0.02, 0.04, 1.1, False), runner.q_overview)
        runner.executor.settle(0.6)
        view = look(scene, runner.data, renderer, np.random.default_rng(3), RealismConfig())
    target = target_masks(view.ground_truth, scene.target_class_id, scene.target_part_id)[0]
    lug = scene.lug_position(runner.data)
    stuff = tuple(scene.taxonomy.stuff_ids)
    cfg = TrialConfig()
    for depth in (view.sensor_depth, view.depth):
        result, point, _ = locate(target, view.ground_truth, view, depth, stuff, cfg, 0.0008, np.random.default_rng(0))
        assert isinstance(result, G.GraspPoint)
        assert np.linalg.norm(point[:2] - lug[:2]) < 0.006
        assert abs(point[2] - 0.0008 - (lug[2] - 0.003)) < 0.004  # face down: the lug lies ~11 mm up


def test_position_controlled_arm_yields_to_the_table():
    """A pinch commanded 2 cm into the table: the pads stop on it (the arm is pushed back), nothing passes
    through it, and the joint torques stay within their limits."""
    from monitorgen.grasp.motion import Executor, Planner
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.scene import ARM_GAINS, TCP_SITE, GraspSceneConfig, build_grasp_scene

    scene = build_grasp_scene(GraspSceneConfig(image_size=96))
    data = scene.make_data()
    planner = Planner(scene)
    q0 = planner.look(np.array([0.0, 0.05, 0.0]), 0.42, np.pi / 2, 0.0)
    scene.place_bag(data, BagPose(0.1, 0.15, 0.0, True), q0)
    segments = planner.grasp(np.array([-0.05, 0.0, -0.02]), np.array([1.0, 0.0]), q0)
    down = [s for s in segments if s.name in ("approach", "descend")]
    Executor(scene, data).run(down)
    tcp = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_SITE, TCP_SITE)
    assert -0.003 < data.site_xpos[tcp][2] < 0.01
    forces = np.abs(data.actuator_force[scene.arm_actuators])
    limits = np.array([g[2] for g in ARM_GAINS.values()])
    assert np.all(forces <= limits + 1e-6) and forces.max() > 1.0


def test_oracle_picks_the_top_bag_first_then_the_one_below(two_bags):
    from monitorgen.grasp.perceive import OraclePerception
    from monitorgen.grasp.trial import PickRunner

    scene, renderer, poses = two_bags
    runner = PickRunner(scene, renderer, OraclePerception(scene.taxonomy), RealismConfig(enabled=False))
    picks, frames = runner.run_scene(poses, np.random.default_rng(5))
    assert [p["success"] for p in picks] == [True, True], [t["outcome"] for p in picks for t in p["trial_log"]]
    assert picks[0]["picked"] == 1 and picks[1]["picked"] == 0  # A (on top) first
    assert all(p["grasp_error_mm"] < 10 for p in picks) and len(frames) == sum(p["trials"] for p in picks)
    assert all(scene.is_parked(runner.data, k) for k in (0, 1))
