"""Part specs (monitorgen.mask.spec): the packaged default, a round trip through a file and the CLI, every
bad spec refused with one line (exit 2, nothing written), the priors on synthetic objects, and classes
the spec does not list (objects labelled, parts 0)."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from click.testing import CliRunner

from monitorgen import labels as L
from monitorgen.cli import main
from monitorgen.errors import MonitorgenError
from monitorgen.io import read_json
from monitorgen.mask.parts import part_regions
from monitorgen.mask.spec import check_spec, default_spec, load_spec, parse_spec, spec_text
from monitorgen.taxonomy import default_taxonomy

HEAD = 'format = "monitorgen-part-spec"\nversion = 1\n'
SEAL = HEAD + '''
[[classes.transfusion_bag.parts]]
part = "seal"
alpha = [0.9, 1.0]
select = "most_opaque"
outline = "touches"
end = "-x"
end_fraction = 0.2
grow_px = 2
[[classes.transfusion_bag.parts]]
part = "center"
priority = 2
colour = { space = "blue", hue = [170, 190], saturation = [50, 255] }
[[classes.transfusion_bag.parts]]
part = "other"
rest = true
'''


def test_round_trip_of_a_spec_file(tmp_path):
    path = tmp_path / "bags.toml"
    path.write_text(SEAL)
    spec = load_spec(path)
    assert spec.name == "bags" and spec.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    seal, center, other = spec["transfusion_bag"]
    assert (seal.part, seal.select, seal.outline, seal.end, seal.end_fraction, seal.grow_px) == \
        ("transfusion_bag_seal", "most_opaque", "touches", "-x", 0.2, 2)
    assert center.colour.space == "blue" and center.colour.hue == (170, 10)  # written past 180: wraps
    assert other.rest
    # as_dict is JSON-ready and names the same parts in the same order
    d = spec.as_dict()
    assert d["sha256"] == spec.sha256 and [p["part"] for p in d["classes"]["transfusion_bag"]] == \
        ["transfusion_bag_seal", "transfusion_bag_center", "transfusion_bag_other"]
    # the packaged default reads back the same from its file
    default = tmp_path / "default.toml"
    default.write_text(spec_text("default"))
    assert load_spec(default).classes == default_spec().classes


def test_claiming_order_is_priority_then_file_order_with_the_rest_last():
    text = HEAD + '''
[[classes.transfusion_bag.parts]]
part = "other"
rest = true
[[classes.transfusion_bag.parts]]
part = "center"
priority = 2
[[classes.transfusion_bag.parts]]
part = "seal"
priority = 1
'''
    order = [p.part for p in parse_spec(text)["transfusion_bag"]]
    assert order == ["transfusion_bag_seal", "transfusion_bag_center", "transfusion_bag_other"]


def _part(body: str, extra: str = "") -> str:
    return HEAD + f'[[classes.transfusion_bag.parts]]\npart = "seal"\n{body}\n' + extra


BAD = {
    "unknown class": (HEAD + '[[classes.syringe.parts]]\npart = "seal"\n', "unknown class 'syringe'"),
    "unknown part": (HEAD + '[[classes.transfusion_bag.parts]]\npart = "cap"\n', "unknown part 'cap'"),
    "part of another class": (HEAD + '[[classes.bottle.parts]]\npart = "seal"\n', "unknown part 'seal' of bottle"),
    "inverted alpha": (_part("alpha = [0.9, 0.2]"), "inverted"),
    "inverted saturation": (_part('colour = { saturation = [200, 100] }'), "inverted"),
    "empty value range": (_part('colour = { value = [300, 400] }'), "empty"),
    "range reaching outside": (_part("alpha = [0.5, 1.5]"), "outside"),
    "hue wrapping onto itself": (_part('colour = { hue = [20, 250] }'), "wraps onto itself"),
    "range not two numbers": (_part("alpha = [0.5]"), "[lo, hi]"),
    "overlap at one priority": (_part('alpha = [0.5, 1.0]', '[[classes.transfusion_bag.parts]]\npart = "center"\n'
                                      'alpha = [0.8, 1.0]\n'), "both would claim one pixel"),
    "two rest parts": (HEAD + '[[classes.transfusion_bag.parts]]\npart = "other"\nrest = true\n'
                       '[[classes.transfusion_bag.parts]]\npart = "center"\nrest = true\n', "both rest = true"),
    "a part listed twice": (_part('priority = 1', '[[classes.transfusion_bag.parts]]\npart = "seal"\npriority = 2\n'),
                            "listed twice"),
    "a rest part with cues": (HEAD + '[[classes.transfusion_bag.parts]]\npart = "other"\nrest = true\n'
                              'alpha = [0.2, 1.0]\n', "no cues"),
    "unknown key (typo)": (_part("aplha = [0.2, 1.0]"), "unknown key(s) 'aplha'"),
    "unknown select": (_part('select = "brightest"'), "'select' must be one of"),
    "unknown end": (_part('end = "top"'), "'end' must be one of"),
    "unknown colour plane": (_part('colour = { space = "depth" }'), "'space' must be one of"),
    "near without radius": (_part('near = { point_m = [0.1, 0, 0] }'), "'radius_mm'"),
    "wrong version": (HEAD.replace("version = 1", "version = 7"), "version 7 is not supported"),
    "no format": ("version = 1\n", "needs format"),
    "not TOML": (HEAD + "[[classes.transfusion_bag.parts]\n", "not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_spec_is_one_line_exit_2_and_nothing_written(case, tiny_capture, tmp_path):
    text, message = BAD[case]
    with pytest.raises(MonitorgenError, match=None) as e:  # parsed against the capture's taxonomy, or checked later
        check_spec(parse_spec(text, "spec.toml"), default_taxonomy())
    assert message in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(MonitorgenError, match=None) as e:
        parse_spec(text, "spec.toml", taxonomy=default_taxonomy())
    assert message in str(e.value) and "\n" not in str(e.value)
    path = tmp_path / "spec.toml"
    path.write_text(text)
    result = CliRunner().invoke(main, ["mask", str(tiny_capture), "--out", str(tmp_path / "ds"),
                                       "--parts", str(path), "--no-quality"])
    assert result.exit_code == 2, result.output
    last = result.output.strip().splitlines()[-1]
    assert last.startswith("Error: ") and message in last and "Traceback" not in result.output
    assert not (tmp_path / "ds").exists()


def test_a_missing_spec_file_is_one_line(tiny_capture, tmp_path):
    result = CliRunner().invoke(main, ["mask", str(tiny_capture), "--out", str(tmp_path / "ds"),
                                       "--parts", str(tmp_path / "nope.toml")])
    assert result.exit_code == 2 and "cannot read the part spec" in result.output
    assert not (tmp_path / "ds").exists()


def test_parts_at_one_priority_with_disjoint_cues_are_accepted():
    text = _part('alpha = [0.9, 1.0]', '[[classes.transfusion_bag.parts]]\npart = "center"\nalpha = [0.3, 0.6]\n')
    assert len(parse_spec(text)["transfusion_bag"]) == 2
    text = _part('colour = { hue = [100, 130] }', '[[classes.transfusion_bag.parts]]\npart = "center"\n'
                 'colour = { hue = [170, 190] }\n')
    assert len(parse_spec(text)["transfusion_bag"]) == 2


def test_the_cli_records_the_spec_and_an_empty_spec_leaves_parts_unlabelled(tiny_capture, tmp_path):
    """Round trip through `monitorgen mask --parts`: the default spec's file gives the default's labels
    byte for byte; a spec that lists no class labels every object and leaves every part 0."""
    default = tmp_path / "default.toml"
    default.write_text(spec_text("default"))
    empty = tmp_path / "none.toml"
    empty.write_text(HEAD)
    runs = {}
    for name, args in (("builtin", []), ("file", ["--parts", str(default)]), ("none", ["--parts", str(empty)])):
        out = tmp_path / name
        result = CliRunner().invoke(main, ["mask", str(tiny_capture), "--out", str(out), "--no-quality", *args])
        assert result.exit_code == 0, result.output
        runs[name] = read_json(out / "dataset.json")
    assert runs["file"]["part_spec"]["sha256"] == hashlib.sha256(default.read_bytes()).hexdigest()
    assert runs["builtin"]["part_spec"]["sha256"] == runs["file"]["part_spec"]["sha256"]
    assert runs["none"]["part_spec"]["name"] == "none"
    for im_b, im_f, im_n in zip(runs["builtin"]["images"], runs["file"]["images"], runs["none"]["images"]):
        b = (tmp_path / "builtin" / im_b["label"]).read_bytes()
        assert b == (tmp_path / "file" / im_f["label"]).read_bytes()
        lb = L.LabelMap.read(tmp_path / "builtin" / im_b["label"])
        ln = L.LabelMap.read(tmp_path / "none" / im_n["label"])
        assert np.array_equal(lb.semantic, ln.semantic) and np.array_equal(lb.instance, ln.instance)
        assert (ln.part == 0).all() and (lb.part[lb.semantic == L.TRANSFUSION_BAG] > 0).any()


# --- the priors on a synthetic object ----------------------------------------------------------------

IDS = {"transfusion_bag_seal": 1, "transfusion_bag_center": 2, "transfusion_bag_other": 3}


def _bag():
    """A 30 x 90 bag with an opaque block at each end and one in the middle, away from the outline."""
    h, w = 40, 100
    obj = np.zeros((h, w), bool)
    obj[5:35, 5:95] = True
    alpha = np.full((h, w), 0.4, np.float32)
    alpha[15:25, 5:15] = 0.97    # -x end, at the outline
    alpha[15:25, 85:95] = 0.95   # +x end, at the outline
    alpha[14:26, 40:60] = 0.99   # middle, inside (the most opaque)
    return obj, alpha


def test_end_prior_picks_the_region_at_its_end_of_the_box():
    obj, alpha = _bag()
    spec = parse_spec(_part('alpha = [0.9, 1.0]\nselect = "most_opaque"\nend = "+x"',
                            '[[classes.transfusion_bag.parts]]\npart = "other"\nrest = true\n'))["transfusion_bag"]
    zone = np.zeros_like(obj)
    zone[:, 75:] = True  # the box's +x end, as parts.end_zone projects it
    hsv = np.zeros(obj.shape + (3,), np.uint8)
    part = part_regions(hsv, alpha, obj, spec, IDS, min_area=5, priors={"transfusion_bag_seal": {"zone": zone}})
    assert (part[15:25, 85:95] == 1).all() and not (part[15:25, 5:15] == 1).any()
    # without the prior the most opaque region anywhere wins
    part = part_regions(hsv, alpha, obj, spec, IDS, min_area=5)
    assert (part[14:26, 40:60] == 1).all()


def test_outline_priors_touches_and_inside():
    obj, alpha = _bag()
    hsv = np.zeros(obj.shape + (3,), np.uint8)
    for outline, where in (("touches", (slice(15, 25), slice(5, 15))), ("inside", (slice(14, 26), slice(40, 60)))):
        spec = parse_spec(_part(f'alpha = [0.9, 1.0]\nselect = "most_opaque"\noutline = "{outline}"'))
        part = part_regions(hsv, alpha, obj, spec["transfusion_bag"], IDS, min_area=5)
        assert (part[where] == 1).all() and (part == 1).sum() == part[where].size
        assert (part[obj & (part != 1)] == 0).all()  # no rest part: the other pixels stay unlabelled


def test_colour_planes_blue_and_black_are_the_frames_not_the_own_colour():
    obj, alpha = _bag()
    own = np.zeros(obj.shape + (3,), np.uint8)
    blue = np.zeros_like(own)
    blue[10:30, 30:70] = (175, 200, 200)  # red in the blue frame only (hue 175)
    spec = parse_spec(_part('colour = { space = "blue", hue = [170, 190], saturation = [100, 255] }'))
    part = part_regions({"own": own, "blue": blue}, alpha, obj, spec["transfusion_bag"], IDS, min_area=5)
    assert (part[10:30, 30:70] == 1).all() and (part == 1).sum() == 20 * 40
    spec = parse_spec(_part('colour = { space = "own", hue = [170, 190], saturation = [100, 255] }'))
    part = part_regions({"own": own, "blue": blue}, alpha, obj, spec["transfusion_bag"], IDS, min_area=5)
    assert not (part == 1).any()


def test_frame_edge_counts_as_outline_only_when_the_spec_says_so_or_has_a_key():
    # An object cut by the frame's left edge; its only opaque region touches that edge, not the object's
    # own outline.
    h, w = 40, 60
    obj = np.zeros((h, w), bool)
    obj[5:35, 0:50] = True
    alpha = np.full((h, w), 0.4, np.float32)
    alpha[15:25, 0:8] = 0.97
    hsv = np.zeros(obj.shape + (3,), np.uint8)
    for flag, claimed in (("", False), ("\nframe_edge_outline = true", True)):
        spec = parse_spec(_part('alpha = [0.9, 1.0]\nselect = "most_opaque"\noutline = "touches"' + flag))
        part = part_regions(hsv, alpha, obj, spec["transfusion_bag"], IDS, min_area=5)
        assert (part[15:25, 0:8] == 1).all() == claimed


def test_end_prior_needs_most_of_the_region_in_its_zone():
    obj, alpha = _bag()
    hsv = np.zeros(obj.shape + (3,), np.uint8)
    spec = parse_spec(_part('alpha = [0.9, 1.0]\nselect = "most_opaque"\nend = "+x"'))["transfusion_bag"]
    zone = np.zeros_like(obj)
    zone[:, 55:] = True  # a quarter of the middle block, all of the +x block
    part = part_regions(hsv, alpha, obj, spec, IDS, min_area=5, priors={"transfusion_bag_seal": {"zone": zone}})
    assert (part[15:25, 85:95] == 1).all() and not (part[14:26, 40:60] == 1).any()
