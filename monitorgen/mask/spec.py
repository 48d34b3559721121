"""Part specs: how step 8 finds the parts of each class, read from a versioned TOML file.

Owns :class:`PartSpec` (one part's cues and priors), :class:`PartSpecs` (every class's parts, with the
file's name and sha256), :func:`load_spec` / :func:`parse_spec` (reading and checking a spec file:
every mistake a user can make is one :class:`~monitorgen.errors.MonitorgenError` line) and
:func:`default_spec` (``monitorgen/mask/specs/default.toml``, the project's own objects). Must not touch
images, the capture or the ground truth: a spec is plain data that :mod:`monitorgen.mask.parts` applies.
The file format is documented in docs/mask.md ("Part specs").

A part is claimed from an object's pixels by (the paper's step 8):

* cues: an HSV range (OpenCV 8-bit: hue 0..180, saturation and value 0..255) tested on one of three
  colour planes, ``own`` (the object's own colour ``F = (I_black - (1 - a) G) / a``, background removed),
  ``black`` or ``blue`` (the raw frames), and an opacity range (``alpha``, from the blue/black pair);
* a selection among the matching regions: ``largest``, ``most_opaque`` (highest mean opacity) or ``all``;
* geometric priors a user can give without a CAD model: ``outline`` (``touches``: the region reaches the
  object's outline, as a cap sticking out of a bag; ``inside``: it does not; ``frame_edge_outline``:
  whether the frame's edge counts as outline, by default only for a part with a colour key), ``end`` (the region lies at
  one end, ``+x`` / ``-x`` / ``+y`` / ``-y``, of the placed object's box, within ``end_fraction`` of its
  length), a colour ``key`` the region must hold (the seal's blue cap), and ``near`` (a point in the
  object's frame and a radius: the region must overlap that disc; with a ``key``, only where no region
  holds the key, i.e. the key is out of frame);
* a finish: ``fill_holes``, a growth by ``grow_px`` pixels (at 480 px) plus ``grow_mm`` millimetres
  (turned into pixels with the object's depth) into pixels of opacity >= ``grow_alpha``, or, without
  ``grow_alpha``, to the region's half-opacity line.

Parts are claimed in ``priority`` order (1 first), each from the pixels no earlier part took; one part of
a class may be ``rest = true``: every object pixel no other part took. Without a rest part those pixels,
and every pixel of a class the spec does not list, keep part id 0 (unlabelled): parts are never guessed.
Class and part names are the object set's (its taxonomy, :mod:`monitorgen.taxonomy`): :func:`check_spec`
refuses a spec naming a class or part the capture's taxonomy lacks.
Two parts of one priority must be disjoint by construction (an opacity range, a hue/saturation/value range
in the same colour plane, opposite outline or end priors): otherwise both would claim one pixel.
"""

from __future__ import annotations

import hashlib
import tomllib
from dataclasses import asdict, dataclass, replace
from importlib import resources
from pathlib import Path

from ..errors import MonitorgenError
from ..taxonomy import Taxonomy

FORMAT = "monitorgen-part-spec"
VERSION = 1
SPACES = ("own", "black", "blue")
SELECTS = ("largest", "most_opaque", "all")
OUTLINES = ("any", "touches", "inside")
ENDS = ("+x", "-x", "+y", "-y")
FULL_HUE, FULL_BYTE, FULL_ALPHA = (0, 180), (0, 255), (0.0, 1.0)


@dataclass(frozen=True)
class ColourRange:
    """An HSV range on one colour plane. ``hue`` wraps past 180 when ``lo > hi`` (written ``[170, 190]``)."""

    space: str = "own"
    hue: tuple[int, int] = FULL_HUE
    saturation: tuple[int, int] = FULL_BYTE
    value: tuple[int, int] = FULL_BYTE

    @property
    def is_full(self) -> bool:
        return self.hue == FULL_HUE and self.saturation == FULL_BYTE and self.value == FULL_BYTE


@dataclass(frozen=True)
class ColourKey:
    """A colour a part's region must hold: at least ``min_pixels`` (at 480 px) and ``min_fraction`` of it."""

    colour: ColourRange
    min_pixels: int = 0
    min_fraction: float = 0.0


