"""Predictions to files: label PNGs (R semantic, G instance, B part) and overlay pictures, for ``monitorgen predict``.

For each input image ``NAME.ext`` it writes, atomically, ``OUT/NAME.png`` (the label map, the project's label
format via :class:`monitorgen.labels.LabelMap`) and ``OUT/NAME_overlay.png`` (a contact sheet: the image, then
its semantic, instance and part overlays with the detections' boxes). When two inputs share a file name (as
``poses/*/textured_00.png`` do), every output is named ``PARENT_NAME`` instead. All inputs are checked before
anything is written. Uses the network through its checkpoint only; never imports capture, render or mask.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from tqdm import tqdm

from monitorgen.errors import MonitorgenError
from monitorgen.io import read_image, write_image
from monitorgen.labels import LabelMap, overlay
from monitorgen.taxonomy import Taxonomy
from monitorgen.sheet import contact_sheet

from ..config import FUSIONS
from ..data import image_tensor
from ..targets import to_label_map
from . import checkpoint
from .onnx_runtime import OnnxEfficientPPS


@dataclass(frozen=True)
class PredictConfig:
    """``monitorgen predict``: checkpoint, input images, output folder, fusion variant (None: the checkpoint's)."""

    checkpoint: Path
    images: tuple[Path, ...]
    out: Path
    fusion: str | None = None
    overlays: bool = True
    onnx: Path | None = None
    """An ONNX export (``monitorgen export``) to run on ONNX Runtime instead of the checkpoint (then None)."""


def predict_image(net: torch.nn.Module, image: np.ndarray, fusion: str | None = None) -> tuple[LabelMap, dict[str, torch.Tensor]]:
    """One RGB uint8 image through an eval-mode network: its label map and the raw output dict."""
    with torch.inference_mode():
        (output,) = net([image_tensor(image)], fusion=fusion)
    return to_label_map(output), output


def overlay_sheet(image: np.ndarray, label_map: LabelMap, output: dict[str, torch.Tensor] | None = None,
                  taxonomy: Taxonomy | None = None) -> np.ndarray:
    """Image, semantic, instance and part overlays side by side; kept instances' boxes drawn on the instance tile
    (named by ``taxonomy``, the network's; without one, by semantic id)."""
    instance_tile = overlay(image, label_map, "instance")
    if output is not None:
        for k, det in enumerate(output["instance_index"].tolist(), start=1):
            x0, y0, x1, y1 = (int(round(v)) for v in output["boxes"][det].tolist())
            cv2.rectangle(instance_tile, (x0, y0), (x1, y1), (255, 255, 255), 1)
            cid = int(output["labels"][det])
            name = taxonomy.semantic_classes[cid] if taxonomy is not None else f"class {cid}"
            cv2.putText(instance_tile, f"{k} {name} {float(output['scores'][det]):.2f}", (x0 + 2, max(10, y0 + 10)),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 255), 1, cv2.LINE_AA)
    tiles = [
        ("image", image),
        ("semantic", overlay(image, label_map, "semantic")),
        ("instance", instance_tile),
        ("part", overlay(image, label_map, "part")),
    ]
    return contact_sheet(tiles, columns=4, tile=max(160, min(480, max(image.shape[:2]))))


def _check(config: PredictConfig) -> None:
    if config.fusion is not None and config.fusion not in FUSIONS:
        raise MonitorgenError(f"unknown fusion {config.fusion!r}; choose one of {', '.join(FUSIONS)}")
    if not config.images:
        raise MonitorgenError("no input images given")
    if (config.checkpoint is None) == (config.onnx is None):
        raise MonitorgenError("give one of --checkpoint and --onnx")
    if config.onnx is not None and not Path(config.onnx).is_file():
        raise MonitorgenError(f"{config.onnx}: ONNX file not found")
    if config.checkpoint is not None and not Path(config.checkpoint).is_file():
        raise MonitorgenError(f"{config.checkpoint}: checkpoint not found")
    output_names(config.images)
    for path in config.images:
        read_image(path)  # raises a one-line MonitorgenError for a missing or unreadable image
    if config.out.exists() and not config.out.is_dir():
        raise MonitorgenError(f"{config.out}: exists and is not a folder")


def output_names(images: tuple[Path, ...]) -> list[str]:
    """Output base names: the file stems, or ``PARENT_STEM`` for all when stems collide; else an error."""
    for names in ([p.stem for p in images], [f"{p.parent.name}_{p.stem}" for p in images]):
        if len(set(names)) == len(names):
            return names
    seen: dict[str, Path] = {}
    for path, name in zip(images, names):
        if name in seen:
            raise MonitorgenError(f"{path} and {seen[name]} would write the same output name {name}.png")
        seen[name] = path
    raise AssertionError("unreachable")


def predict_images(config: PredictConfig, progress: bool = True) -> list[Path]:
    """Run the checkpoint's network on every image and write the label PNGs (and overlays); returns the label paths."""
    _check(config)
    if config.onnx is not None:  # same outputs from ONNX Runtime (model.export.onnx_runtime)
        net = OnnxEfficientPPS(config.onnx)
        for path in config.images:  # every input's size checked against the graph before anything is written
            net.check_input(*read_image(path).shape[:2])
    else:
        net = checkpoint.load(config.checkpoint, fold_batch_norm=True)
    written = []
    iterator = config.images
    if progress:
        iterator = tqdm(config.images, desc="predict", unit="image", file=sys.stderr)
    names = dict(zip(config.images, output_names(config.images)))
    for path in iterator:
        image = read_image(path)
        label_map, output = predict_image(net, image, config.fusion)
        target = config.out / f"{names[path]}.png"
        label_map.write(target)
        if config.overlays:
            write_image(config.out / f"{names[path]}_overlay.png", overlay_sheet(image, label_map, output, net.taxonomy))
        written.append(target)
    return written
