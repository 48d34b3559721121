"""The dataset and test-set format (``dataset.json`` format ``monitorgen-dataset`` version 1): writers, readers,
the split, COCO panoptic and the Panoptic Parts tables, all from the taxonomy the data carries.

Layout (``monitorgen mask``, ``label-depth`` and every test set of ``monitorgen testsets``)::

    DATASET/images/<pose>_<frame>.<ext>   the image (a capture's textured frame, bytes copied; a test set's render)
    DATASET/labels/<pose>_<frame>.png     3-channel label PNG (monitorgen.labels): R semantic, G instance, B part
    DATASET/mattes/<pose>.png             16-bit opacity matte of the pose (mask only)
    DATASET/panoptic/<pose>_<frame>.png   COCO panoptic PNG: segment id = R + 256 G + 256^2 B
    DATASET/panoptic.json                 COCO panoptic: images, annotations (segments_info), categories (isthing)
    DATASET/panoptic_parts.json           the class/part table in the Panoptic Parts dataset-spec style
    DATASET/panoptic_parts_datasetspec.yaml, panoptic_parts_evalspec.yaml
                                          the toolkit's own specs of the taxonomy (:mod:`.panoptic_parts`)
    DATASET/dataset.json                  the taxonomy, classes, parts, split, every image's record
    DATASET/poses/<pose>.json             one record per finished pose (the resume marker, written last);
    DATASET/poses/_fingerprint.json       what determines the bytes (the run folder's marker)

``dataset.json`` carries the taxonomy twice: the version-1 tables (``classes``, ``thing_ids``, ``stuff_ids``,
``parts``, ``part_parent``, ``panoptic_parts``) and ``taxonomy`` (:meth:`~monitorgen.taxonomy.Taxonomy.to_dict`),
which readers use (:func:`dataset_taxonomy`; a dataset without it reads as the default taxonomy).

Owns the format only: labelling is the jobs' (:mod:`monitorgen.dataset`, :mod:`monitorgen.label_depth`,
:mod:`monitorgen.testsets`). Ground floor: imports only labels, io, errors and taxonomy.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .. import labels as L
from ..errors import MonitorgenError
from ..io import atomic_write_bytes, encode_image, read_image, read_json, write_json
from ..taxonomy import VOID, Taxonomy, default_taxonomy
from . import panoptic_parts as PP
from .manifest import MAX_INSTANCES, taxonomy_tables
from .runs import check_run_folder

FORMAT = "monitorgen-dataset"
VERSION = 1
DATASET_JSON = "dataset.json"
FINGERPRINT = "poses/_fingerprint.json"
"""What determines a labelled dataset's bytes, written before its first pose (the run folder's marker)."""
LABEL_FORMAT = "RGB PNG: R semantic id, G instance id (0 stuff/void, 1..N things), B part id"
MATTE_FORMAT = "16-bit gray PNG: opacity alpha * 65535"


# --- the taxonomy in a dataset ---------------------------------------------------------------------------


def dataset_taxonomy(meta: Mapping[str, Any], where: str | Path = DATASET_JSON) -> Taxonomy:
    """The taxonomy of a dataset's labels, the one reader of it: its ``taxonomy`` entry; else, for a dataset
    written before the taxonomy travelled whole, the version-1 tables (``classes``, ``stuff_ids``,
    ``thing_ids``, ``parts``, ``part_parent``); else (older than both) the default taxonomy. Tables that do not
    form a taxonomy in its order (void, stuff, things; parts by class) are one line naming ``where``."""
    doc = meta.get("taxonomy")
    if doc is not None:
        return Taxonomy.from_dict(doc, f"{where}: taxonomy")
    classes = meta.get("classes")
    if classes is None:
        return default_taxonomy()
    try:
        classes = [str(c) for c in classes]
        stuff_ids = [int(i) for i in meta.get("stuff_ids", [])]
        thing_ids = [int(i) for i in meta["thing_ids"]]
        parts = [str(p) for p in meta.get("parts", ["none"])]
        parent = {int(k): int(v) for k, v in (meta.get("part_parent") or {}).items()}
        plist: dict[str, list[str]] = {}
        for pid in range(1, len(parts)):
            cls = classes[parent[pid]]
            plist.setdefault(cls, []).append(parts[pid].removeprefix(cls + "_"))
        tax = Taxonomy(tuple(classes[i] for i in stuff_ids), tuple(classes[i] for i in thing_ids),
                       tuple((c, tuple(p)) for c, p in plist.items()), str(meta.get("objects", "")))
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as e:
        raise MonitorgenError(f"{where}: its classes and parts do not form a taxonomy ({e!r})") from None
    except MonitorgenError as e:
        raise MonitorgenError(f"{where}: {e}") from None
    if list(tax.semantic_classes) != classes or list(tax.part_classes) != parts or tax.part_parent != parent:
        raise MonitorgenError(f"{where}: classes {classes} and parts {parts} are not in taxonomy order "
                              "(void, stuff, things; parts by class)")
    return default_taxonomy() if tax.same_ids(default_taxonomy()) else tax


def background_class(taxonomy: Taxonomy) -> int:
    """The id of the pixels no object claims in the cell (the monitor or the table): the stuff class
    ``table`` when the taxonomy has it, else its first stuff class, else void."""
    if "table" in taxonomy.stuff:
        return taxonomy.class_id("table")
    return taxonomy.stuff_ids[0] if taxonomy.stuff_ids else VOID


def panoptic_parts_table(taxonomy: Taxonomy) -> dict[str, Any]:
    """The class/part table in the Panoptic Parts dataset-spec style (scene class -> part classes)."""
    names = taxonomy.semantic_classes
    return {
        "scene_class2part_classes": {
            names[c]: [taxonomy.part_name(p) for p in taxonomy.parts_of.get(c, ())] for c in range(1, len(names))},
        "l": list(names),
        "scene_class_new2part_classes": {
            names[c]: [taxonomy.part_classes[p] for p in taxonomy.parts_of.get(c, ())] for c in range(len(names))},
        "countable_pids_groupings": {},
        "thing_ids": list(taxonomy.thing_ids),
        "stuff_ids": list(taxonomy.stuff_ids),
    }


def taxonomy_header(taxonomy: Taxonomy) -> dict[str, Any]:
    """The taxonomy's keys of ``dataset.json``, in file order."""
    return {**taxonomy_tables(taxonomy), "panoptic_parts": panoptic_parts_table(taxonomy),
            "taxonomy": taxonomy.to_dict()}


