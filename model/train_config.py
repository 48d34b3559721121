"""The training run's typed configuration: every hyperparameter a named field with a default, read from TOML.

A config file has top-level training fields and two tables, ``[model]`` (the network:
:class:`model.config.EfficientPPSConfig`) and ``[augment]`` (:class:`model.augment.AugmentConfig`); a
field left out keeps its default. ``TrainConfig()`` IS the embedded CPU default that ``make train`` runs
(``configs/default.toml`` spells it out; a test keeps the two equal). TOML has no null: an optional field
is set to "none" with the string ``"none"``.

Unknown fields and values of the wrong type are one-line :class:`monitorgen.errors.MonitorgenError`\\ s
naming the field. Owns the config only; the engine (:mod:`model.engine`) reads it.
"""

from __future__ import annotations

import dataclasses
import difflib
import tomllib
import types
import typing
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from monitorgen.errors import MonitorgenError

from .augment import AugmentConfig
from .config import EfficientPPSConfig, with_legacy_defaults

NONE = "none"
"""How TOML spells None for an optional field."""

BEST_METRICS = ("PartPQ", "PQ", "mIoU")


def _default_model() -> EfficientPPSConfig:
    # 480 px, the test sets' size: over training seeds 0-2 it beat 320 px on D1, D2 and the seal in every seed
    # (docs/training.md, "Configs over training seeds") for 1.6x the time (about 14 min on 2 cores).
    return EfficientPPSConfig(input_size=480)


