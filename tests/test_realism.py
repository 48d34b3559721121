"""Behaviour of monitorgen.realism: screen appearance, camera noise/exposure/blur/JPEG, settings."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from monitorgen.errors import MonitorgenError
from monitorgen.realism import (
    CameraSettings,
    RealismConfig,
    apply_camera,
    apply_screen_appearance,
    decode_srgb,
    encode_srgb,
    linear_to_srgb,
    sample_camera_settings,
    srgb_to_linear,
    standard_normal,
)

IDENTITY = CameraSettings.identity()


def _image(seed: int = 0, size: int = 48) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (size, size, 3), dtype=np.uint8)


def _flat(value: int, size: int = 96) -> np.ndarray:
    return np.full((size, size, 3), value, np.uint8)


def test_srgb_curves_are_inverse_and_the_tables_round_trip_every_value():
    x = np.linspace(0, 1, 101)
    assert np.allclose(linear_to_srgb(srgb_to_linear(x)), x, atol=1e-9)
    every = np.stack(np.meshgrid(np.arange(256), np.arange(3), indexing="ij"), -1)[..., 0].astype(np.uint8)
    every = np.repeat(every[None, :, :1], 3, axis=2)  # 1 x 256 x 3: all 8-bit values in each channel
    assert np.array_equal(encode_srgb(decode_srgb(every)), every)


def test_identity_settings_leave_images_unchanged_and_draw_nothing():
    img = _image()
    rng = np.random.default_rng(1)
    state = rng.bit_generator.state
    assert np.array_equal(apply_camera(img, IDENTITY, rng), img)
    assert np.array_equal(apply_screen_appearance(img, IDENTITY), img)
    assert rng.bit_generator.state == state


def test_the_full_linear_light_path_is_lossless_without_effects():
    """Exposure a hair above 1 forces decode -> gain -> encode; without noise the bytes come back."""
    img = _image(2)
    settings = dataclasses.replace(IDENTITY, exposure=1.0 + 1e-7)
    assert np.array_equal(apply_camera(img, settings, np.random.default_rng(0)), img)


def test_disabled_config_gives_identity_settings():
    settings = sample_camera_settings(RealismConfig(enabled=False), np.random.default_rng(0))
    assert settings == IDENTITY and settings.screen_emission == 1.0 and settings.jpeg_quality is None


def test_sampled_settings_lie_in_their_ranges_and_are_seeded():
    cfg = RealismConfig()
    draws = [sample_camera_settings(cfg, np.random.default_rng(s)) for s in range(200)]
    assert sample_camera_settings(cfg, np.random.default_rng(3)) == draws[3]
    assert draws[0] != draws[1]
    for d in draws:
        for name in ("exposure", "shot_noise", "read_noise", "blur_sigma", "saturation", "black_level",
                     "gradient_strength", "screen_emission"):
            lo, hi = getattr(cfg, name)
            assert lo <= getattr(d, name) <= hi, name
        assert cfg.white_balance[0] <= d.wb_r <= cfg.white_balance[1] and d.wb_g == 1.0
        assert d.glare_strength == 0.0 or cfg.glare_strength[0] <= d.glare_strength <= cfg.glare_strength[1]
    jpeg_share = np.mean([d.jpeg_quality is not None for d in draws])
    glare_share = np.mean([d.glare_strength > 0 for d in draws])
    assert 0.18 < jpeg_share < 0.42 and 0.45 < glare_share < 0.75


def test_settings_json_is_plain_and_round_trips():
    settings = sample_camera_settings(RealismConfig(), np.random.default_rng(4))
    data = settings.to_json()
    assert all(type(v) in (float, int, type(None)) for v in data.values())
    assert CameraSettings.from_json(data) == settings
    with pytest.raises(MonitorgenError):
        CameraSettings.from_json({"exposure": 1.0})


def test_bad_config_ranges_are_rejected():
    with pytest.raises(MonitorgenError, match="exposure"):
        RealismConfig(exposure=(1.2, 0.8))
    with pytest.raises(MonitorgenError, match="jpeg_probability"):
        RealismConfig(jpeg_probability=1.5)


def test_table_normals_are_standard():
    n = standard_normal(np.random.default_rng(0), (400_000,))
    assert n.dtype == np.float32
    assert abs(float(n.mean())) < 0.01 and abs(float(n.std()) - 1) < 0.01
    assert abs(float(np.mean(np.abs(n) > 1.96)) - 0.05) < 0.004  # Gaussian tails, not uniform ones


def _noisy_linear_stats(value: int, exposure: float, shot: float, read: float, seed: int):
    settings = dataclasses.replace(IDENTITY, exposure=exposure, shot_noise=shot, read_noise=read)
    out = apply_camera(_flat(value, 128), settings, np.random.default_rng(seed))
    lin = decode_srgb(out).astype(np.float64)
    return lin.mean(), lin.var()


def test_noise_follows_the_poisson_gaussian_model():
    """Measured variance against mean on flat images fits var = a * mean + b^2 with the settings' a, b."""
    a, b = 0.003, 0.005
    means, variances = zip(*(_noisy_linear_stats(v, 1.0, a, b, v) for v in (40, 80, 120, 160, 200)))
    slope, intercept = np.polyfit(means, variances, 1)
    assert slope == pytest.approx(a, rel=0.15)
    assert intercept == pytest.approx(b * b, abs=1.5e-5)


