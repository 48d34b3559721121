"""EfficientPPS on ONNX Runtime: the graph of :mod:`model.export.onnx_export` plus the network's own
pre/post-processing.

``net = OnnxEfficientPPS("model.onnx")`` behaves like an eval-mode :class:`model.efficientpps.EfficientPPS`
for inference: ``net(images, fusion=None)`` takes a list of ``[3, H, W]`` float tensors in [0, 1] and returns
the same list of output dicts (``semantic``, ``instance``, ``part``, ``instance_index``, ``boxes``, ``labels``,
``scores``, ``masks`` at each input's size), so :func:`model.export.predict.predict_image` and
:func:`model.targets.to_label_map` work on it unchanged. Per image:

1. resize to the network size exactly as ``EfficientPPS.preprocess`` does (torch ``F.interpolate``; nothing
   for an image already at that size), and check it is the size the graph was exported for;
2. the ONNX graph on ONNX Runtime's CPU provider (normalise, pad, network, detections);
3. ``EfficientPPS._postprocess``, the network's own code (fusion, mapping back to the input size), borrowed as
   a method: it reads nothing but ``self.config`` and ``self.taxonomy``, here those stored in the ONNX file (an
   export without a taxonomy predates it and has the default one).

Threads: ``intra_op_num_threads`` = ``threads`` (default ``torch.get_num_threads()``), one inter-op thread.
Owns running the exported graph only.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from monitorgen.errors import MonitorgenError
from monitorgen.taxonomy import Taxonomy, default_taxonomy

from ..config import EfficientPPSConfig, check_fusion
from ..efficientpps import EfficientPPS
from .onnx_export import FORMAT, OUTPUTS, VERSION, network_size


def _import_onnxruntime():
    try:
        import onnxruntime  # optional dependency (the onnx extra): only predict --onnx needs it
    except ImportError:
        raise MonitorgenError("onnxruntime is not installed: pip install 'monitorgen[onnx]'") from None
    return onnxruntime


def session_options(threads: int | None = None):
    ort = _import_onnxruntime()
    so = ort.SessionOptions()
    so.intra_op_num_threads = int(threads or torch.get_num_threads())
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return so


class OnnxEfficientPPS:
    """An exported EfficientPPS on ONNX Runtime, called like the eval-mode network (module docstring)."""

    training = False
    postprocess = EfficientPPS.postprocess
    _postprocess = EfficientPPS._postprocess

    def __init__(self, path: str | Path, threads: int | None = None) -> None:
        ort = _import_onnxruntime()
        path = Path(path)
        if not path.is_file():
            raise MonitorgenError(f"{path}: ONNX file not found")
        try:
            self.session = ort.InferenceSession(str(path), session_options(threads), providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types for a file it cannot parse
            raise MonitorgenError(f"{path}: not a readable ONNX model ({str(e).splitlines()[0][:120]})") from None
        meta = self.session.get_modelmeta().custom_metadata_map
        if meta.get("format") != FORMAT:
            raise MonitorgenError(f"{path}: not an EfficientPPS ONNX export (make one with `monitorgen export`)")
        if meta.get("version") != str(VERSION):
            raise MonitorgenError(f"{path}: export version {meta.get('version')}, this code reads {VERSION}")
        self.path = path
        self.config = EfficientPPSConfig.from_dict(json.loads(meta["efficientpps_config"]))
        self.taxonomy = (Taxonomy.from_dict(json.loads(meta["taxonomy"]), f"{path}: taxonomy") if "taxonomy" in meta
                         else default_taxonomy())
        self.image_size = tuple(json.loads(meta["image_size"]))
        self.padded_size = tuple(json.loads(meta["padded_size"]))
        self.input_name = self.session.get_inputs()[0].name

    def eval(self) -> "OnnxEfficientPPS":
        return self

    def _resize(self, image: torch.Tensor) -> torch.Tensor:
        """As ``EfficientPPS.preprocess`` resizes (same call, same arguments), then the graph's size check."""
        if image.ndim != 3 or image.shape[0] != 3 or not image.is_floating_point():
            raise ValueError(f"expected a [3, H, W] float tensor, got {tuple(image.shape)} {image.dtype}")
        h, w = image.shape[-2:]
        size = self.check_input(h, w)
        s = 1.0 if self.config.input_size is None else self.config.input_size / max(h, w)
        return image if size == (h, w) else F.interpolate(image[None], size=size, mode="bilinear", align_corners=False,
                                                         antialias=s < 1)[0]

    def check_input(self, height: int, width: int) -> tuple[int, int]:
        """The network size of a ``height x width`` input; a one-line error when the graph takes another."""
        size = network_size(self.config, height, width)
        if size != self.image_size:
            raise MonitorgenError(f"{self.path} takes images of network size {self.image_size[0]} x {self.image_size[1]};"
                                  f" a {height} x {width} input becomes {size[0]} x {size[1]} (export with "
                                  f"--image-size {size[0]} {size[1]})")
        return size

    def run_graph(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """The graph on one network-size image ``[3, h, w]``: its outputs as CPU tensors, by name."""
        arrays = self.session.run(None, {self.input_name: np.ascontiguousarray(x[None].numpy(), dtype=np.float32)})
        return {name: torch.from_numpy(a) for name, a in zip(OUTPUTS, arrays)}

    def _heads(self, images: list[torch.Tensor]):
        if not isinstance(images, (list, tuple)) or not images:
            raise ValueError("images must be a non-empty list of [3, H, W] float tensors in [0, 1]")
        semantic, part, detections, sizes, original = [], [], [], [], []
        for image in images:
            x = self._resize(image)
            out = self.run_graph(x)
            semantic.append(out["semantic_logits"][0])
            part.append(out["part_logits"][0])
            detections.append({k: out[k] for k in ("boxes", "labels", "scores", "masks")})
            sizes.append(tuple(x.shape[-2:]))
            original.append(tuple(image.shape[-2:]))
        return torch.stack(semantic), torch.stack(part), detections, sizes, original

    @torch.no_grad()
    def __call__(self, images: list[torch.Tensor], fusion: str | None = None) -> list[dict[str, torch.Tensor]]:
        semantic, part, detections, sizes, original = self._heads(images)
        return self.postprocess(semantic, part, detections, sizes, original, fusion)

    @torch.no_grad()
    def predict_fusions(self, images: list[torch.Tensor], fusions: tuple[str, ...] = ("M_B", "M_C", "M_T", "M_P")):
        """As ``EfficientPPS.predict_fusions``: every fusion from one graph run per image."""
        fusions = tuple(check_fusion(f) for f in fusions)
        semantic, part, detections, sizes, original = self._heads(images)
        return self._postprocess(semantic, part, detections, sizes, original, fusions)
