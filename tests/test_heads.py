"""Semantic, part and instance heads on small pyramids: shapes, the DPC layout, learning, detections."""

import pytest
import torch

from model.heads.part import PartHead
from model.heads.semantic import DPC, DPC_DILATIONS, SemanticHead

from tiny_nets import C, labelling_losses, pyramid

pytestmark = pytest.mark.usefixtures("torch_one_thread")


def test_semantic_head_predicts_every_class_at_input_resolution():
    head = SemanticHead(C, num_classes=5, channels=8).eval()
    assert head(pyramid(96, batch=2)).shape == (2, 5, 96, 96)


def test_dpc_uses_the_five_documented_dilations_and_sees_far_context():
    dpc = DPC(C, 8).eval()
    convs = [dpc.first, dpc.local, dpc.wide, dpc.far, dpc.far_refine]
    assert [tuple(block[0].dilation) for block in convs] == [tuple(d) for d in DPC_DILATIONS]
    x = torch.randn(1, C, 48, 48, requires_grad=True)
    dpc(x)[0, :, 0, 0].sum().backward()
    rows, cols = (x.grad.abs().sum(dim=(0, 1)) > 0).nonzero(as_tuple=True)
    assert int(rows.max()) >= 24 and int(cols.max()) >= 24  # far beyond a 3x3 stack's reach


def test_part_head_is_the_semantic_architecture_with_part_classes():
    part, semantic = PartHead(C, num_classes=4, channels=8), SemanticHead(C, num_classes=4, channels=8)
    assert part.num_classes == 4
    assert [tuple(p.shape) for p in part.parameters()] == [tuple(p.shape) for p in semantic.parameters()]


def test_semantic_head_learns_a_pixel_labelling():
    torch.manual_seed(0)
    losses = labelling_losses(SemanticHead(C, num_classes=3, channels=8), (slice(45, 60), slice(5, 25)))
    assert losses[-1] < 0.5 * losses[0]


# --- instance head -------------------------------------------------------------------------------------------

from torchvision.models.detection.image_list import ImageList  # noqa: E402

from model.heads.instance import InstanceHead, SeparableRPNHead, to_dataset_ids, to_detector_labels  # noqa: E402
from monitorgen.taxonomy import Taxonomy  # noqa: E402


def _instance_head(**kw):
    torch.manual_seed(0)
    kw = {"num_thing_classes": 3, **kw}
    return InstanceHead(C, anchor_sizes=((8,), (16,), (32,), (64,)), box_representation_size=32, mask_head_channels=16, **kw)


def _targets():
    masks = torch.zeros(2, 64, 64, dtype=torch.uint8)
    masks[0, 8:40, 10:30] = 1
    masks[1, 44:60, 36:60] = 1
    return [
        {"boxes": torch.tensor([[10.0, 8.0, 30.0, 40.0], [36.0, 44.0, 60.0, 60.0]]), "labels": torch.tensor([1, 3]), "masks": masks},
        {"boxes": torch.zeros(0, 4), "labels": torch.zeros(0, dtype=torch.long), "masks": torch.zeros(0, 64, 64, dtype=torch.uint8)},
    ]


def test_instance_head_trains_with_torchvision_losses_also_on_an_image_without_objects():
    head = _instance_head().train()
    images = ImageList(torch.zeros(2, 3, 64, 64), [(64, 64), (64, 64)])
    _, losses = head(images, pyramid(64, batch=2), _targets())
    assert set(losses) == {"loss_objectness", "loss_rpn_box_reg", "loss_classifier", "loss_box_reg", "loss_mask"}
    assert all(torch.isfinite(v) for v in losses.values())
    sum(losses.values()).backward()
    assert head.roi_heads.mask_head[0][0].weight.grad.abs().sum() > 0


def test_instance_head_eval_respects_the_detection_budget():
    head = _instance_head(box_detections_per_img=5, box_score_thresh=0.0).eval()
    images = ImageList(torch.zeros(1, 3, 64, 64), [(64, 64)])
    with torch.no_grad():
        detections, losses = head(images, pyramid(64))
    d = detections[0]
    assert losses == {} and 0 < len(d["boxes"]) <= 5
    assert d["masks"].shape[1:] == (1, 28, 28) and float(d["masks"].min()) >= 0 and float(d["masks"].max()) <= 1


def test_rpn_and_mask_heads_use_depthwise_separable_convs():
    head = _instance_head()
    assert isinstance(head.rpn.head, SeparableRPNHead) and head.rpn.head.conv[0].groups == C
    assert all(block[0].groups == block[0].in_channels for block in head.roi_heads.mask_head)


def test_detector_labels_round_trip_through_the_thing_ids():
    things = Taxonomy(("floor", "wall"), ("a", "b", "c")).thing_ids  # 3, 4, 5: after two stuff classes
    ids = torch.tensor([5, 3, 4, 3])
    assert to_detector_labels(ids, things).tolist() == [3, 1, 2, 1]
    assert torch.equal(to_dataset_ids(to_detector_labels(ids, things), things), ids)
    assert to_dataset_ids(torch.tensor([0]), things).tolist() == [0]  # background stays 0
