"""monitorgen.scene: the description, the project's objects (scenes/objects/default.toml), placement, and the
compiled model."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from monitorgen import labels as L
from monitorgen.scene import SceneDescription
from monitorgen.scene.builder import ARM_GROUP, FILM_GROUP, OBJECT_GROUP, build_scene
from monitorgen.scene.objectset import load_object_set
from monitorgen.scene.placement import footprint, place_objects, rectangles_overlap


def default_pool():
    """The capture's pool of the project's object set (scenes/objects/default.toml)."""
    return load_object_set("default").train_pool()


@pytest.fixture(scope="module")
def scene():
    return build_scene(SceneDescription(pool=default_pool()))


def test_every_geom_of_the_pool_is_labelled_with_its_class_slot_and_part(scene):
    lab = scene.labels
    for slot, asset in enumerate(scene.pool):
        for g in asset.geoms:
            gid = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_GEOM, f"obj{slot}/{g.name}") + 1
            assert lab.semantic[gid] == asset.class_id
            assert lab.slot[gid] == slot
            assert lab.part[gid] == g.part
            assert lab.film[gid] == g.film
            assert scene.model.geom_group[gid - 1] == (FILM_GROUP if g.film else OBJECT_GROUP)
    assert lab.semantic[scene.screen.geom_id + 1] == scene.pool[0].taxonomy.class_id("table")
    assert lab.semantic[0] == L.VOID  # "no geom"
    arm = np.flatnonzero(lab.arm) - 1
    assert len(arm) >= 8 and np.all(scene.model.geom_group[arm] == ARM_GROUP)
    assert not np.any(lab.arm & (lab.slot >= 0))
    # nothing else is labelled: one slot row per model geom, void elsewhere but on the screen
    assert (lab.slot >= 0).sum() == sum(len(a.geoms) for a in scene.pool)
    others = (lab.slot < 0) & (np.arange(len(lab.slot)) != scene.screen.geom_id + 1)
    assert np.all(lab.semantic[others] == L.VOID) and np.all(lab.part[others] == L.NO_PART)
    assert not lab.film[others].any()


def _spec_with_robot_and_two_objects() -> mujoco.MjSpec:
    """A bare model: a surface, a robot (an unnamed geom on a child link), object 0 with a rim, a foil cut in
    two pieces and a collision box, object 1 with a cap."""
    box = mujoco.mjtGeom.mjGEOM_BOX
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(name="surface", type=box, size=[1, 1, 0.01])
    robot = spec.worldbody.add_body(name="robot")
    robot.add_geom(name="robot/base", type=box, size=[0.1, 0.1, 0.1])
    robot.add_body(name="robot/link").add_geom(type=box, size=[0.05, 0.05, 0.05])
    obj0 = spec.worldbody.add_body(name="obj0", pos=[0.5, 0, 0])
    for name in ("rim", "foil_0", "foil_1", "collide0"):
        obj0.add_geom(name=f"obj0/{name}", type=box, size=[0.01, 0.01, 0.01])
    spec.worldbody.add_body(name="obj1", pos=[-0.5, 0, 0]).add_geom(name="obj1/cap", type=box, size=[0.01] * 3)
    return spec


def test_geom_labels_finds_pieces_skips_collision_boxes_and_takes_the_robot_tree():
    from monitorgen.errors import MonitorgenError
    from monitorgen.scene.geom_labels import LabelledObject, geom_labels

    model = _spec_with_robot_and_two_objects().compile()
    gid = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g): g + 1 for g in range(model.ngeom)}
    robot = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "robot")
    objects = [LabelledObject("obj0/", 5, {"rim": (0, False), "foil": (2, True)}),
               LabelledObject("obj1/", 7, {"cap": (3, False)})]
    lab = geom_labels(model, {gid["surface"] - 1: 1}, objects, robot)
    assert len(lab.semantic) == model.ngeom + 1 and lab.semantic[0] == L.VOID and lab.slot[0] == -1
    assert lab.semantic[gid["surface"]] == 1 and lab.slot[gid["surface"]] == -1
    for name, cls, slot, part, film in (("obj0/rim", 5, 0, 0, False), ("obj0/foil_0", 5, 0, 2, True),
                                        ("obj0/foil_1", 5, 0, 2, True), ("obj1/cap", 7, 1, 3, False),
                                        ("obj0/collide0", L.VOID, -1, L.NO_PART, False)):
        g = gid[name]
        assert (lab.semantic[g], lab.slot[g], lab.part[g], lab.film[g]) == (cls, slot, part, film), name
    assert np.flatnonzero(lab.arm).tolist() == sorted([gid["robot/base"], gid[None]])  # the unnamed link geom too
    with pytest.raises(MonitorgenError, match="scene: no geom named 'obj1/nozzle'"):
        geom_labels(model, {}, [objects[0], LabelledObject("obj1/", 7, {"cap": (3, False), "nozzle": (1, False)})],
                    robot)


def test_transfusion_bag_has_all_three_parts_and_films_and_the_others_none():
    objects = load_object_set("default")
    bag = objects.model("transfusion_bag")
    tax = objects.taxonomy
    assert {g.part for g in bag.geoms} == {tax.part_id("transfusion_bag", p) for p in ("seal", "center", "other")}
    assert any(g.film for g in bag.geoms) and all(g.look.transparent for g in bag.geoms if g.film)
    seal_x = [g.pos[0] for g in bag.geoms if g.part == tax.part_id("transfusion_bag", "seal")]
    lug_x = [g.pos[0] for g in bag.geoms if g.name.startswith("lug")]
    assert min(seal_x) > 0 > max(lug_x)  # seal at one end, hanging lug at the other
    for asset in default_pool():
        if asset.class_name != "transfusion_bag":
            assert {g.part for g in asset.geoms} == {0}  # no part
        assert any(g.look.transparent for g in asset.geoms)
        lo, hi = asset.bounds()
        assert lo[2] >= -1e-9  # nothing below the screen
    assert objects.model("bottle").class_name == "bottle"


def _dh(theta, d, a, alpha):
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])


def test_arm_forward_kinematics_equals_the_ur5e_dh_table(scene):
    """The MJCF chain must be the published UR5e DH chain: compare flange poses for random joint angles."""
    d = (0.1625, 0, 0, 0.1333, 0.0997, 0.0996)
    a = (0, -0.425, -0.3922, 0, 0, 0)
    alpha = (np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0)
    data = scene.make_data()
    flange = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_BODY, "arm/flange")
    base = np.eye(4)
    base[:3, 3] = scene.description.arm_base
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-2.5, 0.0, size=6)
        scene.pose_scene(data, q, [])
        expected = base
        for i in range(6):
            expected = expected @ _dh(q[i], d[i], a[i], alpha[i])
        np.testing.assert_allclose(data.xpos[flange], expected[:3, 3], atol=1e-6)
        np.testing.assert_allclose(data.xmat[flange].reshape(3, 3), expected[:3, :3], atol=1e-6)


def test_joint_limits_are_set(scene):
    assert np.all(scene.model.jnt_limited[:6])
    assert np.all(scene.model.jnt_range[:6, 0] < scene.model.jnt_range[:6, 1])


def test_pose_scene_moves_placed_objects_and_parks_the_rest(scene):
    data = scene.make_data()
    rng = np.random.default_rng(0)
    placements = place_objects(scene.pool, (3, 3), scene.screen.centre, (0.12, 0.1), False, 0.005, rng)
    scene.pose_scene(data, np.zeros(6), placements)
    placed = {p.slot for p in placements}
    for slot in range(len(scene.pool)):
        body = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_BODY, f"obj{slot}")
        if slot in placed:
            assert data.xpos[body][2] == pytest.approx(scene.screen.centre[2])
        else:
            assert data.xpos[body][2] < -0.1  # under the table


def test_rectangles_overlap_separating_axis():
    a = footprint(np.zeros(2), 0.0, np.array([1.0, 0.5]))
    assert rectangles_overlap(a, footprint(np.array([1.9, 0.0]), 0.0, np.array([1.0, 0.5])))
    assert not rectangles_overlap(a, footprint(np.array([2.1, 0.0]), 0.0, np.array([1.0, 0.5])))
    # Rotated 45 deg, a square of half-side 0.5 reaches 0.707 along y: 1.25 - 0.707 > 0.5, 1.15 - 0.707 < 0.5.
    b = footprint(np.array([0.0, 1.25]), np.pi / 4, np.array([0.5, 0.5]))
    assert not rectangles_overlap(a, b)
    assert rectangles_overlap(a, footprint(np.array([0.0, 1.15]), np.pi / 4, np.array([0.5, 0.5])))


@pytest.mark.parametrize("seed", range(8))
def test_non_overlapping_placement_keeps_footprints_apart(seed):
    pool = default_pool()
    rng = np.random.default_rng(seed)
    centre = np.array([0.0, 0.0, 0.04])
    placements = place_objects(pool, (4, 4), centre, (0.13, 0.11), False, 0.006, rng)
    assert [p.instance for p in placements] == list(range(1, len(placements) + 1))
    assert len({p.slot for p in placements}) == len(placements)
    rects = [footprint(np.array(p.position[:2]), p.yaw, pool[p.slot].half_extent()[:2]) for p in placements]
    for i in range(len(rects)):
        assert placements[i].position[2] == pytest.approx(0.04)
        for j in range(i):
            assert not rectangles_overlap(rects[i], rects[j])


def test_overlapping_placement_stacks_objects():
    pool = default_pool()
    rng = np.random.default_rng(1)
    # A tiny area forces every object onto the others.
    placements = place_objects(pool, (3, 3), np.array([0.0, 0.0, 0.04]), (0.005, 0.005), True, 0.0, rng)
    assert len(placements) == 3
    z = sorted(p.position[2] for p in placements)
    assert z[0] == pytest.approx(0.04) and z[1] > z[0] and z[2] > z[1]


def test_texture_size_and_offscreen_buffer_follow_the_description():
    scene = build_scene(SceneDescription(pool=default_pool()[:1], texture_size=(90, 160), image_size=1000))
    assert scene.screen.texture_shape == (90, 160, 3)
    assert scene.model.vis.global_.offwidth >= 1000 and scene.model.vis.global_.offheight >= 1000
    assert scene.screen.half_size == pytest.approx([0.354, 0.199])


def test_menagerie_arm_builds_or_fails_with_one_line():
    """Menagerie's UR5e where its package can fetch it; otherwise a one-line error naming what is missing."""
    from monitorgen.errors import MonitorgenError
    from monitorgen.scene.arms import MENAGERIE_UR5E

    try:
        scene = build_scene(SceneDescription(pool=default_pool()[:1], arm="menagerie"))
    except MonitorgenError as e:
        message = str(e)
        assert "\n" not in message
        assert "mujoco-menagerie" in message or "Menagerie UR5e unavailable" in message
        return
    # Built: the flange camera exists, the arm's visual geoms are labelled arm, its home is the keyframe.
    assert scene.camera_id >= 0 and scene.labels.arm.sum() > 5
    np.testing.assert_allclose(scene.arm_home, MENAGERIE_UR5E.home)


def test_unknown_arm_is_refused():
    from monitorgen.errors import MonitorgenError

    with pytest.raises(MonitorgenError, match="unknown arm"):
        build_scene(SceneDescription(pool=default_pool()[:1], arm="kuka"))
