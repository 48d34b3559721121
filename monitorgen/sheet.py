"""Contact sheets: a grid of titled image tiles, for looking at captures, datasets and predictions.

Pure numpy/OpenCV; knows nothing about where the images come from.
"""

from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np


def _fit(image: np.ndarray, tile: int) -> np.ndarray:
    """Scale an RGB (or gray) image to fit a tile x tile square, centred on dark grey."""
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    h, w = image.shape[:2]
    s = tile / max(h, w)
    resized = cv2.resize(image, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA)
    out = np.full((tile, tile, 3), 32, np.uint8)
    y, x = (tile - resized.shape[0]) // 2, (tile - resized.shape[1]) // 2
    out[y : y + resized.shape[0], x : x + resized.shape[1]] = resized
    return out


def contact_sheet(
    tiles: Sequence[tuple[str, np.ndarray]], columns: int = 4, tile: int = 240, title_height: int = 22
) -> np.ndarray:
    """Lay out ``(title, RGB uint8 image)`` tiles in a grid, each image scaled into ``tile`` pixels."""
    if not tiles:
        raise ValueError("a contact sheet needs at least one tile")
    columns = max(1, min(columns, len(tiles)))
    rows = -(-len(tiles) // columns)
    cell_h = tile + title_height
    sheet = np.full((rows * cell_h, columns * tile, 3), 16, np.uint8)
    for i, (title, image) in enumerate(tiles):
        r, c = divmod(i, columns)
        y, x = r * cell_h, c * tile
        sheet[y + title_height : y + cell_h, x : x + tile] = _fit(image, tile)
        cv2.putText(sheet, title[:40], (x + 4, y + title_height - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (235, 235, 235), 1, cv2.LINE_AA)
    return sheet


def legend_tile(entries: Sequence[tuple[str, Sequence[int]]], tile: int = 240) -> np.ndarray:
    """A tile listing ``(name, RGB colour)`` entries, one swatch and name a line (as many as fit)."""
    out = np.full((tile, tile, 3), 32, np.uint8)
    line = max(14, tile // 10)
    for i, (name, colour) in enumerate(entries[: max(1, (tile - 4) // line)]):
        y = 4 + i * line
        out[y + 2: y + line - 2, 6: 6 + line - 4] = np.asarray(colour, np.uint8)
        cv2.putText(out, name[:28], (line + 8, y + line - 4), cv2.FONT_HERSHEY_SIMPLEX, line / 40, (235, 235, 235), 1,
                    cv2.LINE_AA)
    return out
