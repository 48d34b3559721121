"""The mask pipeline of one pose: a blue/black pair and what the robot placed -> labels and opacity matte.

Owns :func:`mask_pose`, the paper's 8 steps (section 2.2.2, variant B) chained in their order, one call each,
and :class:`PoseMasks`, what it returns. The work is in the step modules; this one only decides the order.
Must not read files, the manifest as a whole, or any ground truth: its inputs are two frames, the camera
and the placed-object list.

Per pose, in the order they run (step 3's fill and step 4's regions come after the black frame's test of
steps 5-6; the details are in docs/mask.md):

- where the robot placed each object: its box projected with the pose's camera, dilated
  (:mod:`.placed`);
1. close each channel of the blue frame and the black frame (:mod:`.steps`);
2. quantise the blue frame's colours (at 1/``screen_scale`` resolution); 3. the clusters in the screen's
   HSV range whose pair difference agrees are screen (:mod:`.screen`); the screen's own blue-minus-black
   level, fitted on them and grown into glare, gives the opacity ``alpha`` of every pixel
   (:mod:`.opacity`); a clear film that the level's growth took for screen under glare is found by its rim
   at its placed footprint's edge (:mod:`.films`);
4. object candidates: opacity above a noise-adaptive threshold, off the void (:mod:`.candidates`);
5. the blue frame's non-screen pixels applied to the black frame; 6. there the HSV value (channel maximum)
   of the object's own light above the screen's light confirms a faint region, and faint regions darker
   than the screen's light are cast shadows (:mod:`.shadows`). The black frame is not quantised: its only
   use is this value test;
3, 7. the candidates' outer contours filled (holes closed), the outlines moved to the half-opacity line
   (anti-aliased and blurred edges), see-through holes such as a hanging lug's opened again
   (:mod:`.edges`);
4. the object masks, one per separate region, each with the class and instance of the placed object whose
   footprint it overlaps most, touching objects split between their boxes (:mod:`.instances`);
8. parts, inside each object, by its class's part spec (:mod:`.parts`).

Speed (docs/mask.md, "Speed"): the hot paths use OpenCV on 8-bit and float32 planes, and the first call of
:func:`mask_pose` asks glibc to keep freed heap between poses (:func:`retain_freed_memory`: a process-wide
allocator setting that changes no result).
"""

from __future__ import annotations

import ctypes
import platform
from dataclasses import dataclass, field

import cv2
import numpy as np

from .. import labels as L
from ..formats.dataset import background_class
from ..geometry import Camera
from ..taxonomy import Taxonomy, default_taxonomy
from . import steps
from .candidates import OpacityField, confirm_by_own_light, opacity_candidates, opacity_field
from .config import MaskConfig
from .edges import refine_edges, reopen_see_through_holes
from .films import film_areas, recover_films
from .instances import Instance, assign_instances, label_maps, opacity_matte
from .opacity import opacity
from .parts import object_parts
from .placed import FilmFootprint, PlacedObject, placed_footprints
from .screen import ShadowStep, level_seed, screen_level, screen_mask


@dataclass
class PoseMasks:
    """The pipeline's output for one pose: labels (for every frame of the pose), opacity matte, instances."""

    labels: L.LabelMap
    alpha: np.ndarray
    instances: list[Instance] = field(default_factory=list)
    dropped_regions: int = 0


def mask_pose(
    blue: np.ndarray,
    black: np.ndarray,
    placed: list[PlacedObject],
    camera: Camera,
    config: MaskConfig,
    rng: np.random.Generator,
    taxonomy: Taxonomy | None = None,
) -> PoseMasks:
    """Labels and opacity matte of one pose: the paper's steps 1-8 (section 2.2.2, variant B), one call
    each below; the speed tricks live inside the step functions (docs/mask.md, "Speed"). Class names and part
    ids from ``taxonomy`` (the capture's; default: the project's own)."""
    tax = taxonomy or default_taxonomy()
    if blue.shape != black.shape or blue.ndim != 3:
        raise ValueError(f"blue {blue.shape} and black {black.shape} frames must be equal RGB images")
    h, w = blue.shape[:2]
    cfg = scaled_config(config, h, w)
    retain_freed_memory()
    # Where the robot placed each object (its projected box) and the film objects' footprints.
    feet, films = placed_footprints(placed, camera, cfg, (h, w), tax.semantic_classes)
    # Steps 1-3: closing, colour quantisation, HSV segmentation of the screen; its level and the opacity.
    blue_c, black_c, screen, alpha, background, film = screen_and_opacity(blue, black, cfg, rng, films)
    op = opacity_field(alpha, background, feet, cfg)
    # Step 4 (candidates): opacity above the noise-adaptive threshold.
    candidate = opacity_candidates(op)
    # Steps 5-6: the blue frame's non-screen mask applied to the black frame; the object's own light
    # there confirms faint regions; cast shadows out, films found under glare in.
    candidate, light_level = confirm_by_own_light(candidate, black_c, screen, background, op, film, cfg)
    # Step 3's filled outer contours, step 7's outlines at the half-opacity line, see-through holes.
    objects = outline_objects(candidate, op, film, cfg)
    # Step 4: one region per object; instances and classes from the placed objects' footprints.
    regions = assign_instances(objects, feet, placed, cfg, camera, op.smooth)
    # Step 8: parts of every object whose class the part spec lists.
    part = object_parts(regions, placed, camera, blue, black, alpha, op.smooth, light_level, cfg, tax)
    return PoseMasks(label_maps(regions, placed, op, part, background_class(tax)), opacity_matte(alpha, regions),
                     regions.instances(placed), regions.dropped)


