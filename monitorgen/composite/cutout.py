"""One object cut from an auto-labelled pose: its premultiplied colour, its opacity and its labels.

For instance ``i`` of a pose, with matte ``A`` (the dataset's ``mattes/<pose>.png``) and black frame
``I_K``:

    region = dilate(instance i, edge_px) minus the other objects' pixels      (its soft edge, nobody else's)
    a      = A on region, 0 elsewhere
    K      = background_light(I_K, screen)      the black screen's light, filled in under the objects
    P      = clip(I_K - (1 - a) K, 0, 255) on region                          (package doc: P = a F)

Laid into a frame of another pose, the object is seen by that pose's camera: :func:`camera_gain` of the two
poses' exposure and white balance (the capture's ``camera_settings``) scales ``F`` in linear light,

    P' = a * srgb(g * lin(P / a))         g = (exposure * wb)_frame / (exposure * wb)_object, per channel

``screen`` is the pixels with ``A = 0`` labelled ``table``. The labels are the pose's own (semantic, part)
on the instance's pixels. An object that touches the frame's edge is marked ``touches_edge``: moved inside a
frame, its cut edge would be a straight line no capture shows, so :mod:`.layout` moves it only by the frame's
own symmetries (turns by 90 degrees and flips), which keep that edge on the frame's edge. Pure numpy/OpenCV.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from monitorgen.errors import MonitorgenError
from monitorgen.io import read_image
from monitorgen.labels import LabelMap
from monitorgen.mask.opacity import background_light
from monitorgen.realism import linear_to_srgb, srgb_to_linear


@dataclass(frozen=True)
class Cutout:
    """One object of a pose, in that pose's frame coordinates (H x W arrays)."""

    pose: str
    instance: int
    semantic_id: int
    premultiplied: np.ndarray  # float32 H x W x 3, P = a F (0..255)
    alpha: np.ndarray  # float32 H x W, a in [0, 1], 0 off the object's region
    mask: np.ndarray  # bool H x W, the object's labelled pixels
    part: np.ndarray  # uint8 H x W, part ids on ``mask`` (0 elsewhere)
    touches_edge: bool = False  # the object is cut by the frame's edge

    @property
    def area(self) -> int:
        return int(self.mask.sum())


def camera_gain(object_settings: dict | None, frame_settings: dict | None) -> tuple[float, float, float]:
    """Per-channel linear gain from an object's camera to a frame's (module docstring); 1 where either pose
    records no ``camera_settings`` (a capture without realism, or a real rig's)."""
    if not object_settings or not frame_settings:
        return (1.0, 1.0, 1.0)
    try:
        return tuple(float(frame_settings["exposure"]) * float(frame_settings[k])
                     / (float(object_settings["exposure"]) * float(object_settings[k]))
                     for k in ("wb_r", "wb_g", "wb_b"))
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        return (1.0, 1.0, 1.0)


def regain(cutout: Cutout, gain: tuple[float, float, float], min_alpha: float = 0.02) -> Cutout:
    """The cutout as a camera with ``gain`` (linear, per channel) would have seen it (module docstring)."""
    if gain == (1.0, 1.0, 1.0):
        return cutout
    a = np.maximum(cutout.alpha, np.float32(min_alpha))[..., None]
    f = srgb_to_linear(np.clip(cutout.premultiplied / (255.0 * a), 0.0, 1.0)) * np.asarray(gain)
    p = (cutout.alpha[..., None] * linear_to_srgb(f) * 255.0).astype(np.float32)
    return dataclasses.replace(cutout, premultiplied=np.where(cutout.alpha[..., None] > 0, p, 0.0).astype(np.float32))


def black_light(black: np.ndarray, alpha: np.ndarray, labels: LabelMap, table_id: int) -> np.ndarray:
    """``K``: the black frame's own light at every pixel (H x W float32), from the pixels with no opacity
    that are labelled as the table, filled in under the objects (:func:`background_light`)."""
    screen = (alpha <= 0.0) & (labels.semantic == table_id)
    if screen.sum() < 16:
        return np.zeros(alpha.shape, np.float32)
    return np.asarray(background_light(black, screen), np.float32)


def pose_cutouts(black: np.ndarray, alpha: np.ndarray, labels: LabelMap, thing_ids: tuple[int, ...],
                 table_id: int, pose: str = "", edge_px: int = 3, min_area: int = 80) -> list[Cutout]:
    """Every thing instance of a pose with at least ``min_area`` pixels, as a :class:`Cutout` (module doc).

    black: the pose's black frame (H x W x 3 uint8); alpha: its matte in [0, 1]; labels: its label map.
    """
    if black.shape[:2] != alpha.shape or alpha.shape != labels.shape:
        raise MonitorgenError(f"{pose}: black frame {black.shape[:2]}, matte {alpha.shape} and labels "
                              f"{labels.shape} differ in size")
    k = black_light(black, alpha, labels, table_id)
    thing = np.isin(labels.semantic, thing_ids) & (labels.instance > 0)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * edge_px + 1, 2 * edge_px + 1))
    out = []
    for iid in np.unique(labels.instance[thing]):
        mask = thing & (labels.instance == iid)
        if mask.sum() < min_area:
            continue
        edge = bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())
        ids, counts = np.unique(labels.semantic[mask], return_counts=True)
        region = cv2.dilate(mask.view(np.uint8), kernel).view(bool) & ~(thing & ~mask)
        a = np.where(region, alpha, 0.0).astype(np.float32)
        p = black.astype(np.float32) - (1.0 - a)[..., None] * k[..., None]
        p = np.where(region[..., None], np.clip(p, 0.0, 255.0), 0.0).astype(np.float32)
        out.append(Cutout(pose, int(iid), int(ids[counts.argmax()]), p, a, mask,
                          np.where(mask, labels.part, 0).astype(np.uint8), edge))
    return out


def read_pose_cutouts(dataset: Path, capture: Path, pose: dict, labels_file: str, matte_file: str,
                      thing_ids: tuple[int, ...], table_id: int, edge_px: int = 3, min_area: int = 80) -> list[Cutout]:
    """The cutouts of one pose of a dataset: its matte and labels from the dataset, its black frame from the
    capture (``pose`` is the capture manifest's pose record)."""
    black = read_image(capture / pose["black"])
    raw = read_image(dataset / matte_file, unchanged=True)
    alpha = raw.astype(np.float32) / (65535.0 if raw.dtype == np.uint16 else 255.0)
    if alpha.ndim == 3:
        alpha = alpha[..., 0]
    labels = LabelMap.read(dataset / labels_file)
    return pose_cutouts(black, alpha, labels, tuple(thing_ids), table_id, pose["id"], edge_px, min_area)
