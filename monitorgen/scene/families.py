"""Design families (docs/objects.md, "Design families"): one ``[[families]]`` entry of an object-set file
describes a whole family of designs of one class -- ranges and choices for sizes and proportions, chamber
layout, fill level and tint, port / cap / nozzle shapes and colours, label sleeves -- and the capture draws
one design from it per object and pose.

Owns parsing a family (:func:`parse_family`), drawing a design from a generator (:meth:`Family.sample`:
the parameters in file order, then the looks, one draw each, so a seed gives the same designs), the
family's nominal design and the template the scene compiles (every geom any design can have), and the rule
that keeps drawn designs away from the set's unseen test variants (:func:`near`: a draw that lies within
a small tolerance of one is drawn again). Plain data out (:class:`Design`, holding an
:class:`~.description.ObjectAsset`); the compiled scene takes a design through :mod:`.designs`.

A design's geoms keep their names, parts and film flags whatever is drawn (a geom may only be left out, by
its ``when``), so the scene's per-geom label tables, the exact ground truth and the part labels hold for
every design.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass, replace
from typing import Any, Mapping

import numpy as np

from ..errors import MonitorgenError
from ..taxonomy import NO_PART, Taxonomy
from . import checks
from .checks import SIZE_LENGTHS
from .description import IDENTITY, GeomPart, Look, ObjectAsset, RestPose, default_refractive_index
from .expressions import CONSTANTS, FUNCTIONS, Expression, compile_expression

FAMILY_KEYS = {"name", "class", "copies", "rest", "params", "looks", "geoms", "description"}
GEOM_KEYS = {"name", "kind", "size", "pos", "quat", "material", "part", "film", "when"}
LOOK_KEYS = {"choice", "weights", "rgba", "hsva", "specular", "shininess", "emission"}
MODELLED_TOLERANCE = 0.001
"""How far (m) a drawn design's lowest point may lie from z = 0 (``rest = "modelled"``)."""
MAX_DRAWS = 50
"""Draws of one design before giving up on keeping it away from the unseen variants."""
CHECK_DRAWS = 24
"""Designs drawn when the file is loaded (a generator seeded by the family's name) to check the family."""
NEAR_LENGTH, NEAR_RELATIVE, NEAR_RGBA = 0.002, 0.1, 0.08
"""Two geoms are near when their bounding boxes' corners differ by at most ``max(NEAR_LENGTH, NEAR_RELATIVE *
|value|)`` metres per coordinate and their colours by at most ``NEAR_RGBA`` per channel (:func:`near`)."""

Value = float | Expression


@dataclass(frozen=True)
class Param:
    """One drawn quantity: ``const``, ``uniform`` in [low, high], ``integers`` in low..high, a ``choice`` of
    ``choices`` (``weights``), or an ``expr`` of the parameters before it (drawn nothing)."""

    name: str
    kind: str
    low: float = 0.0
    high: float = 0.0
    choices: tuple[Any, ...] = ()
    weights: tuple[float, ...] = ()
    expr: Expression | None = None

    def draw(self, rng: np.random.Generator, values: Mapping[str, Any], where: str) -> Any:
        if self.kind == "uniform":
            return float(rng.uniform(self.low, self.high))
        if self.kind == "integers":
            return int(rng.integers(int(self.low), int(self.high) + 1))
        if self.kind == "choice":
            return self.choices[int(rng.choice(len(self.choices), p=self.weights))]
        return self.nominal(values, where)

    def nominal(self, values: Mapping[str, Any], where: str) -> Any:
        """The middle of a range, the first choice, or the expression's value."""
        if self.kind == "uniform":
            return (self.low + self.high) / 2
        if self.kind == "integers":
            return (int(self.low) + int(self.high)) // 2
        if self.kind == "choice":
            return self.choices[0]
        if self.kind == "expr":
            assert self.expr is not None
            return self.expr.evaluate(values, f"{where}, parameter {self.name!r}")
        return self.low


