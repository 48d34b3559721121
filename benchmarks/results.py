"""Where a benchmark module's figures go: ``$BENCH_RESULTS/<name>.json``, when the variable is set.

``python -m benchmarks`` (``make bench``) sets it (default ``out/bench/``) and collects the files into
bench.json (:func:`benchmarks.__main__.collect`); a module run alone without it only prints. Written
atomically (:func:`monitorgen.io.write_json`), so a killed run leaves no half file for the collector.
"""

from __future__ import annotations

import os
from pathlib import Path

from monitorgen.io import write_json


def write_results(name: str, results: dict) -> Path | None:
    """Write ``results`` to ``$BENCH_RESULTS/<name>.json``; the path, or None where the variable is not set."""
    folder = os.environ.get("BENCH_RESULTS")
    if not folder:
        return None
    path = Path(folder) / f"{name}.json"
    write_json(path, results)
    return path