def screen_and_opacity(blue: np.ndarray, black: np.ndarray, config: MaskConfig, rng: np.random.Generator,
                       films: list[FilmFootprint] | None = None):
    """Steps 1-3 on the blue frame and the pair: (closed blue, closed black, screen mask, alpha, background,
    film: the cores of the films recovered under glare, or None).

    ``screen`` is the paper's HSV segmentation of the quantised blue frame (saturated blue clusters);
    ``background`` is it grown into the glare by the level fit (see :func:`.screen.screen_level`).
    ``films``: the footprints of the placed objects of a film class; where the growth
    took a clear film for screen, the film is recovered (see :func:`.films.recover_films`).
    """
    # Step 1: closing of each channel of both frames.
    blue_c = steps.close_channels(blue, config.close_kernel)
    black_c = steps.close_channels(black, config.close_kernel)
    # Of the black frame only the blue channel is needed here (the pair difference).
    black_b = cv2.extractChannel(black_c, 2)
    # Steps 2-3: colour quantisation and HSV segmentation of the screen.
    screen_q, screen = screen_mask(blue_c, black_b, config, rng)
    if config.opacity_screen != "estimated":
        return blue_c, black_c, screen, opacity(blue, black, 255.0), screen, None
    # The screen's own level, fitted on the screen and grown into the glare; the opacity against it.
    seed, clipped = level_seed(screen_q, screen, blue_c, black_b, config)
    d_c = cv2.subtract(cv2.extractChannel(blue_c, 2), black_b, dtype=cv2.CV_32F)  # = pair_difference
    level, background = screen_level(blue_c, black_c, seed, config.opacity_screen_sigma,
                                     iterations=config.opacity_iterations, reject=config.opacity_reject,
                                     return_background=True, difference=d_c, clipped=clipped,
                                     shadow=ShadowStep.from_config(config),
                                     shadow_keep_out=film_areas(films, d_c.shape) if films else None)
    alpha = opacity(blue, black, level)
    film = None  # the cores of the films found under glare
    if films:
        film = recover_films(blue, black, blue_c, black_c, seed, screen, alpha, background, films, config,
                             d_c, clipped)
    return blue_c, black_c, screen, alpha, background, film


def outline_objects(candidate: np.ndarray, op: OpacityField, film, cfg: MaskConfig) -> np.ndarray:
    """Step 3's outer contours filled (holes closed), step 7's outlines moved to the half-opacity line,
    then see-through holes (a lug's) opened again."""
    filled, _ = steps.outer_contours_filled(candidate, cfg.min_object_area)
    refined = refine_edges(filled, op.smooth, cfg)
    if op.not_void is not None:
        refined &= op.not_void
    return reopen_see_through_holes(refined, candidate, op.smooth, op.noise, cfg, film)


_SCALED: dict = {}
_HEAP_RETAINED: list[bool] = []


def scaled_config(config: MaskConfig, h: int, w: int) -> MaskConfig:
    """``config.scaled(h, w)``, remembered for the last few configs (it is pure, and rebuilding the
    nested dataclasses costs a few tenths of a millisecond per pose)."""
    key = (id(config), h, w)
    hit = _SCALED.get(key)
    if hit is None or hit[0] is not config:
        if len(_SCALED) > 16:
            _SCALED.clear()
        hit = _SCALED[key] = (config, config.scaled(h, w))
    return hit[1]


def retain_freed_memory(pad_bytes: int = 64 << 20) -> bool:
    """Ask glibc's allocator to keep up to ``pad_bytes`` of freed heap instead of returning it to the
    operating system (``mallopt(M_TOP_PAD)``, what ``MALLOC_TOP_PAD_`` sets). Idempotent; False where the
    C library is not glibc.

    Why: one pose allocates and frees some 20 MB of short-lived full-frame arrays. With glibc's default
    trimming those pages go back to the kernel after each pose and come back as page faults on the next
    (measured: about 4 ms of a 20 ms pose at 480 x 480). Keeping them costs at most ``pad_bytes`` of
    resident memory. It changes no result, only where freed memory waits.
    """
    if _HEAP_RETAINED:
        return _HEAP_RETAINED[0]
    ok = False
    try:
        if platform.system() == "Linux" and platform.libc_ver()[0] == "glibc":
            libc = ctypes.CDLL("libc.so.6")
            m_top_pad = -2  # <malloc.h>
            ok = bool(libc.mallopt(m_top_pad, int(pad_bytes)))
    except (OSError, AttributeError, ValueError):
        ok = False
    _HEAP_RETAINED.append(ok)
    return ok
