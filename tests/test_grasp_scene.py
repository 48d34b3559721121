"""The grasp cell (monitorgen.grasp.scene, .perceive, .motion): a real MuJoCo build, render and physics run."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from monitorgen.labels import CENTER, OTHER, SEAL, TABLE, TRANSFUSION_BAG
from monitorgen.realism import RealismConfig


@pytest.fixture(scope="module")
def cell():
    from monitorgen.grasp.scene import GraspSceneConfig, build_grasp_scene
    from monitorgen.render import CameraRenderer

    scene = build_grasp_scene(GraspSceneConfig(image_size=160))
    renderer = CameraRenderer(scene.model, 160, 160)
    yield scene, renderer
    renderer.close()


def test_bag_is_five_jointed_panels_of_a_filled_bag(cell):
    scene, _ = cell
    m = scene.model
    assert len(scene.bag_bodies) == 5 and len(scene.hinge_qpos_adr) == 4
    assert abs(sum(m.body_mass[b] for b in scene.bag_bodies) - 0.45) < 1e-6
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and m.opt.impratio == 10


def test_flange_camera_ground_truth_has_the_capture_parts(cell):
    from monitorgen.grasp.perceive import back_project, bag_masks, look
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.trial import PoseRunner

    scene, renderer = cell
    data = scene.make_data()
    runner = PoseRunner(scene, renderer, None, RealismConfig())
    scene.place_bag(data, BagPose(0.0, 0.05, 0.4, True), runner.q_overview)
    view = look(scene, data, renderer, np.random.default_rng(0), RealismConfig())
    gt = view.ground_truth
    assert set(np.unique(gt.semantic)) >= {TABLE, TRANSFUSION_BAG}
    assert set(np.unique(gt.part[gt.semantic == TRANSFUSION_BAG])) == {SEAL, CENTER, OTHER}
    assert not np.array_equal(view.rgb, np.zeros_like(view.rgb))
    # back-projection with K and world_T_camera lands the seal's pixels on the real nozzle, the bag on the table
    bag, seal = bag_masks(gt)
    from monitorgen.grasp.grasp_point import mask_points

    seal_w = back_project(mask_points(seal), view.depth, view.K, view.world_T_camera)
    nozzle = np.mean([data.geom_xpos[g] for g in scene.seal_geoms], axis=0)
    assert np.linalg.norm(seal_w[:, :2].mean(axis=0) - nozzle[:2]) < 0.01
    bag_w = back_project(mask_points(bag), view.depth, view.K, view.world_T_camera)
    assert np.all(bag_w[:, 2] > -0.003) and np.all(bag_w[:, 2] < 0.03)


def test_bag_lies_flat_face_down(cell):
    from monitorgen.grasp.bag import BagPose

    scene, _ = cell
    data = scene.make_data()
    scene.place_bag(data, BagPose(0.0, 0.05, 0.0, False))
    for _ in range(250):
        mujoco.mj_step(scene.model, data)
    assert np.all(np.abs(data.qpos[scene.hinge_qpos_adr][1:]) < 0.1)  # the chambers rest on the table
    assert -0.002 < scene.bag_lowest_z(data) < 0.002


def test_scripted_oracle_grasp_lifts_the_bag_and_a_miss_does_not(cell):
    from monitorgen.grasp.motion import Executor, Planner
    from monitorgen.grasp.perceive import OraclePerception
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.trial import PoseRunner

    scene, renderer = cell
    runner = PoseRunner(scene, renderer, OraclePerception(), RealismConfig())
    record, frames = runner.run(BagPose(0.03, 0.06, 2.2, True), np.random.default_rng(1))
    assert record["success"] and record["trials"] == 1, record
    log = record["trial_log"][0]
    assert log["bag_height_m"] >= 0.06 and log["contacts"] == [True, True] and log["held_by_lug"]
    assert log["grasp_error_mm"] < 5 and record["seal_iou"] > 0.9
    d = runner.data
    assert log["bend_rad"] > 1.0  # the bag bends as it hangs from its lug
    assert scene.is_parked(d, 0)  # held after the 2 s hold, then hung up: out of the scene
    # the same pinch 6 cm beside the lug closes on air: not held
    data = scene.make_data()
    planner = Planner(scene)
    scene.place_bag(data, BagPose(0.03, 0.06, 2.2, True), runner.q_overview)
    lug = scene.lug_position(data)
    closing = np.array([-np.sin(2.2), np.cos(2.2)])
    axis = np.array([np.cos(2.2), np.sin(2.2)])
    miss = np.array([*(lug[:2] - 0.06 * axis), 0.001])
    Executor(scene, data).run(planner.grasp(miss, closing, runner.q_overview))
    assert scene.bag_lowest_z(data) < 0.01 and scene.finger_contacts(data) == (False, False)



def test_bag_instance_with_the_seal_and_seal_iou_on_hand_cases():
    from monitorgen.grasp.perceive import bag_masks, seal_iou
    from monitorgen.labels import LabelMap

    sem = np.zeros((20, 20), np.uint8)
    inst = np.zeros_like(sem)
    part = np.zeros_like(sem)
    sem[2:8, 2:18], inst[2:8, 2:18], part[2:8, 2:18] = TRANSFUSION_BAG, 1, OTHER  # larger, no seal
    sem[10:18, 2:10], inst[10:18, 2:10], part[10:18, 2:10] = TRANSFUSION_BAG, 2, OTHER
    part[10:12, 2:4] = SEAL
    bag, seal = bag_masks(LabelMap(sem, inst, part))
    assert bag.sum() == 64 and seal.sum() == 4  # the instance carrying the seal, not the largest
    # a nozzle beyond the instance mask (fused semantic void, part seal) and a truncated instance mask: the
    # bag is the instance with its connected parts
    inst2 = inst.copy()
    inst2[10:18, 6:10] = 0
    sem2 = np.where(inst2 > 0, sem, 0)
    part2 = part.copy()
    part2[13:15, 10:12] = SEAL
    bag, seal = bag_masks(LabelMap(sem2, inst2, part2))
    assert bag.sum() == 64 + 4 and seal.sum() == 8
    truth = LabelMap(sem, inst, np.where((np.arange(20)[:, None] < 12) & (np.arange(20) < 6) & (inst == 2), SEAL, part))
    assert abs(seal_iou(LabelMap(sem, inst, part), truth) - 4 / 8) < 1e-9
    assert seal_iou(LabelMap(sem, inst, np.zeros_like(part)), LabelMap(sem, inst, np.zeros_like(part))) is None
    assert bag_masks(LabelMap(np.zeros_like(sem), inst * 0, part * 0)) is None


def test_cell_labels_every_drawn_geom_and_its_pieces_as_its_model_geom():
    """Two bags (cut in panels) and a rigid object: every drawn geom of object k (a model geom, or a piece
    ``<geom>_<i>`` of one) has slot k, the class, the model geom's part (in the scene taxonomy) and film flag;
    collision boxes and the cell are unlabelled but the table; the robot is every arm/ and gripper/ geom."""
    from monitorgen.grasp.clutter import object_models
    from monitorgen.grasp.bag import COLLISION_GROUP
    from monitorgen.grasp.scene import GraspSceneConfig, build_grasp_scene

    bags, others = object_models("transfusion_bag")
    objects = (bags[1], bags[0], others[0])
    scene = build_grasp_scene(GraspSceneConfig(image_size=64), objects=objects)
    m, lab, tax = scene.model, scene.labels, scene.taxonomy
    pieces = 0
    for g in range(m.ngeom):
        name, row = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "", g + 1
        assert lab.arm[row] == name.startswith(("arm/", "gripper/")), name
        k = next((k for k in range(len(objects)) if name.startswith(f"obj{k}/")), None)
        if k is None or m.geom_group[g] == COLLISION_GROUP:
            expected = tax.class_id("table") if name == "table" else 0
            assert (lab.semantic[row], lab.slot[row], lab.part[row], lab.film[row]) == (expected, -1, 0, False), name
            continue
        source = {s.name: s for s in objects[k].geoms}
        base = name.removeprefix(f"obj{k}/")
        src = source.get(base) or source[base.rsplit("_", 1)[0]]
        pieces += base not in source
        part = tax.part_id(objects[k].class_name, objects[k].taxonomy.part_name(src.part)) if src.part else 0
        assert (lab.semantic[row], lab.slot[row], lab.part[row], lab.film[row]) == (
            tax.class_id(objects[k].class_name), k, part, src.film), name
    assert pieces >= 8  # both bags' chambers and rims are cut at their hinge lines
    seal = tax.part_id("transfusion_bag", "seal")
    for bag in scene.bags:
        drawn = [g for g in range(m.ngeom) if m.geom_bodyid[g] in bag.bodies and m.geom_group[g] != COLLISION_GROUP]
        assert bag.seal_geoms.tolist() == [g for g in drawn if lab.part[g + 1] == seal] and len(bag.seal_geoms) >= 2
