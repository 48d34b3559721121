"""The mask pipeline of one pose: a blue/black pair and what the robot placed -> labels and opacity matte.

Owns :func:`mask_pose` (chains the steps of :mod:`monitorgen.mask.steps`), the placed-object footprints
(projected with the pose's camera) and the instance/class assignment. Must not read files, the manifest
as a whole, or any ground truth: its inputs are two frames, the camera and the placed-object list.

Per pose (paper section 2.2.2, variant B, steps 1..8; the details are in docs/mask.md):

1. close each channel of the blue frame (and of the black frame, step 6);
2. quantise the blue frame's colours (at 1/``screen_scale`` resolution); 3. the clusters in the screen's
   HSV range whose pair difference agrees are screen; the screen's own blue-minus-black level, fitted on
   them and grown into glare, gives the opacity ``alpha`` of every pixel; object candidates = opacity above
   a noise-adaptive threshold; their outer contours are filled (holes closed, except see-through holes
   such as a hanging lug's, where the screen shows with no opacity). A clear film that the level's growth
   took for screen under glare is found by its rim at its placed footprint's edge and recovered
   (:func:`.films.recover_films`);
4. the object masks, one per separate region;
5. the blue frame's non-screen pixels applied to the black frame; 6. there, after the closing, the HSV
   value (channel maximum) of the object's own light above the screen's light (black level, glare)
   confirms a faint region. The black frame is not quantised: its only use is this value test;
7. the outline contours, refined to the half-opacity line (anti-aliased and blurred edges);
8. parts, inside each object, by the class's colour/opacity ranges (the seal as the most opaque part).

Instances are the separate regions; each takes the class of the placed object whose projected footprint
it overlaps most (regions that overlap no footprint are dropped, regions of one object merged).

Speed (docs/mask.md, "Speed"): the hot paths use OpenCV on 8-bit and float32 planes, and the first call of
:func:`mask_pose` asks glibc to keep freed heap between poses (:func:`retain_freed_memory`: a process-wide
allocator setting that changes no result).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .. import labels as L
from ..formats.dataset import background_class
from ..geometry import Camera
from ..taxonomy import Taxonomy, default_taxonomy
from . import steps
from .config import MaskConfig
from .edges import refine_edges, reopen_see_through_holes
from .films import recover_films
from .opacity import background_light, channel_max, opacity, own_colour
from .placed import FilmFootprint, PlacedObject, footprint, pixels_per_mm, placed_footprints
from .screen import level_seed, screen_level, screen_mask
from .shadows import cast_shadows
from .windows import bounding_window, disc


@dataclass
class Instance:
    """One labelled object instance: its id in the label map, class, pixel count and the placed object."""

    instance: int
    class_id: int
    area: int
    placed_index: int


@dataclass
class PoseMasks:
    """The pipeline's output for one pose: labels (for every frame of the pose), opacity matte, instances."""

    labels: L.LabelMap
    alpha: np.ndarray
    instances: list[Instance] = field(default_factory=list)
    dropped_regions: int = 0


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
                                     return_background=True, difference=d_c, clipped=clipped)
    alpha = opacity(blue, black, level)
    film = None  # the cores of the films found under glare
    if films:
        film = recover_films(blue, black, blue_c, black_c, seed, screen, alpha, background, films, config,
                             d_c, clipped)
    return blue_c, black_c, screen, alpha, background, film


def _overlaps(comp: np.ndarray, n: int, feet: np.ndarray, n_placed: int) -> np.ndarray:
    """(n + 1) x (n_placed + 1) int64 pixel counts of region r (0: none) in footprint i (0: none)."""
    cells = (n + 1) * (n_placed + 1)
    if cells <= 256 and feet.dtype == np.uint8:
        # Both label images fit 8 bits: the joint histogram of one 8-bit image (cv2.calcHist).
        scale = (np.arange(256) * (n_placed + 1)).clip(0, 255).astype(np.uint8)
        pair = cv2.add(cv2.LUT(comp if comp.dtype == np.uint8 else comp.astype(np.uint8), scale), feet)
        hist = cv2.calcHist([pair], [0], None, [256], [0, 256]).ravel()[:cells]
        return np.rint(hist).astype(np.int64).reshape(n + 1, n_placed + 1)
    pair = comp.astype(np.int64) * (n_placed + 1) + feet
    return np.bincount(pair.ravel(), minlength=cells).reshape(n + 1, n_placed + 1)