@dataclass(frozen=True)
class LookSpec:
    """A drawn material: one of the file's ``choices`` (``weights``), or a colour (``space`` rgba or hsva, hue
    in degrees) and specular, shininess, emission, each a :class:`Param`."""

    name: str
    choices: tuple[str, ...] = ()
    weights: tuple[float, ...] = ()
    space: str = "rgba"
    channels: tuple[Param, ...] = ()
    """Four colour channels, then specular, shininess, emission."""

    def draw(self, rng: np.random.Generator | None, values: Mapping[str, Any], materials: Mapping[str, Look],
             where: str) -> tuple[Look, Any]:
        """The look and what the manifest records of it (a material name, or the drawn rgba)."""
        if self.choices:
            k = 0 if rng is None else int(rng.choice(len(self.choices), p=self.weights))
            return materials[self.choices[k]], self.choices[k]
        w = f"{where}, look {self.name!r}"
        v = [p.nominal(values, w) if rng is None else p.draw(rng, values, w) for p in self.channels]
        if not all(checks.is_number(x) for x in v):
            raise MonitorgenError(f"{w}: channels {v} are not all numbers")
        colour = list(v[:4])
        if self.space == "hsva":
            colour[:3] = colorsys.hsv_to_rgb((colour[0] % 360.0) / 360.0, colour[1], colour[2])
        rest = [float(x) for x in v[4:]]
        if not all(0.0 <= c <= 1.0 for c in colour + rest):
            raise MonitorgenError(f"{w}: drawn {self.space} {[round(float(c), 4) for c in v[:4]]} or specular, "
                                  f"shininess, emission {rest} outside [0, 1]")
        rgba = tuple(float(c) for c in colour)
        look = Look(rgba, specular=rest[0], shininess=rest[1], emission=rest[2],
                    refractive_index=default_refractive_index(self.name))
        return look, [round(c, 6) for c in rgba]


@dataclass(frozen=True)
class GeomSpec:
    """One geom of every design: fixed name, part and film; kind, size, pos, quat, look from the parameters;
    present where ``when`` holds (always without one)."""

    name: str
    kind: str | Expression
    size: tuple[Value, ...]
    pos: tuple[Value, ...]
    quat: tuple[Value, ...]
    material: str | Expression
    part: int = NO_PART
    film: bool = False
    when: Expression | None = None


@dataclass(frozen=True)
class Design:
    """One drawn design: its parameters and looks (what the manifest records) and the object it is."""

    family: str
    params: Mapping[str, Any]
    looks: Mapping[str, Any]
    asset: ObjectAsset

    def record(self) -> dict[str, Any]:
        """The manifest's ``design`` entry of an object: family, parameters, looks."""
        def plain(v: Any) -> Any:
            return round(v, 6) if isinstance(v, float) else v

        return {"family": self.family, "params": {k: plain(v) for k, v in self.params.items()},
                "looks": dict(self.looks)}


