"""Arithmetic of design families (docs/objects.md, "Design families"): a small, safe expression language.

Owns :func:`compile_expression` (parse once, at load, with every name checked against the parameters
defined so far) and :class:`Expression` (evaluate against the parameter values of one design). Python's own
expression syntax, restricted to what a family needs: numbers, strings, ``true`` / ``false`` (also ``True``
/ ``False``), parameter names, ``+ - * / ** %``, comparisons, ``and`` / ``or`` / ``not``,
``a if cond else b``, and the functions of :data:`FUNCTIONS`. Nothing else is accepted (no attributes,
subscripts, lambdas or calls of anything but those functions), so a file can never run code.
"""

from __future__ import annotations

import ast
import math
from typing import Any, Callable, Mapping

from ..errors import MonitorgenError

FUNCTIONS: dict[str, Callable[..., Any]] = {
    "sin": math.sin, "cos": math.cos, "tan": math.tan, "sqrt": math.sqrt, "abs": abs, "min": min, "max": max,
    "clip": lambda x, lo, hi: min(max(x, lo), hi), "radians": math.radians, "floor": math.floor,
    "round": round,
}
CONSTANTS: dict[str, Any] = {"pi": math.pi, "true": True, "false": False, "True": True, "False": False}

_ALLOWED = (ast.Constant, ast.Name, ast.Call, ast.BinOp, ast.UnaryOp, ast.Compare, ast.BoolOp, ast.IfExp, ast.Load,
            ast.And, ast.Or, ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.Mod, ast.USub, ast.UAdd, ast.Not,
            ast.Eq, ast.NotEq, ast.Lt, ast.LtE, ast.Gt, ast.GtE)
_GLOBALS: dict[str, Any] = {"__builtins__": {}, **FUNCTIONS, **CONSTANTS}


class Expression:
    """One compiled expression: :meth:`evaluate` with the values of the parameters it names."""

    def __init__(self, text: str, tree: ast.expr, names: frozenset[str]) -> None:
        self.text = text
        # The tree holds only the checked nodes above: Python's own evaluation of it, without builtins, can
        # do nothing but that arithmetic (and is some 20x faster than walking the tree).
        self._code = compile(ast.Expression(tree), "<expression>", "eval")
        self.names = names
        """The parameters it reads."""

    def evaluate(self, values: Mapping[str, Any], where: str) -> Any:
        try:
            return eval(self._code, _GLOBALS, values)  # type: ignore[arg-type]  # noqa: S307  (checked tree, no builtins)
        except (ArithmeticError, ValueError, TypeError) as e:
            raise MonitorgenError(f"{where}: {self.text!r} cannot be evaluated with "
                                  f"{_shown(values, self.names)}: {e}") from None

    def __repr__(self) -> str:
        return f"Expression({self.text!r})"


def compile_expression(text: str, known: set[str] | frozenset[str], where: str) -> Expression:
    """``text`` parsed and checked: only the syntax above, only names in ``known`` (or the constants)."""
    try:
        tree = ast.parse(text.strip(), mode="eval").body
    except SyntaxError as e:
        raise MonitorgenError(f"{where}: {text!r} is not an expression ({e.msg})") from None
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS or node.keywords:
                raise MonitorgenError(f"{where}: {text!r}: only the functions {', '.join(FUNCTIONS)} may be called")
        elif isinstance(node, ast.Name):
            if node.id in FUNCTIONS or node.id in CONSTANTS:
                continue
            if node.id not in known:
                raise MonitorgenError(f"{where}: {text!r} names {node.id!r}, not a parameter defined before it "
                                      f"(known: {', '.join(sorted(known)) or 'none'})")
            names.add(node.id)
        elif not isinstance(node, _ALLOWED):
            raise MonitorgenError(f"{where}: {text!r}: {type(node).__name__} is not allowed in an expression")
        if isinstance(node, ast.Constant) and not isinstance(node.value, (int, float, str, bool)):
            raise MonitorgenError(f"{where}: {text!r}: constant {node.value!r} is not a number or string")
    return Expression(text, tree, frozenset(names))


def _shown(values: Mapping[str, Any], names: frozenset[str]) -> str:
    return ", ".join(f"{n} = {values.get(n)!r}" for n in sorted(names)) or "no parameters"


__all__ = ["CONSTANTS", "Expression", "FUNCTIONS", "compile_expression"]
