"""Reading OBJ and STL meshes for object sets: an STL through MuJoCo's own mesh loader, an OBJ (all of its
faces, or those of one named group) from its ``v`` / ``f`` lines (MuJoCo's OBJ loader keeps only the first
object's faces of a file with several); either way a :class:`~.description.MeshShape` in the mesh's own frame
(scale applied), which the builder hands back to MuJoCo as a mesh asset's vertices and faces.

MuJoCo re-centres a mesh on its centre of mass and turns it onto its principal axes, moving the geom's frame
to match; reading a compiled mesh back, its vertices are put back in the file's frame with the geom's pose:
``v_file = R(geom_quat) v + geom_pos``. OBJ polygons are fanned into triangles (``a b c d`` -> ``a b c``,
``a c d``); negative indices count back from the last vertex read.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from ..errors import MonitorgenError
from ..geometry import quat_matrix
from .description import MeshShape

SUFFIXES = (".obj", ".stl")


def mujoco_reason(e: Exception) -> str:
    """MuJoCo's compile error as one line (its first line, without the ``Error:`` prefix)."""
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    text = lines[0] if lines else type(e).__name__
    return text.removeprefix("Error:").strip()


def read_mesh(path: Path, group: str | None, scale: tuple[float, float, float], where: str) -> MeshShape:
    """The mesh of ``path`` (``.obj`` / ``.stl``), or of one named ``group`` of an OBJ; one line per mistake."""
    if not path.is_file():
        raise MonitorgenError(f"{where}: mesh file {path} does not exist")
    if path.suffix.lower() not in SUFFIXES:
        raise MonitorgenError(f"{where}: mesh file {path} must be .obj or .stl")
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise MonitorgenError(f"{where}: mesh file {path} cannot be read: {e.strerror or e}") from None
    if path.suffix.lower() == ".stl":
        if group is not None:
            raise MonitorgenError(f"{where}: group {group!r} given for {path.name}; only OBJ files have groups")
        return _read_with_mujoco(path, scale, where)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise MonitorgenError(f"{where}: mesh file {path} is not a text OBJ file") from None
    vertices, faces = obj_group(text, group, f"{where}: {path.name}")
    return MeshShape(str(path) if group is None else f"{path}#{group}", vertices * np.asarray(scale), faces)


def _read_with_mujoco(path: Path, scale: tuple[float, float, float], where: str) -> MeshShape:
    spec = mujoco.MjSpec()
    spec.add_mesh(name="mesh", file=str(path.resolve()), scale=list(scale))
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="mesh", contype=0, conaffinity=0)
    try:
        model = spec.compile()
    except ValueError as e:
        raise MonitorgenError(f"{where}: MuJoCo refuses mesh {path.name}: {mujoco_reason(e)}") from None
    va, vn = int(model.mesh_vertadr[0]), int(model.mesh_vertnum[0])
    fa, fn = int(model.mesh_faceadr[0]), int(model.mesh_facenum[0])
    verts = np.asarray(model.mesh_vert[va: va + vn], float)
    rot = quat_matrix(np.asarray(model.geom_quat[0], float))
    verts = verts @ rot.T + np.asarray(model.geom_pos[0], float)
    return MeshShape(str(path), verts, np.asarray(model.mesh_face[fa: fa + fn]))


def obj_group(text: str, group: str | None, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (used ones only, renumbered) and triangles of the faces under ``o group`` / ``g group``
    (``group`` None: every face of the file)."""
    vertices: list[tuple[float, float, float]] = []
    faces: list[tuple[int, int, int]] = []
    groups: list[str] = []
    current: set[str] = set()
    for lineno, line in enumerate(text.splitlines(), 1):
        tokens = line.split("#", 1)[0].split()
        if not tokens:
            continue
        key, args = tokens[0], tokens[1:]
        try:
            if key == "v":
                vertices.append((float(args[0]), float(args[1]), float(args[2])))
            elif key in ("o", "g"):
                current = set(args) if args else set()
                groups += [a for a in args if a not in groups]
            elif key == "f" and (group is None or group in current):
                idx = []
                for tok in args:
                    i = int(tok.split("/")[0])
                    i = i - 1 if i > 0 else len(vertices) + i
                    if not 0 <= i < len(vertices):
                        raise ValueError(f"vertex {tok} out of range")
                    idx.append(i)
                if len(idx) < 3:
                    raise ValueError("a face needs three vertices")
                faces += [(idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1)]
        except (ValueError, IndexError) as e:
            raise MonitorgenError(f"{where}: line {lineno} is not valid OBJ ({e})") from None
    if group is not None and group not in groups:
        raise MonitorgenError(f"{where}: no group {group!r}; groups: {', '.join(groups) or '(none)'}")
    if not faces:
        raise MonitorgenError(f"{where}: {'no faces' if group is None else f'group {group!r} has no faces'}")
    f = np.asarray(faces, np.int64)
    used, inverse = np.unique(f, return_inverse=True)
    return np.asarray(vertices, float)[used], inverse.reshape(-1, 3).astype(np.int32)
