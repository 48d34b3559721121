"""Each mask step on synthetic images with known answers (real OpenCV, no renderer)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mask_synthetic import Scene, Shape, render
from monitorgen.mask import steps
from monitorgen.mask.config import MaskConfig
from monitorgen.mask.opacity import _masked_median_levels, area_mean, channel_max, masked_median_u8, opacity, own_colour
from monitorgen.mask.parts import grow_to_half_opacity, part_regions
from monitorgen.mask.screen import screen_level
from monitorgen.mask.spec import PartSpec


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


# --- step 1 ---------------------------------------------------------------------------------------------


def test_close_channels_removes_a_dark_speck_in_one_channel_only():
    img = np.full((20, 20, 3), (10, 200, 120), np.uint8)
    img[5, 5, 1] = 0  # a lost pixel in green
    img[12:16, 12:16, 2] = 30  # a 4 x 4 dark square in blue: wider than the kernel, stays
    out = steps.close_channels(img, 3)
    assert out[5, 5, 1] == 200
    assert (out[..., 0] == 10).all()
    assert (out[12:16, 12:16, 2] == 30).all() and out[11, 11, 2] == 120


def test_close_channels_kernel_one_is_identity():
    img = _rng().integers(0, 256, (8, 9, 3), dtype=np.uint8)
    assert np.array_equal(steps.close_channels(img, 1), img)


# --- step 2 ---------------------------------------------------------------------------------------------


def _three_colour_image(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    colours = np.array([[10, 20, 230], [200, 180, 40], [120, 120, 120]], np.uint8)
    truth = np.zeros((60, 60), np.int64)
    truth[:, 20:40] = 1
    truth[:, 40:] = 2
    img = colours[truth].astype(np.int16) + rng.integers(-3, 4, (60, 60, 3))
    return np.clip(img, 0, 255).astype(np.uint8), truth


@pytest.mark.parametrize("method", ["kmeans", "histogram"])
def test_quantise_finds_the_three_colours(method):
    img, truth = _three_colour_image(_rng(1))
    q = steps.quantise_colours(img, 3, _rng(2), method=method)
    # Each true region is one cluster, and different regions are different clusters.
    per_region = [np.unique(q.labels[truth == t]) for t in range(3)]
    assert all(len(p) == 1 for p in per_region)
    assert len({int(p[0]) for p in per_region}) == 3
    for t, colour in enumerate(([10, 20, 230], [200, 180, 40], [120, 120, 120])):
        assert np.abs(q.centres[per_region[t][0]] - colour).max() < 2.0
    assert q.image().shape == img.shape


def test_histogram_quantiser_gives_the_kmeans_labels_on_a_real_pair():
    scene = Scene(height=80, width=80, noise=3.0, gradient=0.2,
                  shapes=[Shape("ellipse", (30, 40), (18, 10), 20, 0.25, (230, 225, 215)),
                          Shape("rect", (60, 25), (8, 12), 10, 0.6, (200, 150, 90))])
    blue, _, _, _ = render(scene, _rng(3))
    a = steps.quantise_colours(blue, 6, _rng(4), method="kmeans")
    b = steps.quantise_colours(blue, 6, _rng(4), method="histogram")
    # A noisy blue gradient has no natural cluster borders, so a few pixels near a border flip ...
    assert steps.label_agreement(a, b) > 0.9
    # ... but the segmentation that the quantisation serves is the same.
    screen = dict(hue=(100, 140), saturation=(150, 255), value=(100, 255))
    assert (steps.hsv_segment(a, **screen) == steps.hsv_segment(b, **screen)).mean() > 0.999


def test_quantisers_are_deterministic_in_the_seed():
    img, _ = _three_colour_image(_rng(5))
    for method in ("kmeans", "histogram"):
        q1 = steps.quantise_colours(img, 4, _rng(7), method=method)
        q2 = steps.quantise_colours(img, 4, _rng(7), method=method)
        assert np.array_equal(q1.labels, q2.labels) and np.array_equal(q1.centres, q2.centres)


# --- step 3 ---------------------------------------------------------------------------------------------


def test_hsv_segment_on_pixels_and_on_clusters_agree():
    img, truth = _three_colour_image(_rng(8))
    blue_range = dict(hue=(100, 140), saturation=(150, 255), value=(100, 255))
    direct = steps.hsv_segment(img, **blue_range)
    assert np.array_equal(direct, truth == 0)
    q = steps.quantise_colours(img, 3, _rng(9))
    assert np.array_equal(steps.hsv_segment(q, **blue_range), truth == 0)


def test_hsv_hue_range_wraps_past_180():
    hsv = np.array([[[175, 200, 200], [3, 200, 200], [90, 200, 200]]], np.uint8)
    got = steps.in_hsv_range(hsv, (170, 10), (0, 255), (0, 255))
    assert got.tolist() == [[True, True, False]]


def test_outer_contours_filled_closes_holes_and_drops_specks():
    mask = np.zeros((50, 50), np.uint8)
    cv2.circle(mask, (20, 25), 12, 1, -1)
    cv2.circle(mask, (20, 25), 5, 0, -1)  # a hole
    mask[45, 45] = 1  # a one-pixel speck
    filled, contours = steps.outer_contours_filled(mask.astype(bool), min_area=10)
    disc = np.zeros_like(mask)
    cv2.circle(disc, (20, 25), 12, 1, -1)
    assert np.array_equal(filled, disc.astype(bool))
    assert len(contours) == 1 and not filled[45, 45]


# --- step 4 / 5 -----------------------------------------------------------------------------------------


def test_object_masks_one_region_per_separate_object():
    filled = np.zeros((40, 60), bool)
    filled[5:15, 5:20] = True
    filled[25:35, 30:55] = True
    filled[2, 58] = True  # too small
    comp, n = steps.object_masks(filled, min_area=5)
    assert n == 2
    assert set(np.unique(comp[5:15, 5:20])) == {1} and set(np.unique(comp[25:35, 30:55])) == {2}
    assert comp[2, 58] == 0


def test_apply_mask_keeps_only_the_masked_pixels():
    img = _rng().integers(1, 256, (10, 10, 3), dtype=np.uint8)
    mask = np.zeros((10, 10), bool)
    mask[2:5, 3:7] = True
    out = steps.apply_mask(img, mask)
    assert np.array_equal(out[mask], img[mask]) and (out[~mask] == 0).all()


# --- step 7 ---------------------------------------------------------------------------------------------


def test_outline_contours_trace_every_boundary_pixel_and_refill():
    mask = np.zeros((30, 30), bool)
    mask[5:20, 8:25] = True
    contours = steps.outline_contours(mask)
    assert len(contours) == 1
    x, y, w, h = cv2.boundingRect(contours[0])
    assert (x, y, w, h) == (8, 5, 17, 15)
    assert len(contours[0]) == 2 * (17 - 1) + 2 * (15 - 1)  # CHAIN_APPROX_NONE keeps every pixel
    assert np.array_equal(steps.fill_contours(mask.shape, contours), mask)


# --- opacity --------------------------------------------------------------------------------------------


def test_opacity_recovers_the_true_alpha_and_cancels_glare():
    # The screen's blue is kept below 255 - glare: where a sum clips, no pair can recover it.
    scene = Scene(height=64, width=64, screen_blue=180.0, glare=60.0, black_level=12.0,
                  shapes=[Shape("ellipse", (30, 30), (20, 14), 0, 0.3, (240, 230, 200))])
    blue, black, alpha, truth = render(scene, _rng(10))
    got = opacity(blue, black, 180.0)
    inside = truth[0] & (cv2.erode(truth[0].astype(np.uint8), np.ones((3, 3))) > 0)
    assert np.abs(got[inside] - 0.3).max() < 0.01
    # The glare spot (light in the black frame where no object is) has no opacity.
    assert got[alpha == 0].max() < 0.01
    assert black[alpha == 0].max() > 12 + 40  # the glare really is there


def test_screen_level_follows_a_gradient_so_opacity_stays_flat():
    scene = Scene(height=64, width=64, screen_blue=230.0, gradient=0.35,
                  shapes=[Shape("ellipse", (32, 32), (12, 9), 0, 0.25, (230, 230, 230))])
    blue, black, _, truth = render(scene, _rng(11))
    background = ~cv2.dilate(truth[0].astype(np.uint8), np.ones((5, 5))).astype(bool)
    fixed = opacity(blue, black, 255.0)
    level = screen_level(blue, black, background, sigma=8.0, downsample=2)
    est = opacity(blue, black, level)
    # With the ideal-monitor formula the dim right side looks opaque; the estimated level removes that.
    assert fixed[background][:].max() > 0.35
    assert est[background].max() < 0.06
    inside = cv2.erode(truth[0].astype(np.uint8), np.ones((3, 3))).astype(bool)
    assert np.abs(est[inside] - 0.25).max() < 0.05


def _film_under_glare(h: int = 128, w: int = 128):
    """A pair whose screen level sinks smoothly under a glare spot (the blue channel clips there), with a
    nearly clear film (opacity ramping 0.02 -> 0.12 across it, soft edges) lying under the spot."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    spot = np.exp(-((yy - 64) ** 2 + (xx - 64) ** 2) / (2 * 30.0 ** 2))
    light = 20 + 40 * spot  # the glare in the black frame
    level = 200 * (1 - 0.15 * spot)
    rect = np.zeros((h, w), bool)
    rect[40:88, 34:94] = True
    film = np.zeros((h, w), np.float32)
    film[rect] = np.broadcast_to(np.linspace(0.02, 0.12, 60, dtype=np.float32), (48, 60)).ravel()
    film = cv2.GaussianBlur(film, (0, 0), 1.5)
    black = np.repeat(np.clip(np.rint(light), 0, 255).astype(np.uint8)[..., None], 3, axis=2)
    blue = black.copy()
    blue[..., 2] = np.clip(np.rint(light + level * (1 - film)), 0, 255).astype(np.uint8)
    seed = (yy - 64) ** 2 + (xx - 64) ** 2 > 50 ** 2  # the HSV screen: the glare washed the rest out
    return blue, black, rect, seed


