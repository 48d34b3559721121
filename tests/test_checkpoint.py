"""Checkpoints: identical outputs after a round trip, weights_only loading, clear errors."""

import numpy as np
import pytest
import torch

from model import EfficientPPS
from model.export import checkpoint
from model.synthetic import synthetic_scene
from monitorgen.errors import MonitorgenError

TINY = dict(pretrained=False, fpn_channels=16, head_channels=16, input_size=None, mask_head_channels=16,
            box_representation_size=32, instance_score_thresh=0.0, box_score_thresh=0.0)


pytestmark = pytest.mark.usefixtures("torch_one_thread")


def test_round_trip_gives_identical_outputs(tmp_path):
    torch.manual_seed(0)
    net = EfficientPPS(**TINY)
    net.train()
    rng = np.random.default_rng(0)
    images = [synthetic_scene(rng, 64, 64)[0]]
    with torch.no_grad():  # move the BN running statistics away from their initial values
        net.backbone(net.preprocess(images)[0].tensors)
        net.semantic_head(net.fpn(net.backbone(net.preprocess(images)[0].tensors)))
    net.eval()
    path = tmp_path / "net.pt"
    checkpoint.save(path, net, extra={"epoch": 3})
    loaded = checkpoint.load(path)
    assert loaded.config == net.config and not loaded.training
    with torch.no_grad():
        a, b = net(images, fusion="M_P")[0], loaded(images, fusion="M_P")[0]
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
    payload = torch.load(path, weights_only=True)  # plain data: loads without unpickling code
    assert payload["extra"] == {"epoch": 3} and isinstance(payload["config"], dict)


def test_missing_or_foreign_files_are_one_line_errors(tmp_path):
    with pytest.raises(MonitorgenError, match="not found"):
        checkpoint.load(tmp_path / "none.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(MonitorgenError, match="not an EfficientPPS checkpoint"):
        checkpoint.load(junk)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(2)}, other)
    with pytest.raises(MonitorgenError, match="not an EfficientPPS checkpoint"):
        checkpoint.load(other)


def test_folded_network_predicts_the_same_and_refuses_to_be_saved(tmp_path):
    torch.manual_seed(0)
    net = EfficientPPS(**{**TINY, "pretrained": True}).eval()
    path = tmp_path / "net.pt"
    checkpoint.save(path, net)
    folded = checkpoint.load(path, fold_batch_norm=True)
    assert folded.backbone_folded
    images = [synthetic_scene(np.random.default_rng(1), 64, 64)[0]]
    with torch.no_grad():
        a, b = net(images)[0], folded(images)[0]
    assert torch.allclose(a["scores"], b["scores"], atol=1e-4)
    assert (a["semantic"] == b["semantic"]).float().mean() > 0.999
    with pytest.raises(ValueError, match="folded"):
        checkpoint.save(tmp_path / "again.pt", folded)
