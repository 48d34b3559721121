"""monitorgen.config, the capture configs (tests/test_config.py is model.config's): defaults that make
sense, validation one-liners, arguments that round-trip JSON."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from monitorgen.config import CaptureConfig, SceneConfig, ViewpointConfig
from monitorgen.errors import MonitorgenError
from monitorgen.realism import RealismConfig


def test_defaults_validate_and_arguments_survive_json(tmp_path):
    cfg = CaptureConfig(out=tmp_path / "out", texture_dir=tmp_path)
    cfg.validate()
    args = cfg.arguments()
    assert json.loads(json.dumps(args)) == args
    assert args["texture_dir"] == str(tmp_path.resolve()) and args["clean"] is False
    assert args["viewpoints"]["distance"] == list(ViewpointConfig().distance)


def test_every_byte_relevant_setting_changes_the_arguments(tmp_path):
    base = CaptureConfig(out=tmp_path)
    variants = [
        dataclasses.replace(base, seed=1),
        dataclasses.replace(base, size=256),
        dataclasses.replace(base, textures=1),
        dataclasses.replace(base, poses=3),
        dataclasses.replace(base, realism=RealismConfig(enabled=False)),
        dataclasses.replace(base, scene=SceneConfig(overlap=True)),
        dataclasses.replace(base, scene=SceneConfig(shadows=False)),
        dataclasses.replace(base, viewpoints=ViewpointConfig(elevation=(70.0, 90.0))),
    ]
    for v in variants:
        assert v.arguments() != base.arguments()
    # The progress bar does not change the bytes, so it is not an argument.
    assert dataclasses.replace(base, progress=False).arguments() == base.arguments()


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(size=0), "--size"),
        (dict(size=5000), "--size"),
        (dict(poses=0), "--poses"),
        (dict(textures=-2), "--textures"),
        (dict(seed=-1), "--seed"),
        (dict(viewpoints=ViewpointConfig(distance=(0.5, 0.4))), "distance"),
        (dict(viewpoints=ViewpointConfig(elevation=(0.0, 80.0))), "elevation"),
        (dict(viewpoints=ViewpointConfig(azimuth=(90.0, -90.0))), "azimuth"),
        (dict(viewpoints=ViewpointConfig(roll_jitter=-1.0)), "roll"),
        (dict(scene=SceneConfig(objects=(3, 2))), "objects"),
        (dict(scene=SceneConfig(arm="ikea")), "arm"),
    ],
)
def test_bad_values_raise_one_line(tmp_path, change, message):
    with pytest.raises(MonitorgenError, match=message) as info:
        dataclasses.replace(CaptureConfig(out=tmp_path / "out"), **change).validate()
    assert "\n" not in str(info.value)


def test_out_that_is_a_file_is_refused(tmp_path):
    f = tmp_path / "f"
    f.write_text("")
    with pytest.raises(MonitorgenError, match="not a directory"):
        CaptureConfig(out=Path(f)).validate()
