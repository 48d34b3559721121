"""The meta-architecture: output contract in eval mode, losses in train mode, a tiny overfit, the size budget."""

import numpy as np
import pytest
import torch

from model import EfficientPPS
from model.synthetic import synthetic_scene
from model.targets import targets_from_label_map
from monitorgen.taxonomy import default_taxonomy

T = default_taxonomy()


pytestmark = pytest.mark.usefixtures("torch_one_thread")


TINY = dict(
    fpn_channels=16,
    head_channels=16,
    input_size=None,
    mask_head_channels=16,
    box_representation_size=64,
    anchor_sizes=((16,), (32,), (64,), (128,)),
    rpn_batch_size_per_image=64,
    box_batch_size_per_image=32,
)


def _tiny(**kw):
    torch.manual_seed(0)
    return EfficientPPS(**{"pretrained": False, **TINY, **kw})


def _batch(seed=0, sizes=((64, 96), (80, 64))):
    rng = np.random.default_rng(seed)
    scenes = [synthetic_scene(rng, h, w) for h, w in sizes]
    return [s[0] for s in scenes], [targets_from_label_map(s[1]) for s in scenes]


def test_default_network_fits_the_parameter_budget():
    net = EfficientPPS(pretrained=False)
    assert sum(p.numel() for p in net.parameters()) <= 8_000_000


@pytest.mark.parametrize("fusion", ["M_B", "M_C", "M_T", "M_P"])
def test_eval_output_contract_on_mixed_sizes(fusion):
    net = _tiny(instance_score_thresh=0.0, box_score_thresh=0.0).eval()
    images, _ = _batch()
    with torch.no_grad():
        outputs = net(images, fusion=fusion)
    assert len(outputs) == 2
    for image, out in zip(images, outputs):
        h, w = image.shape[1:]
        for key in ("semantic", "instance", "part"):
            assert out[key].shape == (h, w) and out[key].dtype == torch.int64
        assert 0 <= int(out["semantic"].min()) and int(out["semantic"].max()) < T.num_semantic
        assert 0 <= int(out["part"].min()) and int(out["part"].max()) < T.num_parts
        k = len(out["instance_index"])
        assert torch.unique(out["instance"][out["instance"] > 0]).tolist() == list(range(1, k + 1))
        n = len(out["scores"])
        assert out["boxes"].shape == (n, 4) and out["labels"].shape == (n,) and out["masks"].shape == (n, 1, h, w)
        assert set(out["labels"].tolist()) <= set(T.thing_ids)
        assert n == 0 or (float(out["boxes"][:, 2].max()) <= w and float(out["boxes"][:, 3].max()) <= h)
        for iid, det in enumerate(out["instance_index"].tolist(), start=1):  # each instance has its detection's class
            assert torch.all(out["semantic"][out["instance"] == iid] == out["labels"][det])
        assert torch.all(out["instance"][out["semantic"] == T.class_id("table")] == 0)
    if fusion != "M_C":  # (M_C may void a random network's instances through part conflicts)
        assert any(len(o["instance_index"]) > 0 for o in outputs)  # the instance path was exercised


def test_inputs_are_scaled_inside_and_outputs_come_back_at_input_size():
    net = _tiny(input_size=64, instance_score_thresh=0.0, box_score_thresh=0.0).eval()
    image = torch.rand(3, 96, 128)
    with torch.no_grad():
        batch, _, sizes = net.preprocess([image])
        (out,) = net([image])
    assert tuple(batch.tensors.shape[-2:]) == (64, 64) and batch.image_sizes == [(48, 64)] and sizes == [(96, 128)]
    assert out["semantic"].shape == (96, 128) and out["masks"].shape[-2:] == (96, 128)
    assert len(out["boxes"]) == 0 or float(out["boxes"][:, 2].max()) > 64  # boxes in input pixels


