"""monitorgen.formats: the taxonomy travels with the data (manifest, dataset.json, COCO categories, the Panoptic
Parts toolkit's own specs), readers of older files fall back to the default taxonomy, the one run-folder check,
the 255-instance limit, and the jobs' imports (formats on the ground floor, jobs import formats, not each other)."""

from __future__ import annotations

import ast
import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from click.testing import CliRunner

from model.evaluation.official import load_toolkit
from monitorgen.cli import main
from monitorgen.errors import MonitorgenError
from monitorgen.formats import dataset as D
from monitorgen.formats import manifest as M
from monitorgen.formats import panoptic_parts as PP
from monitorgen.formats.runs import check_run_folder
from monitorgen.io import read_json, write_json
from monitorgen.labels import LabelMap
from monitorgen.mask.spec import spec_text
from monitorgen.taxonomy import Taxonomy, default_taxonomy

ROOT = Path(__file__).resolve().parents[1]
CLINIC = Taxonomy(("table",), ("syringe", "vial", "no"),
                  (("syringe", ("barrel", "plunger", "needle_cap")), ("vial", ("body", "cap"))), "clinic_like")
"""Two classes with parts (global part ids 1..3 and 4..5, per-class pids 1..3 and 1..2) and a class named like
a YAML 1.1 boolean."""
RENAMED = Taxonomy(("table",), ("pouch", "medical_bag", "bottle"), (("pouch", ("seal", "center", "other")),), "renamed")
"""The default taxonomy's ids under other names: labels must be byte-equal, every name must follow the file."""


def _toolkit():
    ev, _, PartPQEvalSpec = load_toolkit()  # imports the toolkit under model.evaluation.official's Python-version patch
    from panoptic_parts.specs.dataset_spec import DatasetSpec  # already imported by load_toolkit (eval_spec's)

    return SimpleNamespace(DatasetSpec=DatasetSpec, PartPQEvalSpec=PartPQEvalSpec, ev=ev)


# --- the toolkit reads our specs -----------------------------------------------------------------------------


@pytest.mark.parametrize("tax", [default_taxonomy(), CLINIC, Taxonomy(("table",), ("a", "b"))], ids=lambda t: t.name or "no_parts")
def test_the_toolkits_spec_classes_load_our_yaml_as_written(tax, tmp_path, monkeypatch):
    tk = _toolkit()
    assert PP.write_specs(tmp_path, tax) == {"dataset": PP.DATASET_SPEC, "eval": PP.EVAL_SPEC}
    monkeypatch.chdir(tmp_path)  # dataset_spec_path is relative to the working directory, as the toolkit's own
    espec = tk.PartPQEvalSpec(PP.EVAL_SPEC)
    dspec = espec.dataset_spec
    assert dspec.l == ["UNLABELED", *tax.semantic_classes[1:]]  # sids are ours: UNLABELED is void
    assert sorted(dspec.l_things) == sorted(tax.semantic_classes[c] for c in tax.thing_ids)
    assert sorted(dspec.l_parts) == sorted(tax.semantic_classes[c] for c in tax.classes_with_parts)
    for c in tax.thing_ids:
        assert dspec.part_classes_from_sid(c)[1:] == [tax.part_name(p) for p in tax.parts_of[c]]
    cats = {d["sem_cls"][0]: d["parts_cls"] for d in espec.cat_definition["cat_def"]}
    assert sorted(cats) == list(range(1, tax.num_semantic))
    for c, parts in cats.items():
        assert parts == (list(range(1, len(tax.parts_of[c]) + 1)) if tax.parts_of.get(c) else [1])
    assert sorted(espec.eval_sid_things) == list(tax.thing_ids) and espec.ignore_label == 255
    flat = {v: k for k, v in espec.eval_sid_pid2eval_pid_flat.items()}
    for gid in range(1, tax.num_parts):  # our global part ids are the eval spec's flat part ids
        sid, pid = divmod(flat[gid], 100)
        assert sid == tax.part_parent[gid] and dspec.part_classes_from_sid(sid)[pid] == tax.part_name(gid)
    if tax is CLINIC:
        assert "no" in dspec.l and "no" in espec.eval_sid2scene_label.values()  # 'no' stays a string


