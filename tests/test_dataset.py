"""``monitorgen mask``: the dataset layout, the COCO panoptic export read back, the split, resume, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from monitorgen import labels as L
from monitorgen.cli import main
from monitorgen.dataset import DatasetConfig, build_dataset, split_poses
from monitorgen.errors import MonitorgenError
from monitorgen.io import read_image, read_json, write_image, write_json


def _build(capture, out, **kw):
    return build_dataset(DatasetConfig(capture=capture, out=out, **kw), progress=False)


def test_layout_and_indexes(tiny_dataset, tiny_capture):
    meta = read_json(tiny_dataset / "dataset.json")
    manifest = read_json(tiny_capture / "manifest.json")
    n_frames = sum(len(p["textured"]) for p in manifest["poses"])
    assert len(meta["images"]) == n_frames
    assert meta["classes"] == list(L.SEMANTIC_CLASSES) and meta["parts"] == list(L.PART_CLASSES)
    assert meta["panoptic_parts"] == L.panoptic_parts_table() == read_json(tiny_dataset / "panoptic_parts.json")
    for im in meta["images"]:
        pose = next(p for p in manifest["poses"] if p["id"] == im["pose"])
        # Each image is its source textured frame, byte for byte, with the pose's labels and matte.
        assert (tiny_dataset / im["file"]).read_bytes() == (tiny_capture / pose["textured"][im["frame"]]).read_bytes()
        lm = L.LabelMap.read(tiny_dataset / im["label"])
        assert lm.shape == tuple(manifest["image_size"])
        matte = read_image(tiny_dataset / im["matte"], unchanged=True)
        assert matte.dtype == np.uint16 and matte.shape == lm.shape
    # All frames of a pose carry the same labels.
    by_pose = {}
    for im in meta["images"]:
        by_pose.setdefault(im["pose"], []).append((tiny_dataset / im["label"]).read_bytes())
    assert all(len(set(v)) == 1 for v in by_pose.values())
    assert not list(tiny_dataset.rglob("*.tmp"))


def test_coco_panoptic_export_reads_back(tiny_dataset):
    coco = read_json(tiny_dataset / "panoptic.json")
    cats = {c["id"]: c for c in coco["categories"]}
    assert {c: cats[c]["isthing"] for c in cats} == {1: 0, 2: 1, 3: 1, 4: 1}
    images = {i["id"]: i for i in coco["images"]}
    meta = read_json(tiny_dataset / "dataset.json")
    for ann in coco["annotations"]:
        png = read_image(tiny_dataset / "panoptic" / ann["file_name"]).astype(np.int64)
        ids = png[..., 0] + 256 * png[..., 1] + 256 * 256 * png[..., 2]
        segs = {s["id"]: s for s in ann["segments_info"]}
        assert set(np.unique(ids)) - {0} == set(segs)
        lm = L.LabelMap.read(tiny_dataset / meta["images"][ann["image_id"]]["label"])
        for sid, s in segs.items():
            m = ids == sid
            assert s["area"] == int(m.sum()) and s["category_id"] in cats
            assert (lm.semantic[m] == s["category_id"]).all()
            ys, xs = np.nonzero(m)
            assert s["bbox"] == [int(xs.min()), int(ys.min()), int(np.ptp(xs)) + 1, int(np.ptp(ys)) + 1]
        assert images[ann["image_id"]]["width"] == png.shape[1]


def test_split_is_by_pose_seeded_and_complete():
    ids = [f"pose_{i:05d}" for i in range(10)]
    a, b = split_poses(ids, 0.2, 0), split_poses(ids, 0.2, 0)
    assert a == b and len(a["val"]) == 2 and sorted(a["train"] + a["val"]) == ids
    assert split_poses(ids, 0.2, 1) != a
    assert split_poses(ids[:2], 0.2, 0)["val"] and not split_poses(ids[:1], 0.2, 0)["val"]


def test_dataset_json_split_keeps_frames_of_a_pose_together(tiny_dataset):
    meta = read_json(tiny_dataset / "dataset.json")
    side = {p: s for s, ids in meta["split"].items() for p in ids}
    assert all(im["split"] == side[im["pose"]] for im in meta["images"])


def test_resume_keeps_finished_poses_and_redoes_a_lost_one(tiny_capture, tmp_path):
    out = tmp_path / "ds"
    first = _build(tiny_capture, out)
    before = {p: p.read_bytes() for p in out.rglob("*.png")}
    again = _build(tiny_capture, out)
    assert again.resumed == first.done and again.done == 0
    # A kill after a pose's files but before its record: the pose is redone, the same bytes come back.
    rec = sorted((out / "poses").glob("pose_*.json"))[0]
    rec.unlink()
    third = _build(tiny_capture, out)
    assert third.done == 1 and {p: p.read_bytes() for p in out.rglob("*.png")} == before


def test_interrupted_pose_leaves_no_record_and_no_temporary_files(tiny_capture, tmp_path, monkeypatch):
    import monitorgen.dataset as D
    import monitorgen.formats.dataset as F

    calls = {"n": 0}
    real = D.atomic_write_bytes

    def dying(path, data):
        calls["n"] += 1
        if calls["n"] == 3:  # in the middle of the first pose's files
            raise KeyboardInterrupt
        real(path, data)

    monkeypatch.setattr(D, "atomic_write_bytes", dying)  # the matte (the mask job's)
    monkeypatch.setattr(F, "atomic_write_bytes", dying)  # images, labels, panoptic PNGs (the format's writers)
    with pytest.raises(KeyboardInterrupt):
        _build(tiny_capture, tmp_path / "ds")
    assert not list((tmp_path / "ds" / "poses").glob("pose_*.json"))
    assert not list((tmp_path / "ds").rglob("*.tmp")) and not (tmp_path / "ds" / "dataset.json").exists()
    monkeypatch.setattr(D, "atomic_write_bytes", real)
    monkeypatch.setattr(F, "atomic_write_bytes", real)
    assert _build(tiny_capture, tmp_path / "ds").done == 2


def test_other_config_in_the_same_folder_is_refused(tiny_capture, tmp_path):
    from monitorgen.mask.config import MaskConfig

    _build(tiny_capture, tmp_path / "ds")
    with pytest.raises(MonitorgenError, match=r"made with other arguments \(differs in: mask\)"):
        _build(tiny_capture, tmp_path / "ds", mask=MaskConfig(clusters=6))


def _first_pose(capture):
    return read_json(capture / "manifest.json")["poses"][0]


@pytest.mark.parametrize("damage", ["missing", "corrupt", "size", "no_object"])
def test_bad_pose_is_skipped_and_counted_or_fatal_with_strict(damage, tiny_capture, copy_capture, tmp_path):
    cap = copy_capture(tiny_capture)
    pose = _first_pose(cap)
    named = cap / pose["black"]
    if damage == "missing":
        named.unlink()
    elif damage == "corrupt":
        named.write_bytes(b"not a png")
    elif damage == "size":
        write_image(named, read_image(named)[:-8])
    else:  # the robot placed nothing there: no region can be an object
        manifest = read_json(cap / "manifest.json")
        manifest["poses"][0]["objects"] = []
        write_json(cap / "manifest.json", manifest)
        named = cap / pose["blue"]
    report = _build(cap, tmp_path / "ds")
    assert len(report.skipped) == 1 and report.skipped[0][0] == pose["id"] and report.done == 1
    meta = read_json(tmp_path / "ds" / "dataset.json")
    assert meta["skipped"][0]["pose"] == pose["id"]
    result = CliRunner().invoke(main, ["mask", str(cap), "--out", str(tmp_path / "strict"), "--strict"])
    assert result.exit_code == 2
    assert str(named) in result.output and len(result.output.strip().splitlines()[-1]) < 300
    assert not list((tmp_path / "strict" / "poses").glob("pose_*.json"))


def test_folder_without_manifest_is_an_error(tmp_path):
    (tmp_path / "empty").mkdir()
    result = CliRunner().invoke(main, ["mask", str(tmp_path / "empty"), "--out", str(tmp_path / "ds")])
    assert result.exit_code == 2 and "manifest.json" in result.output and "no manifest" in result.output


def test_cli_prints_the_quality_table(tiny_capture, tmp_path):
    result = CliRunner().invoke(main, ["mask", str(tiny_capture), "--out", str(tmp_path / "ds")])
    assert result.exit_code == 0, result.output
    assert "transfusion_bag_seal" in result.output and (tmp_path / "ds" / "quality.json").is_file()


# --- poses whose objects carry no pose: labelled from their outlines ---------------------------------------


def _edit_objects(capture, edit):
    """Rewrite every pose record of ``capture``'s manifest with ``edit(pose)``; returns the original poses."""
    manifest = read_json(capture / "manifest.json")
    original = [dict(p) for p in manifest["poses"]]
    for p in manifest["poses"]:
        edit(p)
    write_json(capture / "manifest.json", manifest)
    return original


