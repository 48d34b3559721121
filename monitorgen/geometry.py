"""Camera and rotation maths: the pinhole camera, rigid transforms, quaternions.

Owns the formulas that the capture, the mask pipeline, the depth labels, the depth sensor and the scene
description share, and :class:`Camera`, the pinhole camera of one pose (``K``, pose and image size, as a
capture manifest's pose record holds them) that the mask pipeline projects with. Pure numpy; knows nothing
of MuJoCo, files or labels (callers read the field of view and the poses from their models and manifests).

Camera frame (OpenCV): x right, y down, z forward; pixel (u, v) = (column, row), pixel centres at whole
numbers. A pose ``world_T_camera`` is the 4 x 4 matrix ``[[R, t], [0, 1]]`` taking camera points to the
world: ``p_w = R p_c + t``, so ``p_c = R^T (p_w - t)``.

Intrinsics of a camera with vertical field of view ``fovy``, square pixels, an H x W image::

    f  = (H / 2) / tan(fovy / 2)
    K  = [[f, 0, cx], [0, f, cy], [0, 0, 1]],   (cx, cy) = ((W - 1) / 2, (H - 1) / 2)

(the image centre in the pixel-centre convention; MuJoCo renders ``fovy`` over the full height H).

Projection of a camera point ``p_c = (x, y, z)``, in front of the camera where ``z > 0``::

    (u, v) = (K p_c)[:2] / z = (fx x / z + cx, fy y / z + cy)

Back-projection of pixel (u, v) at depth z (along the optical axis, not the ray length)::

    p_c = z K^-1 (u, v, 1) = ((u - cx) / fx z, (v - cy) / fy z, z)

Quaternions ``q = (w, x, y, z)`` (MuJoCo's order), unit length for a rotation. The rotation matrix::

    R(q) = [[1 - 2 (y^2 + z^2),  2 (x y - w z),      2 (x z + w y)    ],
            [2 (x y + w z),      1 - 2 (x^2 + z^2),  2 (y z - w x)    ],
            [2 (x z - w y),      2 (y z + w x),      1 - 2 (x^2 + y^2)]]

and the Hamilton product ``a * b`` (rotate by ``b``, then by ``a``: ``R(a * b) = R(a) R(b)``)::

    a * b = (aw bw - av . bv,  aw bv + bw av + av x bv)    with v = (x, y, z)

A turn by angle ``theta`` about unit axis ``n`` is ``(cos(theta / 2), sin(theta / 2) n)``.

The functions keep the exact float operations of the copies they replace (saved labels and manifests
stay byte-identical): e.g. :func:`pinhole` divides by ``z`` after the matrix product, and a caller that
holds an inverted pose applies it with :func:`transform` rather than :func:`to_camera`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

MIN_DEPTH = 1e-6
"""Camera-frame z (metres) above which a point counts as in front of the camera."""

_SAFE_Z = 1e-9
"""|z| below which :func:`pinhole` divides by this instead (a point on the camera plane stays finite)."""


def focal_length(fovy_deg: float, height: int) -> float:
    """The focal length in pixels, ``(H / 2) / tan(fovy / 2)``, of a vertical field of view in degrees."""
    return (height / 2) / np.tan(np.deg2rad(fovy_deg) / 2)


def intrinsics(fovy_deg: float, height: int, width: int) -> np.ndarray:
    """The pinhole matrix ``K`` (3 x 3) of an H x W image with vertical field of view ``fovy_deg``."""
    f = focal_length(fovy_deg, height)
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


def transform(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Points (N x 3) moved by the 4 x 4 rigid transform ``T``: ``R p + t``."""
    return points @ T[:3, :3].T + T[:3, 3]


def to_camera(points_world: np.ndarray, world_T_camera: np.ndarray) -> np.ndarray:
    """Camera-frame points (N x 3) of world points: ``R^T (p - t)`` (no matrix inverse)."""
    return (points_world - world_T_camera[:3, 3]) @ world_T_camera[:3, :3]


def pinhole(points_camera: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (N x 2 float, u v) of camera-frame points, ``(K p)[:2] / z``, and which lie in
    front of the camera (``z > MIN_DEPTH``); points behind it get meaningless but finite pixels."""
    z = points_camera[:, 2]
    uv = (points_camera @ K.T)[:, :2] / np.where(np.abs(z) > _SAFE_Z, z, _SAFE_Z)[:, None]
    return uv, z > MIN_DEPTH


def project(points_world: np.ndarray, K: np.ndarray, world_T_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (N x 2 float) of world points (N x 3) and which lie in front of the camera."""
    return pinhole(to_camera(points_world, world_T_camera), K)


def back_project(u: np.ndarray, v: np.ndarray, z: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Camera-frame points (shape of ``u`` + (3,)) of pixels (u, v) at depths z: ``z K^-1 (u, v, 1)``."""
    return np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], axis=-1)


def quat_matrix(q) -> np.ndarray:
    """The rotation matrix ``R(q)`` of a unit quaternion (w, x, y, z); normalise first where it may not be
    unit (:func:`unit_quat_matrix`)."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def unit_quat_matrix(q) -> np.ndarray:
    """The rotation matrix of any non-zero quaternion (w, x, y, z), normalised to unit length first."""
    q = np.asarray(q, float)
    return quat_matrix(q / np.linalg.norm(q))


def quat_multiply(a, b) -> tuple[float, float, float, float]:
    """Hamilton product ``a * b`` (rotate by ``b``, then by ``a``)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: intrinsics ``K`` (3 x 3), pose ``world_T_camera`` (4 x 4, OpenCV axes: x right, y down,
    z forward) and image size, as a capture manifest's pose record carries them (``from_manifest``)."""

    K: np.ndarray
    world_T_camera: np.ndarray
    width: int
    height: int

    @classmethod
    def from_manifest(cls, record: dict) -> "Camera":
        return cls(np.asarray(record["K"], float), np.asarray(record["world_T_camera"], float),
                   int(record["width"]), int(record["height"]))

    @cached_property
    def camera_T_world(self) -> np.ndarray:
        """The inverse pose (computed once per camera)."""
        return np.linalg.inv(self.world_T_camera)

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N x 2) of world points (N x 3), and which lie in front of the camera."""
        return pinhole(transform(points_world, self.camera_T_world), self.K)