@dataclass(frozen=True)
class Family:
    """A parsed ``[[families]]`` entry (see the module docstring); ``template`` is what the scene compiles."""

    name: str
    class_name: str
    taxonomy: Taxonomy
    params: tuple[Param, ...]
    looks: tuple[LookSpec, ...]
    geoms: tuple[GeomSpec, ...]
    materials: Mapping[str, Look]
    where: str
    rest: str = "modelled"
    rests: tuple[RestPose, ...] = ()
    avoid: tuple[ObjectAsset, ...] = ()
    """The set's unseen variants of this class: no drawn design lies near one of them."""
    template: ObjectAsset | None = None

    def _values(self, rng: np.random.Generator | None) -> tuple[dict[str, Any], dict[str, Look], dict[str, Any]]:
        values: dict[str, Any] = {}
        for p in self.params:
            values[p.name] = p.nominal(values, self.where) if rng is None else p.draw(rng, values, self.where)
        looks, shown = {}, {}
        for spec in self.looks:
            looks[spec.name], shown[spec.name] = spec.draw(rng, values, self.materials, self.where)
        return values, looks, shown

    def nominal(self) -> Design:
        """The design at the middle of every range and the first of every choice (drawn nothing)."""
        values, looks, shown = self._values(None)
        return self._design(values, looks, shown)

    def sample(self, rng: np.random.Generator) -> Design:
        """One design drawn from ``rng``; drawn again while it lies near an unseen variant (:func:`near`)."""
        for _ in range(MAX_DRAWS):
            design = self._design(*self._values(rng))
            if not any(near(design.asset, v) for v in self.avoid):
                return design
        raise MonitorgenError(f"{self.where}: {MAX_DRAWS} draws in a row lie within the tolerance of an unseen "
                              f"variant ({', '.join(v.name for v in self.avoid)}); widen the family's ranges")

    def geom_parts(self, values: Mapping[str, Any], looks: Mapping[str, Look]) -> list[GeomPart]:
        """The geoms of the design with parameters ``values`` and drawn ``looks``."""
        out = []
        for g in self.geoms:
            w = f"{self.where}, geom {g.name!r}"
            if g.when is not None and not g.when.evaluate(values, w):
                continue
            kind = g.kind if isinstance(g.kind, str) else g.kind.evaluate(values, w)
            if kind not in SIZE_LENGTHS:
                raise MonitorgenError(f"{w}: kind {kind!r} is not one of {', '.join(SIZE_LENGTHS)}")
            size = _numbers(g.size, values, w, "size")
            if len(size) < SIZE_LENGTHS[kind] or min(size[:SIZE_LENGTHS[kind]]) <= 0:
                raise MonitorgenError(f"{w}: a {kind} needs {SIZE_LENGTHS[kind]} positive sizes, got "
                                      f"{[round(s, 6) for s in size]} with {_shown(values)}")
            quat = _numbers(g.quat, values, w, "quat")
            norm = math.sqrt(sum(q * q for q in quat))
            if norm < 1e-9:
                raise MonitorgenError(f"{w}: quat has zero length with {_shown(values)}")
            if abs(norm - 1.0) > 1e-9:
                quat = tuple(q / norm for q in quat)
            material = g.material if isinstance(g.material, str) else g.material.evaluate(values, w)
            look = looks.get(material) or self.materials.get(material)
            if look is None:
                raise MonitorgenError(f"{w}: material {material!r} is neither a look of the family nor a material")
            out.append(GeomPart(g.name, kind, size[:SIZE_LENGTHS[kind]], _numbers(g.pos, values, w, "pos"),
                                look, quat=quat, part=g.part, film=g.film))  # type: ignore[arg-type]
        return out

    def _design(self, values: dict[str, Any], looks: dict[str, Look], shown: dict[str, Any]) -> Design:
        geoms = self.geom_parts(values, looks)
        if not geoms:
            raise MonitorgenError(f"{self.where}: a design without geoms ({_shown(values)})")
        asset = ObjectAsset(self.name, self.class_name, tuple(geoms), self.taxonomy, "train", self.rest, self.rests)
        if self.rest == "modelled":
            low = float(asset.bounds()[0][2])
            if abs(low) > MODELLED_TOLERANCE:
                raise MonitorgenError(f"{self.where}: a design's lowest point lies at z = {low:.4f} m, not on the "
                                      f"screen (z = 0), with {_shown(values)}")
        return Design(self.name, values, shown, asset)


def _numbers(spec: tuple[Value, ...], values: Mapping[str, Any], where: str, key: str) -> tuple[float, ...]:
    out = []
    for v in spec:
        x = v.evaluate(values, where) if isinstance(v, Expression) else v
        if not checks.is_number(x):
            raise MonitorgenError(f"{where}: {key} entry {getattr(v, 'text', v)!r} gave {x!r}, not a number")
        out.append(float(x))
    return tuple(out)


def _shown(values: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} = {round(v, 5) if isinstance(v, float) else v!r}" for k, v in values.items())


# ---- near: a drawn design against an unseen variant -------------------------------------------------------


def near(a: ObjectAsset, b: ObjectAsset) -> bool:
    """Whether ``a`` equals ``b`` within the tolerance: same class, as many geoms, and a one-to-one pairing of
    their geoms (same kind, part and film flag) whose object-frame bounding boxes and colours agree within
    :data:`NEAR_LENGTH` / :data:`NEAR_RELATIVE` and :data:`NEAR_RGBA`. Names do not matter."""
    if a.class_name != b.class_name or len(a.geoms) != len(b.geoms) or _kinds(a) != _kinds(b):
        return False
    boxes_a = [g.bounds() for g in a.geoms]
    boxes_b = [g.bounds() for g in b.geoms]
    ok = [[_geoms_near(g, ba, h, bb) for h, bb in zip(b.geoms, boxes_b)] for g, ba in zip(a.geoms, boxes_a)]
    return _perfect_matching(ok)


