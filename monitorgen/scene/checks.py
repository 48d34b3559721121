"""The small value checks of object-set files (docs/objects.md), shared by models (:mod:`.objectset`) and
design families (:mod:`.families`): unknown keys, names, numbers, vectors. Each mistake is one
:class:`MonitorgenError` line that starts with ``where``."""

from __future__ import annotations

import math
from typing import Any, Mapping

from ..errors import MonitorgenError
from ..taxonomy import NAME

SIZE_LENGTHS = {"box": 3, "ellipsoid": 3, "pillow": 3, "capsule": 2, "cylinder": 2, "sphere": 1}
"""The primitives a file may name (``description.GEOM_KINDS`` but ``mesh``) and their sizes' lengths."""


def no_unknown(table: Any, allowed: set[str], where: str) -> None:
    if not isinstance(table, Mapping):
        raise MonitorgenError(f"{where}: must be a table")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise MonitorgenError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(allowed))})")


def name(value: Any, what: str, where: str) -> str:
    if not isinstance(value, str) or not NAME.match(value):
        raise MonitorgenError(f"{where}: {what} {value!r} must be lower-case letters, digits and _")
    return value


def is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def unit(value: Any, key: str, where: str) -> float:
    if not is_number(value) or not 0.0 <= float(value) <= 1.0:
        raise MonitorgenError(f"{where}: {key} must be a number in [0, 1], got {value!r}")
    return float(value)


def vector(value: Any, n: int, key: str, where: str) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != n or not all(is_number(v) for v in value):
        raise MonitorgenError(f"{where}: {key} must be a list of {n} numbers, got {value!r}")
    return tuple(float(v) for v in value)


__all__ = ["SIZE_LENGTHS", "is_number", "name", "no_unknown", "unit", "vector"]
