"""The EfficientNet encoders: taps and strides, real ImageNet weights (a cat is a cat), frozen BN, weight files."""

import pytest
import torch
import torch.nn.functional as F

from model.backbone import Backbone, STAGE_CHANNELS, imagenet_classifier_weights, lite0_imagenet_state_dict
from monitorgen.errors import MonitorgenError


def _normalise(x, backbone):
    mean = torch.tensor(backbone.image_mean)[:, None, None]
    std = torch.tensor(backbone.image_std)[:, None, None]
    return (x - mean) / std


@pytest.mark.parametrize("name", ["efficientnet_lite0", "efficientnet_b0"])
def test_taps_have_strides_4_to_32_and_the_documented_channels(name):
    net = Backbone(name, pretrained=False).eval()
    with torch.no_grad():
        features = net(torch.rand(1, 3, 96, 64))
    assert [f.shape[1] for f in features] == list(STAGE_CHANNELS)
    assert [tuple(f.shape[2:]) for f in features] == [(96 // s, 64 // s) for s in (4, 8, 16, 32)]


def test_packaged_lite0_weights_classify_the_cat_photo_as_a_cat():
    from skimage import data as skimage_data  # a test dependency of the project
    image = torch.from_numpy(skimage_data.chelsea()).permute(2, 0, 1).float()[None] / 255
    image = F.interpolate(image, size=(224, 224), mode="bilinear", antialias=True)
    net = Backbone("efficientnet_lite0", pretrained=True).eval()
    weight, bias = imagenet_classifier_weights("efficientnet_lite0")
    with torch.no_grad():
        c32 = net(_normalise(image, net))[-1]
        probabilities = F.linear(c32.mean(dim=(2, 3)), weight, bias).softmax(-1)[0]
    # ImageNet 281..285 are the domestic cats (tabby, tiger cat, Persian, Siamese, Egyptian cat).
    assert 281 <= int(probabilities.argmax()) <= 285
    assert float(probabilities[281:286].sum()) > 0.5
    # And random weights do not: the result is the weights', not the architecture's.
    random_net = Backbone("efficientnet_lite0", pretrained=False).eval()
    with torch.no_grad():
        p_random = F.linear(random_net(_normalise(image, net))[-1].mean(dim=(2, 3)), weight, bias).softmax(-1)[0]
    assert float(p_random[281:286].sum()) < 0.5


def test_frozen_batch_norm_stays_in_eval_mode_and_gets_no_gradient():
    net = Backbone("efficientnet_lite0", pretrained=True, frozen_bn=True)
    net.train()
    bns = [m for m in net.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    assert bns and all(not bn.training for bn in bns)
    assert all(not p.requires_grad for bn in bns for p in bn.parameters())
    x = torch.rand(2, 3, 64, 64)
    before = [b.clone() for b in bns[0].buffers()]
    net(x)[-1].sum().backward()  # a train-mode pass must not move the ImageNet statistics
    assert all(torch.equal(a, b) for a, b in zip(before, bns[0].buffers()))
    assert any(p.grad is not None for p in net.parameters() if p.requires_grad)


def test_trainable_batch_norm_when_not_frozen():
    net = Backbone("efficientnet_lite0", pretrained=False, frozen_bn=False).train()
    assert all(m.training for m in net.modules() if isinstance(m, torch.nn.BatchNorm2d))


def test_b0_without_cached_weights_fails_fast_with_a_clear_message(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    with pytest.raises(MonitorgenError, match="no download offline"):
        Backbone("efficientnet_b0", pretrained=True)


def test_b0_loads_a_local_weights_file(tmp_path):
    from torchvision.models import efficientnet_b0

    source = efficientnet_b0(weights=None)
    path = tmp_path / "b0.pth"
    torch.save(source.state_dict(), path)
    net = Backbone("efficientnet_b0", pretrained=True, weights_path=str(path))
    assert torch.equal(net.stages[0][0][0].weight, source.features[0][0].weight)


def test_lite0_state_dict_is_complete_and_a_bad_path_is_a_clear_error(tmp_path):
    state = lite0_imagenet_state_dict()
    assert state["conv_stem.weight"].shape == (32, 3, 3, 3) and state["classifier.weight"].shape == (1000, 1280)
    with pytest.raises(MonitorgenError, match="not found"):
        lite0_imagenet_state_dict(tmp_path / "missing.pth")


@pytest.mark.parametrize("name", ["efficientnet_lite0", "efficientnet_b0"])
def test_folding_the_frozen_batch_norms_keeps_the_features_and_removes_every_bn(name):
    from model.backbone import fold_batch_norm

    net = Backbone(name, pretrained=False).eval()
    with torch.no_grad():  # give the BNs non-trivial statistics so the fold has something to do
        for bn in (m for m in net.modules() if isinstance(m, torch.nn.BatchNorm2d)):
            bn.running_mean.uniform_(-0.5, 0.5)
            bn.running_var.uniform_(0.5, 2.0)
            bn.weight.uniform_(0.5, 1.5)
            bn.bias.uniform_(-0.2, 0.2)
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        reference = net(x)
        assert fold_batch_norm(net) > 40
        folded = net(x)
    assert not any(isinstance(m, torch.nn.modules.batchnorm._BatchNorm) for m in net.modules())
    for r, f in zip(reference, folded):
        assert torch.allclose(r, f, rtol=1e-4, atol=1e-4 * float(r.abs().max()))


def test_freeze_at_stops_the_backward_at_the_first_trained_stage():
    backbone = Backbone("efficientnet_lite0", pretrained=False, freeze_at=2).train()
    x = torch.randn(1, 3, 64, 64)
    sum(f.float().mean() for f in backbone(x)).backward()
    for i, stage in enumerate(backbone.stages):
        grads = [p.grad for p in stage.parameters() if p.requires_grad]
        if i < 2:
            assert not grads and all(not p.requires_grad for p in stage.parameters())
        else:
            assert grads and all(g is not None and g.abs().sum() > 0 for g in grads[:3])
    with pytest.raises(ValueError, match="freeze_at"):
        from model.config import EfficientPPSConfig
        EfficientPPSConfig(freeze_at=5)