def _kinds(asset: ObjectAsset) -> list[tuple[str, int, bool]]:
    return sorted((g.kind, g.part, g.film) for g in asset.geoms)


def _geoms_near(g: GeomPart, box_g, h: GeomPart, box_h) -> bool:
    if (g.kind, g.part, g.film) != (h.kind, h.part, h.film):
        return False
    for u, v in zip(box_g, box_h):
        if np.any(np.abs(u - v) > np.maximum(NEAR_LENGTH, NEAR_RELATIVE * np.maximum(np.abs(u), np.abs(v)))):
            return False
    return max(abs(x - y) for x, y in zip(g.look.rgba, h.look.rgba)) <= NEAR_RGBA


def _perfect_matching(ok: list[list[bool]]) -> bool:
    """Whether the square compatibility table ``ok`` has a perfect matching (augmenting paths)."""
    n = len(ok)
    owner = [-1] * n

    def augment(i: int, seen: list[bool]) -> bool:
        for j in range(n):
            if ok[i][j] and not seen[j]:
                seen[j] = True
                if owner[j] < 0 or augment(owner[j], seen):
                    owner[j] = i
                    return True
        return False

    return all(augment(i, [False] * n) for i in range(n))


# ---- parsing ----------------------------------------------------------------------------------------------


def parse_family(table: Any, index: int, taxonomy: Taxonomy, materials: Mapping[str, Look], rest: str,
                 rests: tuple[RestPose, ...], avoid: tuple[ObjectAsset, ...], where: str) -> Family:
    """A :class:`Family` from one ``[[families]]`` table (``rest`` and ``rests`` parsed by the caller), checked
    by drawing :data:`CHECK_DRAWS` designs; ``avoid`` are the set's unseen variants (all classes)."""
    name = checks.name(table.get("name") if isinstance(table, Mapping) else None, f"families[{index}] name", where)
    w = f"{where}: family {name!r}"
    checks.no_unknown(table, FAMILY_KEYS, w)
    cls = table.get("class")
    if cls not in taxonomy.things:
        raise MonitorgenError(f"{w}: class {cls!r} is not a thing class ({', '.join(taxonomy.things)})")
    params = _params(table.get("params", {}), w)
    known = {p.name for p in params}
    looks = _looks(table.get("looks", {}), known, materials, w)
    geoms_doc = table.get("geoms")
    if not isinstance(geoms_doc, list) or not geoms_doc:
        raise MonitorgenError(f"{w}: geoms must be a non-empty array of tables")
    look_names = {spec.name for spec in looks} | set(materials)
    geoms = tuple(_geom_spec(g, j, cls, taxonomy, known, look_names, w) for j, g in enumerate(geoms_doc))
    names = [g.name for g in geoms]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise MonitorgenError(f"{w}: duplicate geom {dup!r}")
    family = Family(name, cls, taxonomy, params, looks, geoms, dict(materials), w, rest, rests,
                    tuple(a for a in avoid if a.class_name == cls))
    return replace(family, template=_template(family))


def _template(family: Family) -> ObjectAsset:
    """Every geom any design can have (the nominal design's, then each left-out geom as the first checking
    draw has it), so the scene compiles one body per slot for all designs. Checks the family on the way."""
    rng = np.random.default_rng(list(family.name.encode()))
    designs = [family.nominal()] + [family.sample(rng) for _ in range(CHECK_DRAWS)]
    kinds: dict[str, set[str]] = {}
    first: dict[str, GeomPart] = {}
    for d in designs:
        for g in d.asset.geoms:
            kinds.setdefault(g.name, set()).add(g.kind)
            first.setdefault(g.name, g)
    for g in family.geoms:
        if g.name not in first:
            raise MonitorgenError(f"{family.where}, geom {g.name!r}: present in none of {len(designs)} drawn "
                                  "designs (its when never holds)")
        if "pillow" in kinds[g.name] and len(kinds[g.name]) > 1:
            raise MonitorgenError(f"{family.where}, geom {g.name!r}: a pillow's kind cannot be drawn (drawn: "
                                  f"{', '.join(sorted(kinds[g.name]))}); only primitives may change kind")
    geoms = tuple(first[g.name] for g in family.geoms)
    return ObjectAsset(family.name, family.class_name, geoms, family.taxonomy, "train", family.rest, family.rests)