_SCALED: dict = {}
_HEAP_RETAINED: list[bool] = []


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
        import ctypes
        import platform

        if platform.system() == "Linux" and platform.libc_ver()[0] == "glibc":
            libc = ctypes.CDLL("libc.so.6")
            m_top_pad = -2  # <malloc.h>
            ok = bool(libc.mallopt(m_top_pad, int(pad_bytes)))
    except (OSError, AttributeError, ValueError):
        ok = False
    _HEAP_RETAINED.append(ok)
    return ok


def _scaled(config: MaskConfig, h: int, w: int) -> MaskConfig:
    """``config.scaled(h, w)``, remembered for the last few configs (it is pure, and rebuilding the
    nested dataclasses costs a few tenths of a millisecond per pose)."""
    key = (id(config), h, w)
    hit = _SCALED.get(key)
    if hit is None or hit[0] is not config:
        if len(_SCALED) > 16:
            _SCALED.clear()
        hit = _SCALED[key] = (config, config.scaled(h, w))
    return hit[1]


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
    cfg = _scaled(config, h, w)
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


@dataclass
class OpacityField:
    """Step 3's opacity, ready for the object tests: ``smooth`` (Gaussian ``alpha_smooth_sigma``), the
    screen's robust opacity ``noise``, the object ``threshold`` ``max(alpha_threshold, k noise)``, and the
    ``void`` (bezel, table; ``not_void`` None when there is none, the usual view)."""

    smooth: np.ndarray
    background: np.ndarray
    noise: float
    threshold: float
    void: np.ndarray
    not_void: np.ndarray | None


def opacity_field(alpha: np.ndarray, background: np.ndarray, feet: np.ndarray, cfg: MaskConfig) -> OpacityField:
    """The smoothed opacity, the screen's noise (from every 3rd pixel in each direction: plenty for a
    median), the threshold and the void."""
    alpha_s = cv2.GaussianBlur(alpha, (0, 0), cfg.alpha_smooth_sigma) if cfg.alpha_smooth_sigma > 0 else alpha
    sub_bg = background[::3, ::3]
    noise = _robust_sd(alpha_s[::3, ::3][sub_bg]) if sub_bg.any() else 0.0
    threshold = max(cfg.alpha_threshold, cfg.alpha_noise_factor * noise)
    void = _void_region(alpha_s, feet, cfg)
    # Usually no void at all (the screen fills the frame): then every "& ~void" is skipped.
    return OpacityField(alpha_s, background, noise, threshold, void, ~void if void.any() else None)


def opacity_candidates(op: OpacityField) -> np.ndarray:
    """Step 4's candidates: smoothed opacity at or above the threshold, off the void."""
    candidate = op.smooth >= op.threshold
    if op.not_void is not None:
        candidate &= op.not_void
    return candidate


def confirm_by_own_light(candidate, black_c, screen, background, op: OpacityField, film, cfg: MaskConfig):
    """Steps 5-6: the black frame's own light above the screen's light there (black level, glare; its
    HSV value, the channel maximum) where the blue frame shows no screen confirms faint regions at half
    the threshold; faint regions darker than the screen's light are cast shadows and leave; the cores of
    films recovered under glare join. Returns the candidates and the black frame's light field."""
    black_value = channel_max(black_c)
    light_level = background_light(black_c, background, cfg.opacity_screen_sigma, light=black_value)
    own_light = cv2.subtract(black_value, light_level, dtype=cv2.CV_32F)
    # Step 5 (apply_mask, in one OpenCV copy): the own light where the blue frame shows no screen.
    not_screen = ~screen
    if op.not_void is not None:
        not_screen &= op.not_void
    masked = cv2.copyTo(own_light, not_screen.view(np.uint8), np.zeros_like(own_light))
    lit = cv2.GaussianBlur(masked, (0, 0), 1.0) >= cfg.black_min_value
    lit &= op.smooth >= 0.5 * op.threshold
    if op.not_void is not None:
        lit &= op.not_void
    candidate |= lit
    if cfg.shadow_max_alpha > 0:
        shadow = cast_shadows(candidate, op.smooth, own_light, cfg, light_level)
        if shadow.any():  # most poses have none
            candidate &= ~shadow
    if film is not None:
        # A film found under glare (recover_films: its rim dims the screen at the footprint's edge) covers
        # its core footprint, however faint parts of it read against a level filled in from around it.
        candidate |= film if op.not_void is None else film & op.not_void
    return candidate, light_level