def test_screen_level_growth_kept_out_of_a_footprint_spares_a_clear_film_under_glare():
    blue, black, rect, seed = _film_under_glare()
    inner = np.zeros_like(rect)
    inner[44:84, 38:90] = True
    around = ~cv2.dilate(rect.view(np.uint8), np.ones((9, 9), np.uint8)).view(bool)
    kw = dict(sigma=8.0, iterations=12, reject=0.05, return_background=True)
    level, grown = screen_level(blue, black, seed, **kw)
    free = opacity(blue, black, level)
    # Ring by ring the growth takes the film for screen: the level sinks to the film's own.
    assert grown[inner].mean() > 0.5
    assert np.median(free[inner]) < 0.035  # the film's median opacity is 0.07
    level, grown = screen_level(blue, black, seed, keep_out=rect, **kw)
    kept = opacity(blue, black, level)
    assert not grown[rect].any()
    assert np.median(kept[inner]) > 0.06
    # Outside the footprint the growth still follows the glare: the screen there stays clear.
    assert grown[around].all()
    assert kept[around].max() < 0.03


def test_own_colour_unpremultiplies():
    black = np.array([[[70, 50, 30], [10, 10, 10]]], np.uint8)
    alpha = np.array([[0.5, 0.0]], np.float32)
    got = own_colour(black, alpha, black_level=10.0)
    # 70 = 0.5 F + 0.5 * 10  =>  F = 130 (the screen's light behind the object is dimmed by 1 - a).
    assert got[0, 0].tolist() == [130, 90, 50]


