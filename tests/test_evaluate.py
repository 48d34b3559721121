"""`monitorgen evaluate` on tiny test sets in the dataset format: labels against themselves, degraded
predictions, a saved tiny checkpoint (all four fusions), and each bad input (one line, exit 2, nothing written)."""

import json

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from model.data import image_tensor
from model.evaluation.partpq import PartPQ
from model.export import checkpoint
from model.targets import to_label_map
from monitorgen.cli import main
from monitorgen.evaluate import EvaluateConfig, evaluate, with_paper_total
from monitorgen.io import read_image, write_json
from monitorgen.labels import LabelMap
from monitorgen.taxonomy import Taxonomy, default_taxonomy

from tiny_nets import train_on_set, write_images

pytestmark = pytest.mark.usefixtures("torch_one_thread")

SIZE = 96
T = default_taxonomy()
TABLE = T.class_id("table")
OTHER_SET = Taxonomy(("floor", "wall"), ("vial", "swab", "syringe"),
                     (("vial", ("body", "cap")), ("syringe", ("barrel", "plunger", "cap"))), "other")


def write_set(folder, name, n, seed, size=SIZE, taxonomy=None):
    """A test set in the dataset format (as `monitorgen testsets` writes it): images, labels, dataset.json
    (with its ``taxonomy`` when one is given; without, as older sets, the default one)."""
    records = [{**r, "width": size, "height": size} for r in write_images(folder, n, seed, size, taxonomy)]
    meta = {"format": "monitorgen-dataset", "version": 1, "testset": name, "scene": "tabletop", "images": records}
    if taxonomy is not None:
        meta["taxonomy"] = taxonomy.to_dict()
    write_json(folder / "dataset.json", meta)
    return folder


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    """A root of two test sets D1 (3 images) and D2 (2 images), testsets.json as monitorgen.testsets writes it,
    and the checkpoint of a tiny network trained 40 steps on two D1 images (so that its scores mean something)."""
    root = tmp_path_factory.mktemp("testsets")
    write_set(root / "D1", "D1", 3, seed=1)
    write_set(root / "D2", "D2", 2, seed=2)
    write_json(root / "testsets.json", {"format": "monitorgen-testsets", "version": 1, "sets": [
        {"name": "D1", "path": "D1", "images": 3}, {"name": "D2", "path": "D2", "images": 2}]})
    net = train_on_set(root / "D1", 40)
    checkpoint.save(root / "tiny.pt", net)
    return root, net


def run(*args):
    return CliRunner().invoke(main, ["evaluate", *map(str, args)])


def test_a_test_set_scored_against_itself_gives_100(sets, tmp_path):
    root, _ = sets
    out = tmp_path / "eval"
    result = run("--predictions", root / "D1" / "labels", "--testset", root / "D1", "--out", out)
    assert result.exit_code == 0, result.output
    results = json.loads((out / "results.json").read_text())
    assert list(results) == ["D1"] and list(results["D1"]) == ["given"]
    for metric in ("PartPQ", "PQ"):
        assert results["D1"]["given"][metric] == {"table": 100.0, "transfusion_bag": 100.0, "medical_bag": 100.0,
                                                  "bottle": 100.0, "total": 100.0, "total_paper": 100.0}
    md = (out / "results.md").read_text()
    assert "| D1 (3 images) | table | transfusion_bag | medical_bag | bottle | total | total (paper's classes) |" in md
    assert "| given | 100.0 | 100.0 | 100.0 | 100.0 | 100.0 | 100.0 |" in md
    assert "| paper M_P | 93.5 | 84.3 | 68.8 | 63.4 | - | 77.5 |" in md
    assert "| D1 (3 images)" in result.output  # the table is printed
    counts = json.loads((out / "counts.json").read_text())
    assert counts["sets"]["D1"]["given"]["bottle"]["tp"] == 3
    sheet = read_image(out / "figure7_D1.jpg")
    assert sheet.shape[1] > 2.5 * sheet.shape[0] / 3  # rows of image, ground truth, given


