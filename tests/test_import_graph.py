"""The import graph of ``model/`` and ``monitorgen/`` (read from the sources, nothing imported; imports inside
functions count too): ``model`` takes from monitorgen only its ground floor and ``formats``, which take nothing
from ``model`` (docs/design.md), and no module of ``model`` or of ``monitorgen`` reaches itself again through the
modules it imports: no import circle anywhere in the two packages."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("model", "monitorgen")
GROUND = ("monitorgen.labels", "monitorgen.io", "monitorgen.errors", "monitorgen.taxonomy", "monitorgen.sheet",
          "monitorgen.formats")


def module_names() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _nodes(tree: ast.AST):
    """Every node but those under ``if TYPE_CHECKING:`` (imports for type hints only, never run)."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            yield from (n for child in node.orelse for n in [child, *_nodes(child)])
            continue
        yield node
        yield from _nodes(node)


def imported(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The modules of our packages that ``name`` imports (``from pkg import sub`` is ``pkg.sub``)."""
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out = set()
    for node in _nodes(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            module = ".".join(base + (node.module.split(".") if node.module else []))
            out.update(f"{module}.{a.name}" if f"{module}.{a.name}" in known else module for a in node.names)
    return {m for m in out if m.split(".")[0] in PACKAGES and m != name}


def graph() -> dict[str, set[str]]:
    known = module_names()
    return {name: imported(name, path, known) for name, path in known.items()}


def test_model_imports_only_monitorgens_ground_floor_and_formats():
    edges = graph()
    assert any(m.startswith("model.evaluation.") for m in edges) and "model.export.checkpoint" in edges
    wrong = {(m, i) for m, deps in edges.items() if m.startswith("model") for i in deps
             if i.startswith("monitorgen") and not i.startswith(GROUND)}
    assert not wrong, sorted(wrong)
    back = {(m, i) for m, deps in edges.items() if m.startswith(GROUND) for i in deps if i.startswith("model")}
    assert not back, sorted(back)


def circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """One circle per back edge of a depth-first walk (none iff the graph has no circle)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    found = []

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in sorted(edges.get(m, ())):
            if state.get(d) == 1:
                found.append(path[path.index(d):] + [d])
            elif d not in state:
                visit(d, path + [d])
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m, [m])
    return found


def test_no_import_circle_in_model():
    edges = {m: {d for d in deps if d.startswith("model")} for m, deps in graph().items() if m.startswith("model")}
    assert not circles(edges), circles(edges)[:5]
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c", "a"]]  # the walk does find one


def test_no_import_circle_in_monitorgen():
    edges = {m: {d for d in deps if d.startswith("monitorgen")} for m, deps in graph().items()
             if m.startswith("monitorgen")}
    assert "monitorgen.capture" in edges and "monitorgen.formats.dataset" in edges["monitorgen.dataset"]
    assert not circles(edges), circles(edges)[:5]