@dataclass(frozen=True)
class Near:
    """A disc around ``point_m`` (the object's frame, metres) of ``radius_mm``, projected with its pose."""

    point_m: tuple[float, float, float]
    radius_mm: float


@dataclass(frozen=True)
class PartSpec:
    """One part of a class: its cues, selection, priors and finish (see the module docstring)."""

    part: str
    priority: int = 1
    rest: bool = False
    colour: ColourRange = ColourRange()
    alpha: tuple[float, float] = FULL_ALPHA
    select: str = "largest"
    outline: str = "any"
    end: str | None = None
    end_fraction: float = 0.25
    key: ColourKey | None = None
    near: Near | None = None
    frame_edge_outline: bool | None = None
    fill_holes: bool = False
    grow_px: int = 0
    grow_mm: float = 0.0
    grow_alpha: float | None = None

    def scaled(self, s: float) -> "PartSpec":
        """Pixel sizes (given at 480 px) at an image of ``s`` times that side."""
        area = s * s
        key = self.key and replace(self.key, min_pixels=int(round(self.key.min_pixels * area)))
        return replace(self, grow_px=int(round(self.grow_px * s)), key=key)

    def spaces(self) -> set[str]:
        """The colour planes this part reads."""
        out = set() if self.colour.is_full else {self.colour.space}
        return out | ({self.key.colour.space} if self.key else set())


@dataclass(frozen=True)
class PartSpecs:
    """Every class's parts, in claiming order (priority, then file order; the rest part last)."""

    classes: dict[str, tuple[PartSpec, ...]]
    name: str = ""
    sha256: str = ""
    source: str = ""

    def get(self, class_name: str, default=None):
        return self.classes.get(class_name, default)

    def __getitem__(self, class_name: str) -> tuple[PartSpec, ...]:
        return self.classes[class_name]

    def scaled(self, s: float) -> "PartSpecs":
        return replace(self, classes={c: tuple(p.scaled(s) for p in ps) for c, ps in self.classes.items()})

    def as_dict(self) -> dict:
        """JSON-ready (dataset.json records it): format, name, sha256 of the file's bytes, source, classes."""
        return {"format": FORMAT, "version": VERSION, "name": self.name, "sha256": self.sha256,
                "source": self.source,
                "classes": {c: [asdict(p) for p in ps] for c, ps in self.classes.items()}}


# --- reading and checking ----------------------------------------------------------------------------


class _Reader:
    """Takes keys out of one TOML table, so the keys left at the end are unknown (typos): an error."""

    def __init__(self, table, where: str, file: str):
        if not isinstance(table, dict):
            raise MonitorgenError(f"{file}: {where} must be a table")
        self.t, self.where, self.file = dict(table), where, file

    def fail(self, msg: str):
        raise MonitorgenError(f"{self.file}: {self.where}: {msg}")

    def take(self, key, kind, default=None):
        if key not in self.t:
            return default
        v = self.t.pop(key)
        ok = isinstance(v, kind) and not (isinstance(v, bool) and kind in (int, float, (int, float)))
        if not ok:
            name = {str: "a string", bool: "true or false", int: "an integer", (int, float): "a number",
                    dict: "a table", list: "a list"}.get(kind, str(kind))
            self.fail(f"{key!r} must be {name}, got {v!r}")
        return v

    def range(self, key, domain, integer: bool, default, wrap: bool = False):
        v = self.take(key, list)
        if v is None:
            return default
        kind = int if integer else (int, float)
        if len(v) != 2 or not all(isinstance(x, kind) and not isinstance(x, bool) for x in v):
            self.fail(f"{key!r} must be [lo, hi], two {'integers' if integer else 'numbers'}, got {v!r}")
        lo, hi = v
        top = domain[1] * 2 if wrap else domain[1]
        if lo > hi:
            hint = f" (a hue range wraps when written past {domain[1]}, e.g. [170, 190])" if wrap else ""
            self.fail(f"{key!r} range {v} is inverted (lo > hi){hint}")
        if hi < domain[0] or lo > top:
            self.fail(f"{key!r} range {v} is empty: it lies outside {domain[0]}..{domain[1]}")
        if lo < domain[0] or hi > top:
            self.fail(f"{key!r} range {v} reaches outside {domain[0]}..{top}")
        if wrap and hi > domain[1]:
            if hi - domain[1] >= lo:
                self.fail(f"{key!r} range {v} wraps onto itself (more than the whole hue circle)")
            return (int(lo), int(hi - domain[1]))  # lo > hi: the wrapped form in_hsv_range tests
        return (lo, hi) if integer else (float(lo), float(hi))

    def done(self):
        if self.t:
            self.fail(f"unknown key(s) {', '.join(sorted(map(repr, self.t)))}")


