"""The training set built from a capture: ``monitorgen mask CAPTURE --out DATASET``.

Owns the mask job: reads the capture's manifest and frames (its ground truth only for ``labels="simulator"``;
scoring labels against it is :mod:`monitorgen.quality`'s), checks the part spec against the capture's taxonomy,
runs :mod:`monitorgen.mask` per pose (in ``--workers`` processes), resumes, and writes the dataset format of
:mod:`monitorgen.formats.dataset` (layout there: images, labels, mattes, panoptic PNGs, ``panoptic.json``,
``panoptic_parts.json``, the Panoptic Parts toolkit's specs, ``dataset.json`` with the taxonomy, one record per
finished pose in ``poses/``).

A pose is labelled by one of two paths, chosen per pose from its record
(:func:`monitorgen.formats.manifest.pose_free_classes`): with its placed objects' poses
(:func:`monitorgen.mask.pipeline.mask_pose`), or, where its object records name only their class (or it lists
only the classes present, or the run gives them: ``--classes`` or the manifest's ``classes_present``), from the
objects' own outlines
(:func:`monitorgen.mask.poseless.mask_pose_without_poses`). The record of a pose labelled from its outlines
says so (``labelled_by: "outlines"``, the ``classes`` it was given, and ``ends``: which of the outline's cues
decided the end of each box whose class has a part at one end, or ``"none"``); a placed pose's record is as
before.

What each pose holds (its object records, or its classes) is checked for every pose before a frame is read
(:func:`monitorgen.formats.manifest.objects_problem`): a record with neither a whole pose nor a class, a class
the taxonomy lacks, stops the run with one line and nothing written. A pose whose frames or camera are bad is
skipped with its reason (``--strict``: the run stops).

Class and part ids come from the capture's taxonomy (the manifest's ``taxonomy``; the default one for an older
manifest), never from constants. Every file is written under a temporary name and renamed; a pose counts as
done only when its record is written, after all its files, so a kill loses at most the pose in flight and a
re-run resumes. Must not touch the capture folder, the renderer or the network.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import labels as L
from .errors import MonitorgenError
from .formats import dataset as D
from .formats.dataset import FORMAT, VERSION, PoseSkipped, read_dataset, split_poses  # noqa: F401  (re-exported)
from .geometry import Camera
from .formats.dataset import read_frame, read_frames, write_pose_images
from .formats.manifest import pose_index as capture_index, pose_problem, read_manifest  # noqa: F401
from .formats.manifest import manifest_taxonomy, objects_problem, pose_free_classes, run_classes, too_many_instances
from .io import atomic_write_bytes, encode_image, read_json, write_json
from .mask.config import MaskConfig
from .mask.pipeline import PoseMasks, mask_pose
from .mask.placed import PlacedObject
from .mask.poseless import label_without_poses
from .mask.spec import check_spec
from .taxonomy import Taxonomy


@dataclass(frozen=True)
class DatasetConfig:
    """``monitorgen mask``: which capture, where to, how strict, the split, and the pipeline's config."""

    capture: Path
    out: Path
    strict: bool = False
    val_fraction: float = 0.2
    seed: int = 0
    mask: MaskConfig = field(default_factory=MaskConfig)
    workers: int = 1
    """Processes labelling poses at once (``--workers``); the bytes written are the same for any number."""
    labels: str = "auto"
    """``"auto"``: the mask pipeline's labels; ``"simulator"``: the capture's exact ground truth as labels (the
    same poses, split and files otherwise), to measure what the automatic labels cost a trained network."""
    classes: tuple[str, ...] = ()
    """``--classes``: the classes present in every pose whose record names none (no object records and no
    ``classes`` list), e.g. a rig's capture of one class; such poses are labelled from their outlines. Empty:
    the manifest's ``classes_present``, if any (:func:`monitorgen.formats.manifest.run_classes`)."""

    def __post_init__(self) -> None:
        if self.labels not in ("auto", "simulator"):
            raise MonitorgenError(f"--labels must be auto or simulator, got {self.labels!r}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise MonitorgenError(f"--val-fraction must be in [0, 1), got {self.val_fraction}")
        if not 1 <= self.workers <= 64:
            raise MonitorgenError(f"--workers must lie in 1..64, got {self.workers}")


MaskReport = D.LabelReport
"""What a ``mask`` run did (:class:`monitorgen.formats.dataset.LabelReport`)."""


# --- one pose ------------------------------------------------------------------------------------------


def process_pose(capture: Path, out: Path, pose: dict, index: int, image_size, config: DatasetConfig,
                 before_write=None, taxonomy: Taxonomy | None = None) -> dict:
    """Label one pose and write its files; returns its record (written last by the caller).
    ``before_write``: called once the pose is labelled, before its first file is written; ``taxonomy``: the
    capture's (class ids of its objects, part ids; default: the project's own)."""
    problem = pose_problem(pose, index, taxonomy, config.classes)
    if problem:
        raise PoseSkipped(f"{capture / 'manifest.json'}: {problem}")
    pid = pose["id"]
    blue = read_frame(capture, pose["blue"], tuple(image_size) if image_size else None)
    black = read_frame(capture, pose["black"], blue.shape[:2])
    camera = Camera.from_manifest(pose["camera"])
    if (camera.height, camera.width) != blue.shape[:2]:
        raise PoseSkipped(f"{capture / 'manifest.json'}: pose {pid} camera is {camera.width}x{camera.height}, "
                          f"its frames {blue.shape[1]}x{blue.shape[0]}")
    result, placed, path = _label(capture, pose, index, blue, black, camera, config, taxonomy)
    if not result.instances:
        raise PoseSkipped(f"{capture / pose['blue']}: no object found in pose {pid}")
    labels = result.labels if config.labels == "auto" else _simulator_labels(capture, pose, blue.shape[:2])
    textured = list(pose["textured"])
    frames = read_frames(capture, textured, blue.shape[:2])
    if before_write is not None:
        before_write()
    atomic_write_bytes(out / "mattes" / f"{pid}.png",
                       encode_image(np.rint(np.clip(result.alpha, 0, 1) * 65535).astype(np.uint16)))
    images, segments = write_pose_images(out, pose, frames, labels, blue.shape[:2], matte=f"mattes/{pid}.png")
    return {
        "pose": pid, "index": index, "images": images, "segments_info": segments,
        "instances": [vars(x) for x in result.instances], "placed": placed,
        "dropped_regions": result.dropped_regions, **path,
    }


def _label(capture: Path, pose: dict, index: int, blue: np.ndarray, black: np.ndarray, camera: Camera,
           config: DatasetConfig, taxonomy: Taxonomy | None) -> tuple[PoseMasks, int, dict]:
    """The pose's labels by its path: (the masks, objects placed, what its record adds). Placed objects: the
    pipeline on their boxes, nothing added; objects that name only their class (or none, with the classes
    present given): the boxes from the outlines, ``labelled_by``, ``classes`` and ``ends`` (per box of a
    class with a part at one end, the cue that decided that end, ``"none"`` where none did) added."""
    rng = D.label_rng(config.seed, index)
    classes = pose_free_classes(pose, taxonomy, config.classes)
    if classes is None:
        placed = [PlacedObject.from_manifest(o) for o in pose.get("objects", [])]
        return mask_pose(blue, black, placed, camera, config.mask, rng, taxonomy=taxonomy), len(placed), {}
    try:
        result, ends = label_without_poses(blue, black, camera, classes, config.mask, rng, taxonomy)
    except ValueError as e:  # several classes the config has no cues to tell apart
        raise PoseSkipped(f"{capture / 'manifest.json'}: pose {pose['id']}: {e}") from None
    return result, 0, {"labelled_by": "outlines", "classes": classes, "ends": [e.as_dict() for e in ends]}


def _simulator_labels(capture: Path, pose: dict, shape: tuple[int, int]) -> L.LabelMap:
    """The capture's exact ground truth of a pose (``--labels simulator``), checked against the frame size."""
    try:
        gt = L.LabelMap.read(capture / pose["ground_truth"])
    except (KeyError, TypeError, MonitorgenError) as e:
        raise PoseSkipped(f"{capture / 'manifest.json'}: pose {pose['id']} has no readable ground truth ({e})") from None
    if gt.shape != tuple(shape):
        raise PoseSkipped(f"{capture / pose['ground_truth']}: ground truth size differs from the pose's frames")
    return gt


# --- the whole dataset ---------------------------------------------------------------------------------


def _fingerprint(manifest: dict, config: DatasetConfig) -> dict:
    """What determines a dataset's bytes: the capture's seed and arguments, the mask config, the seed."""
    return {"capture_seed": manifest.get("seed"), "capture_arguments": manifest.get("arguments"),
            "mask": config.mask.as_dict(), "seed": config.seed,
            **({"labels": config.labels} if config.labels != "auto" else {}),
            **({"classes": list(config.classes)} if config.classes else {})}


def _prepare_out(out: Path, stamp: Path, fingerprint: dict) -> None:
    """A --workers process's ``before_write``: the folder and its fingerprint (idempotent, atomic)."""
    out.mkdir(parents=True, exist_ok=True)
    write_json(stamp, fingerprint)


def _worker_init() -> None:
    import cv2

    cv2.setNumThreads(1)  # K processes on K cores, not K x OpenCV's thread pool


def _start_workers(capture: Path, out: Path, manifest: dict, config: DatasetConfig, stamp: Path, fingerprint: dict,
                   taxonomy: Taxonomy):
    """With ``config.workers > 1``: a spawned process pool and, per manifest position, the future of
    :func:`process_pose` for every pose the loop of :func:`build_dataset` will label (a valid, first-seen
    id without a finished record). The loop takes the results in manifest order, so records, skips and the
    indexes are written exactly as with one process; a pose not submitted here is labelled in the loop."""
    if config.workers <= 1:
        return None, {}
    import functools
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    before_write = functools.partial(_prepare_out, out, stamp, fingerprint)
    pool = ProcessPoolExecutor(config.workers, mp_context=mp.get_context("spawn"), initializer=_worker_init)
    ahead, seen = {}, set()
    for index, pose in enumerate(manifest["poses"]):
        if pose_problem(pose, index, taxonomy, config.classes) is not None:
            continue
        pid = pose["id"]
        if pid in seen:
            continue
        seen.add(pid)
        rec_path = out / "poses" / f"{pid}.json"
        if rec_path.is_file():
            continue  # the loop resumes it (or, if its files are gone, labels it itself)
        ahead[index] = pool.submit(process_pose, capture, out, pose, capture_index(pose, index),
                                   manifest.get("image_size"), config, before_write, taxonomy)
    return pool, ahead


def _stopping_workers(items, pool):
    """``items``, then the pool shut down (pending poses cancelled) however the loop over them ends: on an
    error or ``--strict`` stop the generator is closed as the loop unwinds, which runs the ``finally``."""
    try:
        yield from items
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)


