"""The synthetic smoke-test scenes: every channel used, consistent parts, determinism from the seed."""

import numpy as np

from model.synthetic import synthetic_scene
from monitorgen import labels


def test_scene_uses_every_class_and_part_consistently():
    image, lm = synthetic_scene(np.random.default_rng(0), 96, 128)
    assert image.shape == (3, 96, 128) and 0 <= float(image.min()) and float(image.max()) <= 1
    assert set(np.unique(lm.semantic)) == {labels.TABLE, *labels.THING_IDS}
    assert set(np.unique(lm.part)) == {0, *labels.PART_PARENT}
    assert np.all(lm.semantic[lm.part > 0] == labels.TRANSFUSION_BAG)
    assert set(np.unique(lm.instance)) == {0, 1, 2, 3}


def test_same_seed_same_scene_other_seed_other_scene():
    a = synthetic_scene(np.random.default_rng(5))
    b = synthetic_scene(np.random.default_rng(5))
    c = synthetic_scene(np.random.default_rng(6))
    assert np.array_equal(a[0].numpy(), b[0].numpy()) and np.array_equal(a[1].encode(), b[1].encode())
    assert not np.array_equal(a[1].encode(), c[1].encode())
