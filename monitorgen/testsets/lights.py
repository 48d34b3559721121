"""Each image's lighting (pure numpy): the key light's position and colour, the fill light and the
headlight's ambient, drawn for the tabletop (room light from above) or the drawer (dim, slanted light from
above the cabinet side). :class:`monitorgen.testsets.render.SetRenderer` sets them on the compiled model.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..scene.surfaces import DRAWER, Surface


@dataclass(frozen=True)
class Lights:
    """One image's lighting: key light position and colour, fill strength, headlight ambient."""

    key_pos: tuple[float, float, float]
    key_diffuse: tuple[float, float, float]
    fill: float
    ambient: float

    def to_json(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()}


def sample_lights(surface: Surface, rng: np.random.Generator) -> Lights:
    """Room light over the table (key light anywhere above, warm to cool); dim light over the drawer from
    high above the cabinet side, slanted so the walls shade the floor."""
    warmth = rng.uniform(-1.0, 1.0)
    tint = np.array([1.0 + 0.08 * warmth, 1.0, 1.0 - 0.08 * warmth])
    if surface is DRAWER:
        az = rng.uniform(-0.9, 0.9) + np.pi / 2  # from +y (the cabinet) or its sides
        radius, height = rng.uniform(0.3, 0.7), rng.uniform(1.0, 1.5)
        strength, fill, ambient = rng.uniform(0.25, 0.5), rng.uniform(0.03, 0.12), rng.uniform(0.04, 0.12)
    else:
        # Mostly from beyond the table's centre (the arm stands at -y): its shadow falls off the frame.
        az = rng.uniform(0.1 * np.pi, 0.9 * np.pi) if rng.random() < 0.8 else rng.uniform(-np.pi, np.pi)
        radius, height = rng.uniform(0.2, 1.0), rng.uniform(1.2, 2.0)
        strength, fill, ambient = rng.uniform(0.4, 0.8), rng.uniform(0.1, 0.35), rng.uniform(0.1, 0.28)
    pos = (float(radius * np.cos(az)), float(radius * np.sin(az)), float(height))
    return Lights(pos, tuple(float(v) for v in np.clip(strength * tint, 0, 1)), float(fill), float(ambient))
