"""The table a module of texture families registers its families in: the generator of each DTD category and
the building block it is made of (``periodic``, ``noise``, ``cellular``, ``drawn``; the benchmark groups by it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

Family = Callable[[int, np.random.Generator], np.ndarray]
"""``(size, rng)`` -> float32 RGB, size x size x 3, nominally in [0, 1], before the finish."""


@dataclass
class FamilyTable:
    """Families by DTD category name, with the building block of each."""

    families: dict[str, Family] = field(default_factory=dict)
    groups: dict[str, str] = field(default_factory=dict)

    def add(self, name: str, group: str) -> Callable[[Family], Family]:
        """Decorator: the decorated function is the family of category ``name``, made of ``group``."""

        def register(fn: Family) -> Family:
            self.families[name] = fn
            self.groups[name] = group
            return fn

        return register
