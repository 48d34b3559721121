"""What a run reports: ``RUN/log.csv`` (TensorBoard beside it where installed) and the lines on stderr.

``log.csv`` has the columns of :func:`log_columns`: a ``train`` row every ``log_every_steps`` optimiser steps
with the lr, the images per second and each loss averaged over the steps since the previous row (the
:func:`empty_window` of sums, which the resume state keeps, so that a resumed row averages the same steps), and
a ``val`` row of val scores per validation. On resume the rows after the checkpoint's step are dropped. Owns the
formats of the rows, the progress bar's text and the val line; decides nothing about when they are written.
"""

from __future__ import annotations

import csv
import io
import sys
from pathlib import Path

from tqdm import tqdm

from monitorgen.io import atomic_write_bytes
from monitorgen.taxonomy import Taxonomy

from ..evaluation.val_scores import val_keys

LOSS_NAMES = ("loss_semantic", "loss_part", "loss_objectness", "loss_rpn_box_reg", "loss_classifier",
              "loss_box_reg", "loss_mask")


def log_columns(taxonomy: Taxonomy) -> tuple[str, ...]:
    """``log.csv``'s columns: the losses, then the val scores of ``taxonomy``'s classes and parts."""
    return ("kind", "epoch", "step", "elapsed_s", "lr", "images_per_s", "loss", *LOSS_NAMES,
            *(f"val_{k}" for k in val_keys(taxonomy)))


def empty_window() -> dict:
    """Loss sums and the step count since the last train row."""
    return {"count": 0, "sums": dict.fromkeys(LOSS_NAMES, 0.0)}


def add_losses(window: dict, values: dict[str, float]) -> None:
    for k in LOSS_NAMES:
        window["sums"][k] += values.get(k, 0.0)
    window["count"] += 1


class Log:
    """RUN/log.csv (and TensorBoard where installed); on resume, rows after the checkpoint's step are dropped."""

    def __init__(self, path: Path, resume_step: int | None, columns: tuple[str, ...]) -> None:
        self.path = path
        self.columns = columns
        rows = []
        if resume_step is not None and path.is_file():
            with open(path, newline="") as f:
                rows = [r for r in csv.DictReader(f) if r.get("step", "").isdigit() and int(r["step"]) <= resume_step
                        and None not in r.values()]
        text = _csv_text([dict.fromkeys(columns, "") | r for r in rows], columns, header=True)
        atomic_write_bytes(path, text.encode())
        self.file = open(path, "a", newline="")
        self.tb = None
        try:  # tensorboard: an optional dependency
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(path.parent / "tensorboard"), purge_step=resume_step)
        except ImportError:
            pass

    def row(self, **values) -> None:
        self.file.write(_csv_text([values], self.columns, header=False))
        self.file.flush()
        if self.tb is not None:
            for k, v in values.items():
                if isinstance(v, (int, float)) and k not in ("epoch", "step") and v is not None:
                    self.tb.add_scalar(f"{values['kind']}/{k}", v, values["step"])

    def train(self, epoch: int, step: int, elapsed_s: float, lr: float, images_per_s: float, window: dict) -> None:
        """A train row: each loss averaged over ``window``'s steps, and their sum."""
        n, sums = window["count"], window["sums"]
        self.row(kind="train", epoch=epoch, step=step, elapsed_s=elapsed_s, lr=lr, images_per_s=images_per_s,
                 loss=sum(sums.values()) / n, **{k: v / n for k, v in sums.items()})

    def val(self, epoch: int, step: int, elapsed_s: float, scores: dict) -> None:
        self.row(kind="val", epoch=epoch, step=step, elapsed_s=elapsed_s, **{f"val_{k}": v for k, v in scores.items()})

    def close(self) -> None:
        self.file.close()
        if self.tb is not None:
            self.tb.close()


def _csv_text(rows: list[dict], columns: tuple[str, ...], header: bool) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    if header:
        w.writeheader()
    for r in rows:
        w.writerow({k: _fmt(v) for k, v in r.items()})
    return buf.getvalue()


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def progress_bar(total: int, done: int, epoch: int, epochs: int, enabled: bool) -> tqdm:
    """The epoch's progress bar on stderr (``epoch`` counted from 1)."""
    return tqdm(total=total, initial=done, desc=f"epoch {epoch}/{epochs}", unit="step", file=sys.stderr,
                disable=not enabled, dynamic_ncols=True)


def step_text(loss: float, values: dict[str, float], images_per_s: float) -> str:
    """The progress bar's text after a step: the total loss, three of its terms, the speed."""
    return (f"loss {loss:.3f} sem {values.get('loss_semantic', 0):.3f} part {values.get('loss_part', 0):.3f} "
            f"mask {values.get('loss_mask', 0):.3f} {images_per_s:.2f} img/s")


def val_summary(scores: dict) -> str:
    """The val line's scores: PartPQ, PQ, mIoU, the seal's IoU and the instances matched, in %."""
    def f(k):
        v = scores.get(k)
        return "-" if v is None else f"{v:.1f}"

    return (f"PartPQ {f('PartPQ')} PQ {f('PQ')} mIoU {f('mIoU')} seal IoU {f('iou_seal')} "
            f"instances matched {f('instances_recall')} %")
