"""EfficientPPS checkpoints: the weights plus the network's config as a plain dict, loadable with
``torch.load(weights_only=True)`` (no pickled code, so a checkpoint from elsewhere cannot run anything).

Layout: ``{"format": "efficientpps", "version": 1, "config": {...}, "taxonomy": {...}, "state_dict": {...},
"extra": {...}}``. ``taxonomy`` is the classes and parts the network was sized for and trained on
(:meth:`monitorgen.taxonomy.Taxonomy.to_dict`); a checkpoint written before it existed has none and reads as
the default taxonomy (the only one there was). ``extra`` is for the trainer (epoch, metrics, optimiser state)
and must itself be plain data and tensors.
Nothing is pickled by class or module path (``weights_only``), so moving a module never breaks an existing
checkpoint. Files are written atomically (temporary name, then rename). Owns the file format only.
"""

from __future__ import annotations

import io
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from monitorgen.errors import MonitorgenError
from monitorgen.io import atomic_write_bytes
from monitorgen.taxonomy import Taxonomy, default_taxonomy

from ..config import EfficientPPSConfig, with_legacy_defaults
from ..efficientpps import EfficientPPS

FORMAT = "efficientpps"
VERSION = 1


def save(path: str | Path, net: torch.nn.Module, config: EfficientPPSConfig | None = None, extra: dict[str, Any] | None = None) -> None:
    """Write ``net``'s weights and config (default ``net.config``) to ``path`` atomically."""
    if getattr(net, "backbone_folded", False):
        raise ValueError("a network with folded batch norms cannot be saved; save before folding")
    config = config or net.config
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "config": config.to_dict(),
        "taxonomy": net.taxonomy.to_dict(),
        "state_dict": {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()},
        "extra": extra or {},
    }
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def read(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """The checkpoint's payload dict, checked; a missing or foreign file is a one-line MonitorgenError."""
    path = Path(path)
    if not path.is_file():
        raise MonitorgenError(f"{path}: checkpoint not found")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except (pickle.UnpicklingError, zipfile.BadZipFile, RuntimeError, EOFError, ValueError) as e:
        raise MonitorgenError(f"{path}: not an EfficientPPS checkpoint ({str(e).splitlines()[0][:120]})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise MonitorgenError(f"{path}: not an EfficientPPS checkpoint")
    if payload.get("version") != VERSION:
        raise MonitorgenError(f"{path}: checkpoint version {payload.get('version')}, this code reads {VERSION}")
    if isinstance(payload.get("config"), dict):  # fields added since it was written: the values it was built with
        payload["config"] = with_legacy_defaults(payload["config"])
    return payload


def taxonomy(payload: dict[str, Any], path: str | Path = "checkpoint") -> Taxonomy:
    """The taxonomy a checkpoint's payload (:func:`read`) carries; the default one for an older checkpoint."""
    if payload.get("taxonomy") is None:
        return default_taxonomy()
    return Taxonomy.from_dict(payload["taxonomy"], f"{path}: taxonomy")


def load(path: str | Path, map_location: str | torch.device = "cpu", fold_batch_norm: bool = False) -> torch.nn.Module:
    """The network stored at ``path``, in eval mode. The backbone is built without ImageNet weights (the
    checkpoint holds all weights), so loading never needs the pretrained files. ``fold_batch_norm`` folds
    the frozen backbone BNs into the convs for faster inference (the result cannot be saved again)."""
    payload = read(path, map_location)
    tax = taxonomy(payload, path)
    try:
        config = EfficientPPSConfig.from_dict(payload["config"])
        net = EfficientPPS(config, taxonomy=tax, pretrained=False, weights_path=None)
    except (TypeError, ValueError) as e:
        raise MonitorgenError(f"{path}: bad network config in checkpoint ({e})") from None
    try:
        net.load_state_dict(payload["state_dict"])
    except RuntimeError as e:
        raise MonitorgenError(f"{path}: weights do not fit the stored config ({str(e).splitlines()[0][:120]})") from None
    # Keep the stored config (pretrained flag included) as the record of how the weights were made.
    net.config = config
    if fold_batch_norm and config.frozen_backbone_bn:
        net.fold_backbone_batch_norm()
    return net.to(map_location).eval()