def _random_labels(tax: Taxonomy, rng: np.random.Generator, size: int = 48) -> LabelMap:
    sem = np.full((size, size), tax.stuff_ids[0], np.uint8)
    inst = np.zeros_like(sem)
    part = np.zeros_like(sem)
    sem[:3] = 0  # some void
    for i, c in enumerate(tax.thing_ids, start=1):
        y, x = int(rng.integers(4, size - 14)), 14 * (i - 1) + 1
        sem[y:y + 12, x:x + 12], inst[y:y + 12, x:x + 12] = c, i
        band = 12 // max(1, len(tax.parts_of[c]))
        for k, gid in enumerate(tax.parts_of[c]):  # the object in bands, one per part
            part[y + band * k: y + band * (k + 1), x:x + 12] = gid
    return LabelMap(sem, inst, part)


def test_the_toolkits_partpq_scores_our_labels_with_our_spec(tmp_path, monkeypatch):
    """The official evaluation loop (its file pairing, reader, uid decoding, PartPQ) on the files of
    :func:`write_toolkit_inputs` (ground-truth uids, predictions in per-class pids), from our written spec: the same labels
    score 100; a prediction whose vial parts (global ids 4, 5: per-class pids 1, 2) are swapped loses exactly
    the vial's part IoU."""
    tk = _toolkit()
    PP.write_specs(tmp_path, CLINIC)
    monkeypatch.chdir(tmp_path)
    espec = tk.PartPQEvalSpec(PP.EVAL_SPEC)
    rng = np.random.default_rng(3)
    gts = [_random_labels(CLINIC, rng) for _ in range(5)]  # the toolkit prints progress every len // 5 images

    def score(preds):
        names = [f"img_{k:05d}" for k in range(len(gts))]
        paths = PP.write_toolkit_inputs(tmp_path / "toolkit", CLINIC, dict(zip(names, gts)), dict(zip(names, preds)))
        from panoptic_parts.evaluation.eval_PartPQ import filepaths_pairs_fn, pred_reader_fn

        pairs = filepaths_pairs_fn(str(paths["gt"]), str(paths["pred"]), str(paths["images"]))  # the toolkit's own
        assert [Path(g).stem for g, _ in pairs] == names and [Path(p).stem for _, p in pairs] == names
        stats = tk.ev.evaluate_single_core(0, pairs, pred_reader_fn, espec)
        return stats.pq_average(espec.cat_definition)[1]

    same = score(gts)
    assert all(same[cat]["PartPQ"] == pytest.approx(1.0) for cat in range(4))
    vial = CLINIC.class_id("vial")
    body, cap = CLINIC.parts_of[vial]
    swapped = []
    for gt in gts:
        part = gt.part.copy()
        part[gt.part == body], part[gt.part == cap] = cap, body
        swapped.append(LabelMap(gt.semantic, gt.instance, part))
    worse = score(swapped)
    cat_of = {d["sem_cls"][0]: i for i, d in enumerate(espec.cat_definition["cat_def"])}
    # Both vial parts wrong everywhere; the toolkit's part IoU also counts part 0 (the evaluated pixels outside
    # the segment), which the swap leaves right: (1 + 0 + 0) / 3.
    assert worse[cat_of[vial]]["PartPQ"] == pytest.approx(1 / 3)
    for c in (CLINIC.class_id("syringe"), CLINIC.class_id("no"), CLINIC.class_id("table")):
        assert worse[cat_of[c]]["PartPQ"] == pytest.approx(1.0)


def test_toolkit_part_ids_are_per_class():
    lm = LabelMap(np.array([[2, 2, 3, 3]], np.uint8), np.array([[1, 1, 2, 2]], np.uint8),
                  np.array([[1, 3, 4, 5]], np.uint8))
    assert PP.toolkit_part_ids(lm, CLINIC).tolist() == [[1, 3, 1, 2]]
    assert PP.toolkit_uids(lm, CLINIC).tolist() == [[200101, 200103, 300201, 300202]]
    default = default_taxonomy()  # one class with parts: per-class pids equal the global ids
    lm = LabelMap(np.array([[2, 2, 1]], np.uint8), np.array([[1, 1, 0]], np.uint8), np.array([[1, 3, 0]], np.uint8))
    assert PP.toolkit_part_ids(lm, default).tolist() == lm.part.tolist()


