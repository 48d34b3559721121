"""The label format: encode/decode round trip, PNG round trip, tables, overlays."""

import numpy as np
import pytest

from monitorgen import labels as L


def _random_labels(rng, shape=(17, 23)):
    return L.LabelMap(
        rng.integers(0, 5, shape), rng.integers(0, 9, shape), rng.integers(0, 4, shape)
    )


def test_encode_puts_semantic_instance_part_in_r_g_b():
    lm = L.LabelMap(np.full((2, 2), 2), np.full((2, 2), 3), np.full((2, 2), 1))
    rgb = lm.encode()
    assert rgb.dtype == np.uint8 and rgb.shape == (2, 2, 3)
    assert (rgb[..., 0] == 2).all() and (rgb[..., 1] == 3).all() and (rgb[..., 2] == 1).all()


def test_png_round_trip_is_exact(tmp_path):
    lm = _random_labels(np.random.default_rng(0))
    lm.write(tmp_path / "l.png")
    back = L.LabelMap.read(tmp_path / "l.png")
    for a, b in ((lm.semantic, back.semantic), (lm.instance, back.instance), (lm.part, back.part)):
        np.testing.assert_array_equal(a, b)


def test_out_of_range_ids_and_mismatched_shapes_are_refused():
    with pytest.raises(ValueError):
        L.LabelMap(np.zeros((2, 2)), np.zeros((2, 3)), np.zeros((2, 2)))
    with pytest.raises(ValueError):
        L.LabelMap(np.full((2, 2), 256), np.zeros((2, 2)), np.zeros((2, 2))).encode()


def test_tables_are_consistent():
    assert L.SEMANTIC_CLASSES[L.TRANSFUSION_BAG] == "transfusion_bag"
    assert set(L.THING_IDS).isdisjoint(L.STUFF_IDS) and L.VOID not in L.THING_IDS + L.STUFF_IDS
    for pid, parent in L.PART_PARENT.items():
        assert L.PART_CLASSES[pid].startswith(L.SEMANTIC_CLASSES[parent] + "_")
    assert L.PARTS_OF[L.TRANSFUSION_BAG] == (L.SEAL, L.CENTER, L.OTHER) and L.PARTS_OF[L.BOTTLE] == ()
    table = L.panoptic_parts_table()
    assert table["scene_class2part_classes"]["transfusion_bag"] == ["seal", "center", "other"]
    assert L.class_id("bottle") == L.BOTTLE and L.part_id("transfusion_bag_seal") == L.SEAL
    with pytest.raises(ValueError, match="unknown class"):
        L.class_id("syringe")


def test_overlay_changes_only_labelled_pixels():
    image = np.full((20, 20, 3), 100, np.uint8)
    sem = np.zeros((20, 20), np.int64)
    sem[5:15, 5:15] = L.BOTTLE
    out = L.overlay(image, L.LabelMap(sem, (sem > 0).astype(int), np.zeros_like(sem)), "semantic")
    np.testing.assert_array_equal(out[sem == 0], image[sem == 0])
    assert (out[8:12, 8:12] != image[8:12, 8:12]).any(axis=-1).all()
    colours = L.instance_colours(6)
    assert len({tuple(c) for c in colours}) == 7


def test_every_class_and_part_id_has_its_own_overlay_colour():
    """Ids beyond the fixed colour tables (a taxonomy of many parts) get colours of their own, not the last one."""
    ids = np.arange(12, dtype=np.uint8).reshape(3, 4)
    for channel in ("semantic", "part"):
        lm = L.LabelMap(ids if channel == "semantic" else np.zeros_like(ids), np.zeros_like(ids),
                        ids if channel == "part" else np.zeros_like(ids))
        colours = L.colourise(lm, channel).reshape(-1, 3)
        assert len({tuple(c) for c in colours}) == 12, channel
    np.testing.assert_array_equal(L.id_colours(L.PART_COLOURS, 2), L.PART_COLOURS)  # the fixed ones kept