def outline_objects(candidate: np.ndarray, op: OpacityField, film, cfg: MaskConfig) -> np.ndarray:
    """Step 3's outer contours filled (holes closed), step 7's outlines moved to the half-opacity line,
    then see-through holes (a lug's) opened again."""
    filled, _ = steps.outer_contours_filled(candidate, cfg.min_object_area)
    refined = refine_edges(filled, op.smooth, cfg)
    if op.not_void is not None:
        refined &= op.not_void
    return reopen_see_through_holes(refined, candidate, op.smooth, op.noise, cfg, film)


@dataclass
class Regions:
    """Step 4's object regions on their bounding ``window``: labels ``comp`` (1..``n``; 8-bit when
    n < 255), pixels per region, and the placed object each belongs to (``owner``, -1: none)."""

    window: tuple[slice, slice]
    shape: tuple[int, int]
    comp: np.ndarray
    n: int
    sizes: np.ndarray
    owner: np.ndarray
    dropped: int

    def owners(self, placed: list[PlacedObject]) -> list[int]:
        """The placed objects that got a region, by instance number."""
        return sorted({int(k) for k in self.owner[1:] if k >= 0}, key=lambda i: placed[i].instance)

    def instances(self, placed: list[PlacedObject]) -> list[Instance]:
        return [Instance(placed[k].instance, placed[k].class_id, int(self.sizes[self.owner == k].sum()), k)
                for k in self.owners(placed)]

    def per_region(self, values: np.ndarray, dtype=np.uint8) -> np.ndarray:
        """A per-region table (index 0: no region) looked up on the window."""
        return steps.relabel(self.comp, values.astype(dtype))


def assign_instances(objects: np.ndarray, feet: np.ndarray, placed: list[PlacedObject], cfg: MaskConfig,
                     camera: Camera | None = None, alpha: np.ndarray | None = None) -> Regions:
    """Step 4: one region per separate object; each goes to the placed object whose footprint it overlaps
    most (regions of one object merge; a region overlapping none is dropped and counted). Two objects
    whose outlines touch make one region: with ``camera``, a region that holds at least
    ``min_object_area`` pixels inside each of two or more placed objects' own (undilated) boxes is split
    between them (:func:`_split_touching`). Every region lies inside the regions' bounding box: labelled,
    counted and looked up there only (a window's raster order is the frame's, so the same labels; outside
    it every table gives its entry 0)."""
    h, w = objects.shape
    win = bounding_window(objects, 0)
    if win[0].stop <= win[0].start or win[1].stop <= win[1].start:
        win = (slice(0, h), slice(0, w))
    comp, n = steps.object_masks(objects[win], cfg.min_object_area)
    if n < 255:  # 8-bit labels: every look-up is one cv2.LUT
        comp = comp.astype(np.uint8)
    # Row 0 (the pixels of no region) counts only the window's and is never used.
    overlap = _overlaps(comp, n, feet[win], len(placed))
    sizes = overlap.sum(axis=1)  # pixels per region
    overlap[:, 0] = 0  # outside every footprint
    owner = np.where(overlap.max(axis=1) > 0, overlap.argmax(axis=1) - 1, -1)
    owner[0] = -1
    if camera is not None and len(placed) > 1:
        # Regions in two or more dilated footprints by min_object_area each: candidates for a split.
        shared = np.flatnonzero((overlap[:, 1:] >= cfg.min_object_area).sum(axis=1) >= 2)
        shared = shared[shared > 0]  # row 0: the window's pixels of no region
        if len(shared):
            split = _split_touching(comp, n, shared, overlap, owner, placed, camera, win, cfg.min_object_area,
                                    None if alpha is None else alpha[win], cfg.split_opacity_gap)
            if split is not None:
                comp, n, sizes, owner = split
    return Regions(win, (h, w), comp, n, sizes, owner, int((owner[1:] < 0).sum()))


