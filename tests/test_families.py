"""Design families (docs/objects.md, "Design families"): parsing, drawing, the unseen variants kept out,
designs in the compiled scene as if compiled alone, and captures with families reproducible and resumable."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest
from click.testing import CliRunner

from monitorgen.capture import _upload_meshes
from monitorgen.cli import main
from monitorgen.errors import MonitorgenError
from monitorgen.labels import LabelMap
from monitorgen.scene import SceneDescription
from monitorgen.scene.builder import build_scene
from monitorgen.scene.description import Placement
from monitorgen.scene.designs import DesignSlots
from monitorgen.scene.families import near
from monitorgen.scene.objectset import OBJECTS_DIR, load_object_set, parse_object_set
from monitorgen.render import SceneRenderer

FAMILIES = OBJECTS_DIR / "families.toml"


@pytest.fixture(scope="module")
def families():
    return load_object_set(FAMILIES)


@pytest.fixture(scope="module")
def default():
    return load_object_set("default")


def _set(tmp_path: Path, text: str, name: str = "fam.toml"):
    path = tmp_path / name
    path.write_text(text)
    return load_object_set(path)


# --- the file ---------------------------------------------------------------------------------------------


def test_families_file_keeps_the_default_ids_and_class_mix(families, default):
    assert families.taxonomy.same_ids(default.taxonomy)
    assert families.name == "families" and families.record()["extends"] == default.record()
    assert [m.name for m in families.test_pool()] == [m.name for m in default.test_pool()]
    classes = sorted(a.class_name for a in families.train_pool())
    assert classes == sorted(a.class_name for a in default.train_pool())  # 2 bags, 2 bottles, 3 medical bags
    slots = families.capture_slots()
    assert [f.name for _, f in slots] == [a.name for a in families.train_pool()]
    assert all(f is not None and a is f.template for a, f in slots)


def test_designs_are_drawn_from_the_generator_alone(families):
    for family in families.families:
        a = [family.sample(np.random.default_rng([7, 3])).record() for _ in range(2)]
        b = family.sample(np.random.default_rng([7, 4])).record()
        assert a[0] == a[1] and a[0] != b
        assert json.loads(json.dumps(a[0])) == a[0]  # what the manifest records


def test_drawn_designs_rest_on_the_screen_and_keep_their_parts(families):
    rng = np.random.default_rng(11)
    for family in families.families:
        parts = {g.name: (g.part, g.film) for g in family.template.geoms}
        seen = set()
        for _ in range(150):
            d = family.sample(rng)
            assert abs(d.asset.bounds()[0][2]) <= 0.001
            assert all(parts[g.name] == (g.part, g.film) for g in d.asset.geoms)
            seen.add(tuple(sorted(g.name for g in d.asset.geoms)))
        assert (len(seen) > 1) == any(g.when is not None for g in family.geoms)  # left-out geoms are left out
    bag = families.family("transfusion_bag_family")
    tax = families.taxonomy
    kinds = {next(g.kind for g in bag.sample(rng).asset.geoms if g.name == "cap") for _ in range(60)}
    assert kinds == {"cylinder", "capsule", "box"}
    assert {g.part for g in bag.template.geoms} == {tax.part_id("transfusion_bag", p) for p in ("seal", "center",
                                                                                              "other")}


def test_the_docs_family_example_loads(tmp_path):
    text = (Path(__file__).resolve().parents[1] / "docs" / "objects.md").read_text()
    section = text[text.index("### A family"):]
    start = section.index("```toml") + len("```toml")
    example = section[start: section.index("```", start)]
    objects = _set(tmp_path, 'format = "monitorgen-objects"\nversion = 1\nextends = "default"\n' + example)
    design = objects.family("bottle_family").sample(np.random.default_rng(0))
    assert {g.name for g in design.asset.geoms} <= {"body", "label", "cap"}


# --- the unseen variants stay out -------------------------------------------------------------------------


def test_near_finds_a_variant_and_its_small_changes_only(default):
    tests = default.test_pool()
    for v in tests:
        assert near(v, v)
        moved = replace(v, geoms=tuple(replace(g, pos=(g.pos[0] + 0.001, g.pos[1], g.pos[2])) for g in v.geoms))
        assert near(moved, v)
        shuffled = replace(v, geoms=tuple(reversed(v.geoms)))
        assert near(shuffled, v)
        grown = replace(v, geoms=tuple(replace(g, size=tuple(s * 1.5 for s in g.size)) for g in v.geoms))
        assert not near(grown, v)
        others = [w for w in tests if w is not v]
        assert not any(near(v, w) for w in others)
    assert not near(default.model("bottle"), default.model("unseen_bottle_half_full"))


def test_no_drawn_training_design_lies_near_an_unseen_variant(families, default):
    rng = np.random.default_rng(2024)
    tests = default.test_pool()
    for family in families.families:
        for _ in range(200):
            design = family.sample(rng).asset
            assert not any(near(design, v) for v in tests), family.name


VARIANT_FAMILY = """format = "monitorgen-objects"
version = 1
extends = "default"