def _params(doc: Any, where: str) -> tuple[Param, ...]:
    if not isinstance(doc, Mapping):
        raise MonitorgenError(f"{where}: params must be a table ([families.params])")
    out: list[Param] = []
    for pname, value in doc.items():
        checks.name(pname, "parameter name", where)
        if pname in SIZE_LENGTHS or pname in FUNCTIONS or pname in CONSTANTS:
            raise MonitorgenError(f"{where}: parameter {pname!r} has the name of a geom kind, function or constant")
        out.append(_param(pname, value, {p.name for p in out}, f"{where}, parameter {pname!r}"))
    return tuple(out)


def _param(pname: str, value: Any, known: set[str], where: str) -> Param:
    """``number`` / ``true``: a constant; ``[lo, hi]``: uniform; ``"expression"``; ``{ uniform | integers = [lo,
    hi] }``; ``{ choice = [...], weights = [...] }``."""
    if isinstance(value, bool) or checks.is_number(value):
        return Param(pname, "const", low=value)
    if isinstance(value, str):
        return Param(pname, "expr", expr=compile_expression(value, known, where))
    if isinstance(value, list):
        value = {"uniform": value}
    if not isinstance(value, Mapping) or len(set(value) & {"uniform", "integers", "choice"}) != 1:
        raise MonitorgenError(f"{where}: must be a number, [lo, hi], an expression, or a table with one of "
                              f"uniform, integers, choice; got {value!r}")
    if "choice" in value:
        checks.no_unknown(value, {"choice", "weights"}, where)
        choices = value["choice"]
        if not isinstance(choices, list) or not choices or \
                not all(isinstance(c, (str, bool)) or checks.is_number(c) for c in choices):
            raise MonitorgenError(f"{where}: choice must be a non-empty list of numbers, strings or booleans")
        return Param(pname, "choice", choices=tuple(choices), weights=_weights(value.get("weights"), len(choices),
                                                                                where))
    kind = "uniform" if "uniform" in value else "integers"
    checks.no_unknown(value, {kind}, where)
    lo, hi = checks.vector(value[kind], 2, kind, where)
    if kind == "integers" and not all(float(v).is_integer() for v in (lo, hi)):
        raise MonitorgenError(f"{where}: integers needs two whole numbers, got {value[kind]!r}")
    if not lo <= hi:
        raise MonitorgenError(f"{where}: range [{lo}, {hi}] is empty (low > high)")
    return Param(pname, kind, low=lo, high=hi)


def _weights(value: Any, n: int, where: str) -> tuple[float, ...]:
    if value is None:
        return (1.0 / n,) * n
    w = checks.vector(value, n, "weights (one per choice)", where)
    if min(w) < 0 or sum(w) <= 0:
        raise MonitorgenError(f"{where}: weights must be non-negative with a positive sum, got {list(w)}")
    return tuple(x / sum(w) for x in w)


