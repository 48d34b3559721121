"""``monitorgen preview``: a contact sheet of a real dataset."""

from __future__ import annotations

from click.testing import CliRunner

from monitorgen.cli import main
from monitorgen.io import read_image


def test_sheet_has_one_row_of_five_tiles_per_pose(tiny_dataset, tmp_path):
    out = tmp_path / "sheet.png"
    result = CliRunner().invoke(main, ["preview", str(tiny_dataset), "--out", str(out), "--images", "2"])
    assert result.exit_code == 0, result.output
    sheet = read_image(out)
    tile, title = 240, 22
    assert sheet.shape == (2 * (tile + title), 5 * tile, 3)
    # The overlays differ from the image itself (labels are drawn), the matte tile is grey-level.
    row = sheet[title : title + tile]
    image, classes = row[:, :tile].astype(int), row[:, tile : 2 * tile].astype(int)
    assert abs(image - classes).mean() > 1.0
    matte = row[:, 4 * tile :]
    assert (matte[..., 0] == matte[..., 1]).all()


def test_preview_errors(tiny_dataset, tmp_path):
    r = CliRunner().invoke(main, ["preview", str(tmp_path), "--out", str(tmp_path / "s.png")])
    assert r.exit_code == 2 and "dataset.json" in r.output
    r = CliRunner().invoke(main, ["preview", str(tiny_dataset), "--out", str(tmp_path / "s.gif")])
    assert r.exit_code == 2 and ".png" in r.output