def test_noise_grows_with_exposure():
    stats = [_noisy_linear_stats(90, e, 0.003, 0.002, 1) for e in (0.5, 1.0, 1.6)]
    means, variances = zip(*stats)
    assert means[0] < means[1] < means[2]
    assert variances[0] < variances[1] < variances[2]
    # with shot noise dominant, variance scales about linearly with the signal
    assert variances[2] / variances[0] == pytest.approx(means[2] / means[0], rel=0.25)


def test_same_rng_same_frame_other_rng_other_noise():
    settings = sample_camera_settings(RealismConfig(), np.random.default_rng(8))
    img = _image(3)
    a = apply_camera(img, settings, np.random.default_rng(100))
    b = apply_camera(img, settings, np.random.default_rng(100))
    c = apply_camera(img, settings, np.random.default_rng(101))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_exposure_and_white_balance_shift_colour():
    grey = _flat(120, 32)
    warm = dataclasses.replace(IDENTITY, wb_r=1.1, wb_b=0.9)
    out = apply_camera(grey, warm, np.random.default_rng(0)).reshape(-1, 3).mean(0)
    assert out[0] > 120 > out[2] and abs(out[1] - 120) < 1
    dark = apply_camera(grey, dataclasses.replace(IDENTITY, exposure=0.7), np.random.default_rng(0))
    assert dark.mean() < 110


def test_blur_softens_edges():
    img = np.zeros((32, 32, 3), np.uint8)
    img[:, 16:] = 255
    out = apply_camera(img, dataclasses.replace(IDENTITY, blur_sigma=1.0), np.random.default_rng(0))
    assert 0 < out[0, 15, 0] < 255 and out[0, 0, 0] == 0 and out[0, 31, 0] == 255


def test_jpeg_path_gives_a_close_valid_image():
    img = np.repeat(np.linspace(0, 255, 64).astype(np.uint8)[None, :, None], 64, axis=0).repeat(3, axis=2)
    img[..., 2] = 255 - img[..., 2]
    out = apply_camera(img, dataclasses.replace(IDENTITY, jpeg_quality=70), np.random.default_rng(0))
    assert out.shape == img.shape and out.dtype == np.uint8
    diff = np.abs(out.astype(int) - img.astype(int))
    assert 0 < diff.mean() < 6
    # colours keep their channels (RGB in, RGB out): the red ramp rises left to right, the blue one falls
    assert out[:, :8, 0].mean() < 40 < 215 < out[:, -8:, 0].mean()
    assert out[:, :8, 2].mean() > 215 > 40 > out[:, -8:, 2].mean()


def test_black_screen_is_lifted_and_blue_is_desaturated_when_enabled():
    cfg = RealismConfig()
    for s in range(10):
        settings = sample_camera_settings(cfg, np.random.default_rng(s))
        black = apply_screen_appearance(_flat(0, 32), settings)
        assert black.min() > 0  # backlight bleed: never pure black
        blue = apply_screen_appearance(np.tile(np.array([0, 0, 255], np.uint8), (32, 32, 1)), settings)
        assert blue[..., :2].min() > 0 and blue[..., 2].mean() < 255


def test_glare_raises_brightness_near_its_centre():
    settings = dataclasses.replace(IDENTITY, glare_u=0.25, glare_v=0.75, glare_radius=0.1, glare_strength=0.3)
    out = apply_screen_appearance(_flat(20, 64), settings).astype(int)
    centre, far = out[48, 16].mean(), out[10, 54].mean()
    assert centre > far + 40 and far <= 21
    y, x = np.unravel_index(out[..., 1].argmax(), out.shape[:2])
    assert abs(y - 48) <= 2 and abs(x - 16) <= 2


def test_gradient_darkens_the_screen_toward_its_direction():
    settings = dataclasses.replace(IDENTITY, gradient_angle=0.0, gradient_strength=0.25)  # darker toward +u
    out = apply_screen_appearance(_flat(200, 64), settings).astype(float)
    left, right = out[:, :8].mean(), out[:, -8:].mean()
    assert left > right + 10
    assert np.allclose(out[:, :8], out[:, :8].mean(axis=0), atol=1)  # constant along v


def test_inputs_must_be_rgb_uint8():
    with pytest.raises(ValueError):
        apply_camera(np.zeros((8, 8), np.uint8), IDENTITY, np.random.default_rng(0))
    with pytest.raises(ValueError):
        apply_screen_appearance(np.zeros((8, 8, 3), np.float32), IDENTITY)


def test_example_sheet_command_writes_an_image(tmp_path):
    from monitorgen.io import read_image
    from monitorgen.realism import _main

    out = tmp_path / "realism.png"
    assert _main(["--out", str(out), "--poses", "2"]) == 0
    assert read_image(out).shape == (2 * (320 + 22), 3 * 320, 3)
