"""Real-looking surfaces without a monitor: the tabletop and the cabinet-drawer cells, and the textures of the
surface the objects lie on (wood, laminate, plastic, cloth; darker felt, melamine and plastic in the drawer).

Owns the two scene builders (:func:`build_tabletop_scene`, :func:`build_drawer_scene`; MJCF in
``scenes/tabletop.xml`` and ``scenes/drawer.xml``), the surface texture generator (:func:`surface_texture`,
offline and seeded like :mod:`monitorgen.textures`, whose public building blocks, noise fields and colours,
it reuses) and the description of where objects may lie (:class:`Surface`). Must not render, sample viewpoints
or write files.

The surface is the scene's geom named ``screen``: that is the builder's contract for "the geom labelled
``table`` whose texture the renderer swaps" (:class:`~monitorgen.scene.builder.BuiltScene.screen`), so the
capture's renderer (:meth:`monitorgen.render.SceneRenderer.set_screen_texture`), viewpoints and
ground-truth composition work unchanged. Its material emits nothing: do not call
``SceneRenderer.set_screen_emission`` on these scenes (it would make the table glow like a monitor).

Using the tabletop from another stage (e.g. ``monitorgen capture --scene tabletop``)::

    from monitorgen.scene.objectset import load_object_set
    from monitorgen.scene.surfaces import TABLETOP, build_tabletop_scene, surface_texture
    pool = load_object_set("default").train_pool()                    # scenes/objects/default.toml
    scene = build_tabletop_scene(pool, image_size=480)                # BuiltScene, surface = scene.screen
    renderer = SceneRenderer(scene, 480, 480)                         # monitorgen.render
    renderer.set_screen_texture(surface_texture("wood", scene.screen.texture_shape[0], rng))
    # objects: centres within TABLETOP.placement_half_extent of scene.screen.centre, z = scene.screen.centre[2]

Texture maths. Wood: growth rings are level lines of the distance to the tree's axis; seen on a plank cut
along the axis they become bands ``frac(k * (b + w(a, b)))`` across the grain, where ``b`` runs across the
plank and ``w`` is a noise field stretched along the grain (the rings' wander), plus fine pores (noise
stretched 20-40 times along the grain). Laminate: a flat colour with a faint printed grain or fleck. Plastic:
a flat colour with orange-peel relief (shaded fine noise). Cloth: two perpendicular thread profiles
``|sin(pi n u)|``, alternating over/under (a plain weave), and fibre noise.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import textures as T
from ..io import write_image
from ..sheet import contact_sheet
from .builder import BuiltScene, build_scene
from .description import SCENES_DIR, ObjectAsset, SceneDescription

TABLETOP_XML: Path = SCENES_DIR / "tabletop.xml"
DRAWER_XML: Path = SCENES_DIR / "drawer.xml"

TABLETOP_KINDS: tuple[str, ...] = ("wood", "laminate", "plastic", "cloth")
"""Surfaces of the tabletop (D1, D2)."""
DRAWER_KINDS: tuple[str, ...] = ("dark_plastic", "felt", "melamine", "dark_wood")
"""Drawer floors (D3, D4): darker and less structured, as the paper's drawer images."""
SURFACE_KINDS: tuple[str, ...] = TABLETOP_KINDS + DRAWER_KINDS

_F32 = np.float32


@dataclass(frozen=True)
class Surface:
    """Where objects lie in a cell: a rectangle of half-size ``placement_half_extent`` (x, y, metres) about
    the surface centre that object centres are drawn in; ``contain`` keeps whole footprints inside it (the
    drawer's walls), otherwise only centres (the table continues beyond); ``frame_half_extent`` the rectangle
    the camera's frame corners must hit (the table top, or the drawer up to its rim)."""

    name: str
    xml: Path
    kinds: tuple[str, ...]
    placement_half_extent: tuple[float, float]
    contain: bool
    frame_half_extent: tuple[float, float]
    texture_size: int = 1024
    """Side of the square surface texture, pixels (0.6 m per tile on the table, the whole drawer floor)."""