def _split_touching(comp, n, shared, overlap, owner, placed, camera, win, min_area, alpha=None, opacity_gap=0.0):
    """Split the ``shared`` regions that hold at least ``min_area`` pixels inside each of two or more
    placed objects' undilated projected boxes (two objects whose outlines touch, merged by the blur of
    their edges): each of their pixels goes to the box it lies deepest in (signed distance to the box's
    outline: inside positive). Returns the new (comp, n, sizes, owner), or None when no region splits."""
    ys, xs = win
    shape = (ys.stop - ys.start, xs.stop - xs.start)
    hulls = {}

    def depth(k):  # signed distance to object k's undilated box, on the window
        if k not in hulls:
            full = footprint(placed[k], camera, 0).view(np.uint8)[ys, xs]
            inside = cv2.distanceTransform(np.ascontiguousarray(full), cv2.DIST_L2, 3)
            outside = cv2.distanceTransform(np.ascontiguousarray(1 - full), cv2.DIST_L2, 3)
            hulls[k] = (full.view(bool), inside - outside)
        return hulls[k]

    comp = comp.astype(np.int32)
    new_owner = {}
    nxt = n + 1
    changed = False
    for r in shared:
        m = comp == r
        cands = [k for k in np.flatnonzero(overlap[r, 1:] >= min_area)]
        inside = [k for k in cands if int(np.count_nonzero(m & depth(k)[0])) >= min_area]
        if len(inside) < 2:
            continue
        best = np.argmax(np.stack([depth(k)[1][m] for k in inside]), axis=0)
        if alpha is not None and opacity_gap > 0:
            best = _by_opacity(best, m, alpha, [depth(k)[0] for k in inside], opacity_gap, min_area)
        ids = np.empty(len(inside), np.int32)
        for j, k in enumerate(inside):
            ids[j] = r if j == 0 else nxt
            new_owner[int(ids[j])] = int(k)
            if j:
                nxt += 1
        comp[m] = ids[best]
        changed = True
    if not changed:
        return None
    n_new = nxt - 1
    sizes = np.bincount(comp.ravel(), minlength=n_new + 1)
    owner = np.concatenate([owner, np.full(n_new - n, -1, owner.dtype)])
    for r, k in new_owner.items():
        owner[r] = k
    return (comp.astype(np.uint8) if n_new < 255 else comp), n_new, sizes, owner


def _by_opacity(best, m, alpha, boxes, gap, min_area):
    """Where the region's pixels lie in two or more boxes (a tall object seen at a slant covers its
    neighbour's side with its box), give each to the object whose opacity it is nearest, when the objects'
    opacities differ by at least ``gap``: each object's median opacity over the region's pixels in its
    own box only (a bottle 0.95, a pouch 0.6). Pixels in one box only keep the depth rule's answer."""
    inb = np.stack([b[m] for b in boxes])  # (objects, pixels)
    alone = inb & (inb.sum(axis=0) == 1)
    med = []
    for j in range(len(boxes)):
        if int(alone[j].sum()) < min_area:
            return best
        med.append(float(np.median(alpha[m][alone[j]])))
    med = np.asarray(med)
    if med.max() - med.min() < gap:
        return best
    shared = inb.sum(axis=0) >= 2
    near = np.argmin(np.abs(alpha[m][None, :] - med[:, None]) + np.where(inb, 0.0, np.inf), axis=0)
    out = best.copy()
    out[shared] = near[shared]
    return out


def label_maps(regions: Regions, placed: list[PlacedObject], op: OpacityField, part: np.ndarray,
               background: int = L.TABLE) -> L.LabelMap:
    """Semantic (``background``, the table, where no object, void on top), instance and part maps of the frame."""
    n, win = regions.n, regions.window
    sem_of = np.zeros(n + 1, np.uint8)
    inst_of = np.zeros(n + 1, np.uint8)
    for r in range(1, n + 1):
        if regions.owner[r] >= 0:
            sem_of[r] = placed[regions.owner[r]].class_id
            inst_of[r] = placed[regions.owner[r]].instance
    semantic = np.full(regions.shape, np.uint8(background))
    semantic[win] = regions.per_region(np.where(sem_of > 0, sem_of, background))
    if op.not_void is not None:  # regions never lie on void (outline_objects excludes it)
        np.copyto(semantic, np.uint8(L.VOID), where=op.void)
    instance = np.zeros(regions.shape, np.uint8)
    instance[win] = regions.per_region(inst_of)
    return L.LabelMap(semantic, instance, part)


