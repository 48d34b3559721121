"""Object-set files (docs/objects.md) written as TOML text for the tests (not a test module itself).

Each function gives the lines of one piece of the file, keys in the order given: :func:`header` (format,
version, optional name, stuff classes, ``[classes.*]`` and ``[materials.*]``), :func:`model` (one
``[[models]]`` with its keys and geoms), :func:`geom` and :func:`mesh` (one ``[[models.geoms]]`` or
``[[models.meshes]]``). A set is their concatenation; tests edit the text further with ``str.replace``.
Values: strings quoted, numbers as Python writes them, lists as arrays, dicts as inline tables.
"""

from __future__ import annotations

import json


QUAT_Y = [0.7071068, 0.0, 0.7071068, 0.0]
"""A quarter turn about y as the files write it (w, x, y, z): a cylinder or capsule with its axis along x."""


def value(v) -> str:
    """One TOML value: ``"text"``, ``true``, ``0.25``, ``[1, 2]``, ``{ key = value }``."""
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
    return repr(v)


def keys(**values) -> str:
    """``key = value`` lines."""
    return "".join(f"{k} = {value(v)}\n" for k, v in values.items())


def header(classes: dict[str, dict], materials: dict[str, dict], name: str | None = None) -> str:
    """The set's header: ``classes`` name -> its keys (``parts``), ``materials`` name -> its keys (``rgba``, ...);
    one blank line before the classes and before the materials."""
    text = keys(format="monitorgen-objects", version=1) + (keys(name=name) if name else "") + keys(stuff=["table"])
    text += "\n" + "".join(f"[classes.{c}]\n" + keys(**k) for c, k in classes.items())
    return text + "\n" + "".join(f"[materials.{m}]\n" + keys(**k) for m, k in materials.items())


def model(name: str, cls: str, *parts: str, **model_keys) -> str:
    """One model after a blank line: name, class, its other keys (``rest``, ``split``, ``copies``, inline
    ``geoms``), then its ``parts`` (:func:`geom`, :func:`mesh`)."""
    return "\n[[models]]\n" + keys(name=name) + keys(**{"class": cls}) + keys(**model_keys) + "".join(parts)


def geom(**geom_keys) -> str:
    """One ``[[models.geoms]]`` table (a MuJoCo primitive)."""
    return "[[models.geoms]]\n" + keys(**geom_keys)


def mesh(**mesh_keys) -> str:
    """One ``[[models.meshes]]`` table (an OBJ group or an STL file)."""
    return "[[models.meshes]]\n" + keys(**mesh_keys)