TABLETOP = Surface("tabletop", TABLETOP_XML, TABLETOP_KINDS, placement_half_extent=(0.12, 0.10), contain=False,
                   frame_half_extent=(0.86, 0.71))
DRAWER = Surface("drawer", DRAWER_XML, DRAWER_KINDS, placement_half_extent=(0.222, 0.172), contain=True,
                 frame_half_extent=(0.285, 0.225))
"""The drawer: inner floor 0.46 m x 0.36 m (objects wholly inside, 8 mm clear of the walls); the frame may
show the walls, the rim and a little beyond (the front panel, the cabinet)."""


def _build(surface: Surface, pool: tuple[ObjectAsset, ...], image_size: int, arm: str) -> BuiltScene:
    side = surface.texture_size
    return build_scene(SceneDescription(pool=pool, cell_xml=surface.xml, arm=arm, texture_size=(side, side),
                                        image_size=image_size))


def build_tabletop_scene(pool: tuple[ObjectAsset, ...], image_size: int = 480, arm: str = "own") -> BuiltScene:
    """The tabletop cell (``scenes/tabletop.xml``: a 1.8 m x 1.5 m table, no monitor) with the arm and ``pool``.

    ``scene.screen`` is the table top (labelled ``table``; texture 1024 x 1024, one tile per 0.6 m, the table
    centre in a tile's middle); object centres go within :data:`TABLETOP` ``.placement_half_extent`` of
    ``scene.screen.centre`` at its height; the capture's viewpoints (looking at that centre) see only table.
    Fill the surface with :func:`surface_texture` (one of :data:`TABLETOP_KINDS`) through
    ``SceneRenderer.set_screen_texture``; never ``set_screen_emission``.
    """
    return _build(TABLETOP, pool, image_size, arm)


def build_drawer_scene(pool: tuple[ObjectAsset, ...], image_size: int = 480, arm: str = "own") -> BuiltScene:
    """The cabinet-drawer cell (``scenes/drawer.xml``): ``scene.screen`` is the drawer's floor (``table``);
    walls, rim, front panel and cabinet are void. See :data:`DRAWER`."""
    return _build(DRAWER, pool, image_size, arm)


# --- surface textures ----------------------------------------------------------------------------------


def _hsv(rng: np.random.Generator, h: tuple[float, float], s: tuple[float, float],
         v: tuple[float, float]) -> np.ndarray:
    return T.hsv(rng.uniform(*h), rng.uniform(*s), rng.uniform(*v))


def _wood(size: int, rng: np.random.Generator, dark: bool) -> np.ndarray:
    angle = rng.choice([0.0, np.pi / 2]) + rng.uniform(-0.05, 0.05)
    a, b = T.rotated(size, angle)
    wander = T.noise_field(rng, size, rng.uniform(1.0, 2.5), octaves=2, angle=angle, stretch=0.25)
    rings = T.frac(b * _F32(rng.uniform(10, 28)) + _F32(rng.uniform(0.1, 0.35)) * wander)
    ring = T.smoothstep(0.0, 0.55, rings) * T.smoothstep(1.0, 0.7, rings)
    pores = T.noise_field(rng, size, rng.uniform(20, 40), octaves=2, angle=angle, stretch=0.04)
    v = (0.12, 0.3) if dark else (0.35, 0.75)
    light = _hsv(rng, (0.05, 0.1), (0.35, 0.65), v)
    darker = light * _F32(rng.uniform(0.55, 0.75))
    rgb = T.mix(darker, light, ring * _F32(0.7) + pores * _F32(0.3))
    if rng.random() < 0.6:  # planks: thin dark seams across the grain direction's normal
        n = int(rng.integers(3, 7))
        seam = np.abs(T.frac(b * _F32(n) + _F32(0.5)) - _F32(0.5)) < _F32(0.6 / size * n)
        rgb = T.mix(rgb, darker * _F32(0.5), seam.astype(_F32))
    return rgb


