"""Every parameter of the mask pipeline, in one typed config with documented defaults.

Owns: :class:`MaskConfig` (the eight steps, the opacity matte, instance and part assignment) and
:class:`PartRange` (the colour/opacity range that picks one part inside an object). Must not touch the
renderer, the capture's files or the ground truth: the defaults are physical reasoning about a monitor and
a camera, tuned on captures and measured by :mod:`monitorgen.quality`, never read from ground truth.

Colours are OpenCV 8-bit HSV: hue 0..180 (blue is 120), saturation and value 0..255.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

QUANTISERS = ("histogram", "kmeans")


@dataclass(frozen=True)
class PartRange:
    """One part's appearance inside its object, tested on the object's own (background-free) colour.

    A pixel matches when its hue lies in ``hue`` (wrapping past 180 when lo > hi), its saturation and value
    in ``saturation`` / ``value``, and its opacity in ``alpha``. Unmatched object pixels get the class's
    ``fallback`` part. ``most_opaque`` marks the part found by opacity first (the seal), before colour.
    """

    part: str
    hue: tuple[int, int] = (0, 180)
    saturation: tuple[int, int] = (0, 255)
    value: tuple[int, int] = (0, 255)
    alpha: tuple[float, float] = (0.0, 1.0)
    most_opaque: bool = False


def _default_parts() -> dict[str, tuple[PartRange, ...]]:
    # The transfusion bag's three chambers: the central chamber holds the light-brown fluid (a warm hue,
    # clearly saturated); the seal is the most opaque part of the bag (a solid cap), found by opacity;
    # everything else (clear and milky chambers, film, lug) is "other".
    return {
        "transfusion_bag": (
            PartRange("transfusion_bag_seal", alpha=(0.55, 1.0), most_opaque=True),
            PartRange("transfusion_bag_center", hue=(5, 35), saturation=(60, 255), value=(40, 255)),
            PartRange("transfusion_bag_other"),
        ),
    }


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
    clusters: int = 8
    kmeans_iterations: int = 12
    kmeans_epsilon: float = 0.25
    histogram_bits: int = 6
    # Step 3: the screen in the blue frame (cluster colours inside this HSV range are background). The value
    # floor is relative to the screen's own median brightness so exposure jitter does not move it.
    screen_hue: tuple[int, int] = (100, 140)
    screen_min_saturation: int = 150
    screen_min_value_fraction: float = 0.45
    # Step 6: the object in the black frame: value above the screen's black level by this many levels.
    black_min_value: int = 10
    # Opacity alpha = 1 - (blue_B - black_B) / screen_B; screen_B is the screen's own blue-minus-black level
    # estimated from background pixels (normalised convolution, Gaussian sigma below) or 255 ("fixed").
    opacity_screen: str = "estimated"
    opacity_screen_sigma: float = 24.0
    # A pixel is object when its (smoothed) opacity passes this threshold, or the quantised blue frame
    # says so and the black frame shows light there.
    alpha_threshold: float = 0.06
    alpha_smooth_sigma: float = 0.8
    # Steps 3/7: edges. Near an object's outline a pixel belongs to it when its opacity is at least this
    # fraction of the object's interior opacity nearby (anti-aliased and blurred edges: half coverage).
    edge_fraction: float = 0.5
    edge_band: int = 3
    # Steps 4/7: regions smaller than this are noise, not objects (pixels at 480 x 480).
    min_object_area: int = 80
    # Instances: a contour takes the class of the placed object whose projected footprint it overlaps most;
    # a contour overlapping no placed object's (dilated) footprint is dropped.
    footprint_margin: int = 12
    # Step 8: parts, per class, in priority order (the first matching range wins).
    parts: dict[str, tuple[PartRange, ...]] = field(default_factory=_default_parts)
    min_part_area: int = 20
    part_close_kernel: int = 5
    seed: int = 0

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
            footprint_margin=max(2, int(round(self.footprint_margin * s))),
            opacity_screen_sigma=max(4.0, self.opacity_screen_sigma * s),
            part_close_kernel=odd(self.part_close_kernel),
        )

    def as_dict(self) -> dict:
        """JSON-ready parameters (written into dataset.json so a dataset says how it was made)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "parts":
                v = {c: [vars(p) | {} for p in ranges] for c, ranges in v.items()}
            out[f.name] = v
        return out
