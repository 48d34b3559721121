"""Tiny networks and what they learn from, for the tests (not a test module itself).

* :func:`pyramid`: a random feature pyramid as the FPN hands it to the dense heads (``C`` channels, strides 4 to 32);
* :func:`train_losses`: a few optimiser steps on a loss, the loss of each step (a test asserts it fell);
  :func:`labelling_losses`: those of a dense head learning a fixed pixel labelling;
* :func:`write_images`: synthetic scenes (:func:`model.synthetic.synthetic_scene`) written as a test set's images
  and labels, the way ``monitorgen testsets`` lays them out;
* :data:`TINY` and :func:`train_on_set`: the tiny EfficientPPS the evaluation tests score, trained on a set's first
  two images so that its scores mean something.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
import torch

from model import EfficientPPS
from model.data import image_tensor
from model.losses import top_k_cross_entropy
from model.synthetic import synthetic_scene
from model.targets import targets_from_label_map
from monitorgen.io import read_image, write_image
from monitorgen.labels import LabelMap
from monitorgen.taxonomy import Taxonomy

C = 16
"""Channels of :func:`pyramid`'s levels."""

TINY = dict(fpn_channels=16, head_channels=16, input_size=None, mask_head_channels=16, box_representation_size=64,
            anchor_sizes=((16,), (32,), (64,), (128,)), rpn_batch_size_per_image=64, box_batch_size_per_image=32)
"""EfficientPPS keyword arguments of the evaluation tests' network (about 96 px images)."""


def pyramid(size: int = 64, batch: int = 1, seed: int = 0) -> OrderedDict[str, torch.Tensor]:
    """Levels "0".."3" of a ``size`` px image at strides 4, 8, 16, 32: ``batch`` x ``C`` x size/s x size/s
    normal noise, drawn from ``seed``."""
    g = torch.Generator().manual_seed(seed)
    return OrderedDict((k, torch.randn(batch, C, size // s, size // s, generator=g))
                       for k, s in zip("0123", (4, 8, 16, 32)))


def train_losses(parameters: Iterable[torch.nn.Parameter], loss: Callable[[], torch.Tensor], steps: int = 25,
                 lr: float = 1e-2, optimiser: type[torch.optim.Optimizer] = torch.optim.Adam) -> list[float]:
    """``steps`` steps of ``optimiser`` on ``parameters``, each on a fresh ``loss()``; the loss of every step."""
    opt = optimiser(parameters, lr=lr)
    losses = []
    for _ in range(steps):
        value = loss()
        opt.zero_grad()
        value.backward()
        opt.step()
        losses.append(float(value.detach()))
    return losses


def labelling_losses(head: torch.nn.Module, second: tuple[slice, slice]) -> list[float]:
    """``head``'s losses over :func:`train_losses`' 25 Adam steps learning a pixel labelling of a fixed 64 px
    pyramid (seed 1, two images): class 1 in one rectangle of both, class 2 at ``second`` (rows, columns) of the
    second image."""
    features = pyramid(64, batch=2, seed=1)
    target = torch.zeros(2, 64, 64, dtype=torch.long)
    target[:, 10:40, 20:50] = 1
    target[(1, *second)] = 2
    return train_losses(head.parameters(), lambda: top_k_cross_entropy(head(features), target))


def write_images(folder: Path, n: int, seed: int, size: int, taxonomy: Taxonomy | None = None) -> list[dict]:
    """``n`` synthetic scenes of ``taxonomy`` (None: the default one) from seed ``seed``, written as
    ``folder/images/img_NNNNN.png`` and ``folder/labels/img_NNNNN.png``; their records of dataset.json."""
    rng = np.random.default_rng(seed)
    records = []
    for i in range(n):
        image, labels = synthetic_scene(rng, size, size, taxonomy=taxonomy)
        rgb = (image.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
        write_image(folder / "images" / f"img_{i:05d}.png", rgb)
        labels.write(folder / "labels" / f"img_{i:05d}.png")
        records.append({"file": f"images/img_{i:05d}.png", "label": f"labels/img_{i:05d}.png", "split": "test"})
    return records


def train_on_set(folder: Path, steps: int, taxonomy: Taxonomy | None = None) -> EfficientPPS:
    """The :data:`TINY` network (seed 0, the packaged Lite0 ImageNet weights) after ``steps`` AdamW steps on the
    first two images of the set in ``folder`` (labels read as ``taxonomy``'s), in eval mode."""
    torch.manual_seed(0)
    net = EfficientPPS(pretrained=True, **TINY).train()
    names = [f"img_{i:05d}.png" for i in range(2)]
    images = [image_tensor(read_image(folder / "images" / n)) for n in names]
    targets = [targets_from_label_map(LabelMap.read(folder / "labels" / n), taxonomy) for n in names]
    train_losses([p for p in net.parameters() if p.requires_grad], lambda: sum(net(images, targets).values()), steps,
                 lr=3e-3, optimiser=torch.optim.AdamW)
    return net.eval()


def step_losses_and_gradients(images, targets):
    """A tiny training-mode EfficientPPS (seeded) and a function that runs one forward on ``images``/``targets``
    and returns its losses and the gradients of their sum over the trainable parameters, with torch's generator
    reseeded first (the RPN's and RoI heads' samplers draw from it), so that two calls on two code paths compare."""
    torch.manual_seed(0)
    net = EfficientPPS(pretrained=False, input_size=64, fpn_channels=16, head_channels=8, mask_head_channels=16,
                       box_representation_size=32).train()
    params = [p for p in net.parameters() if p.requires_grad]

    def step():
        torch.manual_seed(1)
        losses = net(images, targets)
        return losses, torch.autograd.grad(sum(losses.values()), params, allow_unused=True)

    return net, step