def _laminate(size: int, rng: np.random.Generator, dark: bool) -> np.ndarray:
    v = (0.25, 0.45) if dark else (0.6, 0.92)
    base = _hsv(rng, (0.0, 1.0), (0.0, 0.15), v)
    rgb = T.fill(size, base)
    if rng.random() < 0.5:  # a faint printed grain
        field = T.noise_field(rng, size, rng.uniform(3, 8), octaves=3, angle=rng.uniform(0, np.pi), stretch=0.08)
        amount = 0.12
    else:  # fleck
        field = T.noise_field(rng, size, rng.uniform(60, 120), kind="value", res=size // 2)
        amount = 0.18
    return T.tint(rgb, field, amount)


def _plastic(size: int, rng: np.random.Generator, dark: bool) -> np.ndarray:
    v = (0.1, 0.3) if dark else (0.45, 0.9)
    base = _hsv(rng, (0.0, 1.0), (0.0, 0.45), v)
    peel = T.noise_field(rng, size, rng.uniform(60, 140), octaves=2, res=size // 2)
    shade = T.shade(peel, 0.08, rng.uniform(0, 2 * np.pi))
    return T.tint(T.fill(size, base), T.noise_field(rng, size, 2.0), 0.1) * shade[..., None]


def _cloth(size: int, rng: np.random.Generator, dark: bool) -> np.ndarray:
    u, v = T.rotated(size, rng.uniform(-0.3, 0.3))
    n = rng.uniform(80, 160)
    warp = np.abs(np.sin(_F32(np.pi * n) * u))
    weft = np.abs(np.sin(_F32(np.pi * n) * v))
    over = T.parity(np.floor(u * _F32(n)) + np.floor(v * _F32(n)))
    thread = np.sqrt(weft + (warp - weft) * over)
    fibre = T.noise_field(rng, size, rng.uniform(20, 40), octaves=2)
    val = (0.06, 0.22) if dark else (0.3, 0.8)
    base = _hsv(rng, (0.0, 1.0), (0.05, 0.5), val)
    return T.tint(T.fill(size, base), thread * _F32(0.7) + fibre * _F32(0.3), 0.35)


_GENERATORS = {
    "wood": lambda s, r: _wood(s, r, False),
    "laminate": lambda s, r: _laminate(s, r, False),
    "plastic": lambda s, r: _plastic(s, r, False),
    "cloth": lambda s, r: _cloth(s, r, False),
    "dark_plastic": lambda s, r: _plastic(s, r, True),
    "felt": lambda s, r: _cloth(s, r, True),
    "melamine": lambda s, r: _laminate(s, r, True),
    "dark_wood": lambda s, r: _wood(s, r, True),
}


def surface_texture(kind: str, size: int, rng: np.random.Generator) -> np.ndarray:
    """A ``size`` x ``size`` x 3 uint8 texture of the surface ``kind`` (one of :data:`SURFACE_KINDS`),
    drawn from ``rng`` only (same generator state, same bytes), with the textures' photographic finish."""
    gen = _GENERATORS.get(kind)
    if gen is None:
        raise ValueError(f"unknown surface {kind!r}; expected one of {', '.join(SURFACE_KINDS)}")
    rgb = np.ascontiguousarray(np.clip(gen(size, rng), 0.0, 1.0), dtype=_F32)
    return T.finish(rgb, rng)


def _main(argv: list[str] | None = None) -> int:
    """``python -m monitorgen.scene.surfaces --out sheet.jpg``: a contact sheet of every surface kind."""
    parser = argparse.ArgumentParser(description=_main.__doc__)
    parser.add_argument("--out", type=Path, default=Path("surfaces_sheet.jpg"))
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    tiles = [(k, surface_texture(k, args.size, rng)) for k in SURFACE_KINDS for _ in range(2)]
    write_image(args.out, contact_sheet(tiles, columns=4, tile=200), jpeg_quality=85)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())


__all__ = ["DRAWER", "DRAWER_KINDS", "SURFACE_KINDS", "Surface", "TABLETOP", "TABLETOP_KINDS",
           "build_drawer_scene", "build_tabletop_scene", "surface_texture"]
