"""The dense heads at output stride 4 (EfficientPS, the default) and 8, the shared part classifier; old checkpoints
load as the network they were (stride 4, a part head of its own)."""

import pytest
import torch

from model import EfficientPPS
from model.config import EfficientPPSConfig
from model.export import checkpoint
from model.heads.part import PartHead
from model.heads.semantic import SemanticHead
from model.losses import top_k_cross_entropy

from tiny_nets import C, labelling_losses, pyramid, train_losses

pytestmark = pytest.mark.usefixtures("torch_one_thread")


def test_stride_8_head_has_no_stride_4_branch_and_predicts_at_input_resolution():
    fast, full = SemanticHead(C, 5, 8, output_stride=8).eval(), SemanticHead(C, 5, 8, output_stride=4).eval()
    assert fast(pyramid(96, batch=2)).shape == full(pyramid(96, batch=2)).shape == (2, 5, 96, 96)
    assert not hasattr(fast, "lsfe4") and not any(k.startswith("lsfe4.") for k in fast.state_dict())
    assert fast.classifier.in_channels == 3 * 8 and full.classifier.in_channels == 4 * 8
    # P4 does not reach the stride-8 head's output at all
    features = pyramid(64)
    features["0"].requires_grad_(True)
    fast(features).sum().backward()
    assert features["0"].grad is None or float(features["0"].grad.abs().sum()) == 0
    part = PartHead(C, 4, 8, output_stride=8)
    assert [p.shape for p in part.parameters()] == [p.shape for p in SemanticHead(C, 4, 8, output_stride=8).parameters()]
    with pytest.raises(ValueError, match="output_stride"):
        SemanticHead(C, 5, 8, output_stride=16)


def test_stride_8_head_learns_a_pixel_labelling():
    torch.manual_seed(0)
    head = SemanticHead(C, num_classes=3, channels=8, output_stride=8)
    losses = labelling_losses(head, (slice(40, 60), slice(8, 32)))
    assert losses[-1] < 0.5 * losses[0]


def test_a_stored_config_without_the_new_keys_is_the_network_it_was_before():
    fast = EfficientPPSConfig(head_output_stride=8)
    assert EfficientPPSConfig.from_dict(fast.to_dict()).head_output_stride == 8
    old = fast.to_dict()
    del old["head_output_stride"], old["part_head_shares_trunk"]
    back = EfficientPPSConfig.from_dict(old)
    assert back.head_output_stride == 4 and back.part_head_shares_trunk is False
    assert EfficientPPSConfig().part_head_shares_trunk is False  # the default keeps a part trunk of its own


def test_a_checkpoint_from_before_the_field_loads_as_stride_4_with_the_same_outputs(tmp_path):
    torch.manual_seed(0)
    kw = dict(pretrained=False, input_size=64, fpn_channels=16, head_channels=8, mask_head_channels=16,
              box_representation_size=32)
    net = EfficientPPS(head_output_stride=4, part_head_shares_trunk=False, **kw).eval()
    path = tmp_path / "old.pt"
    checkpoint.save(path, net)
    payload = torch.load(path, weights_only=True)
    del payload["config"]["head_output_stride"], payload["config"]["part_head_shares_trunk"]  # as written before
    torch.save(payload, path)
    loaded = checkpoint.load(path)
    assert loaded.config.head_output_stride == 4 and not loaded.config.part_head_shares_trunk
    assert "semantic_head.lsfe4.0.0.weight" in loaded.state_dict() and "part_head.lsfe4.0.0.weight" in loaded.state_dict()
    x = [torch.rand(3, 64, 64, generator=torch.Generator().manual_seed(2))]
    with torch.inference_mode():
        a, b = net(x)[0], loaded(x)[0]
    for key in ("semantic", "instance", "part"):
        assert torch.equal(a[key], b[key])


def test_shared_part_classifier_reads_the_semantic_trunk_and_both_heads_learn():
    from model.heads.part import SharedPartClassifier
    from model.heads.semantic import classify_trunk

    torch.manual_seed(0)
    head = SemanticHead(C, num_classes=3, channels=8)
    part = SharedPartClassifier(head.feature_channels, 2)
    features = pyramid(64, batch=2, seed=1)
    semantic_t = torch.zeros(2, 64, 64, dtype=torch.long)
    semantic_t[:, 10:40, 20:50] = 1
    part_t = torch.zeros(2, 64, 64, dtype=torch.long)
    part_t[:, 10:25, 20:50] = 1  # the upper half of class 1 is a part

    def both_losses():
        maps, size = head.trunk(features)
        assert size == (64, 64)
        s, p = classify_trunk(head.classifier, maps, size), part(maps, size)
        assert s.shape == (2, 3, 64, 64) and p.shape == (2, 2, 64, 64)
        return top_k_cross_entropy(s, semantic_t) + top_k_cross_entropy(p, part_t)

    losses = train_losses([*head.parameters(), *part.parameters()], both_losses)
    assert losses[-1] < 0.5 * losses[0]
    assert sum(p.numel() for p in part.parameters()) == head.feature_channels * 2 + 2  # a 1 x 1 conv only
    net = EfficientPPS(pretrained=False, fpn_channels=16, head_channels=8, mask_head_channels=16,
                       box_representation_size=32, part_head_shares_trunk=True)
    assert isinstance(net.part_head, SharedPartClassifier) and not any(k.startswith("part_head.lsfe") for k in net.state_dict())
