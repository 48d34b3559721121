"""Tiny synthetic part-panoptic scenes (flat-coloured objects on a noisy table) for smoke tests and benchmarks.

Not training data: a fixed, learnable toy world that exercises every label channel (a transfusion bag with its
three parts, and a bottle and a medical bag without parts) so that the network's training and inference
paths can be run without a dataset. Randomness only from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import numpy as np
import torch

from monitorgen import labels
from monitorgen.labels import LabelMap


def synthetic_scene(rng: np.random.Generator, height: int = 96, width: int = 96) -> tuple[torch.Tensor, LabelMap]:
    """One image ``[3, H, W]`` float in [0, 1] and its label map: table, a bag with parts, a bottle, a medical bag.

    Objects scale with the image (bag ~40 % of the height) and never overlap; the colours are fixed per class
    and part so that a small network can learn them in a few dozen steps.
    """
    h, w = height, width
    image = np.empty((h, w, 3), np.float32)
    image[:] = rng.uniform(0.15, 0.35, 3)
    image += rng.normal(0.0, 0.03, (h, w, 3)).astype(np.float32)
    semantic = np.full((h, w), labels.TABLE, np.uint8)
    instance = np.zeros((h, w), np.uint8)
    part = np.zeros((h, w), np.uint8)

    def box(y0, x0, bh, bw):
        return slice(y0, y0 + bh), slice(x0, x0 + bw)

    # Transfusion bag in the left half: "other" body, a "center" chamber, a "seal" at the top.
    bh, bw = int(0.42 * h), int(0.3 * w)
    y, x = int(rng.integers(2, h // 2 - bh // 2)), int(rng.integers(2, w // 2 - bw))
    body = box(y, x, bh, bw)
    image[body] = (0.25, 0.8, 0.35)
    semantic[body], instance[body], part[body] = labels.TRANSFUSION_BAG, 1, labels.OTHER
    centre = box(y + bh // 3, x + bw // 6, bh // 3, 2 * bw // 3)
    image[centre], part[centre] = (0.9, 0.9, 0.55), labels.CENTER
    seal = box(y, x + bw // 3, max(2, bh // 7), max(2, bw // 3))
    image[seal], part[seal] = (0.9, 0.1, 0.1), labels.SEAL
    # Bottle in the bottom right quadrant, medical bag in the top right quadrant.
    for iid, cid, colour, y_range in (
        (2, labels.BOTTLE, (0.8, 0.3, 0.8), (h // 2 + 2, h)),
        (3, labels.MEDICAL_BAG, (0.95, 0.65, 0.1), (2, h // 2)),
    ):
        oh, ow = int(0.25 * h), int(0.2 * w)
        y = int(rng.integers(y_range[0], y_range[1] - oh))
        x = int(rng.integers(w // 2 + 2, w - ow - 1))
        region = box(y, x, oh, ow)
        image[region] = colour
        semantic[region], instance[region] = cid, iid
    tensor = torch.from_numpy(image.clip(0.0, 1.0)).permute(2, 0, 1).contiguous()
    return tensor, LabelMap(semantic, instance, part)
