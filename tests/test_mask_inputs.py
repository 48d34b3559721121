"""``monitorgen mask`` on captures written by another tool: every manifest field the mask reads is checked
the same way (a pose with a bad frame, camera or id field is skipped with a one-line reason, or with
``--strict`` stops the run: exit 2, nothing written; a bad object record stops every run the same way), and a
run that labels nothing fails naming the first reason."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from monitorgen.cli import main
from monitorgen.formats.manifest import pose_problem
from monitorgen.io import read_json, write_json


def _edit_manifest(cap, edit):
    manifest = read_json(cap / "manifest.json")
    edit(manifest["poses"])
    write_json(cap / "manifest.json", manifest)
    return manifest


def _mask(cap, out, *extra):
    return CliRunner().invoke(main, ["mask", str(cap), "--out", str(out), "--no-quality", *extra])


def _one_error_line(result) -> str:
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    last = result.output.strip().splitlines()[-1]
    assert last.startswith("Error: ") and len(last) < 300
    return last


# (edit of the first pose record, what the reason must name)
FAULTS = {
    "no_id": (lambda p: p.pop("id"), "'id'"),
    "id_not_a_name": (lambda p: p.update(id="../x"), "'id'"),
    "no_camera": (lambda p: p.pop("camera"), "'camera'"),
    "camera_without_K": (lambda p: p["camera"].pop("K"), "'K'"),
    "K_wrong_shape": (lambda p: p["camera"].update(K=[[1, 0], [0, 1]]), "'K'"),
    "pose_matrix_not_numbers": (lambda p: p["camera"].update(world_T_camera="eye"), "'world_T_camera'"),
    "width_not_integer": (lambda p: p["camera"].update(width=12.5), "'width'"),
    "no_textured": (lambda p: p.update(textured=[]), "'textured'"),
    "no_blue": (lambda p: p.pop("blue"), "'blue'"),
}
# What a pose holds (its object records): one wrong stops every run, nothing written.
OBJECT_FAULTS = {
    "no_objects": (lambda p: p.pop("objects"), "'objects'"),
    "object_without_pose": (lambda p: p["objects"][0].pop("quat_wxyz"), "'quat_wxyz'"),
    "object_unknown_class": (lambda p: p["objects"][0].update(class_id=9), "'class_id'"),
    "object_instance_0": (lambda p: p["objects"][0].update(instance=0), "'instance'"),
    "object_short_position": (lambda p: p["objects"][0].update(position=[0.0, 0.0]), "'position'"),
}


@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_a_bad_field_skips_its_pose_with_one_line_or_stops_a_strict_run(fault, tiny_capture, copy_capture,
                                                                          tmp_path):
    edit, named = FAULTS[fault]
    cap = copy_capture(tiny_capture)
    _edit_manifest(cap, lambda poses: edit(poses[0]))
    pose0 = read_json(cap / "manifest.json")["poses"][0]
    assert named in pose_problem(pose0, 0)

    result = _mask(cap, tmp_path / "ds")
    assert result.exit_code == 0, result.output
    assert "Traceback" not in result.output
    meta = read_json(tmp_path / "ds" / "dataset.json")
    assert len(meta["skipped"]) == 1 and named in meta["skipped"][0]["reason"]
    assert len(meta["poses"]) == 1  # the other pose is labelled

    last = _one_error_line(_mask(cap, tmp_path / "strict", "--strict"))
    assert named in last
    assert not (tmp_path / "strict").exists()  # nothing written


@pytest.mark.parametrize("fault", sorted(OBJECT_FAULTS))
def test_a_bad_object_record_stops_the_run_with_one_line_and_nothing_written(fault, tiny_capture, copy_capture,
                                                                            tmp_path):
    edit, named = OBJECT_FAULTS[fault]
    cap = copy_capture(tiny_capture)
    _edit_manifest(cap, lambda poses: edit(poses[1]))  # the second pose: the first is fine
    assert named in pose_problem(read_json(cap / "manifest.json")["poses"][1], 1)
    for extra in ((), ("--strict",), ("--workers", "2")):
        last = _one_error_line(_mask(cap, tmp_path / "ds", *extra))
        assert named in last and "pose_00001" in last and "manifest.json" in last
        assert not (tmp_path / "ds").exists()


def test_a_run_that_labels_nothing_fails_naming_the_first_reason_and_writes_nothing(tiny_capture, copy_capture,
                                                                                     tmp_path):
    cap = copy_capture(tiny_capture)
    _edit_manifest(cap, lambda poses: [p.pop("camera") for p in poses])
    last = _one_error_line(_mask(cap, tmp_path / "ds"))
    assert "no pose labelled" in last and "2 skipped" in last and "'camera'" in last
    assert not (tmp_path / "ds").exists()


def test_a_manifest_without_poses_is_a_failure(tiny_capture, copy_capture, tmp_path):
    cap = copy_capture(tiny_capture)
    _edit_manifest(cap, lambda poses: poses.clear())
    last = _one_error_line(_mask(cap, tmp_path / "ds"))
    assert "no pose labelled" in last and "lists no poses" in last
    assert not (tmp_path / "ds").exists()


def test_a_repeated_id_is_skipped_not_overwritten(tiny_capture, copy_capture, tmp_path):
    cap = copy_capture(tiny_capture)
    _edit_manifest(cap, lambda poses: poses[1].update(id=poses[0]["id"]))
    result = _mask(cap, tmp_path / "ds")
    assert result.exit_code == 0, result.output
    meta = read_json(tmp_path / "ds" / "dataset.json")
    assert len(meta["poses"]) == 1 and "repeats" in meta["skipped"][0]["reason"]


def test_a_camera_that_does_not_match_its_frames_is_skipped(tiny_capture, copy_capture, tmp_path):
    cap = copy_capture(tiny_capture)
    _edit_manifest(cap, lambda poses: poses[0]["camera"].update(width=64))
    meta_result = _mask(cap, tmp_path / "ds")
    assert meta_result.exit_code == 0, meta_result.output
    meta = read_json(tmp_path / "ds" / "dataset.json")
    assert len(meta["skipped"]) == 1 and "camera is 64x128" in meta["skipped"][0]["reason"]


def test_every_field_the_mask_reads_is_present_in_a_monitorgen_capture(tiny_capture):
    for i, pose in enumerate(read_json(tiny_capture / "manifest.json")["poses"]):
        assert pose_problem(pose, i) is None