def object_parts(regions: Regions, placed: list[PlacedObject], camera: Camera, blue, black, alpha, alpha_s,
                 light_level, cfg: MaskConfig, taxonomy: Taxonomy | None = None) -> np.ndarray:
    """Step 8 on each object's bounding box: its class's part spec (:mod:`.spec`) applied to its colour
    planes, opacity and placed-object priors. Classes without a spec keep part id 0."""
    part = np.zeros(regions.shape, np.uint8)
    owner_map = None
    tax = taxonomy or default_taxonomy()
    for k in regions.owners(placed):
        obj = placed[k]
        parts = cfg.parts.get(tax.semantic_classes[obj.class_id])
        if not parts:
            continue
        if owner_map is None:
            owner_map = np.zeros(regions.shape, np.int32)  # owner[0] + 1 = 0 outside the window
            owner_map[regions.window] = regions.per_region(regions.owner + 1, np.int32)
        ys, xs = bounding_window(owner_map == k + 1, 4)
        m = owner_map[ys, xs] == k + 1
        ppmm = pixels_per_mm(obj, camera)
        sub = part_labels(_planes(blue, black, alpha, light_level, (ys, xs), parts), alpha_s[ys, xs], m,
                          parts, cfg, ppmm, part_priors(obj, camera, parts, ppmm, (ys, xs)), tax)
        part[ys, xs][m] = sub[m]
    return part


def opacity_matte(alpha: np.ndarray, regions: Regions) -> np.ndarray:
    """The opacity on the objects and one pixel around them (their 3 x 3 dilation, computed on the
    regions' window grown by one pixel: it reaches no further), 0 elsewhere."""
    h, w = regions.shape
    win = regions.window
    ys1 = slice(max(0, win[0].start - 1), min(h, win[0].stop + 1))
    xs1 = slice(max(0, win[1].start - 1), min(w, win[1].stop + 1))
    objects1 = np.zeros((ys1.stop - ys1.start, xs1.stop - xs1.start), np.uint8)
    objects1[win[0].start - ys1.start : win[0].stop - ys1.start, win[1].start - xs1.start : win[1].stop - xs1.start] = \
        regions.per_region(regions.owner >= 0)
    near = cv2.dilate(objects1, disc(1))
    matte = np.zeros_like(alpha)
    matte[ys1, xs1] = cv2.copyTo(alpha[ys1, xs1], near, np.zeros(near.shape, alpha.dtype))
    return matte