def build_dataset(config: DatasetConfig, progress: bool = True) -> MaskReport:
    """Label every complete pose of the capture into ``config.out`` (resuming), then write the indexes."""
    capture, out = Path(config.capture), Path(config.out)
    manifest = read_manifest(capture)
    taxonomy = manifest_taxonomy(manifest, str(capture / "manifest.json"))
    # The part spec names classes and parts of the capture's object set; a mistake is one line, nothing written.
    config = replace(config, mask=replace(config.mask, parts=check_spec(config.mask.parts, taxonomy)))
    # The classes of the poses that name none: --classes, else the manifest's classes_present.
    config = replace(config, classes=run_classes(manifest, config.classes, taxonomy, str(capture / "manifest.json")))
    # What is in each pose (placed objects, or classes) is checked for every pose before anything is written.
    crowded = next((why for why in map(too_many_instances, manifest["poses"]) if why), None)
    unusable = crowded or objects_problem(manifest["poses"], taxonomy, config.classes)
    if unusable:
        raise MonitorgenError(f"{capture / 'manifest.json'}: {unusable}")
    fingerprint = json.loads(json.dumps(_fingerprint(manifest, config)))  # as it reads back (tuples -> lists)
    stamp = out / D.FINGERPRINT
    D.check_dataset_out(out, fingerprint)
    # Nothing is written until a pose is labelled: a run that labels nothing leaves no trace.
    ready = []

    def prepare() -> None:
        if not ready:
            out.mkdir(parents=True, exist_ok=True)
            write_json(stamp, fingerprint)
            ready.append(True)

    report = MaskReport()
    records = []
    poses = manifest["poses"]
    from tqdm import tqdm

    bar = tqdm(poses, desc="mask", unit="pose", file=sys.stderr, disable=not progress)
    pool, ahead = _start_workers(capture, out, manifest, config, stamp, fingerprint, taxonomy)
    seen: set[str] = set()
    for index, pose in _stopping_workers(enumerate(bar), pool):
        problem = pose_problem(pose, index, taxonomy, config.classes)
        pid = pose["id"] if problem is None else (pose.get("id") if isinstance(pose, dict) else None)
        pid = pid if isinstance(pid, str) and pid else f"#{index}"
        if problem is None and pid in seen:
            problem = f"pose {pid}: 'id' repeats an earlier pose's"
        seen.add(pid)
        rec_path = out / "poses" / f"{pid}.json"
        if problem is None and rec_path.is_file():
            rec = read_json(rec_path)
            if all((out / im["label"]).is_file() and (out / im["file"]).is_file() for im in rec["images"]):
                records.append(rec)
                report.resumed += 1
                continue
        try:
            if problem:
                raise PoseSkipped(f"{capture / 'manifest.json'}: {problem}")
            if index in ahead:  # labelled by a --workers process (same function, same bytes)
                rec = ahead.pop(index).result()
            else:
                rec = process_pose(capture, out, pose, capture_index(pose, index), manifest.get("image_size"), config,
                                   prepare, taxonomy)
        except PoseSkipped as e:
            if config.strict:
                raise MonitorgenError(str(e)) from None
            report.skipped.append((str(pid), str(e)))
            tqdm.write(f"Warning: skipped {pid}: {e}", file=sys.stderr)
            continue
        write_json(rec_path, rec)
        records.append(rec)
        report.done += 1
    bar.close()
    if not records:
        first = report.skipped[0][1] if report.skipped else f"{capture / 'manifest.json'}: lists no poses"
        raise MonitorgenError(f"no pose labelled ({len(report.skipped)} skipped); first: {first}")
    prepare()
    write_indexes(out, capture, manifest, records, report, config)
    report.images = sum(len(r["images"]) for r in records)
    return report


def write_indexes(out: Path, capture: Path, manifest: dict, records: list[dict], report: MaskReport,
                  config: DatasetConfig) -> None:
    """dataset.json, panoptic.json, panoptic_parts.json and the toolkit's specs from the finished pose records
    (:func:`monitorgen.formats.dataset.write_indexes`), with the capture's taxonomy."""
    parts = config.mask.parts
    D.write_indexes(out, manifest_taxonomy(manifest), records, capture=capture, seed=config.seed,
                    val_fraction=config.val_fraction, mask_config=config.mask.as_dict(), labels=config.labels,
                    part_spec={"name": parts.name, "source": parts.source, "sha256": parts.sha256},
                    skipped=report.skipped)