# --- step 8 ---------------------------------------------------------------------------------------------


def test_part_regions_seal_by_opacity_at_the_outline_then_centre_by_colour_then_the_rest():
    h, w = 40, 90
    obj = np.zeros((h, w), bool)
    obj[10:30, 10:70] = True  # the welded rim
    obj[11:29, 70:78] = True  # a port film at the right end, wider than the nozzle by 6 px a side
    obj[17:23, 78:88] = True  # the cap sticks out of it
    hsv = np.zeros((h, w, 3), np.uint8)
    hsv[..., :] = (0, 10, 200)  # milky white everywhere
    hsv[13:27, 35:55] = (18, 150, 160)  # a light-brown central chamber
    alpha = np.full((h, w), 0.5, np.float32)
    alpha[11:29, 70:78] = 0.77
    alpha[12:28, 36:54] = 0.9  # the central chamber's fluid
    alpha[12:28, 34:36] = alpha[12:28, 54:56] = 0.7  # its foil margin, more opaque than the rim
    alpha[13:27, 14:30] = 0.985  # an opaque milky chamber, inside the rim
    seal = np.zeros((h, w), bool)
    seal[17:23, 72:88] = True  # nozzle under the port film, and the cap
    alpha[seal] = 0.995
    hsv[17:23, 80:88] = (115, 180, 200)  # the cap is saturated blue (the key that tells it from a chamber)
    ranges = MaskConfig().parts["transfusion_bag"]
    ids = {"transfusion_bag_seal": 1, "transfusion_bag_center": 2, "transfusion_bag_other": 3}
    # An image scale at which the centre's metric foil margin is one pixel.
    scale = 1.0 / ranges[1].grow_mm
    part = part_regions(hsv, alpha, obj, ranges, ids, min_area=5, px_per_mm=scale)
    assert (part[seal] == 1).all()
    # The seal grows to its half-opacity line, never beyond its growth budget. (Known limit, see
    # docs/mask.md: film pixels next to the bare rim, within that budget, can pass the line too.)
    grow = ranges[0].grow_px
    budget = cv2.dilate(seal.astype(np.uint8), np.ones((2 * grow + 1, 2 * grow + 1), np.uint8)).astype(bool)
    assert not ((part == 1) & ~budget).any()
    assert (part[12:28, 34:56] == 2).all() and (part == 2).sum() == 16 * 22  # grown over the foil margin
    assert (part[13:27, 14:30] == 3).all()  # opaque, but not the seal
    assert (part[~obj] == 0).all() and (part[obj] > 0).all()
    # Without its blue cap (out of frame) an opaque region is no seal.
    hsv[17:23, 80:88] = (0, 10, 200)
    assert not (part_regions(hsv, alpha, obj, ranges, ids, min_area=5, px_per_mm=scale) == 1).any()


