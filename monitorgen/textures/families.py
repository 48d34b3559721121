"""The 47 category names of the Describable Textures Dataset (DTD, Cimpoi et al. 2014), one procedural family
per category (:mod:`~monitorgen.textures.periodic`, :mod:`~monitorgen.textures.irregular`), and
:func:`generate_texture`: a family's image with the photographic finish, as uint8 RGB.
"""

from __future__ import annotations

import numpy as np

from .colour import finish
from .irregular import IRREGULAR
from .noise import F32
from .periodic import PERIODIC
from .registry import Family

DTD_CATEGORIES: tuple[str, ...] = (
    "banded", "blotchy", "braided", "bubbly", "bumpy", "chequered", "cobwebbed", "cracked", "crosshatched",
    "crystalline", "dotted", "fibrous", "flecked", "freckled", "frilly", "gauzy", "grid", "grooved",
    "honeycombed", "interlaced", "knitted", "lacelike", "lined", "marbled", "matted", "meshed", "paisley",
    "perforated", "pitted", "pleated", "polka-dotted", "porous", "potholed", "scaly", "smeared", "spiralled",
    "sprinkled", "stained", "stratified", "striped", "studded", "swirly", "veined", "waffled", "woven",
    "wrinkled", "zigzagged",
)  # fmt: skip

_FAMILIES = {**PERIODIC.families, **IRREGULAR.families}
_GROUPS = {**PERIODIC.groups, **IRREGULAR.groups}
# one family per category, none registered twice
assert set(_FAMILIES) == set(DTD_CATEGORIES), set(DTD_CATEGORIES) ^ set(_FAMILIES)
assert len(PERIODIC.families) + len(IRREGULAR.families) == len(DTD_CATEGORIES)

FAMILIES: dict[str, Family] = {c: _FAMILIES[c] for c in DTD_CATEGORIES}
"""The family of each category, in :data:`DTD_CATEGORIES`' order."""
FAMILY_GROUPS: dict[str, str] = {c: _GROUPS[c] for c in DTD_CATEGORIES}
"""The building block each category's family is made of (for the benchmark)."""


def generate_texture(category: str, size: int, rng: np.random.Generator) -> np.ndarray:
    """A ``size`` x ``size`` x 3 RGB uint8 texture of the DTD ``category``, drawn with ``rng``.

    The same generator state gives the same pixels. Raises ``ValueError`` for an unknown category.
    """
    family = FAMILIES.get(category)
    if family is None:
        raise ValueError(f"unknown texture category {category!r}; expected one of the 47 DTD categories")
    if size < 8:
        raise ValueError(f"texture size must be at least 8 pixels, got {size}")
    rgb = family(size, rng)
    return finish(np.ascontiguousarray(rgb, dtype=F32), rng)
