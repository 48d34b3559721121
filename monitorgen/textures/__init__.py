"""Screen textures: an offline, seeded generator of DTD-like textures, and a folder of the user's images.

Owns: the 47 category names of the Describable Textures Dataset (DTD, Cimpoi et al. 2014), one procedural
family per category (:func:`generate_texture`), and the two texture sources the capture loop draws from
(:class:`GeneratedTextures`, the default, and :class:`FolderTextures` for ``--texture-dir``). Must not touch:
the scene, the renderer or the capture loop (they call :meth:`sample`), and camera realism
(:mod:`monitorgen.realism` is applied to the texture afterwards, by the capture loop).

DTD itself cannot be shipped or downloaded here, so each family imitates what its DTD name describes
(stripes for ``striped``, a hexagonal lattice for ``honeycombed``, Voronoi edges for ``cracked``, ...) from a
small set of shared building blocks, which other generators of textures (:mod:`monitorgen.scene.surfaces`)
use too. One role a module:

* :mod:`~monitorgen.textures.noise`: coordinates, noise fields (:func:`noise_field`), periodic profiles,
  lattices, relief shading (:func:`shade`);
* :mod:`~monitorgen.textures.colour`: palettes (on purpose many blue and dark ones: a texture that is itself
  blue or black is the hard case for the blue/black segmentation), ramps, mixing, tinting, and the
  photographic finish (:func:`finish`: uneven illumination, grain, slight blur; DTD's images are photographs);
* :mod:`~monitorgen.textures.periodic`, :mod:`~monitorgen.textures.irregular`: the families, registered in a
  :class:`~monitorgen.textures.registry.FamilyTable`; :mod:`~monitorgen.textures.families`: the categories
  and :func:`generate_texture`;
* :mod:`~monitorgen.textures.sources`: :class:`GeneratedTextures`, :class:`FolderTextures`,
  :func:`texture_source`;
* :mod:`~monitorgen.textures.__main__`: ``python -m monitorgen.textures --out textures_sheet.png``, a contact
  sheet of all 47 families.

Everything is vectorised numpy/OpenCV in float32; the one ``numpy.random.Generator`` passed in is the only
source of randomness (noise seeds are drawn from it), so the same generator state gives the same bytes.
"""

from .colour import PALETTE_SCHEMES, apply_lut, by_lightness, fill, finish, hsv, mix, palette, pick, ramp, tint, to_u8
from .families import DTD_CATEGORIES, FAMILIES, FAMILY_GROUPS, generate_texture
from .noise import (TAU, draw_seed, frac, hash01, lattice, noise_field, parity, pixel, rotated, round_half_up, shade,
                    smoothstep, uv_grid)
from .registry import Family, FamilyTable
from .sources import IMAGE_SUFFIXES, FolderTextures, GeneratedTextures, fit_texture, texture_source

__all__ = [
    # the textures and their sources
    "DTD_CATEGORIES", "FAMILIES", "FAMILY_GROUPS", "IMAGE_SUFFIXES", "Family", "FamilyTable", "FolderTextures",
    "GeneratedTextures", "fit_texture", "generate_texture", "texture_source",
    # building blocks: coordinates, noise, profiles, shading
    "TAU", "draw_seed", "frac", "hash01", "lattice", "noise_field", "parity", "pixel", "rotated", "round_half_up",
    "shade", "smoothstep", "uv_grid",
    # building blocks: colour
    "PALETTE_SCHEMES", "apply_lut", "by_lightness", "fill", "finish", "hsv", "mix", "palette", "pick", "ramp", "tint",
    "to_u8",
]