# --- the taxonomy in the manifest and the dataset ---------------------------------------------------------------


def test_manifest_carries_the_taxonomy_and_old_manifests_read_as_default(tmp_path):
    cfg = SimpleNamespace(seed=1, size=64, cell="monitor", arguments=lambda: {"poses": 1, "seed": 1})
    M.write_manifest(tmp_path, cfg, {0: {"id": M.pose_id(0)}}, taxonomy=CLINIC)
    manifest = M.read_manifest(tmp_path)
    assert M.manifest_taxonomy(manifest) == CLINIC
    assert manifest["classes"] == list(CLINIC.semantic_classes) and manifest["thing_ids"] == [2, 3, 4]
    assert list(manifest)[-2:] == ["taxonomy", "poses"]
    del manifest["taxonomy"]  # written before the taxonomy travelled with the data
    assert M.manifest_taxonomy(manifest) == default_taxonomy()
    assert D.dataset_taxonomy({"format": D.FORMAT}) == default_taxonomy()
    manifest["taxonomy"] = {"things": ["a"], "semantic_classes": ["void", "b"]}  # inconsistent: one line
    with pytest.raises(MonitorgenError, match="disagree"):
        M.manifest_taxonomy(manifest)


def test_an_object_beyond_the_taxonomys_things_is_a_pose_problem():
    pose = {"id": "p", "blue": "b.png", "black": "k.png", "textured": ["t.png"],
            "camera": {"K": np.eye(3).tolist(), "world_T_camera": np.eye(4).tolist(), "width": 8, "height": 8},
            "objects": [{"class_id": 4, "instance": 1, "position": [0, 0, 0], "quat_wxyz": [1, 0, 0, 0],
                         "half_extent": [0.1, 0.1, 0.1]}]}
    assert M.pose_problem(pose, 0, CLINIC) is None
    assert "not a thing class [2, 3]" in M.pose_problem(pose, 0, Taxonomy(("table",), ("x", "y")))


def _rename_capture(src: Path, dst: Path, tax: Taxonomy) -> Path:
    shutil.copytree(src, dst)
    manifest = read_json(dst / "manifest.json")
    manifest["taxonomy"] = tax.to_dict()
    write_json(dst / "manifest.json", manifest)
    return dst


def test_mask_takes_names_from_the_captures_taxonomy_and_checks_the_spec_against_it(tiny_capture, tiny_dataset,
                                                                                     tmp_path):
    renamed = _rename_capture(tiny_capture, tmp_path / "cap", RENAMED)
    out = tmp_path / "ds"
    # The packaged spec names transfusion_bag, which this object set lacks: one line, exit 2, nothing written.
    r = CliRunner().invoke(main, ["mask", str(renamed), "--out", str(out), "--no-quality"])
    assert r.exit_code == 2 and "unknown class 'transfusion_bag'" in r.output and not out.exists(), r.output
    assert r.output.strip().splitlines()[-1].startswith("Error: ")
    spec = tmp_path / "pouch.toml"
    spec.write_text(spec_text("default").replace("classes.transfusion_bag.", "classes.pouch."))
    bad = tmp_path / "bad.toml"
    bad.write_text(spec_text("default").replace("classes.transfusion_bag.", "classes.pouch.").replace(
        'part = "center"', 'part = "middle"'))
    r = CliRunner().invoke(main, ["mask", str(renamed), "--out", str(out), "--no-quality", "--parts", str(bad)])
    assert r.exit_code == 2 and "unknown part 'middle' of pouch" in r.output and not out.exists(), r.output
    r = CliRunner().invoke(main, ["mask", str(renamed), "--out", str(out), "--no-quality", "--parts", str(spec)])
    assert r.exit_code == 0, r.output
    meta = read_json(out / "dataset.json")
    assert D.dataset_taxonomy(meta) == RENAMED and meta["classes"][2] == "pouch"
    assert meta["panoptic_parts"]["scene_class2part_classes"]["pouch"] == ["seal", "center", "other"]
    assert [c["name"] for c in read_json(out / "panoptic.json")["categories"]] == list(RENAMED.semantic_classes[1:])
    assert "pouch: [seal, center, other]" in (out / PP.DATASET_SPEC).read_text()
    # Same ids as the default set: the label bytes equal the default capture's dataset's.
    old = read_json(tiny_dataset / "dataset.json")
    assert [im["label"] for im in meta["images"]] == [im["label"] for im in old["images"]]
    for im in meta["images"]:
        assert (out / im["label"]).read_bytes() == (tiny_dataset / im["label"]).read_bytes()
    # quality and preview read the names from the dataset
    r = CliRunner().invoke(main, ["quality", str(out)])
    assert r.exit_code == 0 and "pouch_seal" in r.output and "transfusion_bag" not in r.output, r.output


