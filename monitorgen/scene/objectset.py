"""Object sets: the object models of an object-set file (docs/objects.md) as :class:`ObjectSet`.

Owns the parsing and checking of a file's materials and ``[[models]]`` (the ``[classes]`` part is
:func:`monitorgen.taxonomy.parse_taxonomy`'s, not repeated here), reading meshes (OBJ, STL) into
:class:`~.description.MeshShape` through MuJoCo's mesh assets, compiling every model once with MuJoCo (so a
mesh MuJoCo refuses is a one-line error at load, not a crash in the capture), and the rest poses of each
model (stated faces; physics drops, :mod:`.drop`). Every mistake is one :class:`MonitorgenError` line naming
the file and the model; nothing is written. Plain data out: the builder never sees a file.

The pools: a capture compiles :meth:`ObjectSet.train_pool` (the ``split = "train"`` models in file order,
each ``copies`` times); the test sets :meth:`ObjectSet.testsets_pool` (the train pool, then the
``split = "test"`` models likewise). Design families (``[[families]]``, parsed by :mod:`.families`) add pool
slots whose design the capture draws per pose (:meth:`ObjectSet.capture_slots`). A set may ``extends``
another: it keeps that set's classes (so its ids), materials and models, and adds its own.

A stated face ``a`` (an object axis, ``+z`` ... ``-x``) that should point up is the shortest-arc turn taking
``a`` onto ``+z``: ``q = normalise(1 + a . z, a x z)`` (half a turn about x for ``-z``).
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import MonitorgenError
from ..taxonomy import NAME, NO_PART, Taxonomy, parse_taxonomy
from .builder import compile_asset
from .checks import SIZE_LENGTHS, is_number as _is_number, name as _name, no_unknown as _no_unknown, \
    unit as _unit, vector as _vector
from .description import IDENTITY, SCENES_DIR, GeomPart, Look, MeshShape, ObjectAsset, RestPose, \
    default_refractive_index
from .drop import settle
from .families import Design, Family, parse_family
from .meshes import mujoco_reason, read_mesh

FORMAT = "monitorgen-objects"
VERSION = 1
OBJECTS_DIR = SCENES_DIR / "objects"
"""The project's object sets: ``scenes/objects/NAME.toml`` is the short name ``NAME``."""
DEFAULT_SET = "default"

TOP_KEYS = {"format", "version", "name", "description", "stuff", "classes", "materials", "models", "require_models",
            "extends", "base_train", "families"}
CLASS_KEYS = {"parts", "description"}
MATERIAL_KEYS = {"rgba", "specular", "shininess", "emission", "refractive_index"}
MODEL_KEYS = {"name", "class", "split", "copies", "rest", "geoms", "meshes"}
GEOM_KEYS = {"name", "kind", "size", "pos", "quat", "material", "part", "film"}
MESH_KEYS = {"name", "file", "group", "scale", "pos", "quat", "material", "part", "film"}
FACES = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1), "-z": (0, 0, -1)}
MODELLED_TOLERANCE = 0.001
"""How far (m) a ``rest = "modelled"`` object's lowest point may lie from z = 0."""
MAX_COPIES = 64