def test_a_root_of_sets_with_degraded_predictions_and_a_chosen_set(sets, tmp_path):
    root, _ = sets
    preds = tmp_path / "preds"
    for name in ("D1", "D2"):
        for label in sorted((root / name / "labels").iterdir()):
            truth = LabelMap.read(label)
            if name == "D2":  # everything predicted as table: the objects are missed
                truth = LabelMap(np.full(truth.shape, TABLE, np.uint8), np.zeros(truth.shape, np.uint8),
                                 np.zeros(truth.shape, np.uint8))
            truth.write(preds / name / label.name)
    out = tmp_path / "eval"
    result = run("--predictions", preds, "--testset", root, "--out", out)
    assert result.exit_code == 0, result.output
    results = json.loads((out / "results.json").read_text())
    assert results["D1"]["given"]["PartPQ"]["total"] == 100.0
    d2 = results["D2"]["given"]["PQ"]
    assert d2["bottle"] == 0.0 and d2["transfusion_bag"] == 0.0 and 0.0 < d2["table"] < 100.0
    assert d2["total"] == pytest.approx(d2["table"] / 4) and d2["total_paper"] == d2["total"]  # D2 counts the table
    assert sorted(p.name for p in out.glob("figure7_*.jpg")) == ["figure7_D1.jpg", "figure7_D2.jpg"]
    only = tmp_path / "only"
    assert run("--predictions", preds, "--testset", root, "--out", only, "--sets", "D2").exit_code == 0
    assert list(json.loads((only / "results.json").read_text())) == ["D2"]


def test_a_checkpoint_is_scored_for_every_fusion_from_one_pass_and_its_labels_rescore_the_same(sets, tmp_path):
    root, net = sets
    out = tmp_path / "eval"
    result = run("--checkpoint", root / "tiny.pt", "--testset", root, "--out", out, "--pictures", "2")
    assert result.exit_code == 0, result.output
    results = json.loads((out / "results.json").read_text())
    assert list(results["D1"]) == ["M_B", "M_C", "M_T", "M_P"]
    # The M_P column is PartPQ of the network's own M_P output (net(images, fusion="M_P")), image by image.
    direct = PartPQ(T)
    for label in sorted((root / "D1" / "labels").iterdir()):
        with torch.inference_mode():
            (o,) = net([image_tensor(read_image(root / "D1" / "images" / label.name))], fusion="M_P")
        direct.process(to_label_map(o), LabelMap.read(label))
    assert results["D1"]["M_P"] == with_paper_total(direct.summarize(), "D1", T)
    assert results["D1"]["M_P"]["PartPQ"]["total"] > 30  # it found objects: the comparison is not of zeros
    # Its label PNGs are kept in the root layout and re-score to the same numbers.
    again = tmp_path / "again"
    assert run("--predictions", out / "predictions" / "M_T", "--testset", root, "--out", again).exit_code == 0
    rescored = json.loads((again / "results.json").read_text())
    assert all(rescored[s]["given"] == results[s]["M_T"] for s in ("D1", "D2"))
    # A second run reuses them (resume): same numbers, label files untouched.
    kept = {p: p.stat().st_mtime_ns for p in (out / "predictions").rglob("*.png")}
    assert len(kept) == 4 * 5
    assert run("--checkpoint", root / "tiny.pt", "--testset", root, "--out", out).exit_code == 0
    assert json.loads((out / "results.json").read_text()) == results
    assert {p: p.stat().st_mtime_ns for p in kept} == kept
    assert sorted(p.name for p in out.glob("figure7_*.jpg")) == ["figure7_D1.jpg", "figure7_D2.jpg"]
    md = (out / "results.md").read_text()
    assert md.count("| M_P |") == 4 and "(77.5) |" in md and "(57.8) |" in md  # paper's D1 / D2 M_P totals


def test_the_api_scores_one_set_of_a_mask_style_dataset(sets, tmp_path):
    root, _ = sets
    r = evaluate(EvaluateConfig(testset=root / "D2", out=tmp_path / "e", predictions=root / "D2",
                                pictures=0, progress=False))
    assert r["D2"]["given"]["PQ"]["total"] == 100.0 and not list((tmp_path / "e").glob("*.jpg"))


def _other_size(root, tmp_path):
    preds = tmp_path / "small"
    for label in (root / "D1" / "labels").iterdir():
        m = LabelMap.read(label)
        LabelMap(m.semantic[:32, :48], m.instance[:32, :48], m.part[:32, :48]).write(preds / label.name)
    return preds


def _missing_file(root, tmp_path):
    preds = tmp_path / "partial"
    for label in sorted((root / "D1" / "labels").iterdir())[:-1]:
        LabelMap.read(label).write(preds / label.name)
    return preds


def _foreign_architecture(root, tmp_path):
    payload = torch.load(root / "tiny.pt", weights_only=True)
    payload["config"]["fpn_channels"] = 32  # weights of a 16-channel FPN under a 32-channel config
    torch.save(payload, tmp_path / "other.pt")
    return tmp_path / "other.pt"