def _class_only(pose):
    pose["objects"] = [{"class": o["class"], "class_id": o["class_id"]} for o in pose["objects"]]


def test_mask_labels_a_capture_whose_objects_name_only_their_class(tiny_capture, copy_capture, tmp_path):
    from monitorgen.dataset import read_dataset
    from monitorgen.formats.dataset import label_rng
    from monitorgen.mask.config import MaskConfig
    from monitorgen.geometry import Camera
    from monitorgen.mask.poseless import mask_pose_without_poses
    from monitorgen.quality import match_instances

    cap = copy_capture(tiny_capture)
    poses = _edit_objects(cap, _class_only)
    ds = tmp_path / "ds"
    result = CliRunner().invoke(main, ["mask", str(cap), "--out", str(ds)])
    assert result.exit_code == 0, result.output
    assert "2 of the poses labelled from their outlines" in result.output and "bound.F@2" in result.output
    assert "ends undecided" in result.output and "ends from the outlines' cues: key" in result.output
    meta = read_dataset(ds)
    assert len(meta["images"]) == sum(len(p["textured"]) for p in poses) and not meta["skipped"]
    label_of = {im["pose"]: im["label"] for im in meta["images"]}
    visible = found = 0
    for index, pose in enumerate(poses):
        classes = sorted({o["class"] for o in pose["objects"]})
        rec = read_json(ds / "poses" / f"{pose['id']}.json")
        assert rec["labelled_by"] == "outlines" and rec["classes"] == classes
        # every bag's box says which of the outline's cues decided its seal's end, or that none did
        assert [e["class"] for e in rec["ends"]].count("transfusion_bag") >= 1
        assert all(e["cue"] in ("key", "frame", "opacity", "none") and e["part"].endswith("seal") for e in rec["ends"])
        labels = L.LabelMap.read(ds / label_of[pose["id"]])
        g, f, _ = match_instances(labels, L.LabelMap.read(cap / pose["ground_truth"]))  # a wrong class is no match
        visible, found = visible + g, found + f
        # the pose-free path itself, on the pair, with the pose's generator
        direct = mask_pose_without_poses(read_image(cap / pose["blue"]), read_image(cap / pose["black"]),
                                         Camera.from_manifest(pose["camera"]), classes, MaskConfig(),
                                         label_rng(0, index)).labels
        assert all(np.array_equal(a, b) for a, b in zip(vars(labels).values(), vars(direct).values()))
    assert visible > 0 and found == visible


