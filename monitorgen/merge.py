"""``monitorgen merge SHARD... --out CAPTURE``: join the shards of one capture into the capture an unsharded
run writes, byte for byte.

A shard is a capture made with ``--shard i/N`` (:func:`monitorgen.config.shard_indices` gives its poses).
Pose ``k`` draws everything from ``default_rng([seed, k])``, so its folder is the same in the shard and in
the unsharded run; the shard's manifest is the unsharded one restricted to its poses plus a ``shard`` entry
(index, count, pose range, the versions of the libraries that make the bytes). Merging therefore copies the
pose folders and writes the manifest without the ``shard`` entry, poses in index order.

Refused with one line, before anything is written: a folder that is not a shard, shards of other seeds,
arguments, manifest format or library versions, shards of different counts, a shard given twice, a missing
shard, an incomplete shard (a pose not yet written), an OUT that exists and is not an empty folder. The
merged capture is assembled under a temporary name beside OUT and renamed into place, so a kill leaves
nothing at OUT. Owns merging only; reads shards through their manifests (:mod:`monitorgen.formats.manifest`,
which also makes the OUT check), never renders; the taxonomy is part of the header every shard must share.
"""

from __future__ import annotations

import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from .config import shard_indices
from .errors import MonitorgenError
from .formats.manifest import MANIFEST, POSES_DIR, is_manifest, pose_id
from .formats.runs import check_run_folder
from .io import read_json, write_json


@dataclass(frozen=True)
class Shard:
    path: Path
    header: dict[str, Any]
    """The manifest without ``shard`` and ``poses``: what every shard of one capture shares."""
    shard: dict[str, Any]
    poses: list[dict[str, Any]]


def read_shard(path: Path) -> Shard:
    """A shard's manifest, checked: a capture manifest with a ``shard`` entry and every pose of its slice."""
    path = Path(path)
    manifest_path = path / MANIFEST
    if not path.is_dir() or not manifest_path.is_file():
        raise MonitorgenError(f"{path}: not a shard (no {manifest_path.name}; make shards with `capture --shard i/N`)")
    manifest = read_json(manifest_path)
    if not is_manifest(manifest):
        raise MonitorgenError(f"{manifest_path}: not a monitorgen capture manifest")
    block = manifest.get("shard")
    if not isinstance(block, dict) or not {"index", "count", "poses", "versions"} <= set(block):
        raise MonitorgenError(f"{path}: not a shard (a capture made without --shard)")
    poses = manifest.get("poses")
    if not isinstance(poses, list):
        raise MonitorgenError(f"{manifest_path}: has no list of poses")
    header = {k: v for k, v in manifest.items() if k not in ("shard", "poses")}
    try:
        expected = shard_indices(int(header["arguments"]["poses"]), (int(block["index"]), int(block["count"])))
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        raise MonitorgenError(f"{manifest_path}: shard entry or arguments unreadable") from None
    if list(block["poses"]) != [expected.start, expected.stop]:
        raise MonitorgenError(f"{manifest_path}: shard {block['index']}/{block['count']} lists poses "
                              f"{block['poses']}, expected [{expected.start}, {expected.stop}]")
    ids = [p.get("id") if isinstance(p, dict) else None for p in poses]
    want = [pose_id(k) for k in expected]
    if ids != want:
        missing = sorted(set(want) - set(ids))
        if missing:
            raise MonitorgenError(f"{path}: shard {block['index']}/{block['count']} is incomplete ({len(missing)} of "
                                  f"{len(want)} poses missing, first {missing[0]}); re-run its capture command")
        raise MonitorgenError(f"{manifest_path}: poses are not those of shard {block['index']}/{block['count']}")
    for pose in poses:
        if not (path / POSES_DIR / pose["id"] / "record.json").is_file():
            raise MonitorgenError(f"{path}: pose folder {POSES_DIR}/{pose['id']} is missing or incomplete")
    return Shard(path, header, block, poses)


def _differences(a: dict, b: dict) -> list[str]:
    keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    out = []
    for k in keys:
        if isinstance(a.get(k), dict) and isinstance(b.get(k), dict):
            out += [f"{k}.{sub}" for sub in _differences(a[k], b[k])]
        else:
            out.append(k)
    return out


def check_shards(shards: list[Shard]) -> list[Shard]:
    """The shards in index order, after checking they are all N shards of one run (module docstring)."""
    if not shards:
        raise MonitorgenError("merge: no shards given")
    first = shards[0]
    for s in shards[1:]:
        diff = _differences(first.header, s.header)
        if diff:
            raise MonitorgenError(f"{s.path}: not a shard of the same capture as {first.path} "
                                  f"(differs in: {', '.join(diff)})")
        diff = _differences(first.shard["versions"], s.shard["versions"])
        if diff:
            raise MonitorgenError(f"{s.path}: made with other library versions than {first.path} "
                                  f"(differs in: {', '.join(diff)})")
        if s.shard["count"] != first.shard["count"]:
            raise MonitorgenError(f"{s.path}: one of {s.shard['count']} shards, {first.path} one of "
                                  f"{first.shard['count']}")
    n = int(first.shard["count"])
    seen: dict[int, Path] = {}
    for s in shards:
        i = int(s.shard["index"])
        if i in seen:
            raise MonitorgenError(f"shard {i}/{n} given twice: {seen[i]} and {s.path}")
        seen[i] = s.path
    missing = [i for i in range(n) if i not in seen]
    if missing:
        raise MonitorgenError(f"merge: shard{'s' if len(missing) > 1 else ''} "
                              f"{', '.join(map(str, missing))} of {n} missing (nothing written)")
    return sorted(shards, key=lambda s: s.shard["index"])


def merge_shards(paths: list[Path], out: Path, link: bool = False, progress: bool = True) -> int:
    """Join the shards at ``paths`` into the capture ``out``; returns the number of poses.

    ``link``: hard-link the pose files instead of copying them (same file system; the shards then share
    their bytes with the merged capture).
    """
    out = Path(out)
    check_run_folder(out, MANIFEST, "capture", resume=False)  # a merge never resumes: OUT new or empty
    shards = check_shards([read_shard(Path(p)) for p in paths])
    for s in shards:
        if s.path.resolve() == out.resolve():
            raise MonitorgenError(f"--out {out}: is one of the shards")
    copy = os.link if link else shutil.copyfile
    tmp = out.parent / f".{out.name}.merge.tmp"
    if tmp.exists():
        shutil.rmtree(tmp)  # a merge killed before its rename
    poses: list[dict[str, Any]] = []
    try:
        (tmp / POSES_DIR).mkdir(parents=True)
        total = sum(len(s.poses) for s in shards)
        with tqdm(total=total, desc="merge", unit="pose", file=sys.stderr, disable=not progress) as bar:
            for s in shards:
                for pose in s.poses:
                    shutil.copytree(s.path / POSES_DIR / pose["id"], tmp / POSES_DIR / pose["id"],
                                    copy_function=copy)
                    poses.append(pose)
                    bar.update(1)
        write_json(tmp / MANIFEST, {**shards[0].header, "poses": poses})
        if out.exists():
            out.rmdir()  # checked empty above
        os.replace(tmp, out)
    except BaseException as e:
        shutil.rmtree(tmp, ignore_errors=True)
        if isinstance(e, OSError):  # a full disk, or --link across file systems: one line, nothing left
            raise MonitorgenError(f"merge into {out}: {e.strerror or e}" + (" (--link needs one file system)"
                                  if link else "")) from None
        raise
    return len(poses)