def test_grow_to_half_opacity_stops_at_the_half_level():
    region = np.zeros((7, 7), bool)
    region[:, 4:] = True
    for edge, joins in ((0.55, True), (0.45, False)):
        alpha = np.array([[0.0, 0.0, 0.0, edge, 1.0, 1.0, 1.0]], np.float32).repeat(7, 0)
        got = grow_to_half_opacity(region, alpha, np.ones_like(region), 3)
        assert got[3].tolist() == [False, False, False, joins, True, True, True]


def test_grow_to_half_opacity_reaches_the_outline_through_a_blurred_ramp():
    # An opaque part at the object's outline, its edge blurred over three pixels: the ramp's inner pixel
    # (0.6) lies above the half line against the screen beyond (0.475) but below it against the ramp's
    # own outer pixel (0.3), which a window of the object alone would take for "beyond".
    alpha = np.array([[0.0, 0.0, 0.3, 0.6, 0.95, 0.95, 0.95, 0.95]], np.float32).repeat(7, 0)
    obj = alpha > 0.1
    region = alpha >= 0.9
    got = grow_to_half_opacity(region, alpha, obj, 3)
    assert got[3].tolist() == [False, False, False, True, True, True, True, True]
    # Far from the outline, an opaque part over a film still stops at its half line against the film.
    film = np.array([[0.4] * 6 + [0.55, 0.75, 1.0, 1.0, 1.0]], np.float32).repeat(9, 0)
    inside = np.ones(film.shape, bool)
    got = grow_to_half_opacity(film >= 0.9, film, inside, 3)
    assert got[4].tolist() == [False] * 7 + [True] * 4


def test_part_regions_drops_small_matches_to_the_fallback():
    obj = np.ones((20, 20), bool)
    hsv = np.zeros((20, 20, 3), np.uint8)
    alpha = np.full((20, 20), 0.2, np.float32)
    alpha[3, 3] = 0.95  # a single noisy pixel is no seal
    ranges = (PartSpec("transfusion_bag_seal", alpha=(0.55, 1.0)), PartSpec("transfusion_bag_other", rest=True))
    part = part_regions(hsv, alpha, obj, ranges, {"transfusion_bag_seal": 1, "transfusion_bag_other": 3},
                              min_area=4)
    assert (part == 3).all()


# --- the fast paths give the plain answers -----------------------------------------------------------