@dataclass(frozen=True)
class ObjectSet:
    """The parsed file: its taxonomy, materials and models (``copies[i]`` instances of ``models[i]``), and its
    design families (``family_copies[i]`` pool slots of ``families[i]``, each showing a design drawn per pose).
    A set that ``extends`` another keeps that one as ``base``, and its own name as ``own_name``."""

    path: Path
    sha256: str
    taxonomy: Taxonomy
    materials: tuple[tuple[str, Look], ...]
    models: tuple[ObjectAsset, ...]
    copies: tuple[int, ...]
    description: str = ""
    families: tuple[Family, ...] = ()
    family_copies: tuple[int, ...] = ()
    own_name: str = ""
    base: "ObjectSet | None" = None

    @property
    def name(self) -> str:
        return self.own_name or self.taxonomy.name

    def _pool(self, split: str) -> tuple[ObjectAsset, ...]:
        return tuple(m for m, n in zip(self.models, self.copies) if m.split == split for _ in range(n))

    def train_pool(self) -> tuple[ObjectAsset, ...]:
        """What a capture compiles: the train models in file order, each ``copies`` times, then each family's
        nominal design ``copies`` times (what a consumer that draws no designs places: the test sets, the
        grasp; the capture draws a design per pose instead, :meth:`capture_slots`)."""
        nominal = tuple(f.nominal().asset for f, n in zip(self.families, self.family_copies) for _ in range(n))
        return self._pool("train") + nominal

    def capture_slots(self) -> tuple[tuple[ObjectAsset, Family | None], ...]:
        """The capture's pool slot by slot: a train model and None, or a family's template (every geom any of
        its designs has; :attr:`Family.template`) and the family, in :meth:`train_pool`'s order."""
        fixed = tuple((m, None) for m in self._pool("train"))
        return fixed + tuple((f.template, f) for f, n in zip(self.families, self.family_copies) for _ in range(n))

    def test_pool(self) -> tuple[ObjectAsset, ...]:
        """The unseen variants (``split = "test"``), each ``copies`` times."""
        return self._pool("test")

    @property
    def pool(self) -> tuple[ObjectAsset, ...]:
        """The capture's pool (:meth:`train_pool`)."""
        return self.train_pool()

    def testsets_pool(self) -> tuple[ObjectAsset, ...]:
        """What the test sets compile: the train pool, then the unseen variants."""
        return self.train_pool() + self.test_pool()

    def model(self, name: str) -> ObjectAsset:
        for m in self.models:
            if m.name == name:
                return m
        raise MonitorgenError(f"{self.path}: no model named {name!r}")

    def family(self, name: str) -> Family:
        for f in self.families:
            if f.name == name:
                return f
        raise MonitorgenError(f"{self.path}: no family named {name!r}")

    def record(self) -> dict[str, Any]:
        """What a manifest records of the set: its name, file name and content hash (of a set that extends
        another: of both files), and the set it extends."""
        out: dict[str, Any] = {"name": self.name, "file": self.path.name, "sha256": self.sha256}
        if self.base is not None:
            out["extends"] = self.base.record()
        return out


def check_same_set(recorded: Any, current: ObjectSet, where: str) -> None:
    """Refuse to extend output made with another version of the object set: ``recorded`` is the output's
    ``object_set`` entry (:meth:`ObjectSet.record`; None for output written before sets had files)."""
    if isinstance(recorded, Mapping) and recorded.get("sha256") not in (None, current.sha256):
        raise MonitorgenError(f"{where}: was made with another version of object set {recorded.get('name')!r} "
                              f"(sha256 {str(recorded.get('sha256'))[:12]}..., now {current.sha256[:12]}...); "
                              "use another --out or the same file")


# ---- where a set lives ---------------------------------------------------------------------------------


def resolve_objects(value: str | Path) -> Path:
    """The file of an ``--objects`` value: a path (anything with a ``/`` or ending in ``.toml``), or the short
    name ``NAME`` of ``scenes/objects/NAME.toml``."""
    text = str(value)
    if "/" in text or text.endswith(".toml"):
        return Path(text).expanduser()
    if not NAME.match(text):
        raise MonitorgenError(f"object set {text!r}: not a file and not a set name (lower-case letters, digits, _)")
    return OBJECTS_DIR / f"{text}.toml"


def short_name(value: str | Path) -> str:
    """``value`` as the capture's arguments record it: the short name for a file of ``scenes/objects/``, else
    the file's absolute path (so ``--objects scenes/objects/bag_b.toml`` and ``--objects-set bag_b`` agree)."""
    path = resolve_objects(value).resolve()
    if path.parent == OBJECTS_DIR.resolve() and path.suffix == ".toml" and NAME.match(path.stem):
        return path.stem
    return str(path)


# ---- loading --------------------------------------------------------------------------------------------

_CACHE: dict[tuple[str, str], ObjectSet] = {}


def load_object_set(value: str | Path = DEFAULT_SET) -> ObjectSet:
    """Parse, check and compile the object set ``value`` (a path or a short name); one line per mistake.

    Cached by path and content hash: the configs' checks and the renderer load a set once per process.
    """
    path = resolve_objects(value)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise MonitorgenError(f"object set {path} does not exist") from None
    except (OSError, IsADirectoryError) as e:
        raise MonitorgenError(f"object set {path} cannot be read: {e.strerror or e}") from None
    digest = hashlib.sha256(data).hexdigest()
    key = (str(path.resolve()), digest)
    if key not in _CACHE:
        try:
            doc = tomllib.loads(data.decode("utf-8"))
        except UnicodeDecodeError as e:
            raise MonitorgenError(f"object set {path} is not UTF-8 text: {e}") from None
        except tomllib.TOMLDecodeError as e:
            raise MonitorgenError(f"object set {path} is not valid TOML: {e}") from None
        _CACHE[key] = parse_object_set(doc, path, digest)
    return _CACHE[key]