def test_the_default_dataset_carries_its_taxonomy_and_specs(tiny_dataset):
    meta = read_json(tiny_dataset / "dataset.json")
    assert Taxonomy.from_dict(meta["taxonomy"]) == default_taxonomy()
    assert meta["panoptic_parts_specs"] == {"dataset": PP.DATASET_SPEC, "eval": PP.EVAL_SPEC}
    keys = list(meta)  # the version-1 keys keep their order, the taxonomy follows its tables
    assert keys[:9] == ["format", "version", "capture", "classes", "thing_ids", "stuff_ids", "parts",
                        "part_parent", "panoptic_parts"]
    assert keys[9:11] == ["taxonomy", "panoptic_parts_specs"]
    assert (tiny_dataset / PP.EVAL_SPEC).is_file() and (tiny_dataset / PP.DATASET_SPEC).is_file()


# --- limits and the run folder ---------------------------------------------------------------------------------


def test_more_than_255_instances_is_one_line(tiny_capture, tmp_path):
    lm = LabelMap(np.zeros((2, 2), np.int32), np.array([[1, 2], [3, 256]], np.int32), np.zeros((2, 2), np.int32))
    with pytest.raises(MonitorgenError, match="256 instances in one image; a label PNG holds at most 255"):
        D.encode_labels(lm, "x.png")
    cap = tmp_path / "cap"
    shutil.copytree(tiny_capture, cap)
    manifest = read_json(cap / "manifest.json")
    obj = manifest["poses"][0]["objects"][0]
    manifest["poses"][0]["objects"] = [dict(obj, instance=1 + k % 255) for k in range(256)]
    write_json(cap / "manifest.json", manifest)
    for args in (["mask", str(cap)], ["mask", str(cap), "--strict"]):
        r = CliRunner().invoke(main, [*args, "--out", str(tmp_path / "ds"), "--no-quality"])
        assert r.exit_code == 2 and "places 256 objects; a label PNG holds at most 255" in r.output, r.output
        assert len(r.output.strip().splitlines()) == 1 and not (tmp_path / "ds").exists()