@dataclass(frozen=True)
class TrainConfig:
    """A training run: optimisation, schedule, data, logging, the network and the augmentation.

    Attributes:
        seed: seeds the network's initialisation, the epoch shuffles, the augmentation and the RPN/RoI
            sampling (torch, numpy and python generators); same seed and config, same loss curve on a CPU.
        epochs: passes over the train split.
        batch_size: images per optimiser step and process (with torchrun the global batch is
            ``batch_size * WORLD_SIZE``).
        max_steps: stop after this many optimiser steps in all (None: run every epoch); the learning-rate
            schedule still spans ``epochs``, so a stopped run resumes onto the same curve.
        lr: AdamW peak learning rate.
        backbone_lr_factor: the pretrained backbone's learning rate is ``lr * backbone_lr_factor``.
        weight_decay: AdamW decoupled weight decay.
        betas: AdamW (beta1, beta2).
        warmup_steps: linear warm-up from 0.1 ``lr`` over this many steps, then cosine decay.
        min_lr_fraction: the cosine ends at ``lr * min_lr_fraction`` after the last step.
        grad_clip_norm: clip the gradients' global norm to this (None: no clipping).
        amp: mixed precision (torch.autocast float16 + GradScaler) when the device is CUDA; ignored on a CPU.
        device: ``"auto"`` (CUDA if available), ``"cpu"`` or ``"cuda"``.
        num_workers: DataLoader worker processes (0: load in the training process).
        prefetch: with ``num_workers = 0``, load the next batch in a background thread while the current step
            runs (the same batches in the same order: every item's augmentation has its own seeded stream). Off
            by default: on 2 busy cores the thread slowed training (1.42-1.55 against 1.75-1.78 images/s) and
            two runs of one seed ended 20 steps at different losses (4.130, 4.159), so it is not bit-reproducible.
        val_every: validate every this many epochs (and after the last).
        val_fusion: the fusion variant scored during validation (``M_B``, ``M_C``, ``M_T``, ``M_P``).
        val_max_images: validate on at most this many val images (None: all).
        best_metric: which validation score picks ``checkpoint_best.pt``: ``"PartPQ"`` (total, the
            paper's metric), ``"PQ"`` or ``"mIoU"`` (semantic mean IoU).
        checkpoint_every_steps: also write ``checkpoint_last.pt`` every this many steps within an epoch
            (0: at each epoch's end only); a kill loses at most the steps since the last one.
        log_every_steps: a ``log.csv`` row of the losses every this many steps.
        part_class_balance: the part loss's class-balance exponent ``beta`` (:class:`model.losses.PartLoss`):
            each pixel's cross-entropy weighted by ``f_c ** -beta`` (``f_c`` its class's share of the batch's
            valid pixels) before the top-k; 0.5 (default): the rare seal weighs about 12x a plain pixel on make
            train's shares; 0: the plain top-k loss (in 3 training seeds of each, the plain loss left the seal
            unlearned in one, D1 seal IoU 0.00; the default learned it in all three, 0.33-0.34:
            docs/training.md, "Configs over training seeds").
        ema_decay: keep an exponential moving average of the weights with this decay (0: off; e.g. 0.98, a
            window of about 50 steps); validation, ``checkpoint_best.pt`` and the final network use it
            (:mod:`model.engine.ema`).
        ema_tau_steps: the average's ramp: its decay rises as ``ema_decay (1 - exp(-step / ema_tau_steps))``.
        part_lovasz_weight: factor of a Lovasz-softmax term (IoU surrogate per present part class, pixels
            pooled over the batch) added to the part loss; 1.0 (default); 0: off.
            Both are training-only (the network and its checkpoints do not change), so a run may resume
            with other values.
        model: the network (``[model]`` table).
        augment: the training augmentation (``[augment]`` table).
    """

    seed: int = 0
    epochs: int = 8
    batch_size: int = 4
    max_steps: int | None = None
    lr: float = 1e-3
    backbone_lr_factor: float = 0.5
    weight_decay: float = 1e-4
    betas: tuple[float, float] = (0.9, 0.999)
    warmup_steps: int = 30
    min_lr_fraction: float = 0.02
    grad_clip_norm: float | None = 10.0
    amp: bool = True
    device: str = "auto"
    num_workers: int = 0
    prefetch: bool = False
    val_every: int = 1
    val_fusion: str = "M_P"
    val_max_images: int | None = None
    best_metric: str = "PartPQ"
    checkpoint_every_steps: int = 0
    log_every_steps: int = 5
    part_class_balance: float = 0.5
    part_lovasz_weight: float = 1.0
    ema_decay: float = 0.0
    ema_tau_steps: float = 32.0
    model: EfficientPPSConfig = field(default_factory=_default_model)
    augment: AugmentConfig = field(default_factory=AugmentConfig)

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "val_every", "log_every_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("warmup_steps", "num_workers", "checkpoint_every_steps"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1 or \"none\", got {self.max_steps}")
        if self.lr <= 0 or self.backbone_lr_factor < 0 or self.weight_decay < 0:
            raise ValueError("lr must be > 0, backbone_lr_factor and weight_decay >= 0")
        if not 0 <= self.min_lr_fraction <= 1:
            raise ValueError(f"min_lr_fraction must lie in [0, 1], got {self.min_lr_fraction}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise ValueError(f"device must be 'auto', 'cpu' or 'cuda', got {self.device!r}")
        if self.best_metric not in BEST_METRICS:
            raise ValueError(f"best_metric must be one of {', '.join(BEST_METRICS)}, got {self.best_metric!r}")
        if not 0.0 <= self.part_class_balance <= 1.0:
            raise ValueError(f"part_class_balance must lie in [0, 1], got {self.part_class_balance}")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"ema_decay must lie in [0, 1), got {self.ema_decay}")
        if self.ema_tau_steps <= 0.0:
            raise ValueError(f"ema_tau_steps must be > 0, got {self.ema_tau_steps}")
        if self.part_lovasz_weight < 0.0:
            raise ValueError(f"part_lovasz_weight must be >= 0, got {self.part_lovasz_weight}")
        if self.val_fusion not in ("M_B", "M_C", "M_T", "M_P"):
            raise ValueError(f"val_fusion must be M_B, M_C, M_T or M_P, got {self.val_fusion!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain data (nested dicts, lists), e.g. for a checkpoint's ``extra``."""
        return dataclasses.asdict(self)

    def to_toml(self) -> str:
        """The resolved config as TOML that :func:`load_config` reads back to an equal config."""
        top = {k: v for k, v in self.to_dict().items() if k not in ("model", "augment")}
        lines = ["# Resolved training config (model.train_config.TrainConfig); every field spelled out."]
        lines += [f"{k} = {_toml_value(v)}" for k, v in top.items()]
        for table in ("model", "augment"):
            lines += ["", f"[{table}]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in self.to_dict()[table].items()]
        return "\n".join(lines) + "\n"


def _toml_value(v: Any) -> str:
    if v is None:
        return f'"{NONE}"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


# --- reading and checking --------------------------------------------------------------------------------


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """``value`` (as TOML gives it) as type ``tp``, or a MonitorgenError naming the field."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if type(None) in args and value == NONE:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, where)
            except MonitorgenError as e:
                errors.append(e)
        raise errors[0] if errors else MonitorgenError(f"{where}: bad value {value!r}")
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list):
            raise MonitorgenError(f"{where}: expected a list, got {_kind(value)} {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise MonitorgenError(f"{where}: expected a list of {len(args)} values, got {len(value)}")
        return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if tp is bool:
        if not isinstance(value, bool):
            raise MonitorgenError(f"{where}: expected true or false, got {_kind(value)} {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise MonitorgenError(f"{where}: expected an integer, got {_kind(value)} {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise MonitorgenError(f"{where}: expected a number, got {_kind(value)} {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise MonitorgenError(f"{where}: expected a string, got {_kind(value)} {value!r}")
        return value
    raise MonitorgenError(f"{where}: unsupported field type {tp}")


def _kind(value: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "a list",
            dict: "a table"}.get(type(value), type(value).__name__)


def _build(cls, table: dict, where: str, base=None):
    """An instance of dataclass ``cls`` from a TOML table over ``base`` (default: ``cls()``)."""
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in fields(cls)}
    values = {}
    for key, value in table.items():
        name = f"{where}{key}"
        if key not in known:
            close = sorted(k for k in known if k.startswith(key)) or difflib.get_close_matches(key, known, n=1)
            hint = f"; did you mean '{where}{close[0]}'?" if close else f"; see {cls.__module__}.{cls.__name__}"
            raise MonitorgenError(f"unknown config field {name!r}{hint}")
        tp = hints[key]
        if dataclasses.is_dataclass(tp):
            if not isinstance(value, dict):
                raise MonitorgenError(f"{name}: expected a table [{name}], got {_kind(value)}")
            values[key] = _build(tp, value, f"{name}.", getattr(base, key) if base is not None else None)
        else:
            values[key] = _coerce(value, tp, name)
    try:
        return dataclasses.replace(base, **values) if base is not None else cls(**values)
    except (ValueError, TypeError) as e:
        raise MonitorgenError(f"bad config ({where.rstrip('.') or 'top level'}): {e}") from None


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"model.input_size=64"`` -> (["model", "input_size"], 64); the value is read as TOML
    (a bare word that is not TOML counts as a string)."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise MonitorgenError(f"--set {text!r}: expected KEY=VALUE (e.g. epochs=2 or model.input_size=64)")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return [k.strip() for k in key.split(".")], value


def load_config(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """The config of ``path`` (a TOML file; None: the embedded default) with ``KEY=VALUE`` overrides."""
    table: dict = {}
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise MonitorgenError(f"{path}: config file not found")
        try:
            table = tomllib.loads(path.read_text())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise MonitorgenError(f"{path}: not valid TOML ({str(e).splitlines()[0]})") from None
    for text in overrides:
        keys, value = parse_override(text)
        node = table
        for k in keys[:-1]:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise MonitorgenError(f"--set {text!r}: {k!r} is not a table")
        node[keys[-1]] = value
    where = f"{path}: " if path is not None else ""
    try:
        return _build(TrainConfig, table, "", TrainConfig())
    except MonitorgenError as e:
        raise MonitorgenError(f"{where}{e}") from None


def config_from_dict(d: dict) -> TrainConfig:
    """Inverse of :meth:`TrainConfig.to_dict` (a checkpoint's stored config)."""
    def plain(x):
        if x is None:
            return NONE
        if isinstance(x, dict):
            return {k: plain(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [plain(v) for v in x]
        return x

    if isinstance(d.get("model"), dict):  # a run stored before a network field existed resumes as it was built
        d = {**d, "model": with_legacy_defaults(d["model"])}
    return _build(TrainConfig, plain(d), "", TrainConfig())
