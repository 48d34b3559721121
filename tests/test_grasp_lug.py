"""The lug in 3-D (monitorgen.grasp.lug, candidate.locate): its top plane from the sensor's returns on its own
pixels (see-through returns of the table dropped), its outline on that plane from the mask's rays, and the
pinch aimed at its centre and height, on a real render of a bag draped over a bottle."""

from __future__ import annotations

import numpy as np
import pytest

from monitorgen.realism import RealismConfig


def _camera():
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down
    T[:3, 3] = [0.05, 0.02, 0.4]
    return K, T


def test_rays_meet_a_tilted_plane_where_its_points_project():
    from monitorgen.grasp.perceive import project, ray_to_height, ray_to_plane

    K, T = _camera()
    plane = np.array([0.7, -0.2, 0.03])  # 36 degrees steep along x
    xy = np.random.default_rng(0).uniform(-0.05, 0.05, (50, 2))
    points = np.column_stack([xy, plane[0] * xy[:, 0] + plane[1] * xy[:, 1] + plane[2]])
    assert np.allclose(ray_to_plane(project(points, K, T), K, T, plane), points, atol=1e-9)
    px = project(points, K, T)
    assert np.allclose(ray_to_plane(px, K, T, np.array([0.0, 0.0, 0.01])), ray_to_height(px, K, T, 0.01))


def test_the_top_plane_drops_the_table_seen_through_the_film():
    """60 % of the returns are the table seen through a clear lug tilted 30 degrees 40 mm up: dropped, the plane
    is the lug's; kept, RANSAC would take the table."""
    from monitorgen.grasp.lug import LugConfig, top_plane
    from monitorgen.grasp.perceive import fit_plane

    rng = np.random.default_rng(1)
    slope = np.tan(np.deg2rad(30.0))
    lug_xy, table_xy = rng.uniform(-0.01, 0.01, (80, 2)), rng.uniform(-0.01, 0.01, (120, 2))
    lug = np.column_stack([lug_xy, 0.04 + slope * lug_xy[:, 0] + rng.normal(0, 0.0004, 80)])
    table = np.column_stack([table_xy, rng.normal(0, 0.0004, 120)])
    points = np.concatenate([lug, table])
    plane, kept, fitted = top_plane(points, np.zeros(3), np.random.default_rng(2), LugConfig())
    assert fitted and len(kept) == 80
    assert plane == pytest.approx([slope, 0.0, 0.04], abs=0.02)
    naive = fit_plane(points, np.random.default_rng(2))
    assert abs(naive[2]) < 0.005 and abs(naive[0]) < 0.05  # without the rule: the table


DRAPED = (0.01, 0.05, np.pi / 2)
"""A bottle on its side across the bag, under its second chamber: dropped onto it, the bag drapes over the
bottle and its lug hangs down towards the table, tilted about 35-40 degrees."""


@pytest.fixture(scope="module")
def draped():
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.clutter import object_models
    from monitorgen.grasp.perceive import look
    from monitorgen.grasp.scene import GraspSceneConfig, build_grasp_scene
    from monitorgen.grasp.trial import PickRunner
    from monitorgen.render import CameraRenderer

    bags, others = object_models("transfusion_bag")
    a = next(b for b in bags if b.name == "transfusion_bag")
    bottle = next(o for o in others if o.name == "bottle")
    scene = build_grasp_scene(GraspSceneConfig(image_size=240, surface="wood"), objects=(bottle, a))
    with CameraRenderer(scene.model, 240, 240) as renderer:
        runner = PickRunner(scene, renderer, None, RealismConfig(enabled=False))
        scene.place(runner.data, [BagPose(*DRAPED, True), BagPose(0.0, 0.05, 0.0, True, 0.053)], runner.q_overview)
        runner.executor.settle(1.0)
        view = look(scene, runner.data, renderer, np.random.default_rng(0), RealismConfig(enabled=False))
    bag = scene.bags[0]
    rot = runner.data.xmat[bag.lug_body].reshape(3, 3).copy()
    return scene, view, scene.lug_position(runner.data, bag), rot


def test_a_draped_bags_tilted_lug_is_found_in_3d_where_the_table_plane_projection_is_off(draped):
    from monitorgen.grasp import grasp_point as G
    from monitorgen.grasp.candidate import _outline, locate
    from monitorgen.grasp.perceive import support_plane, target_masks
    from monitorgen.grasp.trial import TrialConfig

    scene, view, lug, rot = draped
    tilt = np.rad2deg(np.arccos(abs(rot[2, 2])))
    assert tilt > 25 and lug[2] > 0.005  # the scene is what it claims: a lug hanging tilted off the pile
    target = target_masks(view.ground_truth, scene.target_class_id, scene.target_part_id)[0]
    stuff, cfg, clearance = tuple(scene.taxonomy.stuff_ids), TrialConfig(), 0.0008
    result, point, found = locate(target, view.ground_truth, view, view.sensor_depth, stuff, cfg, clearance,
                                  np.random.default_rng(0))
    assert isinstance(result, G.GraspPoint) and found is not None and found.from_plane
    assert abs(np.rad2deg(found.tilt) - tilt) < 5
    error = np.linalg.norm(found.centre - lug)
    assert error < 0.006  # the aim is 6 mm in from the far end: 4-5 mm outwards of the 22 mm lug's centre
    assert abs(point[2] - clearance - (found.centre[2] - 0.003 / np.cos(found.tilt))) < 1e-9
    assert abs(point[2] - clearance - (lug[2] - 0.003 / abs(rot[2, 2]))) < 0.004  # at the lug's underside
    width = rot[:2, 1] / np.linalg.norm(rot[:2, 1])
    assert np.rad2deg(np.arccos(min(1.0, abs(float(width @ result.closing))))) < 3
    # the mask's grasp point on the table plane (the former rule's outline) is off by more
    plane = support_plane(target.mask, view.ground_truth, view.sensor_depth, view.K, view.world_T_camera, stuff,
                          np.random.default_rng(0))
    flat = _outline(G.mask_points(target.mask), G.mask_points(target.part), view, plane[2] + 0.003, cfg)
    assert np.linalg.norm(flat.point - lug[:2]) > error + 0.004