def _colour(r: _Reader, default_space: str = "own") -> ColourRange:
    space = r.take("space", str, default_space)
    if space not in SPACES:
        r.fail(f"'space' must be one of {', '.join(SPACES)}, got {space!r}")
    return ColourRange(space, r.range("hue", FULL_HUE, True, FULL_HUE, wrap=True),
                       r.range("saturation", FULL_BYTE, True, FULL_BYTE),
                       r.range("value", FULL_BYTE, True, FULL_BYTE))


def _full_part_name(name: str, class_name: str, taxonomy: Taxonomy | None) -> str:
    """A part's full name ``<class>_<part>`` from the spec's ``part`` (short, or already full); with a
    taxonomy, one of its part classes or an error naming the class's parts."""
    if taxonomy is None:
        return name if name.startswith(class_name + "_") else f"{class_name}_{name}"
    known = [taxonomy.part_classes[p] for p in taxonomy.parts_of.get(taxonomy.class_id(class_name), ())]
    full = name if name in known else f"{class_name}_{name}"
    if full not in known:
        raise MonitorgenError(f"unknown part {name.removeprefix(class_name + '_')!r} of {class_name} (known: "
                              f"{', '.join(k.removeprefix(class_name + '_') for k in known) or 'none'})")
    return full


def _part(table, class_name: str, index: int, file: str, taxonomy: Taxonomy | None = None) -> PartSpec:
    r = _Reader(table, f"classes.{class_name}.parts[{index}]", file)
    name = r.take("part", str)
    if name is None:
        r.fail("needs 'part' (the part's name)")
    try:
        full = _full_part_name(name, class_name, taxonomy)
    except MonitorgenError as e:
        r.fail(str(e))
    r.where += f" ({full.removeprefix(class_name + '_')})"
    rest = r.take("rest", bool, False)
    priority = r.take("priority", int, 1)
    if priority < 1:
        r.fail(f"'priority' must be >= 1, got {priority}")
    colour = _colour(_Reader(r.take("colour", dict, {}), r.where + ".colour", file))
    alpha = r.range("alpha", FULL_ALPHA, False, FULL_ALPHA)
    select = r.take("select", str, "largest")
    if select not in SELECTS:
        r.fail(f"'select' must be one of {', '.join(SELECTS)}, got {select!r}")
    outline = r.take("outline", str, "any")
    if outline not in OUTLINES:
        r.fail(f"'outline' must be one of {', '.join(OUTLINES)}, got {outline!r}")
    end = r.take("end", str)
    if end is not None and end not in ENDS:
        r.fail(f"'end' must be one of {', '.join(ENDS)}, got {end!r}")
    end_fraction = float(r.take("end_fraction", (int, float), 0.25))
    if not 0.0 < end_fraction <= 1.0:
        r.fail(f"'end_fraction' must lie in (0, 1], got {end_fraction}")
    key = None
    if "key" in r.t:
        k = _Reader(r.take("key", dict), r.where + ".key", file)
        min_pixels = k.take("min_pixels", int, 0)
        min_fraction = float(k.take("min_fraction", (int, float), 0.0))
        if min_pixels < 0 or not 0.0 <= min_fraction <= 1.0:
            k.fail("'min_pixels' must be >= 0 and 'min_fraction' in [0, 1]")
        key = ColourKey(_colour(k), min_pixels, min_fraction)
        k.done()
    near = None
    if "near" in r.t:
        n = _Reader(r.take("near", dict), r.where + ".near", file)
        point = n.take("point_m", list)
        radius = n.take("radius_mm", (int, float))
        if point is None or radius is None:
            n.fail("needs 'point_m' ([x, y, z] in the object's frame, metres) and 'radius_mm'")
        if len(point) != 3 or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in point):
            n.fail(f"'point_m' must be three numbers, got {point!r}")
        if radius <= 0:
            n.fail(f"'radius_mm' must be > 0, got {radius}")
        near = Near(tuple(float(x) for x in point), float(radius))
        n.done()
    frame_edge_outline = r.take("frame_edge_outline", bool)
    fill_holes = r.take("fill_holes", bool, False)
    grow_px = r.take("grow_px", int, 0)
    grow_mm = float(r.take("grow_mm", (int, float), 0.0))
    grow_alpha = r.take("grow_alpha", (int, float))
    if grow_px < 0 or grow_mm < 0:
        r.fail("'grow_px' and 'grow_mm' must be >= 0")
    if grow_alpha is not None and not 0.0 <= grow_alpha <= 1.0:
        r.fail(f"'grow_alpha' must lie in [0, 1], got {grow_alpha}")
    r.done()
    spec = PartSpec(full, priority, rest, colour, alpha, select, outline, end, end_fraction, key, near,
                    frame_edge_outline, fill_holes, grow_px, grow_mm, None if grow_alpha is None else float(grow_alpha))
    if rest and spec != PartSpec(full, priority, True):
        r.fail("a rest part takes every pixel no other part took: it has no cues, priors or finish")
    return spec


