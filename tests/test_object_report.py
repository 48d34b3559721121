"""monitorgen objects FILE [--sheet]: an object set checked, described and rendered on the monitor with its
exact labels (real MuJoCo renders at 64 px)."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from monitorgen import object_report
from monitorgen.cli import main
from monitorgen.io import read_image
from monitorgen.object_report import SheetConfig, describe, render_sheet, sheet_models
from monitorgen.scene.objectset import load_object_set

from objects_toml import geom, header, model

SET = (header(dict(flask=dict(parts=["body", "stopper"]), block={}),
              dict(glass=dict(rgba=[0.85, 0.9, 1.0, 0.35]), rubber=dict(rgba=[0.9, 0.2, 0.1, 1.0])), name="lab")
       + model("flask_small", "flask",
               geom(name="body", kind="cylinder", size=[0.02, 0.03], pos=[0.0, 0.0, 0.03], material="glass",
                    part="body", film=True),
               geom(name="stopper", kind="cylinder", size=[0.01, 0.008], pos=[0.0, 0.0, 0.068], material="rubber",
                    part="stopper"),
               rest=dict(faces=["+z", "+x"]))
       + model("block", "block",
               geom(name="cube", kind="box", size=[0.03, 0.02, 0.01], pos=[0.0, 0.0, 0.01], material="rubber")))

UNSEEN = model("block_tall", "block",
               geom(name="cube", kind="box", size=[0.02, 0.02, 0.02], pos=[0.0, 0.0, 0.02], material="rubber"),
               split="test", copies=2)


@pytest.fixture
def lab(tmp_path):
    path = tmp_path / "lab.toml"
    path.write_text(SET)
    return path


def test_objects_prints_the_taxonomy_models_rests_and_sizes(lab):
    lab.write_text(SET + UNSEEN)
    res = CliRunner().invoke(main, ["objects", str(lab)])
    assert res.exit_code == 0, res.output
    out = res.output
    # ids: void 0, table 1, then the things; parts numbered globally from 1
    assert "  1 table (stuff)" in out and "  2 flask (thing): parts 1 body, 2 stopper" in out
    assert "  3 block (thing): no parts" in out
    assert "flask_small: flask, train, copies 1, rest 2 stated faces" in out
    assert "models (2 train, 1 test; a capture's pool has 2 slots)" in out
    assert "block_tall: block, test, copies 2, rest as modelled" in out
    assert "size 40.0 x 40.0 x 76.0 mm" in out  # the flask's box, object frame
    # standing on its -x side (+x up): 76 mm long on the screen, its axis 20 mm up
    assert "footprint 152.0 x 40.0 mm, origin 20.0 mm and top 40.0 mm above the screen" in out
    assert "stopper: cylinder size 10.0 8.0 mm; rubber (alpha 1.00); part 2 stopper" in out
    assert "body: cylinder size 20.0 30.0 mm; glass (alpha 0.35); part 1 body; film" in out


def test_a_bad_object_set_is_one_line_exit_2_and_no_sheet(lab, tmp_path):
    lab.write_text(SET.replace('part = "stopper"', 'part = "cork"'))
    sheet = tmp_path / "sheet.png"
    res = CliRunner().invoke(main, ["objects", str(lab), "--sheet", str(sheet), "--size", "64"])
    assert res.exit_code == 2
    assert res.output.count("\n") == 1 and res.output.startswith("Error: ") and "unknown part 'cork'" in res.output
    assert str(lab) in res.output and not sheet.exists()


def test_the_sheet_renders_each_model_with_its_exact_class_and_parts(lab, tmp_path, monkeypatch):
    """Two models at 64 px: a row of six tiles each; every part of the flask is in its ground truth, the block
    (no parts) has its class and part 0 only, and the frames show the monitor blue, black and textured."""
    rendered = []

    def render_and_keep(objects, cfg):
        assert cfg == SheetConfig(size=64)
        rendered.extend(render_sheet(objects, cfg))
        return rendered

    monkeypatch.setattr(object_report, "render_sheet", render_and_keep)
    sheet = tmp_path / "sheet.png"
    res = CliRunner().invoke(main, ["objects", str(lab), "--sheet", str(sheet), "--size", "64"])
    assert res.exit_code == 0, res.output
    assert f"{sheet}: 2 models" in res.output
    image = read_image(sheet)
    assert image.shape == (2 * (240 + 22), 6 * 240, 3)  # tiles drawn at least 240 px wide

    objects = load_object_set(lab)
    assert [m.name for m in sheet_models(objects)] == ["flask_small", "block"]
    flask, block = rendered
    tax = objects.taxonomy
    assert flask.part_pixels["body"] > 20 and flask.part_pixels["stopper"] > 5, flask.part_pixels
    assert set(np.unique(flask.ground_truth.part)) == {0, 1, 2}
    assert set(np.unique(flask.ground_truth.semantic)) == {tax.class_id("table"), tax.class_id("flask")}
    assert block.part_pixels == {} and block.class_pixels > 50
    assert set(np.unique(block.ground_truth.part)) == {0}
    blue, black = flask.frames["blue"], flask.frames["black"]
    screen = flask.ground_truth.semantic == tax.class_id("table")
    assert blue[screen][:, 2].mean() > 200 and blue[screen][:, 0].mean() < 40  # the screen shows blue
    assert black[screen].mean() < 30
    textured = next(v for k, v in flask.frames.items() if k.startswith("texture "))
    assert textured[screen].std() > 5  # a pattern, not a flat colour
    assert f"flask_small (train): flask {flask.class_pixels} px; body {flask.part_pixels['body']}" in res.output


def test_describe_names_the_families_nominal_designs():
    lines = describe(load_object_set("families"))
    assert any(line.startswith("  family bottle_family:") for line in lines)
    assert any(line.startswith("  bottle_family: bottle, train, copies 2") for line in lines)
