"""The placed objects of one pose and where they fall in the frame (no image information).

Owns :class:`PlacedObject` (what the robot cell placed: class, instance, pose and box), the projected
footprints that assign regions to objects (:func:`footprint`, :func:`placed_footprints`), the footprint
window of a film-class object (:class:`FilmFootprint`) and the image scale at an object
(:func:`pixels_per_mm`). The camera and its maths are :mod:`monitorgen.geometry`'s. Must not read
images, files or ground truth.

An object's box in its own frame: x, y symmetric about the origin (``+-hx``, ``+-hy``), z from 0 to
``2 hz``; its world corners ``p_w = R(q) p_o + t`` (``q`` its quaternion, normalised; ``t`` its position).
A footprint is the convex hull of the projected corners, dilated by a disc of ``margin`` px (drawn as a
thick outline with round joins). The image scale at the object is ``f / z`` px per metre (``f`` the
focal length in px, ``z`` the object's origin's depth in the camera).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .. import labels as L
from ..geometry import MIN_DEPTH, Camera, transform, unit_quat_matrix
from .config import MaskConfig


@dataclass(frozen=True)
class PlacedObject:
    """One object the robot cell placed: class, instance number and its pose (no image information)."""

    class_id: int
    instance: int
    position: np.ndarray
    quat_wxyz: np.ndarray
    half_extent: np.ndarray

    @classmethod
    def from_manifest(cls, record: dict) -> "PlacedObject":
        return cls(int(record["class_id"]), int(record["instance"]), np.asarray(record["position"], float),
                   np.asarray(record["quat_wxyz"], float), np.asarray(record["half_extent"], float))

    def corners(self) -> np.ndarray:
        """The 8 world corners of its bounding box: x, y symmetric about the origin, z from 0 to 2 hz."""
        hx, hy, hz = self.half_extent
        local = np.array([[sx * hx, sy * hy, z] for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, 2 * hz)])
        return self.to_world(local)

    def to_world(self, points: np.ndarray) -> np.ndarray:
        """World points (N x 3) of points in the object's frame: ``R(q) p + t``."""
        return np.asarray(points, float) @ self.rotation.T + self.position

    @property
    def rotation(self) -> np.ndarray:
        """The 3 x 3 world rotation of the object frame (its quaternion normalised)."""
        return unit_quat_matrix(self.quat_wxyz)


def footprint(obj: PlacedObject, camera: Camera, margin: int, out: np.ndarray | None = None,
              value: int = 1) -> np.ndarray:
    """Bool mask of the object's projected bounding box (convex hull of its corners), dilated by ``margin``;
    or, given ``out`` (uint8), the footprint drawn into it with ``value`` (and ``out`` returned)."""
    target = np.zeros((camera.height, camera.width), np.uint8) if out is None else out
    uv, front = camera.project(obj.corners())
    if front.sum() >= 3:
        hull = cv2.convexHull(np.rint(uv[front]).astype(np.int32))
        cv2.fillConvexPoly(target, hull, value)
        if margin > 0:
            # A thick outline with round joins adds a disc of radius margin along the hull: the dilation by
            # a disc, drawn instead of computed.
            cv2.polylines(target, [hull], True, value, thickness=2 * margin + 1)
    return target.view(bool) if out is None else target


@dataclass(frozen=True)
class FilmFootprint:
    """Where a placed object of a film class may lie, on a window ``(ys, xs)`` of the frame: ``core``, what
    both the bottom and the top face of its bounding box cover (its body seen from every height, not the
    sides of a tilted box's silhouette), ``hull`` its projected box, ``near`` the hull dilated by
    ``margin`` (the footprint that assigns regions to it)."""

    ys: slice
    xs: slice
    core: np.ndarray
    hull: np.ndarray
    near: np.ndarray

    @classmethod
    def project(cls, obj: PlacedObject, camera: Camera, margin: int) -> "FilmFootprint | None":
        uv, front = camera.project(obj.corners())
        if not front.all():
            return None
        pts = np.rint(uv).astype(np.int32)
        x0, y0 = np.maximum(pts.min(axis=0) - margin - 2, 0)
        x1 = min(camera.width, int(pts[:, 0].max()) + margin + 3)
        y1 = min(camera.height, int(pts[:, 1].max()) + margin + 3)
        if x1 - x0 < 2 or y1 - y0 < 2:
            return None
        pts = pts - np.array([x0, y0], np.int32)
        shape = (int(y1 - y0), int(x1 - x0))
        faces = []
        for z in (0, 1):  # corners() alternates bottom (z = 0) and top (z = 2 hz)
            face = np.zeros(shape, np.uint8)
            cv2.fillConvexPoly(face, cv2.convexHull(np.ascontiguousarray(pts[z::2])), 1)
            faces.append(face)
        hull_pts = cv2.convexHull(pts)
        hull = np.zeros(shape, np.uint8)
        cv2.fillConvexPoly(hull, hull_pts, 1)
        near = hull.copy()
        if margin > 0:
            cv2.polylines(near, [hull_pts], True, 1, thickness=2 * margin + 1)
        return cls(slice(int(y0), int(y1)), slice(int(x0), int(x1)), (faces[0] & faces[1]).view(bool),
                   hull.view(bool), near.view(bool))


def placed_footprints(placed: list[PlacedObject], camera: Camera, cfg: MaskConfig, shape: tuple[int, int],
                      names: tuple[str, ...] = L.SEMANTIC_CLASSES):
    """The placed objects' footprints as one label image (i + 1 inside object i's dilated projected box;
    placed objects do not overlap in training scenes, and where two dilated footprints meet the later
    one wins the few shared pixels), and the :class:`FilmFootprint` of each object of a film class."""
    h, w = shape
    if len(placed) < 255:
        feet = np.zeros((h, w), np.uint8)
        for i, o in enumerate(placed):
            footprint(o, camera, cfg.footprint_margin, out=feet, value=i + 1)
    else:
        feet = np.zeros((h, w), np.int32)
        for i, o in enumerate(placed):
            feet[footprint(o, camera, cfg.footprint_margin)] = i + 1
    # Objects of a film class (a clear pouch): the level's growth into glare may take their film.
    films = [f for f in (FilmFootprint.project(o, camera, cfg.footprint_margin) for o in placed
                         if names[o.class_id] in cfg.film_classes) if f is not None]
    return feet, films


def pixels_per_mm(obj: PlacedObject, camera: Camera) -> float:
    """Image scale at the object: focal length (px) over its depth in the camera (mm)."""
    z = transform(obj.position[None], camera.camera_T_world)[0, 2]
    return float(camera.K[0, 0] / (1000.0 * z)) if z > MIN_DEPTH else 0.0
