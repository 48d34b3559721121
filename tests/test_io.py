"""Atomic writes and image/JSON reading with one-line errors."""

import os

import numpy as np
import pytest

from monitorgen.errors import MonitorgenError
from monitorgen.io import atomic_write_bytes, read_image, read_json, write_image, write_json


def test_atomic_write_leaves_no_temporary_file_and_readable_mode(tmp_path):
    target = tmp_path / "sub" / "a.bin"
    atomic_write_bytes(target, b"hello")
    assert target.read_bytes() == b"hello"
    assert [p.name for p in target.parent.iterdir()] == ["a.bin"]
    assert os.stat(target).st_mode & 0o044  # group/other may read, as with a plain open()


def test_failed_write_keeps_the_old_file(tmp_path):
    target = tmp_path / "a.json"
    write_json(target, {"v": 1})

    with pytest.raises(TypeError):
        atomic_write_bytes(target, "not bytes")  # fails inside the write, after the temporary file exists
    assert read_json(target) == {"v": 1}
    assert len(list(tmp_path.iterdir())) == 1


def test_image_round_trip_keeps_rgb_order(tmp_path):
    img = np.zeros((4, 5, 3), np.uint8)
    img[..., 0] = 200  # red
    write_image(tmp_path / "r.png", img)
    np.testing.assert_array_equal(read_image(tmp_path / "r.png"), img)
    depth = (np.arange(20, dtype=np.uint16) * 3000).reshape(4, 5)
    write_image(tmp_path / "d.png", depth)
    np.testing.assert_array_equal(read_image(tmp_path / "d.png", unchanged=True), depth)


def test_missing_and_corrupt_files_name_the_file(tmp_path):
    with pytest.raises(MonitorgenError, match="not found"):
        read_image(tmp_path / "nope.png")
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"\x89PNG garbage")
    with pytest.raises(MonitorgenError, match="bad.png: not a readable image"):
        read_image(bad)
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(MonitorgenError, match="bad.json: not valid JSON"):
        read_json(tmp_path / "bad.json")