def _robust_sd(values: np.ndarray) -> float:
    """Standard deviation from the median absolute deviation (1.4826 MAD), robust to a few outliers."""
    if values.size == 0:
        return 0.0
    sample = values[:: max(1, values.size // 20000)]
    med = _median(np.partition(sample, _median_kth(sample.size)))
    dev = np.subtract(sample, med)
    np.abs(dev, out=dev)
    dev.partition(_median_kth(dev.size))  # in place: dev is our own
    return float(1.4826 * _median(dev))


def _median_kth(n: int) -> tuple[int, ...]:
    return (n // 2,) if n % 2 else (n // 2 - 1, n // 2)


def _median(part: np.ndarray):
    """``np.median`` of an array already partitioned at :func:`_median_kth` (the middle element, or the
    mean of the middle two in the array's own dtype, as ``np.median`` takes it; without its NaN check's
    extra partition point and copy: the values are opacities, never NaN)."""
    n = part.size
    return part[n // 2] if n % 2 else np.mean(part[n // 2 - 1 : n // 2 + 1])


def _void_region(alpha: np.ndarray, any_foot: np.ndarray, cfg: MaskConfig) -> np.ndarray:
    """What is not screen: the monitor's bezel and the table show the same in both frames (opacity 1)
    and lie outside every placed object's footprint (``any_foot``: non-zero inside one; bool or the
    footprint label image), reaching the image border."""
    # Void reaches the image border: none there, none at all (the usual view, screen filling the frame);
    # the border tested first, on its four lines only.
    if not any(((alpha[e] >= 0.5) & (any_foot[e] == 0)).any()
               for e in ((0, slice(None)), (-1, slice(None)), (slice(None), 0), (slice(None), -1))):
        return np.zeros(alpha.shape, bool)
    cand = (alpha >= 0.5) & (any_foot == 0)
    n, comp, stats, _ = cv2.connectedComponentsWithStats(cand.astype(np.uint8), connectivity=8)
    out = np.zeros(alpha.shape, bool)
    h, w = alpha.shape
    for i in range(1, n):
        x, y, bw, bh, area = stats[i]
        if area < cfg.min_object_area or not (x == 0 or y == 0 or x + bw == w or y + bh == h):
            continue
        m = comp == i
        if float(np.median(alpha[m])) >= cfg.void_min_alpha:
            out |= m
    return out


def _planes(blue, black, alpha, light_level, crop, parts) -> dict[str, np.ndarray]:
    """The HSV colour planes of the object's window that its parts read (see :mod:`.spec`): "own" (the
    object's own colour from the black frame, background removed), "black", "blue" (the frames)."""
    ys, xs = crop
    need = set().union(*(p.spaces() for p in parts))
    out = {}
    if "own" in need:
        out["own"] = cv2.cvtColor(own_colour(black[ys, xs], alpha[ys, xs], light_level[ys, xs]),
                                  cv2.COLOR_RGB2HSV)
    for name, frame in (("black", black), ("blue", blue)):
        if name in need:
            out[name] = cv2.cvtColor(np.ascontiguousarray(frame[ys, xs]), cv2.COLOR_RGB2HSV)
    return out


def anchor_disc(obj: PlacedObject, camera: Camera, point_m, radius_px: float, crop) -> np.ndarray:
    """Bool mask (of the ``crop`` window) of a disc around an object-frame point, projected."""
    uv, front = camera.project((obj.rotation @ np.asarray(point_m, float) + obj.position)[None])
    ys, xs = crop
    out = np.zeros((ys.stop - ys.start, xs.stop - xs.start), np.uint8)
    if front[0]:
        centre = (int(round(uv[0, 0] - xs.start)), int(round(uv[0, 1] - ys.start)))
        cv2.circle(out, centre, max(1, int(round(radius_px))), 1, -1)
    return out.astype(bool)


def end_zone(obj: PlacedObject, camera: Camera, end: str, fraction: float, crop) -> np.ndarray:
    """Bool mask (of the ``crop`` window) of one end of the placed object's box: the last ``fraction`` of
    its length along its own ``end`` axis ("+x", "-x", "+y", "-y"), full width and height, projected."""
    axis = "xy".index(end[1])
    sign = 1.0 if end[0] == "+" else -1.0
    h = np.asarray(obj.half_extent, float)
    lo, hi = sign * h[axis], sign * h[axis] * (1.0 - 2.0 * fraction)
    corners = []
    for a in (lo, hi):
        for b in (-h[1 - axis], h[1 - axis]):
            for z in (0.0, 2.0 * h[2]):
                p = [0.0, 0.0, z]
                p[axis], p[1 - axis] = a, b
                corners.append(p)
    uv, front = camera.project(np.asarray(corners) @ obj.rotation.T + obj.position)
    ys, xs = crop
    out = np.zeros((ys.stop - ys.start, xs.stop - xs.start), np.uint8)
    if front.sum() >= 3:
        pts = np.rint(uv[front] - np.array([xs.start, ys.start])).astype(np.int32)
        cv2.fillConvexPoly(out, cv2.convexHull(pts), 1)
    return out.astype(bool)


def part_priors(obj: PlacedObject, camera: Camera, parts, px_per_mm: float, crop) -> dict:
    """Per part name, the masks of its placed-object priors on the ``crop`` window: "near" (the disc of
    its ``near`` point) and "zone" (its ``end`` of the box). Parts without such priors are absent."""
    out = {}
    for p in parts:
        priors = {}
        if p.near is not None:
            priors["near"] = anchor_disc(obj, camera, p.near.point_m, p.near.radius_mm * px_per_mm, crop)
        if p.end is not None:
            priors["zone"] = end_zone(obj, camera, p.end, p.end_fraction, crop)
        if priors:
            out[p.part] = priors
    return out


def part_labels(planes, alpha: np.ndarray, mask: np.ndarray, parts, cfg: MaskConfig,
                px_per_mm: float = 0.0, priors: dict | None = None, taxonomy: Taxonomy | None = None) -> np.ndarray:
    """Step 8 for one object: part ids inside ``mask`` (see :func:`monitorgen.mask.steps.part_regions`), the
    global ids of ``taxonomy`` (default: the project's own)."""
    part_classes = (taxonomy or default_taxonomy()).part_classes
    ids = {p.part: part_classes.index(p.part) for p in parts}
    return steps.part_regions(planes, alpha, mask, parts, ids, cfg.min_part_area, cfg.part_close_kernel,
                              px_per_mm, priors)

