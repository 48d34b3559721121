"""`monitorgen grasp` end to end: bad inputs (one line, exit 2, nothing written), a trial without a seal
retries, and a killed run resumes losing at most the pose in flight."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from monitorgen.cli import main

SMALL = ["--scene", "single", "--perception", "oracle", "--size", "96", "--no-gif"]


def _fails(args: list[str], out: Path, words: str) -> None:
    result = CliRunner().invoke(main, ["grasp", "--out", str(out), *args])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ") and words in lines[0], result.output
    assert not out.exists() or out.is_file()


def test_no_checkpoint_with_no_train(tmp_path):
    _fails(["--checkpoint", str(tmp_path / "none.pt"), "--no-train"], tmp_path / "out", "checkpoint not found")


def test_zero_poses(tmp_path):
    _fails(["--poses", "0", *SMALL], tmp_path / "out", "--poses")


def test_checkpoint_of_another_architecture(tmp_path):
    import torch
    import torchvision

    foreign = tmp_path / "resnet18.pt"
    torch.save(torchvision.models.resnet18(num_classes=2).state_dict(), foreign)
    _fails(["--checkpoint", str(foreign), "--no-train"], tmp_path / "out", "not an EfficientPPS checkpoint")


def test_output_path_is_a_file(tmp_path):
    out = tmp_path / "taken"
    out.write_text("not a folder")
    _fails(SMALL, out, "not a directory")
    assert out.read_text() == "not a folder"


def test_no_seal_seen_is_a_clear_result_and_a_retry():
    from monitorgen.grasp.perceive import OraclePerception
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.scene import GraspSceneConfig, build_grasp_scene
    from monitorgen.grasp.trial import PoseRunner
    from monitorgen.labels import NO_PART, SEAL, LabelMap
    from monitorgen.realism import RealismConfig
    from monitorgen.render import CameraRenderer

    class SealBlindOnce(OraclePerception):
        calls = 0

        def __call__(self, view):
            truth = super().__call__(view)
            self.calls += 1
            if self.calls > 1:
                return truth
            return LabelMap(truth.semantic, truth.instance, np.where(truth.part == SEAL, NO_PART, truth.part))

    scene = build_grasp_scene(GraspSceneConfig(image_size=128))
    with CameraRenderer(scene.model, 128, 128) as renderer:
        record, _ = PoseRunner(scene, renderer, SealBlindOnce(), RealismConfig()).run(
            BagPose(-0.02, 0.04, 0.9, True), np.random.default_rng(3))
    first, second = record["trial_log"]
    assert first["outcome"] == "no seal seen" and "grasp_point" not in first
    assert second["outcome"] == "held" and record["success"] and record["trials"] == 2


def test_a_killed_run_resumes(tmp_path):
    out = tmp_path / "grasp"
    args = [sys.executable, "-m", "monitorgen.cli", "grasp", "--out", str(out), "--poses", "3", "--seed", "5", *SMALL]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    first = out / "oracle" / "scene_00.json"
    deadline = time.monotonic() + 60
    while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert first.is_file()
    kept = first.read_bytes()
    done = CliRunner().invoke(main, ["grasp", "--out", str(out), "--poses", "3", "--seed", "5", *SMALL])
    assert done.exit_code == 0, done.output
    assert first.read_bytes() == kept  # the finished pose was not run again
    report = json.loads((out / "grasp_report.json").read_text())
    scenes = report["runs"]["oracle"]["scenes"]
    assert [s["index"] for s in scenes] == [0, 1, 2] and report["seed"] == 5
    assert all(s["picks"][0]["success"] for s in scenes)
    # another seed into the same folder is refused, nothing changed
    other = CliRunner().invoke(main, ["grasp", "--out", str(out), "--poses", "3", "--seed", "6", *SMALL])
    assert other.exit_code == 2 and "other arguments" in other.output


def test_a_lift_by_the_seal_end_is_not_a_success():
    """A perception that puts the seal on the lug sends the pinch to the seal end: the cap is pinched and the
    bag lifted, but not by its lug, so each trial fails as such."""
    import cv2

    from monitorgen.grasp.perceive import OraclePerception, project
    from monitorgen.grasp.bag import BagPose
    from monitorgen.grasp.report import WRONG_END, failure_class
    from monitorgen.grasp.scene import GraspSceneConfig, build_grasp_scene
    from monitorgen.grasp.trial import NOT_BY_LUG, PoseRunner
    from monitorgen.labels import OTHER, SEAL, TRANSFUSION_BAG, LabelMap
    from monitorgen.realism import RealismConfig
    from monitorgen.render import CameraRenderer

    scene = build_grasp_scene(GraspSceneConfig(image_size=128))

    class SealOnTheLug(OraclePerception):
        def __call__(self, view):
            truth = super().__call__(view)
            u, v = project(scene.lug_position(runner.data)[None], view.K, view.world_T_camera)[0]
            disc = np.zeros(truth.part.shape, np.uint8)
            cv2.circle(disc, (int(round(u)), int(round(v))), 5, 1, -1)
            part = np.where(truth.part == SEAL, OTHER, truth.part)
            part[(disc > 0) & (truth.semantic == TRANSFUSION_BAG)] = SEAL
            return LabelMap(truth.semantic, truth.instance, part)

    with CameraRenderer(scene.model, 128, 128) as renderer:
        runner = PoseRunner(scene, renderer, SealOnTheLug(), RealismConfig())
        record, _ = runner.run(BagPose(0.0, 0.05, 0.8, True), np.random.default_rng(0))
    assert not record["success"] and record["trials"] == 3
    first = record["trial_log"][0]
    assert first["outcome"] == NOT_BY_LUG and first["contacts"] == [True, True] and not first["held_by_lug"]
    assert first["seal_error_mm"] < first["grasp_error_mm"] and failure_class(first) == WRONG_END  # by cause
    # later trials look at the dropped bag from new views: a pinch, where there is one, is never at the lug
    assert all(not t.get("held_by_lug", False) for t in record["trial_log"])
