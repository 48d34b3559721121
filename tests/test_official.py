"""`monitorgen evaluate --official`: the Panoptic Parts toolkit's own PartPQ of the same predictions, from the
specs written beside each set, agrees with ours to 0.1 (a tiny trained network's predictions; another
taxonomy with two classes with parts), and a missing toolkit is one line."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from model.export import checkpoint
from monitorgen.cli import main
from monitorgen.formats import panoptic_parts as pp
from monitorgen.formats.dataset import taxonomy_header
from monitorgen.io import write_json
from monitorgen.labels import LabelMap
from monitorgen.taxonomy import Taxonomy, default_taxonomy

from tiny_nets import train_on_set, write_images

pytestmark = pytest.mark.usefixtures("torch_one_thread")

OTHER_SET = Taxonomy(("floor", "wall"), ("vial", "swab", "syringe"),
                     (("vial", ("body", "cap")), ("syringe", ("barrel", "plunger", "cap"))), "other")


def write_set(folder, name, n, seed, taxonomy, specs=True, size=96):
    """A test set as `monitorgen testsets` writes it: images, labels, dataset.json with the taxonomy and, with
    ``specs``, the toolkit's two YAML specs beside it (monitorgen.formats.panoptic_parts)."""
    records = write_images(folder, n, seed, size, taxonomy)
    write_json(folder / "dataset.json", {"format": "monitorgen-dataset", "version": 1, "testset": name,
                                         **taxonomy_header(taxonomy), "images": records})
    if specs:
        pp.write_specs(folder, taxonomy)
    return folder


def run(*args):
    return CliRunner().invoke(main, ["evaluate", *map(str, args)])


def test_the_toolkit_scores_a_tiny_networks_predictions_as_we_do(tmp_path):
    t = default_taxonomy()
    d1 = write_set(tmp_path / "D1", "D1", 5, seed=1, taxonomy=t)
    checkpoint.save(tmp_path / "tiny.pt", train_on_set(d1, 30, t))
    out = tmp_path / "eval"
    result = run("--checkpoint", tmp_path / "tiny.pt", "--testset", d1, "--out", out, "--fusions", "M_B,M_P",
                 "--pictures", "0", "--official")
    assert result.exit_code == 0, result.output
    official = json.loads((out / "official.json").read_text())["D1"]
    results = json.loads((out / "results.json").read_text())["D1"]
    assert official["specs"].endswith(pp.EVAL_SPEC)  # the set's own written spec
    for variant in ("M_B", "M_P"):
        r = official[variant]
        assert r["same_classes"] and r["max_difference"] <= 0.1
        for name in ("table", "transfusion_bag", "medical_bag", "bottle", "total"):
            assert r["toolkit"][name] == pytest.approx(results[variant]["PartPQ"][name], abs=0.1)
    m_p = official["M_P"]["toolkit"]
    assert 0 < m_p["total"] < 100 and m_p["transfusion_bag"] < 100  # real errors, parts included: not a tie of 100s
    assert "ours / toolkit" in result.output and "| M_P |" in (out / "official.md").read_text()


def _perturbed(label: LabelMap, rng) -> LabelMap:
    """A prediction with real mistakes: shifted objects, parts of each class with parts swapped in a band."""
    dy, dx = (int(v) for v in rng.integers(-3, 4, 2))
    s, i, p = (np.roll(a, (dy, dx), axis=(0, 1)) for a in (label.semantic, label.instance, label.part))
    p = p.copy()
    rows = slice(int(rng.integers(0, 60)), None)
    vial_body, vial_cap = OTHER_SET.part_id("vial", "body"), OTHER_SET.part_id("vial", "cap")
    band = p[rows]
    band[band == vial_body] = vial_cap
    plunger = OTHER_SET.part_id("syringe", "plunger")
    band[band == OTHER_SET.part_id("syringe", "barrel")] = plunger
    return LabelMap(s, i, p)


def test_another_taxonomy_with_two_classes_with_parts_agrees_also_without_written_specs(tmp_path):
    rng = np.random.default_rng(7)
    for specs in (True, False):
        d = write_set(tmp_path / f"D_{specs}", "X", 3, seed=2, taxonomy=OTHER_SET, specs=specs)
        preds = tmp_path / f"pred_{specs}"
        for label in sorted((d / "labels").iterdir()):
            _perturbed(LabelMap.read(label), rng).write(preds / label.name)
        out = tmp_path / f"eval_{specs}"
        result = run("--predictions", preds, "--testset", d, "--out", out, "--pictures", "0", "--official")
        assert result.exit_code == 0, result.output
        r = json.loads((out / "official.json").read_text())["X"]
        assert ("generated" in r["specs"]) == (not specs) and (d / pp.EVAL_SPEC).exists() == specs
        given = r["given"]
        assert given["same_classes"] and given["max_difference"] <= 0.1
        assert set(given["toolkit"]) == {"floor", "wall", "vial", "swab", "syringe", "total"}
        pq = json.loads((out / "results.json").read_text())["X"]["given"]["PQ"]
        for name in ("vial", "syringe"):  # scored on their parts (the per-class part ids mapped right)
            assert abs(given["toolkit"][name] - pq[name]) > 0.5
        assert given["toolkit"]["swab"] == pytest.approx(pq["swab"], abs=0.1)  # no parts: PartPQ is PQ


def test_without_the_toolkit_it_is_one_line_and_nothing_is_written(tmp_path, monkeypatch):
    import builtins

    d = write_set(tmp_path / "D1", "D1", 1, seed=3, taxonomy=default_taxonomy())
    real = builtins.__import__

    def no_toolkit(name, *args, **kw):
        if name.startswith("panoptic_parts"):
            raise ImportError(name)
        return real(name, *args, **kw)

    monkeypatch.setattr(builtins, "__import__", no_toolkit)
    out = tmp_path / "eval"
    result = run("--predictions", d / "labels", "--testset", d, "--out", out, "--official")
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert result.exit_code == 2 and len(lines) == 1 and "Panoptic Parts toolkit" in lines[0]
    assert not out.exists()
