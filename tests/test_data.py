"""Reading a real (tiny) dataset for training: splits, items, targets, seeded augmentation, epoch samplers, bad folders."""

import json
import shutil

import numpy as np
import pytest
import torch

from model.augment import AugmentConfig
from model.data import EpochSampler, EvalSet, TrainSet, collate, epoch_indices, items, read_meta
from monitorgen.errors import MonitorgenError
from monitorgen.taxonomy import default_taxonomy


def test_splits_follow_dataset_json(tiny_dataset):
    meta = json.loads((tiny_dataset / "dataset.json").read_text())
    train, val = items(tiny_dataset, "train"), items(tiny_dataset, "val")
    assert {i.pose for i in train} == set(meta["split"]["train"])
    assert {i.pose for i in val} == set(meta["split"]["val"])
    assert len(train) + len(val) == len(meta["images"])


def test_train_item_is_network_input_with_aligned_targets(tiny_dataset):
    ds = TrainSet(tiny_dataset, AugmentConfig(enabled=False))
    image, target = ds[0]
    assert image.dtype == torch.float32 and image.shape[0] == 3 and 0 <= image.min() and image.max() <= 1
    h, w = image.shape[1:]
    assert target["semantic"].shape == (h, w) and target["part"].shape == (h, w)
    assert target["masks"].shape[1:] == (h, w) and len(target["boxes"]) == len(target["labels"]) >= 1
    assert set(target["labels"].tolist()) <= set(default_taxonomy().thing_ids)
    for box, mask, label in zip(target["boxes"], target["masks"], target["labels"]):
        ys, xs = np.nonzero(mask.numpy())
        assert box.tolist() == [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
        assert (target["semantic"][mask.bool()] == label).float().mean() > 0.99


def test_augmentation_is_a_function_of_seed_epoch_and_index(tiny_dataset):
    ds = TrainSet(tiny_dataset, AugmentConfig(), seed=3)
    a, b = ds[(0, 2)], ds[(0, 2)]
    assert torch.equal(a[0], b[0]) and torch.equal(a[1]["semantic"], b[1]["semantic"])
    c = ds[(0, 3)]
    assert not torch.equal(a[0], c[0])
    plain = TrainSet(tiny_dataset, AugmentConfig(enabled=False))[0][0]
    assert not torch.equal(plain, a[0])


def test_eval_set_gives_ground_truth_label_maps(tiny_dataset):
    ds = EvalSet(tiny_dataset, "val")
    image, gt = ds[0]
    assert gt.shape == tuple(image.shape[1:]) and gt.semantic.max() >= 1


def test_epoch_indices_shard_and_reshuffle():
    full = epoch_indices(10, epoch=0, seed=0)
    assert sorted(full) == list(range(10)) and full == epoch_indices(10, epoch=0, seed=0)
    assert full != epoch_indices(10, epoch=1, seed=0)
    shards = [epoch_indices(10, 0, 0, rank=r, world_size=3) for r in range(3)]
    assert len({len(s) for s in shards}) == 1 and set(sum(shards, [])) == set(range(10))
    sampler = EpochSampler(10, epoch=1, seed=0, start=4)
    assert list(sampler) == [(i, 1) for i in epoch_indices(10, 1, 0)[4:]]


def test_collate_keeps_lists():
    images, targets = collate([(torch.zeros(3, 4, 4), {"a": 1}), (torch.ones(3, 5, 5), {"a": 2})])
    assert [im.shape[1] for im in images] == [4, 5] and [t["a"] for t in targets] == [1, 2]


def test_bad_folders_are_one_line_errors(tmp_path, tiny_dataset):
    with pytest.raises(MonitorgenError, match="no such dataset folder"):
        read_meta(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(MonitorgenError, match="not a dataset"):
        read_meta(tmp_path / "empty")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "dataset.json").write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(MonitorgenError, match="not a monitorgen dataset"):
        read_meta(tmp_path / "other")
    broken = tmp_path / "broken"
    shutil.copytree(tiny_dataset, broken)
    first = json.loads((broken / "dataset.json").read_text())["images"][0]
    (broken / first["label"]).unlink()
    with pytest.raises(MonitorgenError, match="missing"):
        items(broken, first["split"])


def test_simulator_labels_are_the_capture_ground_truth(tiny_capture, tiny_dataset, tmp_path):
    """`monitorgen mask --labels simulator`: the same poses, split and files, the exact labels."""
    from click.testing import CliRunner

    from monitorgen.cli import main
    from monitorgen.labels import LabelMap

    out = tmp_path / "exact"
    result = CliRunner().invoke(main, ["mask", str(tiny_capture), "--out", str(out), "--labels", "simulator",
                                       "--no-quality"])
    assert result.exit_code == 0, result.output
    auto, exact = (json.loads((d / "dataset.json").read_text()) for d in (tiny_dataset, out))
    assert exact["labels"] == "simulator" and auto["labels"] == "auto" and exact["split"] == auto["split"]
    assert [im["file"] for im in exact["images"]] == [im["file"] for im in auto["images"]]
    manifest = json.loads((tiny_capture / "manifest.json").read_text())
    gt = {p["id"]: p["ground_truth"] for p in manifest["poses"]}
    for im in exact["images"]:
        a, b = LabelMap.read(out / im["label"]), LabelMap.read(tiny_capture / gt[im["pose"]])
        assert all(np.array_equal(x, y) for x, y in zip((a.semantic, a.instance, a.part), (b.semantic, b.instance, b.part)))
    assert any(not np.array_equal(LabelMap.read(out / im["label"]).semantic, LabelMap.read(tiny_dataset / im["label"]).semantic)
               for im in exact["images"])  # the auto-labels are not the exact ones
    bad = CliRunner().invoke(main, ["mask", str(tiny_capture), "--out", str(tmp_path / "x"), "--labels", "oracle"])
    assert bad.exit_code == 2 and not (tmp_path / "x").exists()


def test_prefetched_yields_the_same_items_in_order_and_raises_the_loaders_error():
    from model.data import prefetched

    assert list(prefetched(iter(range(50)))) == list(range(50))

    def broken():
        yield 1
        raise ValueError("bad item")

    got = []
    with pytest.raises(ValueError, match="bad item"):
        for x in prefetched(broken()):
            got.append(x)
    assert got == [1]
    early = prefetched(iter(range(1000)))  # closing early stops the thread
    assert [next(early) for _ in range(3)] == [0, 1, 2]
    early.close()
