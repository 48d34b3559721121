"""Step 8's closing fills a part's specks and never joins two regions (``monitorgen.mask.closing``).

A real MuJoCo render: make train's scene, seed 0's pose 24 (camera realism on), rendered at 240 px. Its
second transfusion bag's centre chamber reads as opaque as the seal (alpha >= 0.9) and its nozzle ends a
few pixels short of it. A plain closing whose kernel spans that gap welded nozzle, cap and chamber into one
region that met the seal's priors (it reaches the outline, a tenth of it is the cap's blue): at 480 px the
default 5 x 5 kernel did (seal IoU 0.16 on that bag, make train's 480 px capture 0.80 in all), at 320 px its
3 x 3 did not. Here at 240 px the kernels the default has at 480 and 640 px span the gap the same way.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from monitorgen import labels as L
from monitorgen.geometry import Camera
from monitorgen.io import read_image, read_json
from monitorgen.mask.closing import close_regions_apart
from monitorgen.mask.config import MaskConfig
from monitorgen.mask.pipeline import mask_pose
from monitorgen.mask.placed import PlacedObject

from conftest import make_tiny_capture

SIZE = 240
DISC5 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))


def _blobs() -> np.ndarray:
    """Two 20 x 20 squares 3 px apart, the left one with a speck hole and a 1-px notch in its edge."""
    m = np.zeros((40, 60), bool)
    m[10:30, 10:30] = True
    m[10:30, 33:53] = True
    m[18, 20] = False
    m[15, 10] = False
    return m


def test_a_closing_fills_specks_and_notches_but_keeps_two_regions_apart():
    m = _blobs()
    plain = cv2.morphologyEx(m.view(np.uint8), cv2.MORPH_CLOSE, DISC5).astype(bool)
    assert cv2.connectedComponents(plain.view(np.uint8), connectivity=8)[0] - 1 == 1  # a plain closing welds
    out = close_regions_apart(m, DISC5, min_area=20)
    n, comp = cv2.connectedComponents(out.view(np.uint8), connectivity=8)
    assert n - 1 == 2
    assert out[18, 20] and out[15, 10]  # the speck and the notch filled
    assert out[m].all() and not out[:, 31].any()  # every candidate kept, the gap split down its middle
    # a region below min_area is a speck: it may join (the plain closing's answer)
    small = m.copy()
    small[10:30, 33:53] = False
    small[19, 33] = True
    assert np.array_equal(close_regions_apart(small, DISC5, min_area=20),
                          cv2.morphologyEx(small.view(np.uint8), cv2.MORPH_CLOSE, DISC5).astype(bool))
    assert close_regions_apart(m, None, 20) is m


def test_regions_joined_through_a_chain_of_specks_stay_apart():
    m = np.zeros((30, 60), bool)
    m[5:25, 5:25] = True
    m[5:25, 36:56] = True
    m[13:16, 27:30] = m[13:16, 32:35] = True  # two specks of 9 px, stepping stones across the 11 px gap
    plain = cv2.morphologyEx(m.view(np.uint8), cv2.MORPH_CLOSE, DISC5).astype(bool)
    assert cv2.connectedComponents(plain.view(np.uint8), connectivity=8)[0] - 1 == 1
    out = close_regions_apart(m, DISC5, min_area=20)
    n, comp = cv2.connectedComponents(out.view(np.uint8), connectivity=8)
    assert comp[10, 10] != comp[10, 40] and comp[10, 10] > 0 and comp[10, 40] > 0


@pytest.fixture(scope="module")
def bag_pose(tmp_path_factory):
    out = make_tiny_capture(tmp_path_factory.mktemp("seal") / "cap", clean=False, poses=40, textures=1,
                            size=SIZE, seed=0, shard=(24, 40))
    p = read_json(out / "manifest.json")["poses"][0]
    return (read_image(out / p["blue"]), read_image(out / p["black"]), L.LabelMap.read(out / p["ground_truth"]),
            [PlacedObject.from_manifest(o) for o in p["objects"]], Camera.from_manifest(p["camera"]))


def _ious(bag_pose, cfg: MaskConfig, instance: int) -> tuple[float, float]:
    blue, black, gt, placed, camera = bag_pose
    lab = mask_pose(blue, black, placed, camera, cfg, np.random.default_rng(0)).labels
    out = []
    for part in (L.SEAL, L.CENTER):
        g = (gt.part == part) & (gt.instance == instance)
        q = (lab.part == part) & (lab.instance == instance)
        out.append(float((g & q).sum() / max(1, (g | q).sum())))
    return out[0], out[1]


@pytest.mark.parametrize("at", [480, 640])
def test_the_seal_stays_off_an_opaque_chamber_at_the_kernel_of_every_size(bag_pose, at):
    blue, black, gt, placed, _ = bag_pose
    bag = next(o.instance for o in placed if o.class_id == L.TRANSFUSION_BAG and
               ((gt.part == L.SEAL) & (gt.instance == o.instance)).sum() > 200)
    kernel = MaskConfig().scaled(at, at).part_close_kernel  # 5 at 480 px, 7 at 640
    # the same kernel in pixels at 240 px (the config's sizes are for 480 px, scaled with the image)
    cfg = replace(MaskConfig(), part_close_kernel=kernel * 480 // SIZE)
    assert cfg.scaled(SIZE, SIZE).part_close_kernel == kernel
    seal, centre = _ious(bag_pose, cfg, bag)
    # measured: seal 0.950, centre 0.938 at both (a plain closing: seal 0.16, centre 0)
    assert seal >= 0.9 and centre >= 0.85
    # and no worse than the default's 3 x 3 at this size (measured: seal 0.950, centre 0.935)
    seal_3, centre_3 = _ious(bag_pose, MaskConfig(), bag)
    assert seal >= seal_3 - 0.02 and centre >= centre_3 - 0.02
