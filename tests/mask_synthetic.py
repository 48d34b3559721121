"""Synthetic blue/black pairs with known answers, for the mask step tests (not a test module itself).

The compositing model is the one the pipeline inverts (see monitorgen.mask.steps): a shape of opacity ``a``
and colour ``F`` over a screen ``S`` shows ``a F + (1 - a) S``, edges anti-aliased by 4 x 4 supersampling
(coverage), then optional glare (added to both frames), noise and a black level. The known answer is the
shape's mask at full coverage >= 1/2, as a rasteriser's pixel-centre rule gives.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np


@dataclass
class Shape:
    kind: str  # "ellipse" or "rect"
    centre: tuple[float, float]  # x, y pixels
    size: tuple[float, float]  # half axes (ellipse) or half sizes (rect), pixels
    angle: float = 0.0  # degrees
    alpha: float = 0.3
    colour: tuple[int, int, int] = (220, 220, 230)


@dataclass
class Scene:
    height: int = 96
    width: int = 96
    screen_blue: float = 255.0
    gradient: float = 0.0  # fraction of brightness lost from the left edge to the right
    black_level: float = 0.0
    noise: float = 0.0  # Gaussian sigma, levels
    glare: float = 0.0  # peak of an additive white Gaussian spot (both frames)
    shapes: list[Shape] = field(default_factory=list)


def coverage(shape: Shape, height: int, width: int, ss: int = 4) -> np.ndarray:
    """Fraction of each pixel the shape covers (4 x 4 supersampling)."""
    big = np.zeros((height * ss, width * ss), np.uint8)
    c = (int(round((shape.centre[0] + 0.5) * ss - 0.5)), int(round((shape.centre[1] + 0.5) * ss - 0.5)))
    if shape.kind == "ellipse":
        cv2.ellipse(big, c, (int(shape.size[0] * ss), int(shape.size[1] * ss)), shape.angle, 0, 360, 1, -1)
    else:
        box = cv2.boxPoints(((c[0], c[1]), (shape.size[0] * 2 * ss, shape.size[1] * 2 * ss), shape.angle))
        cv2.fillPoly(big, [np.rint(box).astype(np.int32)], 1)
    return big.reshape(height, ss, width, ss).mean(axis=(1, 3)).astype(np.float32)


def render(scene: Scene, rng: np.random.Generator):
    """(blue, black, alpha, truth): the two frames (RGB uint8), the true opacity and the per-shape masks."""
    h, w = scene.height, scene.width
    x = np.linspace(0.0, 1.0, w, dtype=np.float32)[None, :].repeat(h, 0)
    screen = np.zeros((h, w, 3), np.float32)
    screen[..., 2] = scene.screen_blue * (1.0 - scene.gradient * x)
    blue = screen.copy()
    black = np.zeros_like(screen)
    alpha_total = np.zeros((h, w), np.float32)
    truth = []
    for s in scene.shapes:
        cov = coverage(s, h, w)
        a = (cov * s.alpha)[..., None]
        f = np.asarray(s.colour, np.float32)
        blue = a * f + (1 - a) * blue
        black = a * f + (1 - a) * black
        alpha_total = 1 - (1 - alpha_total) * (1 - a[..., 0])
        truth.append(cov >= 0.5)
    extra = np.full((h, w, 1), scene.black_level, np.float32)
    if scene.glare:
        yy, xx = np.mgrid[0:h, 0:w]
        extra = extra + (scene.glare * np.exp(-((xx - 0.7 * w) ** 2 + (yy - 0.3 * h) ** 2) / (2 * (0.08 * w) ** 2)))[..., None]
    out = []
    for img in (blue + extra, black + extra):
        if scene.noise:
            img = img + rng.normal(0.0, scene.noise, img.shape).astype(np.float32)
        out.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
    return out[0], out[1], alpha_total, truth