def test_placed_poses_keep_their_path_and_records(tiny_dataset):
    for rec in (tiny_dataset / "poses").glob("pose_*.json"):
        rec = read_json(rec)
        assert "labelled_by" not in rec and "classes" not in rec and rec["placed"] > 0


def test_a_pose_listing_only_its_classes_and_the_classes_option(tiny_capture, copy_capture, tmp_path):
    cap = copy_capture(tiny_capture)
    named = {}

    def drop(pose):
        named[pose["id"]] = sorted({o["class"] for o in pose.pop("objects")})
        if len(named) == 1:
            pose["classes"] = named[pose["id"]]  # the first lists its classes, the second names none

    _edit_objects(cap, drop)
    first, second = named
    # the second names nothing: one line, exit 2, nothing written (not a dataset without it)
    result = CliRunner().invoke(main, ["mask", str(cap), "--out", str(tmp_path / "ds"), "--no-quality"])
    last = result.output.strip().splitlines()[-1]
    assert result.exit_code == 2 and last.startswith("Error: ") and second in last and "--classes" in last
    assert not (tmp_path / "ds").exists()
    result = CliRunner().invoke(main, ["mask", str(cap), "--out", str(tmp_path / "ds2"), "--no-quality",
                                       "--classes", ",".join(named[second])])
    assert result.exit_code == 0, result.output
    for pid, classes in named.items():  # a pose's own list wins over --classes
        rec = read_json(tmp_path / "ds2" / "poses" / f"{pid}.json")
        assert rec["labelled_by"] == "outlines" and rec["classes"] == classes and rec["instances"]


