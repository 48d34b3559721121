"""The capture manifest (``CAPTURE/manifest.json``, format ``monitorgen-capture`` version 1): its header, pose
ids, writing, reading, the check of every pose record field the mask reads, and the taxonomy it carries.

Layout of a capture (docs/capture.md)::

    CAPTURE/manifest.json                  header (below) + "poses": the records of the complete poses
    CAPTURE/poses/pose_00000/record.json   one pose's record (the resume marker, written last)
    CAPTURE/poses/pose_00000/{blue,black,textured_00,...}.png, ground_truth.png, depth.npy

Header keys, in file order: ``format``, ``version``, ``seed``, ``arguments`` (what determines the bytes),
``image_size``, ``scene``, ``classes``, ``thing_ids``, ``parts``, ``part_parent`` (the taxonomy's tables, kept
for readers of version 1), ``taxonomy`` (:meth:`monitorgen.taxonomy.Taxonomy.to_dict`: the object set's
classes and parts, whose ids the label PNGs store), ``object_set`` (the object-set file's ``name``, ``file``
and ``sha256``), then ``shard`` for a ``--shard i/N`` capture, then ``poses``.
A manifest without ``taxonomy`` (written before it travelled with the data) reads as the default taxonomy.
A capture written by another tool may add ``classes_present``: the class names present in every pose whose
record names none (a rig's capture of one class), as ``monitorgen mask --classes`` gives them
(:func:`run_classes`; the option wins).

Owns the format only: the capture job (:mod:`monitorgen.capture`) renders and calls these; the mask, quality,
merge and label-depth jobs read through them. Ground floor: imports only labels, io, errors and taxonomy.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Protocol

import numpy as np

from ..errors import MonitorgenError
from ..io import read_json, write_json
from ..taxonomy import Taxonomy, default_taxonomy
from .runs import check_run_folder

FORMAT = "monitorgen-capture"
VERSION = 1
MANIFEST = "manifest.json"
POSES_DIR = "poses"
MAX_INSTANCES = 255
"""Instances per image: the label PNG's G channel is 8 bits (0 = stuff or void)."""


class CaptureArguments(Protocol):
    """What the header needs of a capture's config (:class:`monitorgen.config.CaptureConfig` has it)."""

    seed: int
    size: int
    cell: str

    def arguments(self) -> dict[str, Any]: ...


def pose_id(index: int) -> str:
    """The id (and folder name) of pose ``index``: ``pose_00042``."""
    return f"pose_{index:05d}"


def pose_index(pose: Any, position: int) -> int:
    """The pose's index in its capture run, from its id (``pose_00042`` -> 42), else its manifest position.

    A shard (``capture --shard i/N``) lists only its poses, so positions differ from the merged capture's;
    seeding a pose's generator by this index gives a shard's poses the bytes they get in the merged one.
    For an unsharded, complete capture it equals the position."""
    pid = pose.get("id") if isinstance(pose, dict) else None
    if isinstance(pid, str) and pid.startswith("pose_") and pid[5:].isdigit():
        return int(pid[5:])
    return position


def taxonomy_tables(taxonomy: Taxonomy) -> dict[str, Any]:
    """The version-1 tables of a taxonomy, as the manifest and ``dataset.json`` have always carried them."""
    return {
        "classes": list(taxonomy.semantic_classes),
        "thing_ids": list(taxonomy.thing_ids),
        "stuff_ids": list(taxonomy.stuff_ids),
        "parts": list(taxonomy.part_classes),
        "part_parent": {str(k): v for k, v in taxonomy.part_parent.items()},
    }


