"""ONNX export of EfficientPPS: ``monitorgen export --checkpoint C --onnx FILE``.

What is in the graph, what is not
---------------------------------
The whole network runs in the graph: normalisation and padding, backbone (BN folded), 2-way FPN, semantic
and part heads, and the instance head's torchvision Mask R-CNN parts, RPN (anchors, box decoding, top-k,
NMS), MultiScaleRoIAlign, box head + class-wise NMS and the mask head, exported by torch.onnx's TorchScript
exporter (``dynamo=False``; torchvision registers ONNX symbolics for ``nms`` and ``roi_align``). Inputs and
outputs of the graph::

    image            Float[1, 3, h, w]   RGB in [0, 1], already resized to the network's input size
    semantic_logits  Float[1, C, Hp, Wp] padded network resolution (Hp, Wp = h, w rounded up to 32)
    part_logits      Float[1, P, Hp, Wp]
    boxes            Float[N, 4]         detections at network resolution, xyxy
    labels           Int64[N]            detector classes 1..T (model.heads.instance.to_dataset_ids)
    scores           Float[N]
    masks            Float[N, 1, 28, 28] per-RoI mask probabilities of the detected class

After the graph, :mod:`model.export.onnx_runtime` runs, with torch on CPU tensors, the steps that are not network
layers: the resize of an input to the network size before it (the network's own bilinear/antialias
``F.interpolate``, a no-op for 480 x 480 inputs) and, after it, the network's own post-processing
(:meth:`model.efficientpps.EfficientPPS._postprocess`: the fusion of :mod:`model.fusion`, M_B/M_C/M_T/M_P,
and mapping labels, boxes and masks back to the input size). The fusion stays out of the graph because it is
data-dependent Python (instances taken in score order, an overlap test per instance, crops of varying
size); as a separate step it is the same code as torch's, so its labels follow from the graph's outputs.

The graph has a fixed input size ``h x w`` (default: a square image at ``config.input_size``); the runtime
refuses another one with one line. The network's config (the checkpoint's) and the export's facts are in
the model's metadata (``metadata_props``: ``efficientpps_config``, ``taxonomy`` (the classes and parts, as the
checkpoint's), ``image_size``, ``format``).
Owns the export only; never imports capture, render or mask.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models.detection.image_list import ImageList

from monitorgen.errors import MonitorgenError
from monitorgen.io import atomic_write_bytes

from . import checkpoint

FORMAT = "efficientpps-onnx"
VERSION = 1
OPSET = 17
OUTPUTS = ("semantic_logits", "part_logits", "boxes", "labels", "scores", "masks")


class ExportGraph(nn.Module):
    """The exported computation: [0, 1] image at network size -> logits and detections (module docstring)."""

    def __init__(self, net: nn.Module, image_size: tuple[int, int]) -> None:
        super().__init__()
        self.net = net
        self.image_size = tuple(int(v) for v in image_size)
        d = net.config.size_divisible
        self.padded = tuple(int(math.ceil(v / d) * d) for v in self.image_size)

    def forward(self, image: torch.Tensor):
        net = self.net
        h, w = self.image_size
        x = (image - net.image_mean) / net.image_std
        x = F.pad(x, (0, self.padded[1] - w, 0, self.padded[0] - h))
        if net.config.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        semantic, part, detections, _ = net._heads(ImageList(x, [(h, w)]))
        d = detections[0]
        return semantic, part, d["boxes"], d["labels"], d["scores"], d["masks"]


def network_size(config, height: int, width: int) -> tuple[int, int]:
    """The size an input image of ``height x width`` is resized to inside the network (its ``_scale``)."""
    s = 1.0 if config.input_size is None else config.input_size / max(height, width)
    return max(1, round(height * s)), max(1, round(width * s))


def export_network(net: nn.Module, path: str | Path, image_size: tuple[int, int] | None = None,
                   opset: int = OPSET) -> Path:
    """Export an eval-mode (BN-folded or not) EfficientPPS to ``path`` (atomically); returns the path.

    ``image_size``: the network-resolution input (h, w) the graph takes; default ``config.input_size``
    square (what every square image is resized to).
    """
    import onnx  # optional dependency (the onnx extra): only an export needs it

    net = net.eval()
    c = net.config
    if image_size is None:
        if c.input_size is None:
            raise MonitorgenError("this network keeps input sizes (input_size None): pass the image size to export")
        image_size = (c.input_size, c.input_size)
    graph = ExportGraph(net, image_size).eval()
    example = torch.rand(1, 3, *graph.image_size, generator=torch.Generator().manual_seed(0))
    path = Path(path)
    _writable_folder(path)
    tmp = path.with_name(f".{path.name}.export.tmp")
    try:
        with warnings.catch_warnings(), torch.inference_mode(False), torch.no_grad():
            # Tracer warnings about Python ints taken from tensors: the shapes are fixed by design (see docstring).
            warnings.simplefilter("ignore")
            torch.onnx.export(graph, (example,), str(tmp), dynamo=False, opset_version=opset,
                              input_names=["image"], output_names=list(OUTPUTS),
                              dynamic_axes={k: {0: "detections"} for k in ("boxes", "labels", "scores", "masks")})
        model = onnx.load(str(tmp))
        for key, value in {"format": FORMAT, "version": str(VERSION), "efficientpps_config": json.dumps(c.to_dict()),
                           "taxonomy": json.dumps(net.taxonomy.to_dict()),
                           "image_size": json.dumps(list(graph.image_size)),
                           "padded_size": json.dumps(list(graph.padded))}.items():
            entry = model.metadata_props.add()
            entry.key, entry.value = key, value
        onnx.checker.check_model(model)
        atomic_write_bytes(path, model.SerializeToString())
    except OSError as e:  # the folder vanished or filled up while exporting: one line, not a traceback
        raise MonitorgenError(f"{path}: cannot be written ({e.strerror or e})") from None
    finally:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
    return path


def _writable_folder(path: Path) -> None:
    """Create ``path``'s folder if missing; a folder that cannot be made or written is a one-line error."""
    folder = path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise MonitorgenError(f"--onnx {path}: cannot make the folder {folder} ({e.strerror or e})") from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise MonitorgenError(f"--onnx {path}: the folder {folder} cannot be written")


def export_checkpoint(checkpoint_path: str | Path, onnx_path: str | Path, image_size: tuple[int, int] | None = None) -> Path:
    """``monitorgen export``: the checkpoint's network (backbone BN folded) to an ONNX file."""
    onnx_path = Path(onnx_path)
    if onnx_path.exists() and onnx_path.is_dir():
        raise MonitorgenError(f"--onnx {onnx_path}: is a folder")
    if onnx_path.suffix != ".onnx":
        raise MonitorgenError(f"--onnx {onnx_path}: expected a file name ending in .onnx")
    if image_size is not None and not all(32 <= v <= 4096 for v in image_size):
        raise MonitorgenError(f"--image-size {image_size}: each side must lie in 32..4096")
    net = checkpoint.load(checkpoint_path, fold_batch_norm=True)  # one-line error for a missing/foreign file
    return export_network(net, onnx_path, image_size)