def parse_object_set(doc: Mapping[str, Any], path: Path, digest: str = "") -> ObjectSet:
    """An :class:`ObjectSet` from a parsed file (``path`` names it in errors and anchors mesh paths)."""
    where = str(path)
    if doc.get("format") != FORMAT:
        raise MonitorgenError(f"{where}: format must be {FORMAT!r}, got {doc.get('format')!r}")
    version = doc.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise MonitorgenError(f"{where}: version must be a positive integer, got {version!r}")
    if version > VERSION:
        raise MonitorgenError(f"{where}: version {version} is newer than this monitorgen reads ({VERSION})")
    _no_unknown(doc, TOP_KEYS, where)
    base = _base(doc, path, where)
    if base is None:
        taxonomy = parse_taxonomy(doc, where)
        for cname, table in doc["classes"].items():
            _no_unknown(table, CLASS_KEYS, f"{where}: classes.{cname}")
        materials = _materials(doc.get("materials"), where)
        models, copies = [], []
        families, family_copies = [], []
    else:
        taxonomy, materials, models, copies, families, family_copies = _inherited(doc, base, where)
        digest = hashlib.sha256(f"{digest}:{base.sha256}".encode()).hexdigest()
    require = doc.get("require_models", True)
    if not isinstance(require, bool):
        raise MonitorgenError(f"{where}: require_models must be true or false")
    models_doc = doc.get("models", [] if base is not None or "families" in doc else None)
    if not isinstance(models_doc, list) or (not models_doc and base is None and "families" not in doc):
        raise MonitorgenError(f"{where}: no [[models]]: an object set needs at least one model")
    for i, m in enumerate(models_doc):
        asset, n = _model(m, i, taxonomy, materials, path.parent, where)
        if asset.name in (a.name for a in models):
            raise MonitorgenError(f"{where}: duplicate model {asset.name!r}")
        models.append(asset)
        copies.append(n)
    _families(doc.get("families", []), taxonomy, materials, models, families, family_copies, where)
    trained = {a.class_name for a in models if a.split == "train"} | {f.class_name for f in families}
    missing = [c for c in taxonomy.things if c not in trained]
    if missing and require:
        raise MonitorgenError(f"{where}: class {missing[0]!r} has no train model (every thing class needs one)")
    if not trained:
        raise MonitorgenError(f"{where}: no train model")
    desc = doc.get("description", "")
    own_name = "" if base is None else _name(doc.get("name", path.stem), "name", where)
    return ObjectSet(path, digest, taxonomy, tuple(materials.items()), tuple(models), tuple(copies), str(desc),
                     tuple(families), tuple(family_copies), own_name, base)


_EXTENDING: list[str] = []
"""The files being loaded through ``extends`` (a file that extends itself, at any depth, is refused)."""


def _base(doc: Mapping[str, Any], path: Path, where: str) -> ObjectSet | None:
    """The set named by ``extends`` (a short name, or a path relative to this file's folder), or None."""
    value = doc.get("extends")
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise MonitorgenError(f"{where}: extends must name an object set (a short name or a path)")
    target = resolve_objects(value)
    if not target.is_absolute() and ("/" in value or value.endswith(".toml")):
        target = path.parent / target
    key = str(target.resolve())
    if key == str(path.resolve()) or key in _EXTENDING:
        raise MonitorgenError(f"{where}: extends {value!r}, which extends this file again")
    _EXTENDING.append(str(path.resolve()))
    try:
        return load_object_set(target)
    finally:
        _EXTENDING.pop()


def _inherited(doc: Mapping[str, Any], base: ObjectSet, where: str) -> tuple:
    """What a set that ``extends`` ``base`` starts from: its taxonomy (the ids stay the base's), its materials
    plus this file's, its models (its train models only with ``base_train = true``) and its families."""
    if "classes" in doc or "stuff" in doc:
        raise MonitorgenError(f"{where}: a set that extends another has its classes (and ids); "
                              "remove classes and stuff")
    keep = doc.get("base_train", True)
    if not isinstance(keep, bool):
        raise MonitorgenError(f"{where}: base_train must be true or false")
    materials = dict(base.materials)
    if "materials" in doc:
        own = _materials(doc["materials"], where)
        dup = next((m for m in own if m in materials), None)
        if dup is not None:
            raise MonitorgenError(f"{where}: material {dup!r} is already one of {base.name!r}'s")
        materials.update(own)
    kept = [(m, n) for m, n in zip(base.models, base.copies) if keep or m.split == "test"]
    families = list(base.families) if keep else []
    family_copies = list(base.family_copies) if keep else []
    return (base.taxonomy, materials, [m for m, _ in kept], [n for _, n in kept], families, family_copies)


