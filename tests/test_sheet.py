"""Contact sheets lay tiles out in a grid and keep each image's aspect."""

import numpy as np
import pytest

from monitorgen.sheet import contact_sheet


def test_grid_size_and_tile_placement():
    red = np.zeros((50, 100, 3), np.uint8)
    red[..., 0] = 255
    sheet = contact_sheet([("a", red), ("b", red), ("c", np.zeros((30, 30), np.uint8))], columns=2, tile=64,
                          title_height=10)
    assert sheet.shape == (2 * 74, 128, 3)
    # the wide image fills the tile's width, centred vertically: red in the middle row, grey above it
    assert tuple(sheet[10 + 32, 32]) == (255, 0, 0)
    assert tuple(sheet[10 + 2, 32]) == (32, 32, 32)
    with pytest.raises(ValueError):
        contact_sheet([])
