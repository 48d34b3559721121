"""The test-set job, ``monitorgen testsets``: every requested set made or completed in turn (the arguments
checked first, a set's fingerprint on disk before its first image, each image's files then the indexes), the
root index written once every set is complete.

Owns the loop and the resume; the images come from :class:`monitorgen.testsets.render.SetRenderer`, the files
from :mod:`monitorgen.testsets.writer`.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from .config import SETS, TestSetsConfig
from .render import SetRenderer
from .writer import complete_images, summarise, write_image_files, write_indexes, write_root_index


@dataclass
class SetSummary:
    """One set's outcome: its images in all, those rendered by this run and in how many seconds, its make-up
    (:func:`monitorgen.testsets.writer.summarise`)."""

    name: str
    images_total: int
    images_rendered: int
    seconds: float
    summary: dict[str, Any]


def run_testsets(cfg: TestSetsConfig) -> list[SetSummary]:
    """Make (or complete) every requested set; see :mod:`monitorgen.testsets`. All checks run before writing."""
    cfg.validate()
    out = Path(cfg.out)
    results = []
    for name in cfg.sets:
        spec = SETS[name]
        renderer = SetRenderer(spec, cfg)  # GL and scene files checked before this set writes anything
        try:
            folder = out / name
            folder.mkdir(parents=True, exist_ok=True)
            for stale in folder.glob("*/.*.tmp"):
                stale.unlink()  # a file in flight when the last run was killed (io.atomic_write_bytes' temp name)
            done = complete_images(folder, cfg.images)
            write_indexes(folder, spec, cfg, done)  # the fingerprint is on disk before the first image
            todo = [i for i in range(cfg.images) if i not in done]
            t0 = time.perf_counter()
            with tqdm(total=cfg.images, initial=len(done), desc=name, unit="img", file=sys.stderr,
                      disable=not cfg.progress, dynamic_ncols=True) as bar:
                for i in todo:
                    done[i] = write_image_files(folder, renderer.render(i))
                    write_indexes(folder, spec, cfg, done)
                    bar.update(1)
            seconds = time.perf_counter() - t0
        finally:
            renderer.close()
        entries = [done[i] for i in sorted(done)]
        results.append(SetSummary(name, cfg.images, len(todo), seconds, summarise(entries)))
    # Written once every requested set is complete, so that its presence means "done" (make's file target).
    write_root_index(out, cfg, {r.name: r.summary for r in results})
    return results