def _families(doc: Any, taxonomy: Taxonomy, materials: dict[str, Look], models: list[ObjectAsset],
              families: list[Family], copies: list[int], where: str) -> None:
    """Parse ``[[families]]`` into ``families`` / ``copies``; their designs keep away from the test models."""
    if not isinstance(doc, list):
        raise MonitorgenError(f"{where}: families must be an array of tables ([[families]])")
    avoid = tuple(m for m in models if m.split == "test")
    for i, table in enumerate(doc):
        label = table.get("name") if isinstance(table, Mapping) else None
        w = f"{where}: family {label!r}"
        rest_value = table.get("rest", "modelled") if isinstance(table, Mapping) else "modelled"
        if isinstance(rest_value, Mapping) and "drop" in rest_value:
            raise MonitorgenError(f"{w}: a family's designs rest as modelled or on stated faces, not by a drop")
        rest, rests = _rest(rest_value, None, w)
        family = parse_family(table, i, taxonomy, materials, rest, rests, avoid, where)
        n = table.get("copies", 1)
        if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= MAX_COPIES:
            raise MonitorgenError(f"{w}: copies must be an integer in 1..{MAX_COPIES}, got {n!r}")
        if family.name in {m.name for m in models} | {f.name for f in families}:
            raise MonitorgenError(f"{where}: family {family.name!r} has the name of another model or family")
        families.append(family)
        copies.append(n)


def _materials(doc: Any, where: str) -> dict[str, Look]:
    if not isinstance(doc, Mapping) or not doc:
        raise MonitorgenError(f"{where}: no [materials.<name>] table: a model's geoms need materials")
    out = {}
    for name, table in doc.items():
        w = f"{where}: materials.{name}"
        _name(name, "material name", where)
        _no_unknown(table, MATERIAL_KEYS, w)
        if "rgba" not in table:
            raise MonitorgenError(f"{w}: rgba is required")
        rgba = table["rgba"]
        if not isinstance(rgba, list) or len(rgba) != 4 or not all(_is_number(v) and 0 <= v <= 1 for v in rgba):
            raise MonitorgenError(f"{w}: rgba must be four numbers in [0, 1], got {rgba!r}")
        out[name] = Look(tuple(float(v) for v in rgba), specular=_unit(table.get("specular", 0.5), "specular", w),
                         shininess=_unit(table.get("shininess", 0.5), "shininess", w),
                         emission=_unit(table.get("emission", 0.0), "emission", w),
                         refractive_index=_refractive_index(table, name, w))
    return out


def _refractive_index(table: Mapping[str, Any], name: str, where: str) -> float:
    """A material's ``refractive_index`` (1.0 to 3.0), else the default of its name
    (:func:`~.description.default_refractive_index`)."""
    value = table.get("refractive_index", default_refractive_index(name))
    if not _is_number(value) or not 1.0 <= value <= 3.0:
        raise MonitorgenError(f"{where}: refractive_index must be a number in [1, 3], got {value!r}")
    return float(value)


def _quat(value: Any, where: str) -> tuple[float, float, float, float]:
    q = _vector(value, 4, "quat", where)
    norm = math.sqrt(sum(v * v for v in q))
    if norm < 1e-9:
        raise MonitorgenError(f"{where}: quat {list(q)} has zero length")
    if abs(norm - 1.0) > 1e-9:  # a unit quaternion is kept bit for bit
        q = tuple(v / norm for v in q)
    return q  # type: ignore[return-value]


def _part(table: Mapping[str, Any], cls: str, taxonomy: Taxonomy, where: str) -> int:
    if "part" not in table:
        return NO_PART
    part = table["part"]
    if not isinstance(part, str):
        raise MonitorgenError(f"{where}: part must be a part name, got {part!r}")
    try:
        return taxonomy.part_id(cls, part)
    except MonitorgenError as e:
        raise MonitorgenError(f"{where}: {e}") from None


def _look(table: Mapping[str, Any], materials: dict[str, Look], where: str) -> Look:
    name = table.get("material")
    if name is None:
        raise MonitorgenError(f"{where}: material is required")
    if name not in materials:
        raise MonitorgenError(f"{where}: unknown material {name!r}; known: {', '.join(materials)}")
    return materials[name]