# --- label maps and COCO panoptic --------------------------------------------------------------------------


def encode_labels(labels: L.LabelMap, where: str | Path) -> bytes:
    """The label PNG's bytes; more than 255 instances (or ids past 255) is one :class:`MonitorgenError` line."""
    for name, a, limit in (("instance", labels.instance, f"{MAX_INSTANCES} instances per image"),
                           ("semantic", labels.semantic, "255 classes"), ("part", labels.part, "255 parts")):
        if a.size and (int(a.max()) > 255 or int(a.min()) < 0):
            what = f"{int(a.max())} instances" if name == "instance" else f"{name} id {int(a.max())}"
            raise MonitorgenError(f"{where}: {what} in one image; a label PNG holds at most {limit}")
    return encode_image(labels.encode())


def panoptic_png(labels: L.LabelMap) -> tuple[np.ndarray, list[dict]]:
    """The COCO panoptic PNG (RGB, id = R + 256 G + 256^2 B) and its ``segments_info``; a segment's id is
    ``1000 * class + instance`` (0: void)."""
    ids = np.where(labels.semantic > 0, 1000 * labels.semantic.astype(np.int64) + labels.instance, 0)
    rgb = np.stack([ids % 256, (ids // 256) % 256, ids // 65536], axis=-1).astype(np.uint8)
    info = []
    for sid in np.unique(ids):
        if sid == 0:
            continue
        ys, xs = np.nonzero(ids == sid)
        x0, y0 = int(xs.min()), int(ys.min())
        info.append({
            "id": int(sid), "category_id": int(sid // 1000), "iscrowd": 0, "area": int(len(xs)),
            "bbox": [x0, y0, int(xs.max()) - x0 + 1, int(ys.max()) - y0 + 1],
        })
    return rgb, info


def coco_categories(taxonomy: Taxonomy) -> list[dict]:
    """COCO panoptic categories of every class but void (``isthing`` from the taxonomy)."""
    things = set(taxonomy.thing_ids)
    return [
        {"id": cid, "name": name, "supercategory": "medical" if cid in things else "cell",
         "isthing": int(cid in things), "color": L.class_colour(cid)}
        for cid, name in enumerate(taxonomy.semantic_classes) if cid != VOID
    ]


def write_pose_images(out: Path, pose: dict, frames: list[tuple[str, bytes]], labels: L.LabelMap,
                      shape: tuple[int, int], matte: str | None = None) -> tuple[list[dict], list[dict]]:
    """A pose's ``images/``, ``labels/`` and ``panoptic/`` files (one label map for all its frames), atomically;
    returns the image records for ``dataset.json`` and the panoptic ``segments_info``. Shared by the monitor
    pipeline and the variant A labeller (:mod:`monitorgen.label_depth`)."""
    pid, textured = pose["id"], list(pose["textured"])
    label_bytes = encode_labels(labels, f"pose {pid}")
    pan_rgb, segments = panoptic_png(labels)
    pan_bytes = encode_image(pan_rgb)
    textures = pose.get("textures") or [None] * len(textured)
    images = []
    for i, (ext, data) in enumerate(frames):
        stem = f"{pid}_{i:02d}"
        atomic_write_bytes(out / "images" / f"{stem}{ext}", data)
        atomic_write_bytes(out / "labels" / f"{stem}.png", label_bytes)
        atomic_write_bytes(out / "panoptic" / f"{stem}.png", pan_bytes)
        images.append({
            "file": f"images/{stem}{ext}", "label": f"labels/{stem}.png", "panoptic": f"panoptic/{stem}.png",
            **({"matte": matte} if matte is not None else {}), "pose": pid, "frame": i, "source": textured[i],
            "texture": textures[i] if i < len(textures) else None,
            "width": int(shape[1]), "height": int(shape[0]),
        })
    return images, segments


# --- labelling a capture into a dataset (the mask and label-depth jobs alike) ---------------------------------


class PoseSkipped(Exception):
    """A pose that cannot be labelled (bad or missing frame, no object); skipped unless ``--strict``."""


@dataclass
class LabelReport:
    """What a labelling run (``mask``, ``label-depth``) did: poses done now, done before (resumed), skipped
    (with reasons), images."""

    done: int = 0
    resumed: int = 0
    skipped: list[tuple[str, str]] = field(default_factory=list)
    images: int = 0


def label_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of pose ``index`` in a labelling run of ``seed``: one child stream per pose, so a resumed
    run draws exactly what a full run draws."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def read_frame(capture: Path, rel: str, shape: tuple[int, int] | None) -> np.ndarray:
    """A capture's frame ``rel``, checked readable and of ``shape`` (H, W) when given (else :class:`PoseSkipped`)."""
    path = Path(capture) / rel
    try:
        img = read_image(path)
    except MonitorgenError as e:
        raise PoseSkipped(str(e)) from None
    if shape is not None and img.shape[:2] != tuple(shape):
        raise PoseSkipped(f"{path}: size {img.shape[1]}x{img.shape[0]} differs from the pose's "
                          f"{shape[1]}x{shape[0]} (blue frame)")
    return img


def read_frames(capture: Path, textured: list[str], shape: tuple[int, int]) -> list[tuple[str, bytes]]:
    """Every textured frame's file extension and bytes, each checked readable and of ``shape``: read before
    anything of the pose is written, so a bad frame skips the pose cleanly."""
    frames = []
    for rel in textured:
        path = Path(capture) / rel
        read_frame(capture, rel, shape)
        frames.append((path.suffix.lower() or ".png", path.read_bytes()))
    return frames


def check_dataset_out(out: Path, fingerprint: dict) -> None:
    """Refuse an OUT that is a file, someone else's folder, or a dataset made with another fingerprint (the
    capture's seed and arguments and the labeller's config: :func:`.runs.check_run_folder`)."""
    check_run_folder(out, FINGERPRINT, "dataset", arguments=fingerprint, arguments_of=lambda m: m)


# --- split and indexes --------------------------------------------------------------------------------------


def split_poses(pose_ids: list[str], val_fraction: float, seed: int) -> dict[str, list[str]]:
    """Train/val split by pose (all frames of a pose on one side), seeded; at least one val pose when
    there are two or more poses and ``val_fraction > 0``."""
    ids = sorted(pose_ids)
    n_val = int(round(val_fraction * len(ids)))
    if val_fraction > 0 and len(ids) >= 2:
        n_val = max(1, n_val)
    order = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2**31,))).permutation(len(ids))
    val = sorted(ids[i] for i in order[:n_val])
    return {"train": [i for i in ids if i not in set(val)], "val": val}


def _coco(description: str, version: int, images: list[dict], annotations: list[dict],
          taxonomy: Taxonomy) -> dict[str, Any]:
    return {"info": {"description": description, "version": version}, "images": images,
            "annotations": annotations, "categories": coco_categories(taxonomy)}


def write_indexes(out: Path, taxonomy: Taxonomy, records: list[dict], *, capture: Path, seed: int,
                  val_fraction: float, mask_config: dict, labels: str, part_spec: dict,
                  skipped: list[tuple[str, str]]) -> None:
    """A labelled dataset's ``dataset.json``, ``panoptic.json``, ``panoptic_parts.json`` and toolkit specs from
    its finished pose records (each: pose, index, images, segments_info, instances, placed, dropped_regions)."""
    records = sorted(records, key=lambda r: r["index"])
    split = split_poses([r["pose"] for r in records], val_fraction, seed)
    side = {p: s for s, ids in split.items() for p in ids}
    images, coco_images, annotations = [], [], []
    for rec in records:
        for im in rec["images"]:
            image_id = len(images)
            images.append(im | {"id": image_id, "split": side[rec["pose"]]})
            coco_images.append({"id": image_id, "file_name": Path(im["file"]).name, "width": im["width"],
                                "height": im["height"]})
            annotations.append({"image_id": image_id, "file_name": Path(im["panoptic"]).name,
                                "segments_info": rec["segments_info"]})
    write_json(out / "panoptic_parts.json", panoptic_parts_table(taxonomy))
    write_json(out / "panoptic.json", _coco("monitorgen auto-labelled dataset", VERSION, coco_images, annotations,
                                            taxonomy))
    specs = PP.write_specs(out, taxonomy)
    write_json(out / DATASET_JSON, {
        "format": FORMAT, "version": VERSION,
        "capture": str(Path(capture).resolve()),
        **taxonomy_header(taxonomy), "panoptic_parts_specs": specs,
        "label_format": LABEL_FORMAT, "matte_format": MATTE_FORMAT,
        "split": split, "seed": seed, "val_fraction": val_fraction,
        "mask_config": mask_config, "labels": labels,
        # The part spec that labelled the parts (`--parts FILE`, or the packaged default), with its sha256.
        "part_spec": part_spec,
        "poses": [{k: r[k] for k in ("pose", "instances", "placed", "dropped_regions")} | {"split": side[r["pose"]]}
                  for r in records],
        "skipped": [{"pose": p, "reason": why} for p, why in skipped],
        "images": images,
    })


def testset_header(taxonomy: Taxonomy, *, testset: str, scene: str, overlap: bool, description: str,
                   arguments: dict, seed: int, labels_source: str) -> dict[str, Any]:
    """The header of a test set's ``dataset.json`` (a dataset whose every image is in split ``test``)."""
    return {"format": FORMAT, "version": VERSION, "testset": testset, "scene": scene, "overlap": overlap,
            "description": description, "arguments": arguments, **taxonomy_header(taxonomy),
            "panoptic_parts_specs": None if not PP.fits(taxonomy) else {"dataset": PP.DATASET_SPEC,
                                                                         "eval": PP.EVAL_SPEC},
            "label_format": LABEL_FORMAT, "labels_source": labels_source, "seed": seed}


def write_testset_indexes(folder: Path, taxonomy: Taxonomy, header: dict[str, Any], entries: list[dict],
                          summary: dict[str, Any], description: str, version: int) -> None:
    """A test set's ``dataset.json`` (``entries``: complete images in index order, each with its ``id``),
    ``panoptic.json``, ``panoptic_parts.json`` and toolkit specs."""
    meta = header | {
        "split": {"train": [], "val": [], "test": [e["pose"] for e in entries]},
        "summary": summary,
        "images": [{k: v for k, v in e.items() if k != "segments_info"} for e in entries],
    }
    write_json(folder / "panoptic_parts.json", panoptic_parts_table(taxonomy))
    write_json(folder / "panoptic.json", _coco(
        description, version,
        [{"id": e["id"], "file_name": Path(e["file"]).name, "width": e["width"], "height": e["height"]}
         for e in entries],
        [{"image_id": e["id"], "file_name": Path(e["panoptic"]).name, "segments_info": e["segments_info"]}
         for e in entries], taxonomy))
    PP.write_specs(folder, taxonomy)
    write_json(folder / DATASET_JSON, meta)


def read_dataset(dataset: str | Path) -> dict:
    """A dataset's ``dataset.json``, with a one-line error when the folder is not a dataset."""
    path = Path(dataset) / DATASET_JSON
    if not path.is_file():
        raise MonitorgenError(f"{path}: not found (is {dataset} a dataset made by `monitorgen mask`?)")
    meta = read_json(path)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise MonitorgenError(f"{path}: not a monitorgen dataset")
    return meta