def test_the_manifests_classes_present_name_the_classes_of_poses_that_name_none(tiny_capture, copy_capture,
                                                                                 tmp_path):
    cap = copy_capture(tiny_capture)
    named = {}
    _edit_objects(cap, lambda pose: named.update({pose["id"]: sorted({o["class"] for o in pose.pop("objects")})}))
    everything = sorted(set().union(*named.values()))
    manifest = read_json(cap / "manifest.json")
    write_json(cap / "manifest.json", manifest | {"classes_present": everything})
    result = CliRunner().invoke(main, ["mask", str(cap), "--out", str(tmp_path / "ds"), "--no-quality"])
    assert result.exit_code == 0, result.output
    for pid in named:
        rec = read_json(tmp_path / "ds" / "poses" / f"{pid}.json")
        assert rec["labelled_by"] == "outlines" and rec["classes"] == everything and rec["instances"]
    # --classes wins over the manifest's list; a name outside the object set is one line, nothing written
    result = CliRunner().invoke(main, ["mask", str(cap), "--out", str(tmp_path / "ds2"), "--no-quality",
                                       "--classes", "bottle"])
    assert result.exit_code == 0, result.output
    assert read_json(tmp_path / "ds2" / "poses" / f"{next(iter(named))}.json")["classes"] == ["bottle"]
    write_json(cap / "manifest.json", manifest | {"classes_present": ["bottle", "teapot"]})
    result = CliRunner().invoke(main, ["mask", str(cap), "--out", str(tmp_path / "ds3")])
    last = result.output.strip().splitlines()[-1]
    assert result.exit_code == 2 and "'classes_present' names 'teapot'" in last and "manifest.json" in last
    assert not (tmp_path / "ds3").exists()


@pytest.mark.parametrize("fault, said", [
    ("no_class", "names no class"),
    ("class_and_id_disagree", "disagree"),
    ("unknown_class", "'class' 'teapot' is not a thing class"),
    ("placed_and_not", "names only its class"),
])
def test_an_object_record_without_a_usable_class_is_one_line(fault, said, tiny_capture, copy_capture, tmp_path):
    seen = []

    def edit(pose):  # the first pose's records name their classes; the second's first record is at fault
        seen.append(pose["id"])
        placed = dict(pose["objects"][-1])
        _class_only(pose)
        if len(seen) == 1:
            return
        if fault == "placed_and_not":
            pose["objects"][-1] = placed  # one placed record among class-only ones
            return
        o = pose["objects"][0]
        if fault == "no_class":
            pose["objects"][0] = {}
        elif fault == "class_and_id_disagree":
            o["class_id"] = L.BOTTLE if o["class"] != "bottle" else L.MEDICAL_BAG
        else:
            del o["class_id"]
            o["class"] = "teapot"

    cap = copy_capture(tiny_capture)
    _edit_objects(cap, edit)
    for extra in ([], ["--strict"]):
        result = CliRunner().invoke(main, ["mask", str(cap), "--out", str(tmp_path / "ds"), *extra])
        assert result.exit_code == 2 and "Traceback" not in result.output
        last = result.output.strip().splitlines()[-1]
        assert last.startswith("Error: ") and said in last and "object #0" in last and seen[1] in last
        assert len(last) < 300 and not (tmp_path / "ds").exists()


def test_classes_option_naming_no_thing_class_is_one_line(tiny_capture, tmp_path):
    result = CliRunner().invoke(main, ["mask", str(tiny_capture), "--out", str(tmp_path / "ds"), "--classes",
                                       "bottle,teapot"])
    assert result.exit_code == 2 and "--classes names 'teapot'" in result.output
    assert not (tmp_path / "ds").exists()


def test_a_capture_without_ground_truth_is_labelled_and_not_scored(tiny_capture, copy_capture, tmp_path):
    cap = copy_capture(tiny_capture)

    def rig(pose):  # what a rig records: no simulator ground truth, no object poses
        _class_only(pose)
        (cap / pose.pop("ground_truth")).unlink()

    _edit_objects(cap, rig)
    result = CliRunner().invoke(main, ["mask", str(cap), "--out", str(tmp_path / "ds")])
    assert result.exit_code == 0, result.output
    assert "quality: not measured (the capture has no simulator ground truth)" in result.output
    result = CliRunner().invoke(main, ["quality", str(tmp_path / "ds")])
    assert result.exit_code == 2 and "no simulator ground truth" in result.output.strip().splitlines()[-1]