def _film(table: Mapping[str, Any], where: str) -> bool:
    film = table.get("film", False)
    if not isinstance(film, bool):
        raise MonitorgenError(f"{where}: film must be true or false, got {film!r}")
    return film


def _entry(table: Any, array: str, index: int, keys: set[str], where: str, label: str) -> tuple[str, str]:
    """One table of the array ``array`` (models, geoms, meshes) checked: a table, named, no unknown key. Returns its
    name and ``label`` with the name, the place its later messages start with."""
    if not isinstance(table, Mapping):
        raise MonitorgenError(f"{where}: {array}[{index}] must be a table")
    name = _name(table.get("name"), f"{array}[{index}] name", where)
    w = f"{label} {name!r}"
    _no_unknown(table, keys, w)
    return name, w


def _geom_part(g: Mapping[str, Any], name: str, kind: str, size: tuple[float, ...], cls: str, taxonomy: Taxonomy,
               materials: dict[str, Look], w: str, mesh: MeshShape | None = None) -> GeomPart:
    """The GeomPart of a geom or mesh table, from the keys both have: pose (pos, quat), look, part id, film."""
    pos = _vector(g.get("pos", [0.0, 0.0, 0.0]), 3, "pos", w)
    quat = _quat(g.get("quat", list(IDENTITY)), w)
    return GeomPart(name, kind, size, pos, _look(g, materials, w), quat=quat, part=_part(g, cls, taxonomy, w),
                    film=_film(g, w), mesh=mesh)


def _model(m: Any, index: int, taxonomy: Taxonomy, materials: dict[str, Look], base: Path,
           where: str) -> tuple[ObjectAsset, int]:
    name, w = _entry(m, "models", index, MODEL_KEYS, where, f"{where}: model")
    cls = m.get("class")
    if cls not in taxonomy.things:
        kind = "a stuff class" if cls in taxonomy.stuff else "an unknown class"
        raise MonitorgenError(f"{w}: class {cls!r} is {kind}; thing classes: {', '.join(taxonomy.things)}")
    split = m.get("split", "train")
    if split not in ("train", "test"):
        raise MonitorgenError(f"{w}: split must be \"train\" or \"test\", got {split!r}")
    copies = m.get("copies", 1)
    if not isinstance(copies, int) or isinstance(copies, bool) or not 1 <= copies <= MAX_COPIES:
        raise MonitorgenError(f"{w}: copies must be an integer in 1..{MAX_COPIES}, got {copies!r}")
    geoms_doc, meshes_doc = m.get("geoms", []), m.get("meshes", [])
    if not isinstance(geoms_doc, list) or not isinstance(meshes_doc, list):
        raise MonitorgenError(f"{w}: geoms and meshes must be arrays of tables ([[models.geoms]])")
    if not geoms_doc and not meshes_doc:
        raise MonitorgenError(f"{w}: no [[models.geoms]] or [[models.meshes]]")
    geoms: list[GeomPart] = []
    for j, g in enumerate(geoms_doc):
        geoms.append(_geom(g, j, cls, taxonomy, materials, w))
    for j, g in enumerate(meshes_doc):
        geoms.append(_mesh(g, j, cls, taxonomy, materials, base, w))
    names = [g.name for g in geoms]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise MonitorgenError(f"{w}: duplicate geom {dup!r}")
    asset = ObjectAsset(name, cls, tuple(geoms), taxonomy, split)
    _compile(asset, w)
    rest, rests = _rest(m.get("rest", "modelled"), asset, w)
    if rest == "modelled":
        low = float(asset.bounds()[0][2])
        if abs(low) > MODELLED_TOLERANCE:
            raise MonitorgenError(f"{w}: rest \"modelled\" needs the underside at z = 0, its lowest point is at "
                                  f"z = {low:.4f} m (move it, or use rest = {{ drop = true }})")
        return asset, copies
    return ObjectAsset(name, cls, tuple(geoms), taxonomy, split, rest, rests), copies


def _geom(g: Any, j: int, cls: str, taxonomy: Taxonomy, materials: dict[str, Look], where: str) -> GeomPart:
    name, w = _entry(g, "geoms", j, GEOM_KEYS, where, f"{where}, geom")
    kind = g.get("kind")
    if kind not in SIZE_LENGTHS:
        raise MonitorgenError(f"{w}: kind must be one of {', '.join(SIZE_LENGTHS)}, got {kind!r}")
    if "size" not in g:
        raise MonitorgenError(f"{w}: size is required")
    size = _vector(g["size"], SIZE_LENGTHS[kind], f"size of a {kind}", w)
    if min(size) <= 0:
        raise MonitorgenError(f"{w}: size {list(size)} must be positive")
    return _geom_part(g, name, kind, size, cls, taxonomy, materials, w)