def test_the_one_run_folder_check(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(MonitorgenError, match="exists and is not a directory"):
        check_run_folder(f, "marker.json", "capture")
    other = tmp_path / "other"
    other.mkdir()
    (other / "theirs.txt").write_text("x")
    with pytest.raises(MonitorgenError, match="is not empty and holds no capture"):
        check_run_folder(other, "marker.json", "capture")
    with pytest.raises(MonitorgenError, match="is not an empty folder"):
        check_run_folder(other, "marker.json", "capture", resume=False)
    assert check_run_folder(tmp_path / "new", "marker.json", "capture") is None
    run = tmp_path / "run"
    write_json(run / "marker.json", {"format": "x", "arguments": {"seed": 1, "size": 64}})
    assert check_run_folder(run, "marker.json", "capture", arguments={"seed": 1, "size": 64})["format"] == "x"
    with pytest.raises(MonitorgenError, match=r"other arguments \(differs in: seed, size\)"):
        check_run_folder(run, "marker.json", "capture", arguments={"seed": 2, "size": 32})
    with pytest.raises(MonitorgenError, match="not a monitorgen capture"):
        check_run_folder(run, "marker.json", "capture", kind=lambda m: m.get("format") == "y")
    assert (other / "theirs.txt").read_text() == "x" and f.read_text() == "x"


# --- the house rules ---------------------------------------------------------------------------------------------


def _imports(path: Path) -> set[str]:
    """Absolute names of the monitorgen modules a file imports (relative imports resolved)."""
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = package.rsplit(".", node.level - 1)[0] if node.level else ""
            mod = ".".join(p for p in (base, node.module) if p) if node.level else (node.module or "")
            out |= {mod} | {f"{mod}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
    return {m for m in out if m.startswith("monitorgen")}


def test_formats_sits_on_the_ground_floor_and_jobs_import_formats_not_each_other():
    ground = {"monitorgen.labels", "monitorgen.io", "monitorgen.errors", "monitorgen.taxonomy"}
    for path in sorted((ROOT / "monitorgen" / "formats").glob("*.py")):
        outside = {m for m in _imports(path) if not m.startswith("monitorgen.formats")}
        assert {m for m in outside if not any(m == g or m.startswith(g + ".") for g in ground)} <= {"monitorgen"}, path
    testsets = sorted((ROOT / "monitorgen" / "testsets").glob("*.py"))
    jobs = ["merge.py", "quality.py", "preview.py", "label_depth/pipeline.py", "label_depth/compare.py",
            *(p.relative_to(ROOT / "monitorgen").as_posix() for p in testsets)]
    for rel in jobs:
        names = _imports(ROOT / "monitorgen" / rel)
        assert not {m for m in names if m.startswith(("monitorgen.capture", "monitorgen.dataset"))}, (rel, names)


def test_the_toolkit_scores_auto_labels_as_model_partpq_does(tiny_capture, tiny_dataset, tmp_path, monkeypatch):
    """tools/toolkit_partpq.py: the official toolkit, from the specs written beside a real dataset, scores the
    mask's auto-labels against the simulator's (``mask --labels simulator``: same poses, same file names) as
    ``model.evaluation.partpq`` does, class by class to 0.1."""
    import importlib.util

    from model.evaluation.partpq import PartPQ

    exact = tmp_path / "exact"
    r = CliRunner().invoke(main, ["mask", str(tiny_capture), "--out", str(exact), "--labels", "simulator",
                                  "--no-quality"])
    assert r.exit_code == 0, r.output
    spec = importlib.util.spec_from_file_location("toolkit_partpq", ROOT / "tools" / "toolkit_partpq.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    theirs = tool.toolkit_partpq(exact, tiny_dataset)
    ours = PartPQ(default_taxonomy())
    for im in read_json(exact / "dataset.json")["images"]:
        ours.process(LabelMap.read(tiny_dataset / im["label"]), LabelMap.read(exact / im["label"]))
    mine = ours.summarize()["PartPQ"]
    scored = [c for c in default_taxonomy().semantic_classes[1:] if mine[c] is not None]
    assert "transfusion_bag" in scored and theirs["images"] == len(read_json(exact / "dataset.json")["images"])
    for c in scored:
        assert theirs["classes"][c] == pytest.approx(mine[c], abs=0.1), c
    assert any(theirs["classes"][c] < 100 for c in scored)  # auto-labels are not the exact ones
    assert tool.main([str(exact), str(tmp_path / "nowhere")]) == 2  # a missing prediction: one line
    assert tool.main([str(exact), str(tiny_dataset), "--json", str(tmp_path / "toolkit.json")]) == 0
    assert read_json(tmp_path / "toolkit.json") == theirs


def test_dataset_taxonomy_from_its_entry_from_the_older_fields_or_the_default():
    t = Taxonomy(("floor", "wall"), ("vial", "swab", "syringe"),
                 (("vial", ("body", "cap")), ("syringe", ("barrel", "plunger", "cap"))), "other")
    header = D.taxonomy_header(t)
    assert D.dataset_taxonomy(header) == t
    older = {k: v for k, v in header.items() if k != "taxonomy"}  # classes, parts, ids as datasets had them
    assert D.dataset_taxonomy(older).same_ids(t)
    assert D.dataset_taxonomy({"images": []}) == default_taxonomy()
    with pytest.raises(MonitorgenError, match="not in taxonomy order"):
        D.dataset_taxonomy({**older, "stuff_ids": [2, 1]}, "d/dataset.json")