def test_in_hsv_range_fast_path_matches_plain_comparisons():
    hsv = _rng(11).integers(0, 256, (31, 37, 3), dtype=np.uint8)
    hsv[..., 0] %= 181
    h, s, v = (hsv[..., i].astype(int) for i in range(3))
    for hue, sat, val in [((100, 140), (60, 255), (40, 200)), ((170, 10), (0, 255), (0, 255)), ((4, 30), (61, 61), (0, 255))]:
        lo, hi = hue
        hue_ok = (h >= lo) & (h <= hi) if lo <= hi else (h >= lo) | (h <= hi)
        want = hue_ok & (s >= sat[0]) & (s <= sat[1]) & (v >= val[0]) & (v <= val[1])
        got = steps.in_hsv_range(hsv, hue, sat, val)
        assert got.dtype == bool and np.array_equal(got, want)
        assert np.array_equal(~got, ~want)  # a true bool array (0/1), not OpenCV's 0/255 viewed as bool


def test_kmeans_plus_plus_draws_what_generator_choice_draws():
    samples = _rng(12).integers(0, 256, (500, 3)).astype(np.float64)

    def reference(rng):  # the textbook loop with rng.choice
        centres = [samples[rng.integers(len(samples))]]
        d2 = ((samples - centres[0]) ** 2).sum(1)
        for _ in range(5):
            centres.append(samples[rng.choice(len(samples), p=d2 / d2.sum())])
            d2 = np.minimum(d2, ((samples - centres[-1]) ** 2).sum(1))
        return np.asarray(centres)

    for seed in range(5):
        assert np.array_equal(steps.kmeans_plus_plus(samples, 6, _rng(seed)), reference(_rng(seed)))


def test_drop_small_and_relabel():
    mask = np.zeros((40, 50), bool)
    mask[2:12, 2:12] = True  # 100 px
    mask[20:23, 30:33] = True  # 9 px
    mask[30, 5] = True  # 1 px
    kept = steps.drop_small(mask, 10)
    assert kept[5, 5] and not kept[21, 31] and not kept[30, 5] and kept.sum() == 100
    assert np.array_equal(steps.drop_small(mask, 1), mask)
    comp = _rng(13).integers(0, 300, (20, 20))
    for table in (np.arange(300)[::-1] % 7, np.arange(300) * 3):  # 8-bit values (LUT) and wider ones
        small = comp % len(table) if len(table) <= 256 else comp
        assert np.array_equal(steps.relabel(small, table), table[small])
    table = (np.arange(256) * 7 % 256).astype(np.uint8)
    assert np.array_equal(steps.relabel(comp % 256, table), table[comp % 256])


def test_area_mean_is_the_block_mean():
    img = _rng(14).integers(-255, 256, (48, 64)).astype(np.float32)
    for k in (2, 4):
        want = img.reshape(48 // k, k, 64 // k, k).mean(axis=(1, 3))
        assert np.array_equal(area_mean(img, k), want)  # integer-valued input: bit-identical
    odd = _rng(15).random((30, 45)).astype(np.float32)
    assert np.allclose(area_mean(odd, 3), odd.reshape(10, 3, 15, 3).mean(axis=(1, 3)), atol=1e-6)


def test_histogram_medians_are_the_medians_and_channel_max_the_maximum():
    rng = _rng(16)
    for _ in range(20):
        mask = rng.random((23, 29)) < rng.uniform(0.05, 0.95)
        u8 = rng.integers(0, 256, (23, 29), dtype=np.uint8)
        levels = rng.integers(-255, 256, (23, 29)).astype(np.float32)
        assert masked_median_u8(u8, mask) == float(np.median(u8[mask]))
        assert _masked_median_levels(levels, mask) == float(np.median(levels[mask]))
    img = rng.integers(0, 256, (17, 19, 3), dtype=np.uint8)
    assert np.array_equal(channel_max(img), img.max(axis=2))


def test_large_contours_prefilter_keeps_exactly_the_measured_ones():
    rng = _rng(17)
    for _ in range(10):
        noise = cv2.GaussianBlur(rng.random((120, 130)).astype(np.float32), (0, 0), rng.uniform(0.3, 2))
        mask = (noise > rng.uniform(0.5, 0.6)).astype(np.uint8)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        for min_area in (2, 5, 20, 80):
            want = [c for c in contours if steps._filled_area(c) >= min_area]
            got = steps._large_contours(contours, min_area)
            assert len(got) == len(want) and all(a is b for a, b in zip(got, want))
