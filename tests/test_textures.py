"""Behaviour of monitorgen.textures: the 47 generated families and the folder source."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from monitorgen.errors import MonitorgenError
from monitorgen.io import read_image, write_image
from monitorgen.textures import (
    DTD_CATEGORIES,
    FolderTextures,
    GeneratedTextures,
    fit_texture,
    generate_texture,
    texture_source,
)
from monitorgen.textures.__main__ import main as texture_sheet


def _grey(img: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)


def _orientation_concentration(img: np.ndarray) -> float:
    """Share of the (windowed) power spectrum in the strongest of 18 orientation sectors."""
    g = _grey(img).astype(np.float32)
    g -= g.mean()
    g *= np.outer(np.hanning(g.shape[0]), np.hanning(g.shape[1])).astype(np.float32)
    power = np.abs(np.fft.fftshift(np.fft.fft2(g))) ** 2
    h, w = power.shape
    y, x = np.mgrid[:h, :w]
    y, x = y - h // 2, x - w // 2
    keep = np.hypot(x, y) > 2
    hist, _ = np.histogram(np.mod(np.arctan2(y, x), np.pi)[keep], bins=18, range=(0, np.pi), weights=power[keep])
    return float(hist.max() / hist.sum())


def _uniform_blobs(img: np.ndarray) -> int:
    """Compact blobs (either polarity after Otsu) of about the same area as their median, not on the border."""
    g = _grey(img)
    best = 0
    for flag in (cv2.THRESH_BINARY, cv2.THRESH_BINARY_INV):
        _, binary = cv2.threshold(g, 0, 255, flag + cv2.THRESH_OTSU)
        _, _, stats, _ = cv2.connectedComponentsWithStats(binary)
        x, y, w, h, area = stats[1:].T
        fill = area / (w * h)
        inner = (x > 0) & (y > 0) & (x + w < g.shape[1]) & (y + h < g.shape[0])
        areas = area[(fill > 0.6) & (fill < 0.95) & (area >= 6) & inner]
        if len(areas):
            med = np.median(areas)
            best = max(best, int((np.abs(areas - med) < 0.25 * med).sum()))
    return best


def test_there_are_47_dtd_categories():
    assert len(DTD_CATEGORIES) == 47 == len(set(DTD_CATEGORIES))
    assert {"striped", "polka-dotted", "honeycombed", "zigzagged"} <= set(DTD_CATEGORIES)


@pytest.mark.parametrize("category", DTD_CATEGORIES)
def test_every_category_gives_a_valid_varied_image(category):
    img = generate_texture(category, 72, np.random.default_rng(3))
    assert img.shape == (72, 72, 3) and img.dtype == np.uint8
    assert float(img.astype(np.float32).std()) > 2.0  # a pattern, not a flat fill


def test_same_seed_same_pixels_other_seed_other_pixels():
    for category in ("marbled", "woven", "paisley", "cracked"):
        a = generate_texture(category, 96, np.random.default_rng(11))
        b = generate_texture(category, 96, np.random.default_rng(11))
        c = generate_texture(category, 96, np.random.default_rng(12))
        assert np.array_equal(a, b)
        assert np.abs(a.astype(int) - c.astype(int)).mean() > 3


def test_unknown_category_and_tiny_size_are_rejected():
    with pytest.raises(ValueError, match="unknown texture category"):
        generate_texture("plaid", 64, np.random.default_rng(0))
    with pytest.raises(ValueError):
        generate_texture("striped", 4, np.random.default_rng(0))


def test_striped_is_oriented_and_blotchy_is_not():
    striped = [_orientation_concentration(generate_texture("striped", 128, np.random.default_rng(s))) for s in range(5)]
    blotchy = [_orientation_concentration(generate_texture("blotchy", 128, np.random.default_rng(s))) for s in range(5)]
    marbled = [_orientation_concentration(generate_texture("marbled", 128, np.random.default_rng(s))) for s in range(5)]
    assert min(striped) > max(blotchy)
    assert np.mean(striped) > 2.5 * max(np.mean(blotchy), np.mean(marbled))


def test_dotted_families_are_made_of_equal_blobs():
    def total(category):
        return sum(_uniform_blobs(generate_texture(category, 256, np.random.default_rng(s))) for s in range(4))

    others = max(total(c) for c in ("striped", "lined", "blotchy", "marbled"))
    assert total("dotted") >= max(20, 3 * others)
    assert total("polka-dotted") >= max(20, 3 * others)


def test_palettes_include_blue_and_dark_textures():
    """The hard cases for blue/black segmentation must occur often enough."""
    blue = dark = 0
    for s in range(60):
        img = generate_texture("blotchy", 48, np.random.default_rng(s)).reshape(-1, 3).astype(float)
        r, g, b = img.mean(0)
        blue += b > r + 30 and b > g + 10
        dark += img.mean() < 50
    assert blue >= 6 and dark >= 4


def test_generated_source_names_reproduce_their_texture():
    source = texture_source(None, 64)
    assert isinstance(source, GeneratedTextures)
    name, img = source.sample(np.random.default_rng(5))
    kind, category, seed = name.split(":")
    assert kind == "generated" and category in DTD_CATEGORIES and seed.startswith("seed=")
    again = generate_texture(category, 64, np.random.default_rng(int(seed.removeprefix("seed="))))
    assert img.shape == (64, 64, 3) and np.array_equal(img, again)


def test_fit_texture_centre_crops_then_resizes():
    img = np.zeros((40, 120, 3), np.uint8)
    img[:, 40:80] = 200  # the centre square is bright, the sides dark
    out = fit_texture(img, 20)
    assert out.shape == (20, 20, 3)
    assert out.min() == 200


def _write_folder(root):
    rng = np.random.default_rng(0)
    (root / "banded").mkdir(parents=True)
    (root / "dotted").mkdir()
    write_image(root / "banded" / "a.jpg", rng.integers(0, 255, (50, 80, 3), dtype=np.uint8))
    write_image(root / "banded" / "b.png", np.full((30, 30, 3), 90, np.uint8))
    write_image(root / "dotted" / "c.png", np.full((64, 64, 3), 170, np.uint8))
    (root / "notes.txt").write_text("not an image")
    (root / "banded" / "._a.jpg").write_bytes(b"macOS resource fork, not an image")  # hidden: ignored
    (root / ".thumbnails").mkdir()
    (root / ".thumbnails" / "x.png").write_bytes(b"junk")


def test_folder_source_reads_images_recursively_in_sorted_order(tmp_path):
    _write_folder(tmp_path)
    source = texture_source(tmp_path, 32)
    assert isinstance(source, FolderTextures) and len(source) == 3
    assert [p.name for p in source.files] == ["a.jpg", "b.png", "c.png"]
    names = set()
    for s in range(12):
        name, img = source.sample(np.random.default_rng(s))
        assert img.shape == (32, 32, 3) and img.dtype == np.uint8
        names.add(name)
        if name == "dir:dotted/c.png":
            assert abs(int(img.mean()) - 170) <= 1
    assert names == {"dir:banded/a.jpg", "dir:banded/b.png", "dir:dotted/c.png"}
    assert source.sample(np.random.default_rng(7))[0] == FolderTextures(tmp_path, 32).sample(np.random.default_rng(7))[0]


def test_bad_texture_folders_raise_one_line_errors_naming_the_path(tmp_path):
    missing = tmp_path / "nope"
    with pytest.raises(MonitorgenError, match="does not exist") as e:
        FolderTextures(missing)
    assert str(missing) in str(e.value)

    a_file = tmp_path / "file.png"
    a_file.write_bytes(b"x")
    with pytest.raises(MonitorgenError, match="not a directory"):
        FolderTextures(a_file)

    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "readme.md").write_text("no images here")
    with pytest.raises(MonitorgenError, match="no images"):
        FolderTextures(empty)

    broken = tmp_path / "broken"
    _write_folder(broken)
    bad = broken / "dotted" / "zz_bad.jpg"
    bad.write_bytes(b"this is not a jpeg at all")
    with pytest.raises(MonitorgenError, match="not a readable image") as e:
        FolderTextures(broken)
    assert str(bad) in str(e.value) and "\n" not in str(e.value)


def test_truncated_image_with_a_valid_header_fails_when_drawn(tmp_path):
    write_image(tmp_path / "ok.png", np.full((8, 8, 3), 10, np.uint8))
    (tmp_path / "trunc.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 10)
    source = FolderTextures(tmp_path, 16)  # the header check passes
    with pytest.raises(MonitorgenError, match="trunc.png"):
        for s in range(20):
            source.sample(np.random.default_rng(s))


def test_odd_sizes_work_for_every_family():
    for category in DTD_CATEGORIES:
        assert generate_texture(category, 17, np.random.default_rng(0)).shape == (17, 17, 3)


def test_contact_sheet_command_writes_all_families(tmp_path):
    out = tmp_path / "sheet.png"
    assert texture_sheet(["--out", str(out), "--size", "24"]) == 0
    sheet = read_image(out)
    assert sheet.shape[1] == 8 * 200 and sheet.shape[0] == 6 * (200 + 22)  # 47 tiles: 8 columns, 6 rows
