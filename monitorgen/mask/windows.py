"""Windows and kernels the mask steps share: a mask's bounding window, an even-sided window, a disc.

Most steps work on the bounding box of what they look at (with the reach of their kernels as margin), not
on the whole frame: the same answer, a fraction of the pixels. Even sides keep OpenCV's 2 x 2 block means
on their fast integer-factor path.
"""

from __future__ import annotations

import cv2
import numpy as np


def bounding_window(mask: np.ndarray, margin: int) -> tuple[slice, slice]:
    """The bounding box of ``mask``'s pixels grown by ``margin`` px on every side, clipped to the frame."""
    x, y, bw, bh = cv2.boundingRect(mask.view(np.uint8) if mask.dtype == bool else mask.astype(np.uint8))
    h, w = mask.shape
    return (slice(max(0, y - margin), min(h, y + bh + margin)),
            slice(max(0, x - margin), min(w, x + bw + margin)))


def even_window(sl: slice, size: int) -> slice:
    """``sl`` grown by one at its end (or, at the frame's end, its start) when its length is odd."""
    if (sl.stop - sl.start) % 2 == 0:
        return sl
    if sl.stop < size:
        return slice(sl.start, sl.stop + 1)
    return slice(sl.start - 1, sl.stop) if sl.start > 0 else sl


def disc(radius: int) -> np.ndarray:
    """The elliptic structuring element of a disc of ``radius`` px (2 radius + 1 square)."""
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
