"""monitorgen.scene.objectset: object-set files (docs/objects.md) parsed, checked, compiled, rendered, dropped."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from click.testing import CliRunner

from monitorgen.cli import main
from monitorgen.config import SceneConfig
from monitorgen.errors import MonitorgenError
from monitorgen.io import read_json
from monitorgen.labels import LabelMap
from monitorgen.geometry import quat_matrix
from monitorgen.scene.objectset import OBJECTS_DIR, face_quat, load_object_set, resolve_objects, short_name
from monitorgen.taxonomy import load_taxonomy

from objects_toml import QUAT_Y, geom, header, mesh, model

# Box corners by bits (x, y, z) and its 12 outward triangles.
BOX_FACES = [(0, 2, 3), (0, 3, 1), (4, 5, 7), (4, 7, 6), (0, 1, 5), (0, 5, 4), (2, 6, 7), (2, 7, 3), (0, 4, 6),
             (0, 6, 2), (1, 3, 7), (1, 7, 5)]


def box(lo, hi) -> tuple[np.ndarray, list[tuple[int, int, int]]]:
    v = np.array([[(lo, hi)[i & 1][0], (lo, hi)[(i >> 1) & 1][1], (lo, hi)[(i >> 2) & 1][2]] for i in range(8)])
    return v, BOX_FACES


def write_obj(path, groups: dict) -> None:
    """An OBJ file with one named group (``o name``) per entry ``name: (vertices, faces)``."""
    lines, base = [], 0
    for name, (v, f) in groups.items():
        lines.append(f"o {name}")
        lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v]
        lines += ["f " + " ".join(str(base + i + 1) for i in tri) for tri in f]
        base += len(v)
    path.write_text("\n".join(lines) + "\n")


def write_stl(path, v, f) -> None:
    """A binary STL of triangles ``f`` over vertices ``v``."""
    out = bytearray(b"monitorgen test".ljust(80, b" ") + struct.pack("<I", len(f)))
    for tri in f:
        out += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *v[i]) for i in tri) + b"\0\0"
    path.write_bytes(bytes(out))


HEADER = header(dict(vial=dict(parts=["body", "cap"]), brick={}),
                dict(glass=dict(rgba=[0.8, 0.9, 1.0, 0.4]), red=dict(rgba=[0.9, 0.1, 0.1, 1.0]),
                     white=dict(rgba=[0.95, 0.95, 0.95, 1.0], specular=0.2)))

VIAL = model("vial", "vial", mesh(name="body", file="meshes/vial.obj", group="body", material="white", part="body"),
             mesh(name="cap", file="meshes/vial.obj", group="cap", material="red", part="cap"))

BRICK = model("brick", "brick", copies=2, geoms=[dict(name="block", kind="box", size=[0.03, 0.02, 0.01],
                                                      pos=[0.0, 0.0, 0.01], material="glass")])


@pytest.fixture
def clinic(tmp_path):
    """A two-class set: a mesh vial (body and cap: two groups of one OBJ, two parts) and a primitive brick."""
    (tmp_path / "meshes").mkdir()
    write_obj(tmp_path / "meshes" / "vial.obj", {"body": box((-0.04, -0.025, 0.0), (0.02, 0.025, 0.03)),
                                                  "cap": box((0.02, -0.02, 0.003), (0.045, 0.02, 0.027))})
    v, f = box((-0.04, -0.02, -0.01), (0.04, 0.02, 0.01))  # a brick 8 x 4 x 2 cm about its centre
    write_stl(tmp_path / "meshes" / "brick.stl", v, f)
    path = tmp_path / "clinic.toml"
    path.write_text(HEADER + VIAL + BRICK)
    return path


def test_the_project_sets_parse_with_the_taxonomy_of_their_header():
    s = load_object_set("default")
    assert s.taxonomy == load_taxonomy(OBJECTS_DIR / "default.toml")
    assert [a.name for a in s.train_pool()] == ["transfusion_bag", "transfusion_bag", "bottle", "bottle",
                                                "medical_bag_iv", "medical_bag_pouch", "medical_bag_drainage"]
    assert len(s.test_pool()) == 11 and all(a.unseen and a.name.startswith("unseen_") for a in s.test_pool())
    assert s.testsets_pool()[:7] == s.train_pool()
    bag = s.model("transfusion_bag")
    tax = s.taxonomy
    assert {g.part for g in bag.geoms} == {tax.part_id("transfusion_bag", p) for p in ("seal", "center", "other")}
    assert any(g.film for g in bag.geoms) and all(g.look.transparent for g in bag.geoms if g.film)
    b = load_object_set("bag_b")
    assert b.taxonomy.same_ids(tax) and b.model("transfusion_bag_b").class_id == bag.class_id
    film = load_object_set("film_005")
    assert film.taxonomy.same_ids(tax) and {a.class_name for a in film.train_pool()} == {"medical_bag"}
    assert len(s.sha256) == 64 and s.record() == {"name": "default", "file": "default.toml", "sha256": s.sha256}


def test_mesh_groups_become_geoms_with_their_own_part_and_material(clinic):
    s = load_object_set(clinic)
    vial = s.model("vial")
    assert [g.name for g in vial.geoms] == ["body", "cap"]
    assert [s.taxonomy.part_name(g.part) for g in vial.geoms] == ["body", "cap"]
    assert vial.geoms[0].look.rgba != vial.geoms[1].look.rgba
    lo, hi = vial.bounds()
    np.testing.assert_allclose(lo, [-0.04, -0.025, 0.0], atol=1e-6)
    np.testing.assert_allclose(hi, [0.045, 0.025, 0.03], atol=1e-6)
    assert [a.name for a in s.train_pool()] == ["vial", "brick", "brick"]


def test_mesh_model_renders_with_its_part_ids_in_the_segmentation(clinic, tmp_path):
    """A real capture (MuJoCo render) of the OBJ vial: its two groups carry their part ids into the ground truth,
    the manifest names the set, its sha256 and taxonomy, and a brick with stated faces lies on one of them."""
    from conftest import make_tiny_capture

    clinic.write_text(clinic.read_text().replace("copies = 2", 'copies = 2\nrest = { faces = ["+z", "+x"] }'))
    scene = SceneConfig(objects_set=str(clinic), objects=(2, 2), placement_half_extent=(0.06, 0.05))
    s = load_object_set(clinic)
    for seed in range(6):  # two of vial, brick, brick: the vial and a brick in some pose of these seeds
        out = make_tiny_capture(tmp_path / f"cap{seed}", clean=True, size=96, poses=1, textures=0, seed=seed,
                                scene=scene)
        manifest = read_json(out / "manifest.json")
        pose = manifest["poses"][0]
        if sorted(o["asset"] for o in pose["objects"]) == ["brick", "vial"]:
            break
    else:
        pytest.fail("no pose showed the vial and a brick")
    vial_rec, brick_rec = sorted(pose["objects"], key=lambda o: o["asset"] != "vial")
    assert "rest" not in vial_rec and brick_rec["rest"] in (0, 1)  # stated faces: which one was drawn
    up = quat_matrix(brick_rec["quat_wxyz"]).T @ [0, 0, 1]  # the brick's axis pointing up
    np.testing.assert_allclose(np.abs(up), [[0, 0, 1], [1, 0, 0]][brick_rec["rest"]], atol=1e-9)
    lift = s.model("brick").rest_geometry(brick_rec["rest"]).lift
    assert brick_rec["position"][2] - vial_rec["position"][2] == pytest.approx(lift)  # on the screen
    assert manifest["object_set"] == {"name": "clinic", "file": "clinic.toml", "sha256": s.sha256}
    assert manifest["taxonomy"] == s.taxonomy.to_dict()
    assert manifest["arguments"]["scene"]["objects_set"] == str(clinic.resolve())
    gt = LabelMap.read(out / pose["ground_truth"])
    vial = gt.semantic == s.taxonomy.class_id("vial")
    body, cap = s.taxonomy.part_id("vial", "body"), s.taxonomy.part_id("vial", "cap")
    assert vial.sum() > 200
    counts = {p: int(((gt.part == p) & vial).sum()) for p in (body, cap)}
    assert counts[body] > 3 * counts[cap] > 0  # the body is the larger group, both seen
    assert set(np.unique(gt.part[vial])) <= {body, cap}


def test_stated_faces_turn_the_object_and_set_it_on_the_screen(clinic):
    text = HEADER + VIAL.replace('class = "vial"', 'class = "vial"\nrest = { faces = ["+z", "+x", "-z"] }') + BRICK
    clinic.write_text(text)
    vial = load_object_set(clinic).model("vial")
    assert vial.rest == "faces" and len(vial.rests) == 3
    up = vial.rest_geometry(1)  # +x up: standing on its -x end, 8.5 cm tall
    assert up.lift == pytest.approx(0.04) and up.height == pytest.approx(0.085)
    np.testing.assert_allclose(quat_matrix(face_quat("+x")) @ [1, 0, 0], [0, 0, 1], atol=1e-12)
    down = vial.rest_geometry(2)  # upside down: the top at z = 0.03 goes to the screen
    assert down.lift == pytest.approx(0.03) and down.height == pytest.approx(0.03)
    assert vial.rest_geometry(0).height == pytest.approx(0.03)


def test_physics_drop_settles_a_box_mesh_on_a_face(clinic):
    """An STL brick (8 x 4 x 2 cm, origin at its centre) let go in random orientations comes to rest on a face:
    one of its axes vertical, its centre half that extent above the screen, and placement lays it so."""
    vial = geom(name="v", kind="cylinder", size=[0.01, 0.02], pos=[0.0, 0.0, 0.01], quat=QUAT_Y, material="glass",
                part="body")
    brick = mesh(name="block", file="meshes/brick.stl", material="red")
    clinic.write_text(HEADER + model("vial", "vial", vial)
                      + model("brick", "brick", brick, rest=dict(drop=True, tries=4)))
    s = load_object_set(clinic)
    brick = s.model("brick")
    assert brick.rest == "drop" and len(brick.rests) == 4
    assert len({r.quat for r in brick.rests}) == 4  # four different drops
    half = np.array([0.04, 0.02, 0.01])
    for i, r in enumerate(brick.rests):
        up = quat_matrix(r.quat).T @ [0, 0, 1]  # the object axis pointing up
        k = int(np.argmax(np.abs(up)))
        assert abs(up[k]) > 0.999  # at rest on one of its faces, not on an edge
        assert r.lift == pytest.approx(half[k], abs=5e-4)  # its centre half its extent above the screen
        assert brick.rest_geometry(i).height == pytest.approx(2 * half[k], abs=1e-3)
    from monitorgen.scene import objectset

    objectset._CACHE.clear()
    assert load_object_set(clinic).model("brick").rests == brick.rests  # same file, same drops
    from monitorgen.scene.placement import place_objects

    pool = s.train_pool()
    placed = place_objects(pool, (2, 2), np.zeros(3), (0.1, 0.1), False, 0.0, np.random.default_rng(0))
    p = next(p for p in placed if pool[p.slot].name == "brick")
    assert p.rest in range(4) and p.position[2] == pytest.approx(brick.rests[p.rest].lift)
    up = quat_matrix(p.quat_wxyz).T @ [0, 0, 1]  # the yaw keeps the settled axis up
    assert np.max(np.abs(up)) > 0.999


BAD = [
    (lambda t: t.replace('file = "meshes/vial.obj"\ngroup = "cap"', 'file = "meshes/nope.obj"\ngroup = "cap"'),
     "mesh file .*nope.obj does not exist"),
    (lambda t: t.replace('group = "cap"', 'group = "lid"'), "no group 'lid'; groups: body, cap, flat"),
    (lambda t: t.replace('group = "cap"', 'group = "flat"'), "MuJoCo refuses the model: mesh volume is too small"),
    (lambda t: t.replace('class = "vial"', 'class = "syringe"'), "class 'syringe' is an unknown class"),
    (lambda t: t.replace('class = "vial"', 'class = "table"'), "class 'table' is a stuff class"),
    (lambda t: t.replace("[classes.brick]", "[classes.brick]\n[classes.table]"), "duplicate class 'table'"),
    (lambda t: t.replace('part = "cap"', 'part = "lid"'), "unknown part 'lid' of 'vial'"),
    (lambda t: t.replace('parts = ["body", "cap"]', 'parts = ["body", "cap", "body"]'), "duplicate part 'body'"),
    (lambda t: t.replace('material = "red"', 'material = "blue"'), "unknown material 'blue'"),
    (lambda t: t.replace('kind = "box"', 'kind = "cone"'), "kind must be one of box"),
    (lambda t: t.replace("size = [0.03, 0.02, 0.01]", "size = [0.03, 0.02]"), "size of a box must be a list of 3"),
    (lambda t: t.replace("size = [0.03, 0.02, 0.01]", "size = [0.03, -0.02, 0.01]"), "must be positive"),
    (lambda t: t.replace('name = "brick"\nclass = "brick"', 'name = "brick"\nclass = "brick"\nsplit = "test"'),
     "class 'brick' has no train model"),
    (lambda t: t.replace('name = "brick"\nclass', 'name = "vial"\nclass'), "duplicate model 'vial'"),
    (lambda t: t.replace("copies = 2", "copies = 0"), "copies must be an integer in 1..64"),
    (lambda t: t.replace("copies = 2", 'rest = { faces = ["up"] }'), "rest faces must be a non-empty list"),
    (lambda t: t.replace("copies = 2", 'colour = "red"'), "unknown key 'colour'"),
    (lambda t: t.replace("pos = [0.0, 0.0, 0.01]", "pos = [0.0, 0.0, 0.05]"), "lowest point is at z = 0.0400 m"),
    (lambda t: t.replace("version = 1", "version = 2"), "version 2 is newer"),
    (lambda t: t.replace("rgba = [0.9, 0.1, 0.1, 1.0]", "rgba = [0.9, 0.1, 1.0]"), "rgba must be four numbers"),
    (lambda t: t + "[oops", "not valid TOML"),
]


@pytest.mark.parametrize("edit, message", BAD)
def test_every_mistake_is_one_line(clinic, edit, message):
    import re

    obj = clinic.parent / "meshes" / "vial.obj"
    # a flat square (no volume: what MuJoCo calls not watertight enough) as a third group, vertices 17..20
    obj.write_text(obj.read_text() + "o flat\nv 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0.01 0.01 0\nf 17 18 20\nf 17 20 19\n")
    load_object_set(clinic)  # the unedited file is good
    clinic.write_text(edit(clinic.read_text()))
    with pytest.raises(MonitorgenError) as e:
        load_object_set(clinic)
    text = str(e.value)
    assert "\n" not in text and re.search(message, text), text
    assert str(clinic) in text


def test_unreadable_and_missing_files_are_one_line(clinic, tmp_path):
    with pytest.raises(MonitorgenError, match="does not exist"):
        load_object_set(tmp_path / "absent.toml")
    (tmp_path / "folder.toml").mkdir()
    with pytest.raises(MonitorgenError, match="cannot be read"):
        load_object_set(tmp_path / "folder.toml")
    (clinic.parent / "meshes" / "vial.obj").write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(MonitorgenError, match="not a text OBJ file"):
        load_object_set(clinic)


def test_short_names_and_paths_resolve_to_the_same_file():
    assert resolve_objects("bag_b") == OBJECTS_DIR / "bag_b.toml"
    assert short_name(OBJECTS_DIR / "bag_b.toml") == "bag_b" == short_name("bag_b")
    with pytest.raises(MonitorgenError, match="not a file and not a set name"):
        resolve_objects("Bag B")


def test_cli_capture_refuses_a_bad_object_set_in_one_line_and_writes_nothing(clinic, tmp_path):
    clinic.write_text(clinic.read_text().replace('material = "red"', 'material = "blue"'))
    out = tmp_path / "cap"
    res = CliRunner().invoke(main, ["capture", "--out", str(out), "--poses", "1", "--objects", str(clinic)])
    assert res.exit_code == 2, res.output
    assert res.output.startswith("Error: ") and res.output.count("\n") == 1 and "unknown material 'blue'" in res.output
    assert not out.exists()
    res = CliRunner().invoke(main, ["capture", "--out", str(out), "--objects", str(clinic), "--objects-set", "bag_b"])
    assert res.exit_code == 2 and "not both" in res.output and not out.exists()
    res = CliRunner().invoke(main, ["testsets", "--out", str(out), "--objects-set", "film_005"])
    assert res.exit_code == 2 and "no split = \"test\" model" in res.output and not out.exists()


def test_a_capture_refuses_to_resume_with_another_version_of_its_object_set(clinic, tmp_path):
    from conftest import make_tiny_capture

    scene = SceneConfig(objects_set=str(clinic), objects=(1, 1))
    out = make_tiny_capture(tmp_path / "cap", clean=True, size=64, poses=1, textures=0, scene=scene)
    before = (out / "manifest.json").read_bytes()
    clinic.write_text(clinic.read_text().replace("rgba = [0.9, 0.1, 0.1, 1.0]", "rgba = [0.1, 0.1, 0.9, 1.0]"))
    with pytest.raises(MonitorgenError, match="another version of object set 'clinic'") as e:
        make_tiny_capture(out, clean=True, size=64, poses=1, textures=0, scene=scene)
    assert "\n" not in str(e.value)
    assert (out / "manifest.json").read_bytes() == before


def test_testsets_place_the_files_unseen_variants_and_carry_its_taxonomy(clinic, tmp_path):
    """`testsets --objects FILE`: the file's split = "test" model is the unseen variant of every image, and
    dataset.json carries the file's taxonomy and record."""
    from monitorgen.realism import RealismConfig
    from monitorgen.testsets import TestSetsConfig, run_testsets

    clinic.write_text(clinic.read_text() + VIAL.replace('name = "vial"', 'name = "vial_small"\nsplit = "test"'))
    s = load_object_set(clinic)
    assert [a.name for a in s.test_pool()] == ["vial_small"]
    out = tmp_path / "ts"
    run_testsets(TestSetsConfig(out=out, images=2, size=64, sets=("D1",), realism=RealismConfig(enabled=False),
                                progress=False, objects_set=str(clinic)))
    meta = read_json(out / "D1" / "dataset.json")
    assert meta["taxonomy"] == s.taxonomy.to_dict() and meta["object_set"] == s.record()
    assert meta["arguments"]["objects_set"] == str(clinic.resolve())
    for im in meta["images"]:
        unseen = [o for o in im["objects"] if o["unseen"]]
        assert unseen and all(o["asset"] == "vial_small" for o in unseen)
        assert all(o["class_id"] == s.taxonomy.class_id(o["class"]) for o in im["objects"])


def test_a_whole_obj_file_keeps_every_groups_faces(clinic):
    """Without ``group``, the mesh is the whole OBJ: both boxes of vial.obj (24 triangles, 16 vertices)."""
    clinic.write_text(clinic.read_text().replace('group = "body"\n', "").replace("part = \"body\"", ""))
    body = load_object_set(clinic).model("vial").geoms[0]
    assert body.mesh.faces.shape == (24, 3) and body.mesh.vertices.shape == (16, 3)
    assert body.bounds()[1][0] == pytest.approx(0.045)  # reaches the cap's end