def _mesh(g: Any, j: int, cls: str, taxonomy: Taxonomy, materials: dict[str, Look], base: Path,
          where: str) -> GeomPart:
    name, w = _entry(g, "meshes", j, MESH_KEYS, where, f"{where}, mesh")
    if not isinstance(g.get("file"), str) or not g["file"]:
        raise MonitorgenError(f"{w}: file is required (an .obj or .stl path relative to the object-set file)")
    scale = g.get("scale", 1.0)
    if _is_number(scale):
        scale = (float(scale),) * 3
    else:
        scale = _vector(scale, 3, "scale (a number or three)", w)
    if min(scale) <= 0:
        raise MonitorgenError(f"{w}: scale {list(scale)} must be positive")
    group = g.get("group")
    if group is not None and not isinstance(group, str):
        raise MonitorgenError(f"{w}: group must be a group name of the OBJ file, got {group!r}")
    shape = read_mesh(base / g["file"], group, scale, w)
    return _geom_part(g, name, "mesh", (), cls, taxonomy, materials, w, mesh=shape)


def _compile(asset: ObjectAsset, where: str) -> None:
    """Compile the model alone as the scene will (one line with MuJoCo's reason when it refuses)."""
    try:
        compile_asset(asset)
    except ValueError as e:
        raise MonitorgenError(f"{where}: MuJoCo refuses the model: {mujoco_reason(e)}") from None


def face_quat(face: str) -> tuple[float, float, float, float]:
    """The shortest turn taking the object axis ``face`` (``+x`` ... ``-z``) onto world +z."""
    a = np.array(FACES[face], float)
    z = np.array([0.0, 0.0, 1.0])
    if a @ z < -0.5:
        return (0.0, 1.0, 0.0, 0.0)
    q = np.concatenate([[1.0 + a @ z], np.cross(a, z)])
    q /= np.linalg.norm(q)
    return tuple(float(v) for v in q)  # type: ignore[return-value]


def _rest(value: Any, asset: ObjectAsset | None, where: str) -> tuple[str, tuple[RestPose, ...]]:
    if value == "modelled":
        return "modelled", ()
    hint = 'rest must be "modelled", { faces = ["+z", ...] } or { drop = true }'
    if not isinstance(value, Mapping):
        raise MonitorgenError(f"{where}: {hint}, got {value!r}")
    if "faces" in value:
        _no_unknown(value, {"faces"}, f"{where}: rest")
        faces = value["faces"]
        if not isinstance(faces, list) or not faces or any(f not in FACES for f in faces):
            raise MonitorgenError(f"{where}: rest faces must be a non-empty list of {', '.join(FACES)}, "
                                  f"got {faces!r}")
        if len(set(faces)) != len(faces):
            raise MonitorgenError(f"{where}: rest face {next(f for f in faces if faces.count(f) > 1)!r} given twice")
        return "faces", tuple(RestPose(face_quat(f)) for f in faces)
    if value.get("drop") is True:
        _no_unknown(value, {"drop", "tries", "seconds"}, f"{where}: rest")
        tries, seconds = value.get("tries", 8), value.get("seconds", 3.0)
        if not isinstance(tries, int) or isinstance(tries, bool) or not 1 <= tries <= 64:
            raise MonitorgenError(f"{where}: rest tries must be an integer in 1..64, got {tries!r}")
        if not _is_number(seconds) or not 0.1 <= seconds <= 30:
            raise MonitorgenError(f"{where}: rest seconds must lie in 0.1..30, got {seconds!r}")
        assert asset is not None  # a family's rest is checked for drops before
        return "drop", settle(asset, tries, float(seconds), where)
    raise MonitorgenError(f"{where}: {hint}, got {dict(value)!r}")


def model_asset(name: str, objects: str | Path = DEFAULT_SET) -> ObjectAsset:
    """One model of an object set by name (the grasp's bag: ``model_asset("transfusion_bag")``)."""
    return load_object_set(objects).model(name)


__all__ = ["DEFAULT_SET", "Design", "FORMAT", "Family", "OBJECTS_DIR", "ObjectSet", "VERSION", "face_quat", "load_object_set",
           "model_asset", "parse_object_set", "resolve_objects", "short_name"]
