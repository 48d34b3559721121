"""Every parameter of the mask pipeline, in one typed config with documented defaults.

Owns: :class:`MaskConfig` (the eight steps, the opacity matte, instance and part assignment; the parts
themselves come from a part spec, :mod:`monitorgen.mask.spec`, so no object's geometry or colours live in
code). Must not touch the
renderer, the capture's files or the ground truth: the defaults are physical reasoning about a monitor and
a camera, tuned on captures and measured by :mod:`monitorgen.quality`, never read from ground truth.

Colours are OpenCV 8-bit HSV: hue 0..180 (blue is 120), saturation and value 0..255.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

from .spec import PartSpecs, default_spec

QUANTISERS = ("histogram", "kmeans")


@dataclass(frozen=True)
class ClassCue:
    """What tells an object class apart without a placed pose (``monitorgen.mask.poseless``): ranges of the
    region's opacity median, 10th and 90th percentile (from the blue/black pair) and of the aspect of its
    minimum-area rectangle. A region takes the class whose ranges it misses by least."""

    name: str
    median_alpha: tuple[float, float] = (0.0, 1.0)
    p90_alpha: tuple[float, float] = (0.0, 1.0)
    aspect: tuple[float, float] = (1.0, 100.0)
    p10_alpha: tuple[float, float] = (0.0, 1.0)

    def ranges(self):
        return (("median_alpha", self.median_alpha), ("p90_alpha", self.p90_alpha), ("aspect", self.aspect),
                ("p10_alpha", self.p10_alpha))


# The default object set's cues, measured on the auto-labels' opacity of 127 ground-truth objects (seeds
# 42-49 at 640 px, 6 poses each; 5th-95th percentiles: transfusion_bag median 0.61-0.87, p90 0.90-1.00,
# aspect 1.13-2.20; medical_bag 0.23-0.64, 0.64-0.76, 1.17-2.48; bottle 0.91-0.98, 1.00, 1.67-3.25).
# The 10th percentile tells a bottle (opaque up to its blurred outline) from a bag (its film margin around
# the chambers), where a bag cut by the frame keeps only its opaque chambers in view and reads as opaque
# as a bottle by median and 90th percentile: over 206 objects of make train's capture and seeds 102 and
# 113-117 (320 and 480 px), bottles 0.72-0.88, transfusion bags 0.15-0.44, pouches 0.07-0.52.
DEFAULT_CUES = (
    ClassCue("transfusion_bag", median_alpha=(0.55, 0.9), p90_alpha=(0.85, 1.0), aspect=(1.0, 2.3),
             p10_alpha=(0.0, 0.6)),
    ClassCue("medical_bag", median_alpha=(0.1, 0.7), p90_alpha=(0.4, 0.82), aspect=(1.0, 2.8),
             p10_alpha=(0.0, 0.6)),
    ClassCue("bottle", median_alpha=(0.88, 1.0), p90_alpha=(0.97, 1.0), aspect=(1.5, 4.0),
             p10_alpha=(0.65, 1.0)),
)


@dataclass(frozen=True)
class MaskConfig:
    """Parameters of the eight-step pipeline (paper section 2.2.2, variant B) and of the opacity matte.

    Sizes in pixels are for a 480 x 480 image and scale with ``sqrt(H * W) / 480`` (see :meth:`scaled`),
    so a small test capture and the default capture run the same pipeline.
    """

    # Step 1 / 6: morphological closing of each colour channel removes sensor noise specks smaller than the
    # kernel (odd size; 1 turns it off).
    close_kernel: int = 3
    # Step 2 / 6: colour quantisation. "histogram" runs Lloyd's k-means on the colour histogram (bins of
    # 2**(8 - histogram_bits) levels, weighted by their counts) and labels pixels through a look-up table;
    # "kmeans" runs cv2.kmeans on every pixel. Both start from the same seeded k-means++ centres.
    quantiser: str = "histogram"
    # Steps 2-3 (quantise, HSV) run on the blue frame area-averaged by this factor (1 = full resolution), but
    # never below 120 px a side.
    screen_scale: int = 2
    clusters: int = 8
    kmeans_iterations: int = 12
    kmeans_epsilon: float = 0.25
    histogram_bits: int = 6
    # Step 3: the screen in the blue frame: quantised colours of blue hue whose saturation is at least this
    # fraction of the screen's median saturation (exposure, white balance and the panel's own saturation
    # move the absolute numbers) and whose pair difference is at least half the median one (a blue cap is
    # blue but opaque).
    screen_hue: tuple[int, int] = (100, 140)
    screen_saturation_fraction: float = 0.9
    screen_min_value_fraction: float = 0.45
    # ... and whose pair difference is at least this fraction of its local upper envelope (window wider than
    # any object, px at 480): a faint film that fell into a screen-coloured cluster is not screen.
    envelope_fraction: float = 0.85
    envelope_window: int = 160
    # Step 6: the object's own light in the black frame, above the screen's light there (black level,
    # glare) by this many levels, confirms a faint region.
    black_min_value: int = 12
    # Opacity alpha = 1 - (blue_B - black_B) / screen_B; screen_B is the screen's own blue-minus-black level
    # estimated from background pixels (normalised convolution, Gaussian sigma, grown over `iterations`
    # rounds by pixels with opacity below `reject`), or 255 ("fixed", the ideal monitor).
    opacity_screen: str = "estimated"
    opacity_screen_sigma: float = 8.0
    opacity_iterations: int = 12
    opacity_reject: float = 0.05
    # Classes whose objects are mostly a nearly clear film (a pouch): under glare the growth may take the
    # film for screen. Where it took part of such an object's footprint and, just inside the footprint's
    # edge, the faint pixels dim the screen's pair difference just outside by at least film_min_step on
    # average (a region-level test), the level is refitted without growing there (films.recover_films).
    film_classes: tuple[str, ...] = ("medical_bag",)
    film_min_step: float = 0.04
    # ... and where the screen mask itself holds at least this share of such an object's core (a film
    # fainter than 1 - envelope_fraction passes step 3's screen test), the same edge test decides.
    film_screen_fraction: float = 0.5
    # The edge test needs at least this many faint pixels in the hull's inner band (a film cut by the frame
    # shows little of its band; the four-standard-error test guards the few).
    film_min_band: int = 8
    # Glare past the blue frame's clip (its blue channel at full scale, the black frame below it) is screen
    # light: it seeds the level fit, so the level there is the clipped pair difference and the glare reads
    # clear (screen.clipped_screen). False: the level is fitted from the HSV screen only.
    clip_glare: bool = True
    # A shadow cast on the screen (the arm's under the key light) dims its picture and the glare on its
    # glass by one factor: the level's growth crosses a step where the pair difference and the black frame
    # step by the same ratio, |ln(d_c / d_n) - ln(b_c / b_n)| <= shadow_step_tolerance, a step of at least
    # shadow_step_min_ratio, the black frame at least shadow_step_min_light x the level (glare: elsewhere
    # a shadowed screen keeps its colour and is screen anyway; screen.shadow_step_cells). 0 turns it off.
    shadow_step_tolerance: float = 0.04
    shadow_step_min_ratio: float = 0.7
    shadow_step_min_light: float = 0.25
    # Screen regions smaller than this (px at 480 x 480) do not seed the level fit.
    min_seed_area: int = 400
    # A pixel is object when its (smoothed) opacity passes max(alpha_threshold, alpha_noise_factor x the
    # screen's robust opacity noise), or shows own light in the black frame at half that opacity.
    alpha_threshold: float = 0.08
    alpha_noise_factor: float = 4.0
    alpha_smooth_sigma: float = 0.8
    # Shadows: the screen reflects some room light, so an object's cast shadow reads as a faint opacity;
    # a region of candidates fainter than shadow_max_alpha whose median light in the black frame lies at
    # least shadow_min_darkening levels below the screen's there is a shadow (a film adds its own light).
    # shadow_max_alpha 0 turns the test off.
    shadow_max_alpha: float = 0.25
    shadow_min_darkening: float = 2.0
    # ... and by at least this share of what its opacity a predicts for a shadow, a x the screen's light G
    # (a shadow dims all of it, b = (1 - a) G: ratio 0.49 measured; a film adds its own light a F, so a
    # clear film under glare darkens it by a (G - F): ratio 0.08 measured). 0 turns the ratio test off.
    shadow_min_ratio: float = 0.25
    # Void (bezel, table): opaque regions (median opacity >= void_min_alpha) touching the image border
    # outside every placed object's footprint; the screen is everything else.
    void_min_alpha: float = 0.9
    # Steps 3/7: edges. Near an object's outline a pixel belongs to it when its opacity is at least this
    # fraction of the object's interior opacity nearby (anti-aliased and blurred edges: half coverage).
    # 0.55 (was 0.6, chosen on captures of an older capture version): on the current captures the
    # outlines at 0.6 lost 2-40 x more pixels just inside the true outline than they added outside it
    # (seeds 10-13 at 320-640, 0 and 1 at 480); 0.55 raised every class IoU there but one (docs/mask.md).
    edge_fraction: float = 0.55
    edge_band: int = 3
    edge_ring_start: int = 2
    # Steps 4/7: regions smaller than this are noise, not objects (pixels at 480 x 480).
    min_object_area: int = 80
    # Instances: a contour takes the class of the placed object whose projected footprint it overlaps most;
    # a contour overlapping no placed object's (dilated) footprint is dropped.
    footprint_margin: int = 12
    # Touching objects split by their placed boxes: where two boxes overlap, pixels go to the object whose
    # own opacity (median in its box alone) they are nearest, when the two differ by at least this (a
    # bottle 0.95 beside a pouch 0.6); 0 keeps the depth-in-box rule everywhere.
    split_opacity_gap: float = 0.2
    # Step 8: parts, per class, from a part spec (monitorgen/mask/specs/default.toml unless given:
    # `monitorgen mask --parts FILE`); a class without one keeps part id 0.
    parts: PartSpecs = field(default_factory=default_spec)
    min_part_area: int = 20
    part_close_kernel: int = 5
    # Without placed poses (monitorgen.mask.poseless): touching objects split where the region eroded by a
    # disc of neck_px (px at 480) falls apart; classes from class_cues when several are present; each
    # object's box cast onto the monitor's surface at screen_plane_z_m in the rig's world frame (the
    # rig's calibration; monitorgen's own cell: 0.0405 m, the objects' base in its manifests), box_height_m high.
    neck_px: int = 6
    # ... into cores that are each an object's body: half as wide (the largest disc inside the region there)
    # as at least this many mm (every object of the set is wider: the bottle 24.6 mm; a pouch's tube and
    # connector, a syringe's barrel and a bag's port cap are narrower: 5-13 mm); 0 splits at any core.
    neck_min_body_mm: float = 18.0
    class_cues: tuple[ClassCue, ...] = DEFAULT_CUES
    screen_plane_z_m: float = 0.0405
    # ... and the screen's emitting area there (centre x, y and half sizes, m; monitorgen's cell: 0.708 x
    # 0.398 m about the origin), which stands in for the footprints in the void test
    screen_centre_m: tuple[float, float] = (0.0, 0.0)
    screen_half_m: tuple[float, float] = (0.354, 0.199)
    box_height_m: float = 0.004

    def __post_init__(self) -> None:
        if self.quantiser not in QUANTISERS:
            raise ValueError(f"quantiser must be one of {QUANTISERS}, got {self.quantiser!r}")
        if self.close_kernel < 1 or self.close_kernel % 2 == 0:
            raise ValueError(f"close_kernel must be odd and >= 1, got {self.close_kernel}")
        if not 2 <= self.clusters <= 64:
            raise ValueError(f"clusters must be in 2..64, got {self.clusters}")
        if not 3 <= self.histogram_bits <= 7:
            raise ValueError(f"histogram_bits must be in 3..7, got {self.histogram_bits}")
        if self.opacity_screen not in ("estimated", "fixed"):
            raise ValueError(f"opacity_screen must be 'estimated' or 'fixed', got {self.opacity_screen!r}")

    def scaled(self, height: int, width: int) -> "MaskConfig":
        """The same config with pixel sizes scaled from 480 x 480 to an H x W image."""
        s = (height * width) ** 0.5 / 480.0
        area = s * s

        def odd(n: int) -> int:
            return max(1, int(round(n * s)) | 1) if n > 1 else n

        return replace(
            self,
            min_object_area=max(4, int(round(self.min_object_area * area))),
            min_part_area=max(2, int(round(self.min_part_area * area))),
            min_seed_area=max(8, int(round(self.min_seed_area * area))),
            footprint_margin=max(2, int(round(self.footprint_margin * s))),
            envelope_window=max(16, int(round(self.envelope_window * s))),
            screen_scale=max(1, min(self.screen_scale, min(height, width) // 120)),
            opacity_screen_sigma=max(4.0, self.opacity_screen_sigma * s),
            part_close_kernel=odd(self.part_close_kernel),
            parts=self.parts.scaled(s),
        )

    def as_dict(self) -> dict:
        """JSON-ready parameters (written into dataset.json so a dataset says how it was made)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "parts":
                v = v.as_dict()
            elif f.name == "class_cues":
                v = [{"name": c.name, **{k: list(r) for k, r in c.ranges()}} for c in v]
            out[f.name] = v
        return out