@pytest.mark.parametrize("case, message", [
    ("unknown_set", "unknown test set 'D9'"),
    ("missing_prediction", "prediction not found (1 of 3"),
    ("other_size", "48x32 px, its ground truth"),
    ("no_checkpoint", "checkpoint not found"),
    ("foreign_checkpoint", "weights do not fit"),
    ("not_a_checkpoint", "not an EfficientPPS checkpoint"),
    ("both_sources", "exactly one of"),
    ("not_a_testset", "neither a test set"),
    ("unknown_fusion", "unknown fusion 'M_X'"),
])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(sets, tmp_path, case, message):
    root, _ = sets
    out = tmp_path / "eval"
    args = {
        "unknown_set": ["--predictions", root, "--testset", root, "--sets", "D1,D9"],
        "missing_prediction": ["--predictions", _missing_file(root, tmp_path), "--testset", root / "D1"],
        "other_size": ["--predictions", _other_size(root, tmp_path), "--testset", root / "D1"],
        "no_checkpoint": ["--checkpoint", tmp_path / "nope.pt", "--testset", root],
        "foreign_checkpoint": ["--checkpoint", _foreign_architecture(root, tmp_path), "--testset", root],
        "not_a_checkpoint": ["--checkpoint", root / "D1" / "dataset.json", "--testset", root],
        "both_sources": ["--checkpoint", root / "tiny.pt", "--predictions", root, "--testset", root],
        "not_a_testset": ["--predictions", root, "--testset", root / "D1" / "labels"],
        "unknown_fusion": ["--checkpoint", root / "tiny.pt", "--testset", root, "--fusions", "M_P,M_X"],
    }[case]
    result = run(*args, "--out", out)
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error:") and message in lines[0], result.output
    assert not out.exists()


def test_d3_and_d4_are_totalled_over_the_things_only_as_the_paper_counts_them(tmp_path):
    """The paper's Table 1 has no table score on D3 and D4: total_paper leaves the table out there, and the
    paper's total is shown against it alone."""
    d3 = write_set(tmp_path / "D3", "D3", 2, seed=3)
    preds = tmp_path / "preds"
    for label in sorted((d3 / "labels").iterdir()):
        truth = LabelMap.read(label)
        semantic = np.where(truth.semantic == TABLE, 0, truth.semantic).astype(np.uint8)  # the table missed
        LabelMap(semantic, truth.instance, truth.part).write(preds / label.name)
    out = tmp_path / "eval"
    result = run("--predictions", preds, "--testset", d3, "--out", out)
    assert result.exit_code == 0, result.output
    r = json.loads((out / "results.json").read_text())["D3"]["given"]["PartPQ"]
    assert r["table"] == 0.0 and r["total"] == 75.0 and r["total_paper"] == 100.0
    md = (out / "results.md").read_text()
    assert "| given | 0.0 | 100.0 | 100.0 | 100.0 | 75.0 | 100.0 |" in md
    assert "| paper M_P | - | 67.4 | 18.5 | 35.4 | - | 40.3 |" in md


def test_another_taxonomy_gets_its_own_columns_and_no_paper_figures(tmp_path):
    other = write_set(tmp_path / "D1", "D1", 2, seed=4, taxonomy=OTHER_SET)
    out = tmp_path / "eval"
    result = run("--predictions", other / "labels", "--testset", other, "--out", out)
    assert result.exit_code == 0, result.output
    r = json.loads((out / "results.json").read_text())["D1"]["given"]
    assert r["PartPQ"] == {"floor": 100.0, "wall": 100.0, "vial": 100.0, "swab": 100.0, "syringe": 100.0, "total": 100.0}
    md = (out / "results.md").read_text()
    assert "| D1 (2 images) | floor | wall | vial | swab | syringe | total |" in md and "paper M_P" not in md
    assert "(77.5)" not in md
    counts = json.loads((out / "counts.json").read_text())
    assert Taxonomy.from_dict(counts["taxonomy"]["D1"]) == OTHER_SET


def test_a_checkpoint_of_other_classes_than_the_test_set_is_one_line_exit_2_and_writes_nothing(sets, tmp_path):
    root, _ = sets
    other = write_set(tmp_path / "D1", "D1", 1, seed=5, taxonomy=OTHER_SET)
    out = tmp_path / "eval"
    result = run("--checkpoint", root / "tiny.pt", "--testset", other, "--out", out)
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error:") and "trained on other classes than test set D1" in lines[0]
    assert "table, transfusion_bag" in lines[0] and not out.exists()


def test_a_root_whose_sets_have_other_classes_is_one_line_and_writes_nothing(tmp_path):
    root = tmp_path / "root"
    write_set(root / "D1", "D1", 1, seed=6)
    write_set(root / "D2", "D2", 1, seed=7, taxonomy=OTHER_SET)
    write_json(root / "testsets.json", {"sets": ["D1", "D2"]})
    out = tmp_path / "eval"
    result = run("--predictions", root, "--testset", root, "--out", out)
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert result.exit_code == 2 and len(lines) == 1 and "test sets D1 and D2 have other classes" in lines[0]
    assert not out.exists()
