"""The run folder ``RUN/`` and the checks made before anything is written to it.

``RUN/``: ``config.toml`` (the resolved config), ``checkpoint_last.pt`` (the resume state,
:mod:`model.engine.resume`), ``checkpoint_best.pt`` (the network, its weight average where kept, at its best
validation, with those val scores), ``log.csv`` (:mod:`model.engine.log`), ``val_scores.json`` (written when the
run ends: best and last scores), ``tensorboard/`` where the ``tensorboard`` package is installed.

:func:`plan_run` checks the dataset, the config and the folder, and reads the checkpoint to resume, raising a
one-line :class:`MonitorgenError` and writing nothing on bad input. Owns the folder's files; what
``checkpoint_last.pt`` holds is the resume state's.
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass
from pathlib import Path

from monitorgen.errors import MonitorgenError
from monitorgen.formats.dataset import dataset_taxonomy
from monitorgen.io import atomic_write_bytes, read_json
from monitorgen.taxonomy import Taxonomy

from ..data import EvalSet, items, read_meta
from ..export import checkpoint as ckpt
from ..train_config import TrainConfig, config_from_dict, load_config
from .log import Log, log_columns
from .optim import Training
from .resume import STATE_KIND, State


@dataclass(frozen=True)
class RunPaths:
    root: Path

    @property
    def last(self) -> Path:
        return self.root / "checkpoint_last.pt"

    @property
    def best(self) -> Path:
        return self.root / "checkpoint_best.pt"

    @property
    def config(self) -> Path:
        return self.root / "config.toml"

    @property
    def log(self) -> Path:
        return self.root / "log.csv"

    @property
    def scores(self) -> Path:
        return self.root / "val_scores.json"


@dataclass
class Plan:
    """Everything checked before anything is written."""

    dataset: Path
    paths: RunPaths
    config: TrainConfig
    meta: dict
    state: dict | None  # the payload of checkpoint_last.pt when resuming
    taxonomy: Taxonomy  # the dataset's classes and parts: the network is sized from them


def plan_run(dataset: str | Path, out: str | Path, config_path: str | Path | None = None,
             overrides: tuple[str, ...] | list[str] = (), resume: bool = False) -> Plan:
    """Check dataset, config and run folder; read the checkpoint to resume. Raises MonitorgenError, writes nothing.

    With ``resume`` and no config given, the run's own stored config is used; a given config must describe
    the same network (another architecture is an error); other fields may change (a warning is printed).
    ``resume`` on a run folder without a checkpoint starts a new run (what ``make train`` relies on).
    """
    dataset, paths = Path(dataset), RunPaths(Path(out))
    meta = read_meta(dataset)
    taxonomy = dataset_taxonomy(meta, dataset / "dataset.json")
    if not items(dataset, "train", meta):
        raise MonitorgenError(f"{dataset}: the train split is empty (nothing to train on)")
    if paths.root.exists() and not paths.root.is_dir():
        raise MonitorgenError(f"{paths.root}: exists and is not a folder")
    given = config_path is not None or bool(overrides)
    config = load_config(config_path, tuple(overrides)) if given else None
    state = None
    if paths.last.exists():
        if not resume:
            raise MonitorgenError(f"{paths.root}: holds a training run; pass --resume to continue it or choose "
                                  f"another --out")
        state = ckpt.read(paths.last)
        config = _resumed_config(state, config, paths)
        stored_taxonomy = ckpt.taxonomy(state, paths.last)
        if not stored_taxonomy.same_ids(taxonomy):
            raise MonitorgenError(f"{paths.last}: trained on other classes than {dataset} "
                                  f"({stored_taxonomy.difference(taxonomy)}); choose another --out")
    config = config or TrainConfig()
    try:
        config = dataclasses.replace(config, model=config.model.for_taxonomy(taxonomy))
    except ValueError as e:
        raise MonitorgenError(f"{dataset}: {e}") from None
    return Plan(dataset, paths, config, meta, state, taxonomy)


def _resumed_config(payload: dict, config: TrainConfig | None, paths: RunPaths) -> TrainConfig:
    """The config a resumed run goes on with: ``config`` (checked against the stored one), else the stored one."""
    extra = payload.get("extra") or {}
    if extra.get("kind") != STATE_KIND or "train_config" not in extra:
        raise MonitorgenError(f"{paths.last}: not a training checkpoint (no optimizer state); choose another --out")
    try:
        stored = config_from_dict(extra["train_config"])
    except MonitorgenError as e:
        raise MonitorgenError(f"{paths.last}: its training config does not load ({e})") from None
    if stored.model.to_dict() != payload.get("config"):
        raise MonitorgenError(f"{paths.last}: network config and training config disagree")
    if config is None:
        return stored
    check_same_network(config, stored, paths.last)
    changed = [f.name for f in dataclasses.fields(TrainConfig) if getattr(config, f.name) != getattr(stored, f.name)]
    if changed:
        print(f"Warning: resuming {paths.root} with changed fields: {', '.join(changed)}", file=sys.stderr)
    return config


def check_same_network(config: TrainConfig, stored: TrainConfig, where: Path) -> None:
    """One-line error when the checkpoint at ``where`` holds another architecture than ``config.model``."""
    a, b = config.model.to_dict(), stored.model.to_dict()
    counts = ("num_semantic_classes", "num_part_classes")  # None: the dataset's, checked against the checkpoint's
    diff = [k for k in a if a[k] != b.get(k) and not (k in counts and None in (a[k], b.get(k)))]
    if diff:
        k = diff[0]
        raise MonitorgenError(f"{where}: checkpoint of another architecture ({k} {b.get(k)!r} there, {a[k]!r} in "
                              f"the config{'' if len(diff) == 1 else f'; {len(diff)} fields differ'})")


def open_run_folder(plan: Plan, resume_step: int | None) -> Log:
    """Make the folder, write its ``config.toml``, open ``log.csv`` (kept up to ``resume_step`` when resuming)."""
    paths = plan.paths
    paths.root.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(paths.config, plan.config.to_toml().encode())
    log = Log(paths.log, resume_step, log_columns(plan.taxonomy))
    if plan.state is None and paths.scores.exists():
        paths.scores.unlink()
    return log


def metric_value(scores: dict, name: str) -> float | None:
    v = scores.get(name)
    if v is None and name != "mIoU":
        v = scores.get("mIoU")  # PartPQ missing (no class present): fall back
    return v


def keep_if_best(path: Path, training: Training, config: TrainConfig, state: State, scores: dict,
                 always: bool) -> None:
    """``checkpoint_best.pt`` from the network (its weight average where kept) when ``config.best_metric``
    improved on ``state``'s best, or ``always``; ``state`` then records the new best."""
    value = metric_value(scores, config.best_metric)
    if state.best_value is None or (value is not None and value > state.best_value) or always:
        state.best_value, state.best_epoch, state.best_val = value, state.epoch + 1, scores
        with training.averaged():
            ckpt.save(path, training.net, config.model, extra={
                "kind": "best", "epoch": state.epoch + 1, "step": state.step,
                "val": {k: v for k, v in scores.items() if v is not None}, "metric": config.best_metric,
                "train_config": config.to_dict(), **({"weights": "ema"} if training.ema is not None else {})})


def run_result(plan: Plan, state: State, valset: EvalSet) -> dict:
    """The contents of ``val_scores.json``: where the run ended, its speed, its best and last val scores."""
    config = plan.config
    return {
        "complete": state.epoch >= config.epochs, "epoch": state.epoch, "step": state.step,
        "train_seconds": round(state.elapsed_s, 1), "images": state.images,
        "images_per_s": round(state.images / state.elapsed_s, 3) if state.elapsed_s else None,
        "best_metric": config.best_metric, "best_epoch": state.best_epoch,
        "best": state.best_val, "last": state.last_val, "fusion": config.val_fusion,
        "val_images": len(valset) if config.val_max_images is None else min(len(valset), config.val_max_images),
        "dataset": str(plan.dataset),
    }


def read_scores(run: str | Path) -> dict:
    return read_json(RunPaths(Path(run)).scores)