def manifest_header(cfg: CaptureArguments, taxonomy: Taxonomy | None = None,
                    object_set: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The header of a capture of ``cfg`` showing the classes of ``taxonomy`` (default: the project's own);
    ``object_set``: the object-set file's ``name``, ``file`` and ``sha256`` (after ``taxonomy`` when given)."""
    tax = taxonomy or default_taxonomy()
    tables = taxonomy_tables(tax)
    del tables["stuff_ids"]  # never in the manifest's version 1
    header = {"format": FORMAT, "version": VERSION, "seed": cfg.seed, "arguments": cfg.arguments(),
              "image_size": [cfg.size, cfg.size], "scene": cfg.cell, **tables, "taxonomy": tax.to_dict()}
    if object_set is not None:
        header["object_set"] = dict(object_set)
    return header


def write_manifest(out: str | Path, cfg: CaptureArguments, records: Mapping[int, dict[str, Any]],
                   taxonomy: Taxonomy | None = None, shard: dict[str, Any] | None = None,
                   object_set: Mapping[str, Any] | None = None) -> None:
    """``OUT/manifest.json`` listing ``records`` (pose index -> record) in index order, atomically.
    ``shard``: the ``--shard i/N`` entry (before ``poses``: a merge drops it and gets the unsharded order)."""
    manifest = manifest_header(cfg, taxonomy, object_set)
    if shard is not None:
        manifest["shard"] = shard
    manifest["poses"] = [records[i] for i in sorted(records)]
    write_json(Path(out) / MANIFEST, manifest)


def is_manifest(doc: Any) -> bool:
    return isinstance(doc, dict) and doc.get("format") == FORMAT


def read_manifest(capture: str | Path) -> dict:
    """The capture's manifest, checked for a format and a list of poses (one line when it is not one)."""
    capture = Path(capture)
    path = capture / MANIFEST
    if not capture.is_dir():
        raise MonitorgenError(f"{capture}: not a capture folder")
    if not path.is_file():
        raise MonitorgenError(f"{path}: no manifest (is {capture} a capture made by `monitorgen capture`?)")
    manifest = read_json(path)
    if not is_manifest(manifest):
        raise MonitorgenError(f"{path}: not a monitorgen capture manifest")
    if not isinstance(manifest.get("poses"), list):
        raise MonitorgenError(f"{path}: has no list of poses")
    return manifest


def manifest_taxonomy(manifest: Mapping[str, Any], where: str = MANIFEST) -> Taxonomy:
    """The taxonomy a capture's labels use: its ``taxonomy`` entry, or the default one for a manifest
    written before the taxonomy travelled with the data."""
    doc = manifest.get("taxonomy")
    if doc is None:
        return default_taxonomy()
    return Taxonomy.from_dict(doc, f"{where}: taxonomy")


def complete_poses(out: str | Path, poses: int) -> dict[int, dict[str, Any]]:
    """Records of the poses ``0 .. poses - 1`` whose folders are complete (renamed into place, record.json
    readable): what a resumed capture keeps."""
    done = {}
    for index in range(poses):
        record = Path(out) / POSES_DIR / pose_id(index) / "record.json"
        if record.is_file():
            try:
                done[index] = read_json(record)
            except MonitorgenError:
                continue
    return done


def check_capture_out(out: str | Path, arguments: dict[str, Any], shard: dict[str, Any] | None) -> None:
    """Refuse an OUT that is a file, a non-empty folder without a capture, a capture of other arguments, or
    another shard (or an unsharded capture) of these arguments (:func:`.runs.check_run_folder`)."""
    manifest = check_run_folder(out, MANIFEST, "capture", arguments=arguments, kind=is_manifest)
    if manifest is not None and manifest.get("shard") != shard:
        raise MonitorgenError(f"--out {out}: holds another shard (or an unsharded capture) of these arguments; "
                              "use another --out or the same --shard")


# --- the pose record, as the mask reads it -----------------------------------------------------------------

# The fields of a pose record that `monitorgen mask` reads (the contract for captures written by another
# tool; docs/mask.md, "What a capture must carry" and "What a rig must record"). Anything else is ignored.
POSE_FIELDS = ("id", "blue", "black", "textured", "camera")
CAMERA_FIELDS = ("K", "world_T_camera", "width", "height")
OBJECT_FIELDS = ("class_id", "instance", "position", "quat_wxyz", "half_extent")
PLACEMENT_FIELDS = ("position", "quat_wxyz", "half_extent")
"""An object record with any of these is placed (it must then carry every field of OBJECT_FIELDS); one with
none of them names only its class (``class`` and / or ``class_id``): its pose is labelled from its outlines."""


def _matrix(value, rows: int, cols: int) -> bool:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return a.shape == (rows, cols) and bool(np.isfinite(a).all())


def _vector(value, n: int) -> bool:
    return _matrix([value] if isinstance(value, (list, tuple)) else None, 1, n)


def _size(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value > 0


def too_many_instances(pose: Any) -> str | None:
    """A one-line reason when a pose places more objects than a label PNG can number, else None."""
    objects = pose.get("objects") if isinstance(pose, dict) else None
    if isinstance(objects, list) and len(objects) > MAX_INSTANCES:
        pid = pose.get("id", "?")
        return (f"pose {pid} places {len(objects)} objects; a label PNG holds at most {MAX_INSTANCES} instances "
                "per image")
    return None


def _is_placed(obj: Any) -> bool:
    return isinstance(obj, dict) and any(k in obj for k in PLACEMENT_FIELDS)


def class_names_problem(names: Any, taxonomy: Taxonomy | None = None) -> str | None:
    """Why ``names`` is not a non-empty list of the taxonomy's thing class names, or None."""
    tax = taxonomy or default_taxonomy()
    things = [tax.semantic_classes[i] for i in tax.thing_ids]
    if not (isinstance(names, (list, tuple)) and names and all(isinstance(n, str) for n in names)):
        return f"must be a non-empty list of class names {things}"
    unknown = [n for n in names if n not in things]
    return f"names {unknown[0]!r}, not a thing class {things}" if unknown else None


def _class_of(obj: dict, tax: Taxonomy) -> tuple[str | None, str | None]:
    """(the class name of a class-only object record, the problem with it): its ``class`` and / or
    ``class_id``, which must agree."""
    things = [tax.semantic_classes[i] for i in tax.thing_ids]
    name = obj.get("class")
    if "class_id" in obj:
        cid = obj["class_id"]
        if isinstance(cid, bool) or cid not in list(tax.thing_ids):
            return None, f"'class_id' {cid!r} is not a thing class {list(tax.thing_ids)}"
        if name is not None and name != tax.semantic_classes[cid]:
            return None, f"'class' {name!r} and 'class_id' {cid} ({tax.semantic_classes[cid]}) disagree"
        return tax.semantic_classes[cid], None
    if name is None:
        return None, "names no class (give 'class' or 'class_id')"
    if name not in things:
        return None, f"'class' {name!r} is not a thing class {things}"
    return name, None


def _placed_problem(o: dict, thing_ids: list[int]) -> str | None:
    """The first thing wrong with a placed object record, or None."""
    missing = [k for k in OBJECT_FIELDS if k not in o]
    if missing:
        return f"lacks {', '.join(repr(k) for k in missing)}"
    if o["class_id"] not in thing_ids or isinstance(o["class_id"], bool):
        return f"'class_id' {o['class_id']!r} is not a thing class {thing_ids}"
    if not (_size(o["instance"]) and o["instance"] <= MAX_INSTANCES):
        return f"'instance' must be an integer in 1..{MAX_INSTANCES}, got {o['instance']!r}"
    for key, n in (("position", 3), ("quat_wxyz", 4), ("half_extent", 3)):
        if not _vector(o[key], n):
            return f"{key!r} must be {n} numbers"
    if not np.linalg.norm(np.asarray(o["quat_wxyz"], float)) > 0:
        return "'quat_wxyz' is zero"
    return None


def _objects_problem(pose: dict, where: str, tax: Taxonomy, classes: tuple[str, ...]) -> str | None:
    """The first thing wrong with a pose's ``objects`` and ``classes`` (see :func:`pose_free_classes`)."""
    if "objects" not in pose and "classes" not in pose and not classes:
        return (f"{where} record lacks 'objects' (its objects, placed or by 'class') and 'classes' (the classes "
                "present); or give them with --classes")
    objects = pose.get("objects", [])
    if not isinstance(objects, list):
        return f"{where}: 'objects' must be a list of placed objects"
    if "classes" in pose:
        why = class_names_problem(pose["classes"], tax)
        if why:
            return f"{where}: 'classes' {why}"
    bad = next((j for j, o in enumerate(objects) if not isinstance(o, dict)), None)
    if bad is not None:
        return f"{where}: object #{bad} is not a record"
    placed = [_is_placed(o) for o in objects]
    if any(placed) and not all(placed):
        return (f"{where}: object #{placed.index(True)} is placed and object #{placed.index(False)} names only its "
                "class; give every object of a pose its pose, or none")
    thing_ids = list(tax.thing_ids)
    for j, o in enumerate(objects):
        name, why = (None, _placed_problem(o, thing_ids)) if placed[j] else _class_of(o, tax)
        if why:
            return f"{where}: object #{j} {why}"
        if name is not None and "classes" in pose and name not in pose["classes"]:
            return f"{where}: object #{j} is a {name}, which the pose's 'classes' {pose['classes']} lacks"
    return None


def run_classes(manifest: Mapping[str, Any], given: tuple[str, ...] = (), taxonomy: Taxonomy | None = None,
                where: str = MANIFEST) -> tuple[str, ...]:
    """The classes present in every pose whose record names none, sorted: ``given`` (``--classes``), else the
    manifest's ``classes_present``, else none; a name outside the taxonomy's things is one line."""
    if given:
        why = class_names_problem(list(given), taxonomy)
        if why:
            raise MonitorgenError(f"--classes {why} (the capture's object set)")
        return tuple(sorted(set(given)))
    if "classes_present" not in manifest:
        return ()
    why = class_names_problem(manifest["classes_present"], taxonomy)
    if why:
        raise MonitorgenError(f"{where}: 'classes_present' {why}")
    return tuple(sorted(set(manifest["classes_present"])))


def objects_problem(poses: Any, taxonomy: Taxonomy | None = None, classes: tuple[str, ...] = ()) -> str | None:
    """The first pose (of a manifest's ``poses``) whose object records say no usable "what is here": a
    record with neither a whole pose nor a class, a class not in ``taxonomy``, a pose mixing placed and
    class-only records, a pose naming no object and no class without ``classes``; else None.

    Unlike a frame or a camera, which a rig can lose for one pose, these records are the labelling's
    vocabulary: one wrong stops ``monitorgen mask`` before anything is written (a skipped pose would leave
    a dataset missing what a typo hid)."""
    tax = taxonomy or default_taxonomy()
    for index, pose in enumerate(poses if isinstance(poses, list) else []):
        if not isinstance(pose, dict):
            continue  # not a record: a pose problem (skipped), not a question of its objects
        pid = pose.get("id")
        where = f"pose {pid}" if isinstance(pid, str) and pid else f"pose #{index}"
        why = _objects_problem(pose, where, tax, tuple(classes))
        if why:
            return why
    return None


def pose_problem(pose: Any, index: int, taxonomy: Taxonomy | None = None, classes: tuple[str, ...] = ()) -> str | None:
    """The first thing wrong with a pose record for the mask (a missing or malformed field it reads), or
    None. Every field is checked here, the same way, before any frame is read or anything written;
    class ids and names against ``taxonomy`` (default: the project's own). ``classes``: the run's classes
    for a pose that names none (``monitorgen mask --classes``; checked by the caller)."""
    tax = taxonomy or default_taxonomy()
    where = f"pose #{index}"
    if not isinstance(pose, dict):
        return f"{where} is not a record"
    missing = [k for k in POSE_FIELDS if k not in pose]
    pid = pose.get("id")
    if isinstance(pid, str) and pid:
        where = f"pose {pid}"
    if missing:
        return f"{where} record lacks {', '.join(repr(k) for k in missing)}"
    if not (isinstance(pid, str) and pid and pid == Path(pid).name and pid not in (".", "..")):
        return f"{where}: 'id' must be a non-empty file name, got {pid!r}"
    for key in ("blue", "black"):
        if not (isinstance(pose[key], str) and pose[key]):
            return f"{where}: {key!r} must be a frame path, got {pose[key]!r}"
    textured = pose["textured"]
    if not (isinstance(textured, list) and textured and all(isinstance(t, str) and t for t in textured)):
        return f"{where}: 'textured' must be a non-empty list of frame paths"
    cam = pose["camera"]
    if not isinstance(cam, dict):
        return f"{where}: 'camera' is not a record"
    missing = [k for k in CAMERA_FIELDS if k not in cam]
    if missing:
        return f"{where}: 'camera' lacks {', '.join(repr(k) for k in missing)}"
    if not _matrix(cam["K"], 3, 3):
        return f"{where}: camera 'K' must be a 3 x 3 matrix of numbers"
    if not _matrix(cam["world_T_camera"], 4, 4):
        return f"{where}: camera 'world_T_camera' must be a 4 x 4 matrix of numbers"
    if not (_size(cam["width"]) and _size(cam["height"])):
        return f"{where}: camera 'width' and 'height' must be positive integers"
    return _objects_problem(pose, where, tax, tuple(classes))


def pose_classes(pose: dict, taxonomy: Taxonomy | None = None, classes: tuple[str, ...] = ()) -> list[str]:
    """The class names present in a (checked) pose, sorted: its ``classes`` list, else its objects' classes
    (placed or not), else the run's ``classes``."""
    tax = taxonomy or default_taxonomy()
    if pose.get("classes"):
        return sorted(set(pose["classes"]))
    names = {tax.semantic_classes[o["class_id"]] if "class_id" in o else o["class"] for o in pose.get("objects", [])}
    return sorted(names or set(classes))


def pose_free_classes(pose: dict, taxonomy: Taxonomy | None = None,
                      classes: tuple[str, ...] = ()) -> list[str] | None:
    """For a checked pose that is to be labelled from its outlines, the classes present; None for one whose
    objects are placed (the placed-pose path). A pose is labelled from its outlines when its object records
    name only their class, or it has none and lists its ``classes``, or it has none and the run gives
    ``classes``; one with no object and no class at all keeps the placed-pose path (nothing placed)."""
    objects = pose.get("objects", [])
    if objects and all(_is_placed(o) for o in objects):
        return None
    return pose_classes(pose, taxonomy, classes) or None
