"""The design family of bottles (scenes/objects/families.toml) spans the test sets' bottles: their body sizes,
round and square sections, clear plastic and tinted glass, saturated fills and metal caps, while no drawn
design lies near one of them (the unseen variants stay unseen combinations)."""

from __future__ import annotations

import colorsys

import numpy as np
import pytest

from monitorgen.scene.families import near
from monitorgen.scene.objectset import OBJECTS_DIR, load_object_set

DRAWS = 300


@pytest.fixture(scope="module")
def draws():
    family = load_object_set(OBJECTS_DIR / "families.toml").family("bottle_family")
    rng = np.random.default_rng(5)
    return [family.sample(rng).asset for _ in range(DRAWS)]


@pytest.fixture(scope="module")
def bottles():
    return [m for m in load_object_set("default").test_pool() if m.class_name == "bottle"]


def _geom(asset, name):
    return next((g for g in asset.geoms if g.name == name), None)


def _extent(geom) -> np.ndarray:
    lo, hi = geom.bounds()
    return (hi - lo) / 2.0  # half-extents in the object frame: length (x), width (y), height (z)


def _hsv(rgba) -> tuple[float, float, float]:
    return colorsys.rgb_to_hsv(*rgba[:3])


def test_drawn_bodies_span_every_test_bottle_size_and_section(draws, bottles):
    bodies = [_geom(d, "body") for d in draws]
    sizes = np.array([_extent(b) for b in bodies])
    for variant in bottles:
        body = _extent(_geom(variant, "body"))
        assert np.all(sizes.min(axis=0) <= body) and np.all(body <= sizes.max(axis=0)), variant.name
    assert {b.kind for b in bodies} == {"cylinder", "box"}  # round and square sections
    assert {_geom(v, "body").kind for v in bottles} <= {b.kind for b in bodies}


def test_drawn_looks_span_tinted_glass_saturated_fills_and_metal_caps(draws, bottles):
    shells = [_hsv(_geom(d, "body").look.rgba) for d in draws]
    fills = [_hsv(_geom(d, "fluid").look.rgba)[1] for d in draws]
    caps = [_geom(d, "cap").look.specular for d in draws]
    vial = _geom(next(v for v in bottles if v.name == "unseen_bottle_amber_vial"), "body").look
    h, s, _ = _hsv(vial.rgba)
    assert any(abs(x[0] - h) < 0.05 and x[1] >= s - 0.15 for x in shells)  # an amber glass body
    assert max(_hsv(_geom(v, "fluid").look.rgba)[1] for v in bottles) <= max(fills)
    assert max(_geom(v, "cap").look.specular for v in bottles) <= max(caps) + 0.05  # a metal cap's shine
    assert any(_geom(d, "label") is None for d in draws) and any(_geom(d, "label") is not None for d in draws)


def test_no_drawn_bottle_lies_near_a_test_bottle(draws, bottles):
    assert not any(near(d, v) for d in draws for v in bottles)
