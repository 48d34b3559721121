"""The point cloud of one depth image: every valid pixel back-projected into the world.

Owns the coloured point cloud of a depth image (metres along the optical axis, 0 = no return) that remembers
each point's source pixel; the pinhole maths (``K``, the pose ``world_T_camera``, OpenCV axes, projection
back into pixels) is :mod:`monitorgen.geometry`'s. Pure numpy; must not know about labels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import back_project, transform


@dataclass(frozen=True)
class PointCloud:
    """``points`` N x 3 world metres, ``pixels`` N x 2 (u, v) of the source pixel, ``colours`` N x 3 uint8 RGB."""

    points: np.ndarray
    pixels: np.ndarray
    colours: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


def from_depth(depth: np.ndarray, K: np.ndarray, world_T_camera: np.ndarray, rgb: np.ndarray | None = None,
               stride: int = 1) -> PointCloud:
    """Back-project every valid pixel (depth > 0, on a ``stride`` grid): ``p_c = z K^-1 (u, v, 1)``,
    ``p_w = R p_c + t``."""
    h, w = depth.shape
    v, u = np.mgrid[0:h:stride, 0:w:stride]
    z = depth[v, u].astype(np.float64)
    ok = np.isfinite(z) & (z > 0)
    u, v, z = u[ok], v[ok], z[ok]
    world = transform(back_project(u, v, z, K), world_T_camera)
    colours = rgb[v, u] if rgb is not None else np.zeros((len(u), 3), np.uint8)
    return PointCloud(world, np.stack([u, v], axis=1).astype(np.int32), colours)