def _disjoint(a: tuple, b: tuple, wrap: bool = False) -> bool:
    """Whether two closed ranges share no value (hue ranges with lo > hi wrap past 180)."""
    def pieces(r):
        lo, hi = r
        return [(lo, 180), (0, hi)] if wrap and lo > hi else [(lo, hi)]
    return all(x[1] < y[0] or y[1] < x[0] for x in pieces(a) for y in pieces(b))


def disjoint_by_construction(a: PartSpec, b: PartSpec) -> bool:
    """Whether no pixel can match both parts' cues and priors (so their order does not matter)."""
    if _disjoint(a.alpha, b.alpha):
        return True
    if {a.outline, b.outline} == {"touches", "inside"}:
        return True
    if a.end and b.end and a.end[1] == b.end[1] and a.end != b.end and a.end_fraction + b.end_fraction <= 1.0:
        return True
    ca, cb = a.colour, b.colour
    if ca.space == cb.space and (_disjoint(ca.hue, cb.hue, wrap=True) or _disjoint(ca.saturation, cb.saturation)
                                 or _disjoint(ca.value, cb.value)):
        return True
    return False


def _check_class(cname: str, taxonomy: Taxonomy, file: str) -> None:
    things = [taxonomy.semantic_classes[c] for c in taxonomy.thing_ids]
    if cname not in things:
        raise MonitorgenError(f"{file}: unknown class {cname!r} (the object set's thing classes: {', '.join(things)})")


