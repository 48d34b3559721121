"""monitorgen.scene.drop: physics drops that come to rest (meshes and primitives), the settled pose in the
capture's records, and a drop that cannot settle as one line naming the object."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from click.testing import CliRunner

from monitorgen.cli import main
from monitorgen.errors import MonitorgenError
from monitorgen.geometry import quat_matrix, quat_multiply
from monitorgen.io import read_json
from monitorgen.scene import drop
from monitorgen.scene.objectset import load_object_set

from objects_toml import QUAT_Y, geom, header, model

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "objects" / "clinic.toml"

SET = (header(dict(bottle={}, block={}), dict(plastic=dict(rgba=[0.8, 0.9, 1.0, 0.5])))
       + model("round_bottle", "bottle",
               geom(name="body", kind="cylinder", size=[0.02, 0.05], quat=QUAT_Y, material="plastic"),
               geom(name="cap", kind="capsule", size=[0.008, 0.006], pos=[0.058, 0.0, 0.0], quat=QUAT_Y,
                    material="plastic"),
               rest=dict(drop=True, tries=4))
       + model("block", "block",
               geom(name="cube", kind="box", size=[0.02, 0.02, 0.01], pos=[0.0, 0.0, 0.01], material="plastic")))


def _still(asset, rest, seconds: float = 0.5) -> float:
    """How far (m) any point of ``asset`` moves when simulated on from its rest pose (the drop's own physics)."""
    model = drop.drop_model(asset)
    data = mujoco.MjData(model)
    data.qpos[:3] = (0.0, 0.0, rest.lift)
    data.qpos[3:7] = rest.quat
    lo, hi = asset.bounds()
    radius = float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))))
    for _ in range(int(seconds / drop.TIMESTEP)):
        mujoco.mj_step(model, data)
    angle = 2 * np.arccos(min(1.0, abs(float(np.dot(data.qpos[3:7], rest.quat)))))
    return float(np.linalg.norm(data.qpos[:3] - [0.0, 0.0, rest.lift]) + radius * angle)


def test_the_example_syringe_and_drip_chamber_rest_by_physics_on_the_screen():
    """The example's mesh syringe and drip chamber (convex hulls of OBJ groups and STL files) settle in all 8
    drops: each rest stays put when simulated on, and the object lies on the screen (lowest point at z = 0)."""
    objects = load_object_set(EXAMPLE)
    for name in ("syringe_10ml", "drip_chamber_adult"):
        asset = objects.model(name)
        assert asset.rest == "drop" and len(asset.rests) == 8
        for i, rest in enumerate(asset.rests):
            assert _still(asset, rest) < 1e-3, (name, i)
            lowest = asset.bounds(quat_matrix(rest.quat))[0][2] + rest.lift
            assert abs(lowest) < 2e-5, (name, i, lowest)  # its lowest vertex on the screen
        # the drip chamber lies on its side (its long axis x level), at any roll about it
        if name == "drip_chamber_adult":
            for rest in asset.rests:
                assert abs((quat_matrix(rest.quat) @ [1.0, 0.0, 0.0])[2]) < 0.05


def test_a_round_primitive_stops_rolling_and_lies_level_or_stands(tmp_path):
    """A cylinder with a capsule cap (an exact circle in MuJoCo rolls on for ever) settles in every drop, its
    axis level (lying) or vertical (standing), and stays so."""
    path = tmp_path / "lab.toml"
    path.write_text(SET)
    bottle = load_object_set(path).model("round_bottle")
    assert len(bottle.rests) == 4
    for rest in bottle.rests:
        axis_z = abs((quat_matrix(rest.quat) @ [1.0, 0.0, 0.0])[2])
        assert axis_z < 0.05 or axis_z > 0.999, axis_z
        assert _still(bottle, rest) < 1e-3


def test_a_capture_records_the_settled_pose(tmp_path):
    from conftest import make_tiny_capture

    from monitorgen.config import SceneConfig

    path = tmp_path / "lab.toml"
    path.write_text(SET)
    bottle = load_object_set(path).model("round_bottle")
    scene = SceneConfig(objects_set=str(path), objects=(2, 2), placement_half_extent=(0.06, 0.05))
    out = make_tiny_capture(tmp_path / "cap", clean=True, size=64, poses=1, textures=0, scene=scene)
    rec = {o["asset"]: o for o in read_json(out / "manifest.json")["poses"][0]["objects"]}
    b, block = rec["round_bottle"], rec["block"]
    rest = bottle.rests[b["rest"]]
    yaw = (np.cos(b["yaw"] / 2), 0.0, 0.0, np.sin(b["yaw"] / 2))
    np.testing.assert_allclose(b["quat_wxyz"], quat_multiply(yaw, rest.quat), atol=1e-12)
    assert b["position"][2] - block["position"][2] == pytest.approx(rest.lift)  # the block lies as modelled


def test_a_drop_that_does_not_settle_in_time_is_one_line_naming_the_object(tmp_path):
    path = tmp_path / "lab.toml"
    path.write_text(SET.replace("tries = 4 }", "tries = 4, seconds = 0.1 }"))
    with pytest.raises(MonitorgenError) as e:
        load_object_set(path)
    text = str(e.value)
    assert "\n" not in text and "model 'round_bottle': drop 1 of 4 did not settle within 0.1 s" in text, text
    res = CliRunner().invoke(main, ["objects", str(path)])
    assert res.exit_code == 2 and res.output.count("\n") == 1 and "did not settle" in res.output