def test_train_mode_returns_finite_named_losses_and_every_part_gets_gradients():
    net = _tiny().train()
    images, targets = _batch()
    losses = net(images, targets)
    assert set(losses) == {
        "loss_semantic", "loss_part", "loss_objectness", "loss_rpn_box_reg", "loss_classifier", "loss_box_reg", "loss_mask"
    }
    assert all(v.ndim == 0 and torch.isfinite(v) for v in losses.values())
    sum(losses.values()).backward()
    for name in ("backbone", "fpn", "semantic_head", "part_head", "instance_head"):
        grads = [p.grad for p in getattr(net, name).parameters() if p.requires_grad]
        assert grads and any(g is not None and float(g.abs().sum()) > 0 for g in grads), name


def test_loss_weights_scale_the_named_losses():
    images, targets = _batch()
    base = _tiny().train()(images, targets)
    weighted = _tiny(loss_weights=(("loss_part", 0.0), ("loss_semantic", 2.0))).train()(images, targets)
    assert float(weighted["loss_part"].detach()) == 0.0
    assert torch.allclose(weighted["loss_semantic"], 2 * base["loss_semantic"])


def test_tiny_overfit_on_two_synthetic_images_and_then_predicts_them():
    torch.manual_seed(0)
    net = EfficientPPS(pretrained=True, **TINY).train()  # the packaged Lite0 ImageNet weights
    rng = np.random.default_rng(3)
    scenes = [synthetic_scene(rng, 96, 96) for _ in range(2)]
    images, targets = [s[0] for s in scenes], [targets_from_label_map(s[1]) for s in scenes]
    optimiser = torch.optim.AdamW([p for p in net.parameters() if p.requires_grad], lr=3e-3)
    history = []
    for _ in range(60):
        losses = net(images, targets)
        total = sum(losses.values())
        optimiser.zero_grad()
        total.backward()
        optimiser.step()
        history.append({k: float(v.detach()) for k, v in losses.items()})
    first, last = history[0], history[-1]
    assert sum(last.values()) < 0.4 * sum(first.values())
    for name in ("loss_semantic", "loss_part", "loss_classifier", "loss_mask"):
        assert last[name] < 0.6 * first[name], name
    # Eval mode reproduces the training images: every object found (IoU > 0.5, the PQ matching rule) with its
    # class, most pixels right, and the transfusion bag's parts mostly right.
    net.eval()
    with torch.no_grad():
        outputs = net(images, fusion="M_P")
    for out, (_, truth) in zip(outputs, scenes):
        semantic, instance, part = (out[k].numpy() for k in ("semantic", "instance", "part"))
        assert (semantic == truth.semantic).mean() > 0.85
        bag = truth.semantic == T.class_id("transfusion_bag")
        assert (part[bag] == truth.part[bag]).mean() > 0.7
        for gt_id in range(1, int(truth.instance.max()) + 1):
            gt = truth.instance == gt_id
            ious = [(gt & (instance == k)).sum() / (gt | (instance == k)).sum() for k in range(1, int(instance.max()) + 1)]
            assert ious and max(ious) > 0.5, f"object {gt_id} not found"
            k = int(np.argmax(ious)) + 1
            assert np.all(semantic[instance == k] == truth.semantic[gt][0])


def test_bad_calls_are_clear_errors():
    net = _tiny().train()
    with pytest.raises(ValueError, match="targets are required"):
        net([torch.rand(3, 32, 32)])
    net.eval()
    with pytest.raises(ValueError, match="float tensor"):
        net([torch.zeros(32, 32, 3, dtype=torch.uint8)])
    with pytest.raises(ValueError, match="unknown fusion"):
        net([torch.rand(3, 32, 32)], fusion="M_Q")
    with pytest.raises(ValueError, match="backbone"):
        EfficientPPS(backbone="resnet50", pretrained=False)


def test_targets_with_stuff_labels_are_rejected():
    net = _tiny().train()
    images, targets = _batch()
    targets[0]["labels"] = torch.tensor([T.class_id("table")] * len(targets[0]["labels"]))
    with pytest.raises(ValueError, match="thing ids"):
        net(images, targets)