[[families]]
name = "too_close"
class = "bottle"
geoms = [
  { name = "body", kind = "cylinder", size = [0.026, 0.045], pos = [-0.01625, 0.0, "z"], quat = [0.7071067811865476, 0.0, 0.7071067811865475, 0.0], material = "bottle_plastic" },
  { name = "fluid", kind = "cylinder", size = [0.0115, 0.042], pos = [-0.01625, 0.0, "z - 0.0115"], quat = [0.7071067811865476, 0.0, 0.7071067811865475, 0.0], material = "rose_fluid" },
  { name = "shoulder", kind = "ellipsoid", size = [0.0156, 0.02548, 0.02548], pos = [0.02875, 0.0, "z"], material = "bottle_plastic" },
  { name = "neck", kind = "cylinder", size = [0.01092, 0.013], pos = [0.05215, 0.0, "z"], quat = [0.7071067811865476, 0.0, 0.7071067811865475, 0.0], material = "bottle_plastic" },
  { name = "cap", kind = "cylinder", size = [0.0143, 0.0091], pos = [0.07035, 0.0, "z"], quat = [0.7071067811865476, 0.0, 0.7071067811865475, 0.0], material = "orange_cap" },
  { name = "label", kind = "cylinder", size = [0.0266, 0.02475], pos = [-0.02075, 0.0, "z"], quat = [0.7071067811865476, 0.0, 0.7071067811865475, 0.0], material = "bottle_label" },
]
[families.params]
z = [0.0266, 0.0268]
"""
"""A family whose every design is ``unseen_bottle_half_full`` (within the tolerance)."""
WIDE_FAMILY = VARIANT_FAMILY.replace("z = [0.0266, 0.0268]", 'r = [0.02, 0.04]\nz = "max(r, 0.0266) + 0.0001"') \
    .replace("size = [0.026, 0.045]", 'size = ["r", 0.045]')
"""The same with the body's radius drawn in 0.02-0.04 m: near the variant only where it is about 0.026."""


def test_a_family_that_only_draws_an_unseen_variant_is_refused(tmp_path):
    with pytest.raises(MonitorgenError, match="within the tolerance of an unseen variant"):
        _set(tmp_path, VARIANT_FAMILY)
    wide = _set(tmp_path, WIDE_FAMILY, "wide.toml")
    rng = np.random.default_rng(0)
    variant = wide.model("unseen_bottle_half_full")
    draws = [wide.family("too_close").sample(rng) for _ in range(100)]
    assert not any(near(d.asset, variant) for d in draws)
    assert not any(abs(d.params["r"] - 0.026) < 0.0005 for d in draws)  # redrawn where the body matches
    assert sum(abs(d.params["r"] - 0.026) < 0.003 for d in draws) >= 5  # ... and only there


# --- bad input: one line each -----------------------------------------------------------------------------


Z = 'z = "max(r, 0.0266) + 0.0001"'


@pytest.mark.parametrize("change, message", [
    ((Z, 'z = "__import__(\'os\')"'), "only the functions"),
    ((Z, 'z = "y + 1"'), "names 'y'"),
    ((Z, 'z = "r.real"'), "Attribute is not allowed"),
    (('name = "too_close"', 'name = "too_close"\nrest = { drop = true }'), "not by a drop"),
    (('extends = "default"', 'extends = "default"\nstuff = ["table"]'), "remove classes"),
    (('extends = "default"', 'extends = "default"\nbase_train = 1'), "base_train must be"),
    (('name = "too_close"', 'name = "too_close"\ncolour = 1'), "unknown key 'colour'"),
    (('kind = "cylinder", size = [0.0115', 'kind = "pillow", size = [0.0115'), "3 positive sizes"),
    (('material = "orange_cap"', 'material = "nothing"'), "names 'nothing'"),
    ((Z, 'z = "max(r, 0.0266) + 0.005"'), "lowest point"),
])
def test_family_mistakes_are_one_line(tmp_path, change, message):
    assert change[0] in WIDE_FAMILY
    with pytest.raises(MonitorgenError, match=message) as e:
        _set(tmp_path, WIDE_FAMILY.replace(*change))
    assert "\n" not in str(e.value) and "fam.toml" in str(e.value)