def parse_spec(text: str, file: str = "<spec>", name: str | None = None, taxonomy: Taxonomy | None = None) -> PartSpecs:
    """A spec from its TOML text, checked (one :class:`MonitorgenError` line per mistake, naming ``file``).

    Class and part names are checked against ``taxonomy`` when one is given; without one only their form is,
    and :func:`check_spec` checks them once the capture's taxonomy is known (``monitorgen mask`` does, before
    anything is written)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise MonitorgenError(f"{file}: not valid TOML ({e})") from None
    top = _Reader(doc, "top level", file)
    if top.take("format", str) != FORMAT:
        top.fail(f"needs format = {FORMAT!r}")
    version = top.take("version", int)
    if version != VERSION:
        top.fail(f"version {version!r} is not supported (this monitorgen reads version {VERSION})")
    spec_name = top.take("name", str, name or Path(file).stem)
    top.take("description", str)
    classes_t = top.take("classes", dict, {})
    top.done()
    classes = {}
    for cname, table in classes_t.items():
        if taxonomy is not None:
            _check_class(cname, taxonomy, file)
        c = _Reader(table, f"classes.{cname}", file)
        parts_t = c.take("parts", list)
        c.done()
        if not parts_t:
            c.fail("needs at least one [[classes.%s.parts]] table" % cname)
        parts = [_part(t, cname, i, file, taxonomy) for i, t in enumerate(parts_t)]
        seen = set()
        for p in parts:
            if p.part in seen:
                c.fail(f"part {p.part!r} is listed twice")
            seen.add(p.part)
        rests = [p for p in parts if p.rest]
        if len(rests) > 1:
            c.fail(f"parts {rests[0].part!r} and {rests[1].part!r} are both rest = true: both would claim "
                   f"every pixel no other part took")
        claims = [p for p in parts if not p.rest]
        for i, a in enumerate(claims):
            for b in claims[i + 1:]:
                if a.priority == b.priority and not disjoint_by_construction(a, b):
                    c.fail(f"parts {a.part!r} and {b.part!r} have one priority ({a.priority}) and cues that "
                           f"overlap (opacity, colour in one plane, outline or end): both would claim one "
                           f"pixel; give them different priorities or disjoint ranges")
        order = sorted(claims, key=lambda p: p.priority) + rests  # sorted() is stable: file order within
        classes[cname] = tuple(order)
    return PartSpecs(classes, spec_name, hashlib.sha256(text.encode()).hexdigest(), file)


def check_spec(spec: PartSpecs, taxonomy: Taxonomy) -> PartSpecs:
    """``spec`` checked against the capture's taxonomy: every class a thing class of it, every part one of that
    class's parts (one :class:`MonitorgenError` line naming the spec's file otherwise). Returns the spec with
    each part's full name as the taxonomy spells it."""
    file = spec.source or spec.name or "<spec>"
    classes = {}
    for cname, parts in spec.classes.items():
        _check_class(cname, taxonomy, file)
        out = []
        for k, p in enumerate(parts):
            short = p.part.removeprefix(cname + "_")
            try:
                full = _full_part_name(p.part if p.part in taxonomy.part_classes else short, cname, taxonomy)
            except MonitorgenError as e:
                raise MonitorgenError(f"{file}: classes.{cname}.parts[{k}]: {e}") from None
            out.append(replace(p, part=full))
        classes[cname] = tuple(out)
    return replace(spec, classes=classes)


def part_ids(spec: PartSpecs, taxonomy: Taxonomy) -> dict[str, int]:
    """The global part id of every part a (checked) spec names, by its full name."""
    return {p.part: taxonomy.part_classes.index(p.part) for ps in spec.classes.values() for p in ps}


def load_spec(path: str | Path) -> PartSpecs:
    """The spec file at ``path``, checked (a missing or unreadable file is one error line too)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise MonitorgenError(f"{path}: cannot read the part spec ({e.strerror or e})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise MonitorgenError(f"{path}: the part spec is not UTF-8 text") from None
    spec = parse_spec(text, str(path))
    return replace(spec, sha256=hashlib.sha256(data).hexdigest())


_DEFAULT: list[PartSpecs] = []


def spec_text(name: str = "default") -> str:
    """The text of a spec shipped with the package (``monitorgen/mask/specs/NAME.toml``)."""
    return resources.files("monitorgen.mask").joinpath("specs", f"{name}.toml").read_text("utf-8")


def packaged_spec(name: str) -> PartSpecs:
    """A spec shipped with the package, by name (``default``, ``bag_b``...)."""
    try:
        text = spec_text(name)
    except (FileNotFoundError, OSError):
        raise MonitorgenError(f"no packaged part spec {name!r}") from None
    return parse_spec(text, f"monitorgen/mask/specs/{name}.toml", name)


def default_spec() -> PartSpecs:
    """The packaged default spec (the project's own objects), parsed once."""
    if not _DEFAULT:
        _DEFAULT.append(packaged_spec("default"))
    return _DEFAULT[0]