def test_predict_fusions_gives_each_variant_as_the_single_fusion_call_does():
    net = _tiny(instance_score_thresh=0.0, box_score_thresh=0.0).eval()
    images, _ = _batch(seed=1)
    calls = []
    hook = net.backbone.register_forward_hook(lambda *_: calls.append(1))
    with torch.no_grad():
        multi = net.predict_fusions(images, fusions=("M_B", "M_C", "M_T", "M_P"))
        assert len(calls) == 1  # one backbone pass for the four variants
        singles = {f: net(images, fusion=f) for f in ("M_P", "M_B", "M_C")}
    hook.remove()
    assert len(multi) == 2 and all(list(m) == ["M_B", "M_C", "M_T", "M_P"] for m in multi)
    for fusion, outputs in singles.items():
        for m, single in zip(multi, outputs):
            assert set(m[fusion]) == set(single)
            for key, value in single.items():
                assert torch.equal(m[fusion][key], value), (fusion, key)
    assert any(len(m["M_P"]["instance_index"]) > 0 for m in multi)  # the instance path was exercised
    with pytest.raises(ValueError, match="unknown fusion"):
        net.predict_fusions(images, fusions=("M_X",))
    with pytest.raises(ValueError, match="eval mode"):
        net.train().predict_fusions(images)


def test_another_taxonomy_sizes_the_heads_trains_fuses_scores_and_survives_a_checkpoint(tmp_path):
    """2 stuff classes, 3 thing classes, two of them with parts: the heads, detector, fusion, PartPQ and the
    checkpoint all follow the taxonomy, none of it the default set's."""
    from model.export import checkpoint
    from model.evaluation.partpq import PartPQ
    from model.targets import to_label_map
    from monitorgen.taxonomy import Taxonomy

    t = Taxonomy(("floor", "wall"), ("vial", "swab", "syringe"),
                 (("vial", ("body", "cap")), ("syringe", ("barrel", "plunger", "cap"))), "other")
    torch.manual_seed(0)
    net = EfficientPPS(taxonomy=t, pretrained=True, **TINY).train()
    assert net.semantic_head.num_classes == 6 and net.part_head.num_classes == 6
    assert net.instance_head.roi_heads.box_predictor.cls_score.out_features == 4  # 3 things + background
    rng = np.random.default_rng(3)
    scenes = [synthetic_scene(rng, 96, 96, taxonomy=t) for _ in range(2)]
    images, targets = [s[0] for s in scenes], [targets_from_label_map(s[1], t) for s in scenes]
    assert sorted(targets[0]["labels"].tolist()) == [3, 4, 5]
    with pytest.raises(ValueError, match="thing ids"):  # the default set's targets do not fit this network
        net(images, [targets_from_label_map(synthetic_scene(rng, 96, 96)[1])] * 2)
    optimiser = torch.optim.AdamW([p for p in net.parameters() if p.requires_grad], lr=3e-3)
    history = []
    for _ in range(60):
        losses = net(images, targets)
        optimiser.zero_grad()
        sum(losses.values()).backward()
        optimiser.step()
        history.append(float(sum(losses.values()).detach()))
    assert history[-1] < 0.5 * history[0]
    net.eval()
    with torch.no_grad():
        fused = net.predict_fusions(images, fusions=("M_P", "M_C"))
    outputs = [f["M_P"] for f in fused]
    metric = PartPQ(t)
    for out, (_, truth) in zip(fused, scenes):
        pred, consensus = to_label_map(out["M_P"]), to_label_map(out["M_C"])
        assert set(np.unique(pred.semantic)) <= set(range(6)) and set(np.unique(pred.part)) <= set(range(6))
        assert (pred.semantic == truth.semantic).mean() > 0.7
        for pid, parent in t.part_parent.items():  # M_C keeps a part only on its own class (the taxonomy's)
            assert np.all(consensus.semantic[consensus.part == pid] == parent)
        assert not np.any(consensus.part[np.isin(consensus.semantic, (1, 2, 4))])  # stuff and the swab: no parts
        metric.process(pred, truth)
    result = metric.summarize()["PartPQ"]
    assert list(result) == ["floor", "wall", "vial", "swab", "syringe", "total"] and result["total"] > 30
    path = tmp_path / "other.pt"
    checkpoint.save(path, net)
    back = checkpoint.load(path)
    assert back.taxonomy == t and back.config.num_semantic_classes is None
    with torch.no_grad():
        again = back(images, fusion="M_P")
    for a, b in zip(outputs, again):
        assert all(torch.equal(a[k], b[k]) for k in ("semantic", "instance", "part"))