def test_a_set_cannot_extend_itself(tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text('format = "monitorgen-objects"\nversion = 1\nextends = "b.toml"\n')
    b.write_text('format = "monitorgen-objects"\nversion = 1\nextends = "a.toml"\n')
    with pytest.raises(MonitorgenError, match="extends this file again"):
        load_object_set(a)


def test_a_pillow_cannot_change_kind(tmp_path, default):
    doc = {"format": "monitorgen-objects", "version": 1, "extends": "default", "families": [{
        "name": "f", "class": "medical_bag", "params": {"k": {"choice": ["pillow", "box"]}},
        "geoms": [{"name": "g", "kind": "k", "size": [0.03, 0.02, 0.004], "pos": [0, 0, 0.004],
                   "material": "foil"}]}]}
    with pytest.raises(MonitorgenError, match="a pillow's kind cannot be drawn"):
        parse_object_set(doc, tmp_path / "x.toml")


# --- a design in the compiled scene ------------------------------------------------------------------------


def _render(scene, size: int = 96):
    data = scene.make_data()
    centre = scene.screen.centre
    scene.pose_scene(data, scene.arm_home, [Placement(0, 1, (float(centre[0]), float(centre[1]), float(centre[2])),
                                                      0.4)])
    renderer = SceneRenderer(scene, size, size, shadows=False)
    return renderer, data


def test_a_design_rewritten_into_the_template_renders_as_if_compiled_alone(families):
    bag = families.family("transfusion_bag_family")
    rng = np.random.default_rng(5)
    design = next(d for d in (bag.sample(rng) for _ in range(200))
                  if d.params["chambers"] == 2 and d.params["cap_kind"] == "box" and not d.params["ring"])
    template = build_scene(SceneDescription(pool=(bag.template,), image_size=96))
    alone = build_scene(SceneDescription(pool=(design.asset,), image_size=96))
    out = []
    for scene, rewrite in ((template, True), (alone, False)):
        renderer, data = _render(scene)
        if rewrite:
            meshes = DesignSlots(scene, [bag]).apply({0: design})
            assert len(meshes) == 4  # the two chambers' foils and fluids (the third one is left out)
            _upload_meshes(renderer, meshes)
            mujoco.mj_kinematics(scene.model, data)
        renderer.update(data)
        seg = renderer.segmentation()
        lab = scene.labels
        out.append((lab.part[seg + 1], lab.semantic[seg + 1], renderer.rgb().astype(int), renderer.depth()))
        renderer.close()
    (part_a, sem_a, rgb_a, depth_a), (part_b, sem_b, rgb_b, depth_b) = out
    assert (sem_a == families.taxonomy.class_id("transfusion_bag")).sum() > 500  # the bag is in view
    assert np.array_equal(sem_a, sem_b) and np.array_equal(part_a, part_b)
    assert np.abs(depth_a - depth_b).max() < 1e-4
    assert np.abs(rgb_a - rgb_b).mean() < 0.5


# --- captures with families --------------------------------------------------------------------------------


def _capture(out: Path, seed: int = 3, poses: int = 2) -> None:
    result = CliRunner().invoke(main, ["capture", "--out", str(out), "--objects", str(FAMILIES), "--poses", str(poses),
                                       "--textures", "1", "--size", "96", "--seed", str(seed)])
    assert result.exit_code == 0, result.output


def _bytes(capture: Path) -> dict[str, bytes]:
    return {str(p.relative_to(capture)): p.read_bytes() for p in sorted((capture / "poses").rglob("*")) if p.is_file()}


def test_a_capture_with_families_is_reproducible_resumable_and_records_its_designs(tmp_path, families):
    _capture(tmp_path / "a")
    _capture(tmp_path / "b")
    assert _bytes(tmp_path / "a") == _bytes(tmp_path / "b")
    shutil.rmtree(tmp_path / "b" / "poses" / "pose_00000")
    _capture(tmp_path / "b")  # resume renders pose 0 alone: the same designs and pixels
    assert _bytes(tmp_path / "a") == _bytes(tmp_path / "b")
    manifest = json.loads((tmp_path / "a" / "manifest.json").read_text())
    assert manifest["arguments"]["scene"]["objects_set"] == "families"
    assert manifest["object_set"]["extends"]["name"] == "default"
    names = {f.name for f in families.families}
    tax = families.taxonomy
    for pose in manifest["poses"]:
        gt = LabelMap.read(tmp_path / "a" / pose["ground_truth"])
        for o in pose["objects"]:
            assert o["asset"] in names and o["design"]["family"] == o["asset"]
            design = families.family(o["asset"])
            assert set(o["design"]["params"]) == {p.name for p in design.params}
            mask = gt.instance == o["instance"]
            if o["class"] == "transfusion_bag" and mask.sum() > 200:
                assert tax.part_id("transfusion_bag", "center") in set(np.unique(gt.part[mask]))
    _capture(tmp_path / "c", seed=4, poses=1)
    first = lambda d: json.loads((d / "poses/pose_00000/record.json").read_text())["objects"][0]  # noqa: E731
    assert first(tmp_path / "c")["design"] != first(tmp_path / "a")["design"]