def _looks(doc: Any, known: set[str], materials: Mapping[str, Look], where: str) -> tuple[LookSpec, ...]:
    if not isinstance(doc, Mapping):
        raise MonitorgenError(f"{where}: looks must be a table ([families.looks.<name>])")
    out = []
    for lname, table in doc.items():
        w = f"{where}, look {lname!r}"
        checks.name(lname, "look name", where)
        if lname in materials:
            raise MonitorgenError(f"{w}: has the name of a material of the file")
        checks.no_unknown(table, LOOK_KEYS, w)
        if "choice" in table:
            if set(table) - {"choice", "weights"}:
                raise MonitorgenError(f"{w}: a choice of materials takes only choice and weights")
            choices = table["choice"]
            if not isinstance(choices, list) or not choices or any(c not in materials for c in choices):
                raise MonitorgenError(f"{w}: choice must list materials of the file, got {choices!r}")
            out.append(LookSpec(lname, tuple(choices), _weights(table.get("weights"), len(choices), w)))
            continue
        spaces = [s for s in ("rgba", "hsva") if s in table]
        if len(spaces) != 1 or "weights" in table:
            raise MonitorgenError(f"{w}: give choice = [materials], or one of rgba / hsva (with specular, "
                                  "shininess, emission)")
        colour = table[spaces[0]]
        if not isinstance(colour, list) or len(colour) != 4:
            raise MonitorgenError(f"{w}: {spaces[0]} must list four channels (each a number, [lo, hi] or an "
                                  "expression)")
        channels = [_param(f"{spaces[0]}[{i}]", c, known, w) for i, c in enumerate(colour)]
        for key, default in (("specular", 0.5), ("shininess", 0.5), ("emission", 0.0)):
            channels.append(_param(key, table.get(key, default), known, w))
        if any(p.kind == "choice" for p in channels):
            raise MonitorgenError(f"{w}: a channel is a number, [lo, hi] or an expression (choose colours with a "
                                  "parameter or a choice of materials)")
        out.append(LookSpec(lname, space=spaces[0], channels=tuple(channels)))
    return tuple(out)


def _value(v: Any, known: set[str], where: str) -> Value:
    if checks.is_number(v):
        return float(v)
    if isinstance(v, str):
        return compile_expression(v, known, where)
    raise MonitorgenError(f"{where}: {v!r} is neither a number nor an expression")


def _values(doc: Any, n: int | None, key: str, known: set[str], where: str) -> tuple[Value, ...]:
    if not isinstance(doc, list) or not doc or (n is not None and len(doc) != n):
        raise MonitorgenError(f"{where}: {key} must be a list of {n or 'some'} numbers or expressions, got {doc!r}")
    return tuple(_value(v, known, f"{where}, {key}") for v in doc)


def _geom_spec(g: Any, j: int, cls: str, taxonomy: Taxonomy, known: set[str], look_names: set[str],
               where: str) -> GeomSpec:
    name = checks.name(g.get("name") if isinstance(g, Mapping) else None, f"geoms[{j}] name", where)
    w = f"{where}, geom {name!r}"
    checks.no_unknown(g, GEOM_KEYS, w)
    kind: str | Expression = g.get("kind", "")
    if not isinstance(kind, str) or not kind:
        raise MonitorgenError(f"{w}: kind is required (a geom kind, or an expression of the parameters)")
    if kind not in SIZE_LENGTHS:
        kind = compile_expression(kind, known, f"{w}, kind")
    material: str | Expression = g.get("material", "")
    if not isinstance(material, str) or not material:
        raise MonitorgenError(f"{w}: material is required (a look of the family, a material, or an expression)")
    if material not in look_names:
        material = compile_expression(material, known, f"{w}, material")
    part = NO_PART
    if "part" in g:
        try:
            part = taxonomy.part_id(cls, g["part"])
        except MonitorgenError as e:
            raise MonitorgenError(f"{w}: {e}") from None
    film = g.get("film", False)
    if not isinstance(film, bool):
        raise MonitorgenError(f"{w}: film must be true or false")
    when = g.get("when")
    if when is not None and not isinstance(when, str):
        raise MonitorgenError(f"{w}: when must be an expression (a string)")
    return GeomSpec(name, kind, _values(g.get("size"), None, "size", known, w),
                    _values(g.get("pos", [0.0, 0.0, 0.0]), 3, "pos", known, w),
                    _values(g.get("quat", list(IDENTITY)), 4, "quat", known, w), material, part, film,
                    None if when is None else compile_expression(when, known, f"{w}, when"))


__all__ = ["CHECK_DRAWS", "Design", "Family", "GeomSpec", "LookSpec", "MAX_DRAWS", "NEAR_LENGTH", "NEAR_RELATIVE",
           "NEAR_RGBA", "Param", "near", "parse_family"]
