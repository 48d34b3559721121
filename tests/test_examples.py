"""The worked example examples/objects/ (clinic.toml, clinic_parts.toml, meshes made by make_meshes.py):
no Python file of the project knows its classes or parts, its meshes are closed and up to date, and the set
loads and renders from the files alone, every part in the simulator's segmentation."""

from __future__ import annotations

import importlib.util
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from monitorgen.taxonomy import load_taxonomy

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "objects"
OBJECTS = EXAMPLE / "clinic.toml"
PARTS = EXAMPLE / "clinic_parts.toml"


def _make_meshes():
    spec = importlib.util.spec_from_file_location("make_meshes", EXAMPLE / "make_meshes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _python_sources() -> dict[Path, str]:
    files = sorted((ROOT / "monitorgen").rglob("*.py")) + sorted((ROOT / "model").rglob("*.py"))
    return {f: f.read_text("utf-8").lower() for f in files}


def test_no_python_file_of_monitorgen_or_model_names_the_example_classes_or_parts():
    taxonomy = load_taxonomy(OBJECTS)
    things = [taxonomy.semantic_classes[i] for i in taxonomy.thing_ids]
    parts = list(taxonomy.part_classes[1:])  # global names, <class>_<part>
    models = [m["name"] for m in tomllib.loads(OBJECTS.read_text())["models"]]
    assert len(things) == 3 and len(parts) == 7 and len(models) == 7
    sources = _python_sources()
    assert len(sources) > 50  # the search reads the whole package and the network
    # the search finds what is there (a name every module uses), so an absence below is a real absence
    assert any("monitorgenerror" in text for text in sources.values())
    found = [(name, f.relative_to(ROOT).as_posix()) for name in things + parts + models
             for f, text in sources.items() if re.search(re.escape(name.lower()), text)]
    assert found == []


def test_the_part_spec_names_only_parts_of_the_object_set():
    taxonomy = load_taxonomy(OBJECTS)
    spec = tomllib.loads(PARTS.read_text())
    names = taxonomy.semantic_classes
    for cls, table in spec["classes"].items():
        own = taxonomy.parts_of[names.index(cls)]
        spec_parts = {p["part"] for p in table["parts"]}
        assert spec_parts == {taxonomy.part_name(pid) for pid in own}, cls


def test_the_meshes_are_closed_and_the_committed_files_are_the_script_s_output():
    mm = _make_meshes()
    files = mm.build()
    assert len(files) == 9
    for name, data in files.items():
        assert (EXAMPLE / "meshes" / name).read_bytes() == data, name
    syringe = mm.syringe(**mm.SYRINGES["syringe_10ml"])
    for obj in (syringe, mm.vial(**mm.VIALS["vial_10r"]), mm.drip_chamber(**mm.DRIP_CHAMBERS["drip_chamber_adult"])):
        for mesh in obj.values():
            mm.check_closed(mesh)
        lowest = min(mesh.bounds()[0][2] for mesh in obj.values())
        assert lowest == pytest.approx(0.0, abs=1e-9)  # resting on z = 0 as modelled
    # the 10 ml barrel: outer radius 8 mm, a tube of 0.8 mm wall, volume close to the wall's annulus
    lo, hi = syringe["barrel"].bounds()
    assert hi[1] - lo[1] == pytest.approx(0.032, abs=1e-4)  # the flange is the widest (2 x 16 mm)
    wall = np.pi * (0.008 ** 2 - 0.0072 ** 2) * 0.078
    assert wall < syringe["barrel"].volume() < 2.5 * wall
    # an open surface is refused: drop the last triangle
    broken = mm.Mesh(syringe["needle_cap"].vertices, syringe["needle_cap"].faces[:-1])
    with pytest.raises(ValueError, match="open edge"):
        mm.check_closed(broken)
    with pytest.raises(ValueError, match="oriented"):
        mm.check_closed(syringe["needle_cap"].flipped())


@pytest.fixture(scope="module")
def clinic_capture(tmp_path_factory):
    """A real capture of the example from its files alone: 3 poses of 3 objects at 192 px, no camera realism."""
    from conftest import make_tiny_capture
    from monitorgen.config import SceneConfig

    scene = SceneConfig(objects_set=str(OBJECTS), objects=(3, 3), placement_half_extent=(0.06, 0.05))
    return make_tiny_capture(tmp_path_factory.mktemp("clinic") / "capture", clean=True, size=192, poses=3,
                             textures=1, seed=4, scene=scene)


def test_the_example_renders_every_part_of_every_class_into_the_ground_truth(clinic_capture):
    from monitorgen.io import read_json
    from monitorgen.labels import LabelMap

    taxonomy = load_taxonomy(OBJECTS)
    manifest = read_json(clinic_capture / "manifest.json")
    assert manifest["taxonomy"] == taxonomy.to_dict() and manifest["object_set"]["name"] == "clinic"
    seen: dict[int, int] = {}
    for pose in manifest["poses"]:
        gt = LabelMap.read(clinic_capture / pose["ground_truth"])
        for obj in pose["objects"]:
            assert obj["asset"] in {"syringe_10ml", "syringe_20ml", "vial_10r", "drip_chamber_adult"}  # train only
            pixels = (gt.semantic == obj["class_id"]) & (gt.instance == obj["instance"])
            own = set(taxonomy.parts_of[obj["class_id"]])
            assert set(np.unique(gt.part[pixels]).tolist()) <= own  # only its class's parts, never "no part"
            for p in own:
                seen[p] = seen.get(p, 0) + int((gt.part[pixels] == p).sum())
    assert sorted(seen) == list(range(1, len(taxonomy.part_classes)))
    assert min(seen.values()) >= 10, seen  # every part of every class is in view


def test_the_part_spec_labels_every_part_of_the_example(clinic_capture, tmp_path):
    """The 8-step pipeline with clinic_parts.toml on that capture: every object found, every part labelled."""
    from click.testing import CliRunner

    from monitorgen.cli import main
    from monitorgen.io import read_json

    out = tmp_path / "dataset"
    result = CliRunner().invoke(main, ["mask", str(clinic_capture), "--out", str(out), "--parts", str(PARTS)])
    assert result.exit_code == 0, result.output
    quality = read_json(out / "quality.json")
    assert quality["instances"]["found"] == quality["instances"]["visible"] > 0
    assert quality["instances"]["spurious"] == 0
    parts = quality["parts"]
    assert set(parts) == set(load_taxonomy(OBJECTS).part_classes[1:])
    assert min(v["iou"] for v in parts.values()) > 0.6, parts  # at 192 px; the measured figures: README
