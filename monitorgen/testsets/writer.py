"""Writing a test set through the dataset format (:mod:`monitorgen.formats.dataset`): one image's files
(image, labels, COCO panoptic PNG; its record last, the resume marker), the images already complete, the set's
indexes (``dataset.json`` with the set's make-up, ``panoptic.json``, ``panoptic_parts.json``, the toolkit's
specs) and the root's ``testsets.json``. Every file is written to a temporary name and renamed.

Owns the test-set layout (:mod:`monitorgen.testsets`) and the set's summary; renders nothing.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..errors import MonitorgenError
from ..formats import dataset as D
from ..io import atomic_write_bytes, encode_image, read_json, write_json
from ..taxonomy import Taxonomy
from .config import OCCLUDED_SHARE, SETS, TESTSETS_FORMAT, VERSION, TestSetsConfig, TestSetSpec, image_id


def _header(spec: TestSetSpec, cfg: TestSetsConfig, taxonomy: Taxonomy) -> dict[str, Any]:
    return D.testset_header(taxonomy, testset=spec.name, scene=spec.surface.name, overlap=spec.overlap,
                            description=spec.description, arguments=cfg.arguments(spec.name), seed=cfg.seed,
                            labels_source="simulator (exact); the drawer's walls, rim, front panel and cabinet are void"
                            ) | {"object_set": cfg.object_set().record()}  # name, file and sha256 (docs/objects.md)


def write_image_files(folder: Path, result: dict[str, Any]) -> dict[str, Any]:
    """Write one image's files (atomically each), then its record last; returns the dataset.json entry."""
    rec = result["record"]
    stem = rec["pose"]
    pan_rgb, segments = D.panoptic_png(result["labels"])
    label_bytes = D.encode_labels(result["labels"], folder / "labels" / f"{stem}.png")  # <= 255 instances
    atomic_write_bytes(folder / "images" / f"{stem}.png", encode_image(result["rgb"]))
    atomic_write_bytes(folder / "labels" / f"{stem}.png", label_bytes)
    atomic_write_bytes(folder / "panoptic" / f"{stem}.png", encode_image(pan_rgb))
    h, w = result["labels"].semantic.shape
    entry = {"file": f"images/{stem}.png", "label": f"labels/{stem}.png", "panoptic": f"panoptic/{stem}.png",
             **rec, "split": "test", "width": int(w), "height": int(h), "segments_info": segments}
    write_json(folder / "records" / f"{stem}.json", entry)
    return entry


def complete_images(folder: Path, images: int) -> dict[int, dict[str, Any]]:
    """Entries of the images whose record exists and whose files are all in place."""
    done = {}
    for i in range(images):
        path = folder / "records" / f"{image_id(i)}.json"
        if not path.is_file():
            continue
        try:
            entry = read_json(path)
        except MonitorgenError:
            continue
        if all((folder / entry[k]).is_file() for k in ("file", "label", "panoptic")):
            done[i] = entry
    return done


def write_indexes(folder: Path, spec: TestSetSpec, cfg: TestSetsConfig, done: dict[int, dict[str, Any]],
                  taxonomy: Taxonomy | None = None) -> None:
    """dataset.json (complete images only, in index order), panoptic.json, panoptic_parts.json and the toolkit's
    specs (:func:`monitorgen.formats.dataset.write_testset_indexes`), with the object set's ``taxonomy``."""
    tax = taxonomy or cfg.object_set().taxonomy
    entries = [done[i] | {"id": k} for k, i in enumerate(sorted(done))]
    D.write_testset_indexes(folder, tax, _header(spec, cfg, tax), entries, summarise(entries),
                            f"monitorgen test set {spec.name}: {spec.description}", VERSION)


def summarise(entries: list[dict[str, Any]]) -> dict[str, Any]:
    """The set's make-up: objects per image, and the shares of images with an overlap, an object out of
    frame, an unseen variant, and of objects overlapped, out of frame, unseen."""
    objects = [o for e in entries for o in e["objects"]]
    n, m = max(len(entries), 1), max(len(objects), 1)
    return {
        "images": len(entries),
        "objects_per_image": len(objects) / n,
        "images_with_overlap": sum(e["overlapping"] for e in entries) / n,
        "images_with_out_of_frame": sum(e["out_of_frame"] for e in entries) / n,
        "images_with_unseen": sum(e["unseen"] > 0 for e in entries) / n,
        "objects_overlapped": sum(o["occluded_share"] > OCCLUDED_SHARE for o in objects) / m,
        "objects_out_of_frame": sum(o["touches_border"] for o in objects) / m,
        "objects_unseen": sum(o["unseen"] for o in objects) / m,
        "objects_invisible": sum(o["visible_px"] == 0 for o in objects) / m,
    }


def write_root_index(out: Path, cfg: TestSetsConfig, summaries: dict[str, dict[str, Any]]) -> None:
    """DIR/testsets.json: every set written into DIR so far (earlier runs' sets kept)."""
    path = out / "testsets.json"
    sets = {s["name"]: s for s in (read_json(path).get("sets", []) if path.is_file() else [])}
    for name, summary in summaries.items():
        spec = SETS[name]
        sets[name] = {"name": name, "path": name, "scene": spec.surface.name, "overlap": spec.overlap,
                      "description": spec.description, "images": summary["images"],
                      "arguments": cfg.arguments(name)}
    write_json(path, {"format": TESTSETS_FORMAT, "version": VERSION,
                      "sets": [sets[k] for k in sorted(sets)]})
