"""Byte-identity check of the generators: the sha256 of every file that tiny runs of ``monitorgen testsets``,
``monitorgen capture`` and ``monitorgen mask`` (on that capture) write, and of the contact sheets of every
texture family and surface kind, made by one source tree and compared with another's.

A refactoring that moves code must leave these bytes unchanged. Each run is small (a few seconds of CPU, run
with ``nice -n 19`` and one thread)::

    git worktree add --detach /tmp/before HEAD        # the code before the change
    .venv/bin/python tools/output_digests.py --before /tmp/before [--after DIR] [--json digests.json]

``--after`` defaults to this repository; with only ``--json`` the digests of one tree are written and no
comparison is made. Exits 1 when a file differs, is missing or is new, printing each such path.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
JOBS: dict[str, list[str]] = {
    "testsets": ["monitorgen.cli", "testsets", "--images", "2", "--size", "96", "--sets", "D1,D2,D3,D4", "--seed", "0"],
    "testsets_refraction": ["monitorgen.cli", "testsets", "--images", "1", "--size", "96", "--sets", "D1", "--seed",
                            "0", "--refraction"],
    "capture": ["monitorgen.cli", "capture", "--poses", "2", "--textures", "2", "--size", "96", "--seed", "0"],
    "textures": ["monitorgen.textures", "--size", "200", "--per-family", "2", "--seed", "0"],
    "surfaces": ["monitorgen.scene.surfaces", "--size", "200", "--seed", "0"],
    "mask": ["monitorgen.cli", "mask", "{capture}", "--seed", "0"],
}
"""The tiny runs: name -> ``python -m`` module and its arguments; ``--out`` is added (the run's folder for the
CLI's jobs, a ``sheet.png`` in it for a contact sheet). ``{capture}`` stands for the folder the ``capture``
job wrote (run before it): ``mask`` labels that capture."""


def tree_digests(folder: Path) -> dict[str, str]:
    """sha256 of every file under ``folder``, by path relative to it."""
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def run_digests(code: Path, work: Path) -> dict[str, dict[str, str]]:
    """Run every job of :data:`JOBS` with the package found under ``code`` (first on PYTHONPATH), niced and on
    one thread, each into its own folder under ``work``; returns job -> file -> sha256."""
    env = os.environ | {"PYTHONPATH": str(code), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    # The package must come from ``code``, not from the editable install's finder.
    script = ("import runpy, sys, monitorgen; assert monitorgen.__file__.startswith(sys.argv[1]); "
              "sys.argv = sys.argv[2:]; runpy.run_module(sys.argv[0], run_name='__main__', alter_sys=True)")
    out = {}
    for name, (module, *args) in JOBS.items():
        folder = work / name
        target = folder if module == "monitorgen.cli" else folder / "sheet.png"
        target.parent.mkdir(parents=True, exist_ok=True)
        args = [str(work / "capture") if a == "{capture}" else a for a in args]
        cmd = ["nice", "-n", "19", sys.executable, "-c", script, str(code), module, *args, "--out", str(target)]
        done = subprocess.run(cmd, env=env, cwd=code, capture_output=True, text=True)
        if done.returncode != 0:
            sys.exit(f"{code}: python -m {module} {' '.join(args)} failed:\n{done.stderr[-2000:]}")
        out[name] = tree_digests(folder)
    return out


def compare(before: dict[str, dict[str, str]], after: dict[str, dict[str, str]]) -> list[str]:
    """One line per file that differs, is missing after or is new after."""
    lines = []
    for job in sorted(set(before) | set(after)):
        b, a = before.get(job, {}), after.get(job, {})
        for path in sorted(set(b) | set(a)):
            if path not in a:
                lines.append(f"{job}/{path}: missing after")
            elif path not in b:
                lines.append(f"{job}/{path}: new after")
            elif a[path] != b[path]:
                lines.append(f"{job}/{path}: differs")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--before", type=Path, help="source tree of the code before the change")
    parser.add_argument("--after", type=Path, default=ROOT, help="source tree after the change [this repository]")
    parser.add_argument("--json", type=Path, help="write the digests (after, and before when given) here")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="digests_") as tmp:
        # Both trees write into the same folder, one after the other: a path a file records (a dataset's
        # capture) is then the same.
        work = Path(tmp) / "run"
        after = run_digests(args.after.resolve(), work)
        shutil.rmtree(work)
        before = run_digests(args.before.resolve(), work) if args.before else None
    if args.json:
        args.json.write_text(json.dumps({"after": after, "before": before}, indent=1) + "\n")
    files = sum(len(v) for v in after.values())
    if before is None:
        print(f"{files} files digested ({', '.join(JOBS)})")
        return 0
    diff = compare(before, after)
    for line in diff:
        print(line)
    print(f"{files} files, {len(diff)} differ" if diff else f"{files} files, all byte-identical")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
