"""Camera and screen realism: what a real monitor and a real camera do to a clean render.

Owns: the ranges of every effect (:class:`RealismConfig`), the values drawn for one pose
(:class:`CameraSettings`, :func:`sample_camera_settings`), the screen's look applied to a texture before it is
uploaded (:func:`apply_screen_appearance`) and the camera applied to a rendered RGB frame
(:func:`apply_camera`). Pure numpy/OpenCV, seeded; it must not touch the scene, the renderer, the capture loop
or any ground truth (depth, segmentation and labels are never passed through here).

Why: a clean MuJoCo render of a perfectly saturated (0, 0, 255) screen and a perfectly black one makes the
blue/black segmentation trick of the paper's variant B too easy (object IoU 0.99+ untuned). A real monitor
is not uniform, not fully saturated and reflects the room; a real camera has noise, exposure and white
balance errors, blur and compression. Settings are drawn once per pose and shared by its blue, black and
textured frames (a real camera keeps its settings while the screen changes); the sensor noise is drawn
fresh for every frame, from the generator passed in.

Light is handled in linear light where it matters: 8-bit sRGB is decoded with the exact sRGB curve
(a 256-entry table), effects act on linear values, and the result is encoded back through a 16,384-entry
table (exact for every 8-bit value: identity settings return the input unchanged).

============================  ===========================  ==========================================================
effect (field of config)      default range                why
============================  ===========================  ==========================================================
screen saturation             0.80 - 0.97                  an LCD's blue primary is not pure: light leaks through the
(``saturation``)                                           red/green filters; mixes each colour toward its luminance
screen black level            0.002 - 0.012 linear         backlight bleed: a black screen is dark grey, about 7-28 in
(``black_level``)             (7 - 28 of 255 in sRGB)      8-bit sRGB; ``x -> b + (1 - b) x``
brightness gradient           strength 0 - 0.25,           backlight and viewing-angle non-uniformity: brightness falls
(``gradient_strength``)       any direction                linearly across the screen by up to 25 %
specular glare spot           p = 0.6; radius 0.05-0.25    a lamp reflected in the glass: a Gaussian blob added in linear
(``glare_*``)                 of the screen; 0.05 - 0.4    light (it is reflected, so it also shows on the black screen)
screen emission               0.80 - 0.95                  the renderer's emission of the screen material: below 1 the
(``screen_emission``)                                      scene's lights and shadows show faintly on the screen
exposure gain                 0.70 - 1.30                  auto-exposure error, about +-0.4 EV
(``exposure``)
white balance                 R and B gains 0.88 - 1.12    auto-white-balance error, relative to green
(``white_balance``)           (G = 1)
blur                          sigma 0 - 1.0 px             focus, motion and the lens; applied when sigma >= 0.3
(``blur_sigma``)
shot noise                    0.0005 - 0.004               Poisson photon noise, ``var = a * x`` in linear light (a full
(``shot_noise``)                                           scale of 250 - 2000 electrons)
read noise                    sigma 0.001 - 0.006 linear   the sensor's signal-independent Gaussian noise, ``+ b^2``
(``read_noise``)
JPEG                          p = 0.3; quality 60 - 95     a camera or a stream that compresses (blocking, ringing,
(``jpeg_*``)                                               chroma subsampling)
============================  ===========================  ==========================================================

Noise model (Poisson-Gaussian, Foi et al. 2008): ``y = x + sqrt(a x + b^2) n`` with ``n ~ N(0, 1)``, the usual
Gaussian approximation of Poisson photon counts; ``x`` is the linear signal after exposure and white balance,
clipped to the sensor's full scale 1. Normals come from a 65,536-entry table of standard-normal quantiles
indexed by uniform random 16-bit integers (exact to the table's resolution, tails to +-4.3 sigma), four
times faster than ``Generator.standard_normal`` and still drawn from the generator passed in.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
from dataclasses import dataclass
from pathlib import Path
from statistics import NormalDist
from typing import Any

import cv2
import numpy as np

from .errors import MonitorgenError
from .io import write_image
from .sheet import contact_sheet
from .textures import generate_texture

_F32 = np.float32
_ENCODE_LEVELS = 16384
_LUMA = np.array([0.2126, 0.7152, 0.0722], _F32)  # Rec. 709 / sRGB luminance of linear RGB


# ------------------------------------------------------------------------------------------------------
# sRGB transfer and fast normals
# ------------------------------------------------------------------------------------------------------


def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    """The sRGB decoding curve on values in [0, 1]."""
    x = np.asarray(x, np.float64)
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    """The sRGB encoding curve on values in [0, 1]."""
    x = np.clip(np.asarray(x, np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, x * 12.92, 1.055 * x ** (1 / 2.4) - 0.055)


@functools.lru_cache(maxsize=1)
def _decode_lut() -> np.ndarray:
    """uint8 sRGB -> float32 linear, as a 1 x 256 x 3 table for cv2.LUT."""
    lin = srgb_to_linear(np.arange(256) / 255.0).astype(_F32)
    return np.ascontiguousarray(np.repeat(lin[:, None], 3, axis=1)[None])


@functools.lru_cache(maxsize=1)
def _encode_lut() -> np.ndarray:
    """Linear value quantised to 16,384 levels -> uint8 sRGB (rounded)."""
    lin = np.arange(_ENCODE_LEVELS) / (_ENCODE_LEVELS - 1)
    return np.round(linear_to_srgb(lin) * 255.0).astype(np.uint8)


def decode_srgb(image: np.ndarray) -> np.ndarray:
    """uint8 sRGB H x W x 3 -> float32 linear light in [0, 1]."""
    return cv2.LUT(np.ascontiguousarray(image), _decode_lut())


def encode_srgb(linear: np.ndarray) -> np.ndarray:
    """float32 linear light (clipped to [0, 1]) -> uint8 sRGB. Overwrites nothing: ``linear`` is kept."""
    return _encode_inplace(linear.copy())


def _encode_inplace(linear: np.ndarray) -> np.ndarray:
    """:func:`encode_srgb` that scales and clips ``linear`` in place (saves two large temporaries)."""
    np.multiply(linear, _F32(_ENCODE_LEVELS - 1), out=linear)
    np.add(linear, _F32(0.5), out=linear)
    np.clip(linear, 0.0, _F32(_ENCODE_LEVELS - 1), out=linear)
    return np.take(_encode_lut(), linear.astype(np.uint16))


@functools.lru_cache(maxsize=1)
def _normal_table() -> np.ndarray:
    nd = NormalDist()
    q = np.array([nd.inv_cdf((k + 0.5) / 65536.0) for k in range(65536)], np.float64)
    q /= q.std()  # unit variance despite the truncated tails
    return q.astype(_F32)


def standard_normal(rng: np.random.Generator, shape: tuple[int, ...], out: np.ndarray | None = None) -> np.ndarray:
    """float32 standard normals drawn from ``rng`` through a 65,536-entry quantile table (see module doc)."""
    return np.take(_normal_table(), rng.integers(0, 65536, size=shape, dtype=np.uint16), out=out)


# ------------------------------------------------------------------------------------------------------
# configuration and per-pose settings
# ------------------------------------------------------------------------------------------------------

Range = tuple[float, float]


@dataclass(frozen=True)
class RealismConfig:
    """The range of every effect (see the module docstring's table for the why of each default).

    ``enabled=False`` (the CLI's ``--clean``) makes :func:`sample_camera_settings` return
    :meth:`CameraSettings.identity` without drawing from the generator. ``refraction`` (the CLI's
    ``--refraction``, off by default) bends the background seen through transparent objects
    (:mod:`monitorgen.refraction`); it draws nothing and holds with ``enabled`` off too.
    """

    enabled: bool = True
    refraction: bool = False
    # camera
    exposure: Range = (0.70, 1.30)
    white_balance: Range = (0.88, 1.12)
    shot_noise: Range = (0.0005, 0.004)
    read_noise: Range = (0.001, 0.006)
    blur_sigma: Range = (0.0, 1.0)
    jpeg_probability: float = 0.3
    jpeg_quality: tuple[int, int] = (60, 95)
    # screen
    saturation: Range = (0.80, 0.97)
    black_level: Range = (0.002, 0.012)
    gradient_strength: Range = (0.0, 0.25)
    glare_probability: float = 0.6
    glare_radius: Range = (0.05, 0.25)
    glare_strength: Range = (0.05, 0.4)
    screen_emission: Range = (0.80, 0.95)

    def __post_init__(self) -> None:
        bounds = {
            "exposure": (0.05, 20.0), "white_balance": (0.2, 5.0), "shot_noise": (0.0, 1.0),
            "read_noise": (0.0, 1.0), "blur_sigma": (0.0, 20.0), "jpeg_quality": (1, 100),
            "saturation": (0.0, 1.0), "black_level": (0.0, 0.5), "gradient_strength": (0.0, 1.0),
            "glare_radius": (1e-3, 2.0), "glare_strength": (0.0, 5.0), "screen_emission": (0.0, 1.0),
        }  # fmt: skip
        for name, (lo_ok, hi_ok) in bounds.items():
            lo, hi = getattr(self, name)
            if not (lo_ok <= lo <= hi <= hi_ok):
                raise MonitorgenError(f"realism {name} range ({lo}, {hi}) must satisfy {lo_ok} <= lo <= hi <= {hi_ok}")
        for name in ("jpeg_probability", "glare_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise MonitorgenError(f"realism {name} must lie in [0, 1], got {getattr(self, name)}")

    def arguments(self) -> dict[str, Any]:
        """The fields as a capture's or a test set's arguments record them: ``refraction`` only when on, so
        output made before the option keeps its arguments (and resumes)."""
        out = dataclasses.asdict(self)
        if not self.refraction:
            del out["refraction"]
        return out


@dataclass(frozen=True)
class CameraSettings:
    """The realism values of one pose, shared by its blue, black and textured frames.

    Screen: ``saturation`` (1 = untouched), ``black_level`` (linear), ``gradient_angle`` (radians, the
    direction in texture uv, u along columns and v along rows, toward which brightness falls),
    ``gradient_strength`` (fractional drop across the screen), the glare spot at texture
    (``glare_u``, ``glare_v``) in [0, 1] with ``glare_radius`` (in screen widths) and ``glare_strength``
    (linear light added at its centre), and ``screen_emission`` for the renderer's screen material.
    Camera: ``exposure`` gain, white-balance gains ``wb_r``, ``wb_g``, ``wb_b``, ``shot_noise`` (a),
    ``read_noise`` (b, a sigma), ``blur_sigma`` in pixels, ``jpeg_quality`` (None: no JPEG).
    """

    exposure: float
    wb_r: float
    wb_g: float
    wb_b: float
    shot_noise: float
    read_noise: float
    blur_sigma: float
    jpeg_quality: int | None
    saturation: float
    black_level: float
    gradient_angle: float
    gradient_strength: float
    glare_u: float
    glare_v: float
    glare_radius: float
    glare_strength: float
    screen_emission: float

    @classmethod
    def identity(cls) -> "CameraSettings":
        """Everything neutral: images pass unchanged, emission 1.0, no JPEG (``--clean``)."""
        return cls(exposure=1.0, wb_r=1.0, wb_g=1.0, wb_b=1.0, shot_noise=0.0, read_noise=0.0, blur_sigma=0.0,
                   jpeg_quality=None, saturation=1.0, black_level=0.0, gradient_angle=0.0, gradient_strength=0.0,
                   glare_u=0.5, glare_v=0.5, glare_radius=0.1, glare_strength=0.0, screen_emission=1.0)

    def to_json(self) -> dict[str, Any]:
        """Plain Python floats (``jpeg_quality``: an int or None), for the manifest."""
        return {f.name: (None if v is None else int(v) if f.name == "jpeg_quality" else float(v))
                for f in dataclasses.fields(self) for v in [getattr(self, f.name)]}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "CameraSettings":
        names = {f.name for f in dataclasses.fields(cls)}
        if set(data) != names:
            raise MonitorgenError(f"camera settings need exactly the fields {sorted(names)}, got {sorted(data)}")
        return cls(**data)

    @property
    def wb(self) -> tuple[float, float, float]:
        return (self.wb_r, self.wb_g, self.wb_b)


def sample_camera_settings(cfg: RealismConfig, rng: np.random.Generator) -> CameraSettings:
    """Draw one pose's settings uniformly within ``cfg``'s ranges (identity when ``cfg.enabled`` is False)."""
    if not cfg.enabled:
        return CameraSettings.identity()

    def draw(r: Range) -> float:
        return float(rng.uniform(r[0], r[1]))

    use_jpeg = rng.uniform() < cfg.jpeg_probability
    quality = int(rng.integers(cfg.jpeg_quality[0], cfg.jpeg_quality[1] + 1))
    has_glare = rng.uniform() < cfg.glare_probability
    return CameraSettings(
        exposure=draw(cfg.exposure),
        wb_r=draw(cfg.white_balance),
        wb_g=1.0,
        wb_b=draw(cfg.white_balance),
        shot_noise=draw(cfg.shot_noise),
        read_noise=draw(cfg.read_noise),
        blur_sigma=draw(cfg.blur_sigma),
        jpeg_quality=quality if use_jpeg else None,
        saturation=draw(cfg.saturation),
        black_level=draw(cfg.black_level),
        gradient_angle=float(rng.uniform(0.0, 2 * math.pi)),
        gradient_strength=draw(cfg.gradient_strength),
        glare_u=float(rng.uniform(0.1, 0.9)),
        glare_v=float(rng.uniform(0.1, 0.9)),
        glare_radius=draw(cfg.glare_radius),
        glare_strength=draw(cfg.glare_strength) if has_glare else 0.0,
        screen_emission=draw(cfg.screen_emission),
    )


# ------------------------------------------------------------------------------------------------------
# the screen and the camera
# ------------------------------------------------------------------------------------------------------


def _check_rgb(image: np.ndarray, what: str) -> None:
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"{what} must be an H x W x 3 uint8 RGB image, got {image.dtype} {image.shape}")


@functools.lru_cache(maxsize=4)
def _screen_fields(h: int, w: int, s: CameraSettings) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel gain and offset of the screen, ``x -> gain * x + offset``, for one pose's settings.

    Cached, since a pose applies the same settings to its blue, black and every textured screen. Both
    fields are smooth (a linear ramp; a Gaussian at least 5 % of the screen wide), so they are evaluated on
    a grid 4 times coarser and resized up bilinearly.
    """
    hs, ws = max(2, -(-h // 4)), max(2, -(-w // 4))
    u = ((np.arange(ws, dtype=_F32) + _F32(0.5)) / _F32(ws))[None, :]
    v = ((np.arange(hs, dtype=_F32) + _F32(0.5)) / _F32(hs))[:, None]
    c, sn = math.cos(s.gradient_angle), math.sin(s.gradient_angle)
    d = np.clip(((u - _F32(0.5)) * _F32(c) + (v - _F32(0.5)) * _F32(sn)) * _F32(math.sqrt(2.0)), -1.0, 1.0)
    g = _F32(1.0) - _F32(s.gradient_strength) * (_F32(0.5) + _F32(0.5) * d)
    # glare radius in screen widths; v scaled by the aspect so the spot is round on a non-square screen
    du, dv = u - _F32(s.glare_u), (v - _F32(s.glare_v)) * _F32(h / w)
    blob = np.exp((du * du + dv * dv) * _F32(-0.5 / s.glare_radius**2)) * _F32(s.glare_strength)
    gain = np.ascontiguousarray(np.broadcast_to(g * _F32(1.0 - s.black_level), (hs, ws)))
    offset = np.ascontiguousarray(g * _F32(s.black_level) + blob)
    gain = cv2.resize(gain, (w, h), interpolation=cv2.INTER_LINEAR)
    offset = cv2.resize(offset, (w, h), interpolation=cv2.INTER_LINEAR)
    return cv2.merge([gain] * 3), cv2.merge([offset] * 3)


def apply_screen_appearance(texture: np.ndarray, settings: CameraSettings) -> np.ndarray:
    """The monitor's look, on a texture before it is uploaded: the same settings for one pose's blue, black
    and textured screens.

    In linear light: ``x -> lum + s (x - lum)`` (desaturation, one 3 x 3 colour matrix),
    ``x -> g(u, v) (b + (1 - b) x)`` (black level, then the gradient ``g = 1 - strength (0.5 + 0.5 d)``
    with ``d`` in [-1, 1] the position along ``gradient_angle``), then
    ``x -> x + glare exp(-r^2 / (2 radius^2))`` (a reflection, added after the screen's own light).
    Returns a new uint8 image; identity settings return an equal copy.
    """
    _check_rgb(texture, "texture")
    s = settings
    if s.saturation == 1.0 and s.black_level == 0.0 and s.gradient_strength == 0.0 and s.glare_strength == 0.0:
        return texture.copy()
    lin = decode_srgb(texture)
    if s.saturation != 1.0:
        matrix = s.saturation * np.eye(3) + (1.0 - s.saturation) * np.ones((3, 1)) * _LUMA[None, :]
        lin = cv2.transform(lin, matrix.astype(_F32))
    gain, offset = _screen_fields(lin.shape[0], lin.shape[1], s)
    cv2.multiply(lin, gain, dst=lin)
    cv2.add(lin, offset, dst=lin)
    return _encode_inplace(lin)


def apply_camera(image: np.ndarray, settings: CameraSettings, rng: np.random.Generator) -> np.ndarray:
    """The camera, on a rendered uint8 RGB frame: exposure and white balance, blur, Poisson-Gaussian noise
    (drawn from ``rng``: pass a fresh seeded generator per frame), 8-bit quantisation, optional JPEG.

    Order follows the light: optics (blur) before the sensor (clip at full scale, noise), then the camera's
    processing (sRGB encode, JPEG). Identity settings return an equal copy and draw nothing from ``rng``.
    Never pass ground truth through this.
    """
    _check_rgb(image, "image")
    s = settings
    gains = (s.exposure * s.wb_r, s.exposure * s.wb_g, s.exposure * s.wb_b)
    noisy = s.shot_noise > 0.0 or s.read_noise > 0.0
    blurred = s.blur_sigma >= 0.3
    if gains == (1.0, 1.0, 1.0) and not noisy and not blurred:
        out = image.copy()
    else:
        lin = decode_srgb(image)
        if gains != (1.0, 1.0, 1.0):
            cv2.multiply(lin, (*gains, 0.0), dst=lin)
        if blurred:
            lin = cv2.GaussianBlur(lin, (0, 0), s.blur_sigma)
        if noisy:
            cv2.min(lin, (1.0, 1.0, 1.0, 1.0), dst=lin)  # the sensor saturates before it adds noise
            std = cv2.addWeighted(lin, s.shot_noise, lin, 0.0, s.read_noise**2)  # a x + b^2
            cv2.sqrt(std, dst=std)
            cv2.multiply(std, standard_normal(rng, lin.shape), dst=std)
            cv2.add(lin, std, dst=lin)
        out = _encode_inplace(lin)
    if s.jpeg_quality is not None:
        # OpenCV's JPEG expects BGR: convert so that luma and chroma are separated as a camera does
        params = [cv2.IMWRITE_JPEG_QUALITY, int(s.jpeg_quality)]
        ok, buf = cv2.imencode(".jpg", cv2.cvtColor(out, cv2.COLOR_RGB2BGR), params)
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        out = cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    return out


def _main(argv: list[str] | None = None) -> int:
    """``python -m monitorgen.realism --out realism.jpg``: blue, black and textured screens of a few poses,
    through the screen appearance and the camera (a picture of what this module does)."""
    parser = argparse.ArgumentParser(description=_main.__doc__)
    parser.add_argument("--out", type=Path, default=Path("realism_examples.jpg"))
    parser.add_argument("--poses", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    tiles = []
    for pose in range(args.poses):
        rng = np.random.default_rng([args.seed, pose])
        settings = sample_camera_settings(RealismConfig(), rng)
        blue = np.zeros((180, 320, 3), np.uint8)
        blue[..., 2] = 255
        texture = generate_texture(("chequered", "marbled", "woven")[pose % 3], 320, rng)[70:250]
        for name, screen in (("blue", blue), ("black", np.zeros_like(blue)), ("textured", texture)):
            frame = apply_camera(apply_screen_appearance(screen, settings), settings, rng)
            tiles.append((f"pose {pose} {name} jpeg={settings.jpeg_quality}", frame))
    write_image(args.out, contact_sheet(tiles, columns=3, tile=320), jpeg_quality=85)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
