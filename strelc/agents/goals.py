"""Goal and keep-out discs a spec states, for drawing: ``sqrt((x - a)^2 + (y - b)^2) <= r`` or ``d <= r``
with ``d`` a scenario's distance-to-point signal (a goal), and the same with ``>`` / ``>=`` (a keep-out
disc: an obstacle the agents must stay out of).

Only these readable forms are recognised (the checker has already inlined the constants); a spec
that says "near a point" another way simply gets no disc.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from strelc.syntax import ast

Disc = tuple[tuple[float, float], float]


def goal_discs(formula: Any, xy: tuple[str, str] = ("x", "y"),
               points: Mapping[str, tuple[float, float]] | None = None) -> list[Disc]:
    """The (centre, radius) of every ``distance <= r`` atom of ``formula`` (a checked AST), each once,
    in the plane of the position signals ``xy``."""
    return _discs(formula, xy, points or {}, inside=True)


def keepout_discs(formula: Any, xy: tuple[str, str] = ("x", "y"),
                  points: Mapping[str, tuple[float, float]] | None = None) -> list[Disc]:
    """The (centre, radius) of every ``distance > r`` atom of ``formula``, each once: the discs the
    spec keeps the agents out of."""
    return _discs(formula, xy, points or {}, inside=False)


def _discs(formula: Any, xy: tuple[str, str], points: Mapping[str, tuple[float, float]], inside: bool) -> list[Disc]:
    found: list[Disc] = []
    for node in _walk(formula):
        if isinstance(node, ast.Compare):
            disc = _disc(node, xy, points, inside)
            if disc is not None and disc not in found:
                found.append(disc)
    return found


def _walk(node: Any) -> Any:
    yield node
    if hasattr(node, "__dataclass_fields__"):
        for name in node.__dataclass_fields__:
            value = getattr(node, name)
            for child in value if isinstance(value, tuple) else (value,):
                if isinstance(child, ast.Formula | ast.Term):
                    yield from _walk(child)


def _disc(c: ast.Compare, xy: tuple[str, str], points: Mapping[str, tuple[float, float]],
          inside: bool) -> Disc | None:
    """The disc of ``distance <= r`` (``inside``) or ``distance > r``, either side written first."""
    below, above = ("<", "<="), (">", ">=")
    if c.op in (below if inside else above) and isinstance(c.right, ast.Num):
        term, r = c.left, c.right.value
    elif c.op in (above if inside else below) and isinstance(c.left, ast.Num):
        term, r = c.right, c.left.value
    else:
        return None
    if isinstance(term, ast.Name) and term.name in points:
        px, py = points[term.name]
        return (float(px), float(py)), float(r)
    if isinstance(term, ast.Call) and term.func == "sqrt" and len(term.args) == 1:
        centre = _centre(term.args[0], xy)
        return None if centre is None else (centre, float(r))
    return None


def _centre(t: ast.Term, xy: tuple[str, str]) -> tuple[float, float] | None:
    """(a, b) of ``(x - a)^2 + (y - b)^2`` (either order, ``x^2`` for a = 0)."""
    if not (isinstance(t, ast.BinOp) and t.op == "+"):
        return None
    parts = dict(p for p in (_square(t.left), _square(t.right)) if p is not None)
    if set(parts) != set(xy):
        return None
    return parts[xy[0]], parts[xy[1]]


def _square(t: ast.Term) -> tuple[str, float] | None:
    """(name, a) of ``(name - a)^2``, ``(name + a)^2`` or ``name^2``."""
    if not (isinstance(t, ast.BinOp) and t.op == "^" and isinstance(t.right, ast.Num) and t.right.value == 2):
        return None
    base = t.left
    if isinstance(base, ast.Name):
        return base.name, 0.0
    if isinstance(base, ast.BinOp) and base.op in "+-" and isinstance(base.left, ast.Name) \
            and isinstance(base.right, ast.Num):
        return base.left.name, (base.right.value if base.op == "-" else -base.right.value)
    return None


def goal_point(formula: Any, xy: tuple[str, str] = ("x", "y"),
               points: Mapping[str, tuple[float, float]] | None = None) -> tuple[float, float] | None:
    """The centre of the first goal region the spec states under an eventually (``F[a, b] region``): a disc
    (:func:`goal_discs`) or a box ``x >= x0 & x <= x1 & y >= y0 & y <= y1``; None when it states none."""
    for node in _walk(formula):
        if isinstance(node, ast.Temporal) and node.op == "F":
            discs = goal_discs(node.operand, xy, points)
            if discs:
                return discs[0][0]
            box = _first_box(node.operand, xy)
            if box is not None:
                return box
    return None


def _first_box(formula: Any, xy: tuple[str, str]) -> tuple[float, float] | None:
    """The centre of the first conjunction of bounds on both position signals found in ``formula``."""
    for node in _walk(formula):
        if isinstance(node, ast.And):
            ends: dict[tuple[str, str], float] = {}
            for part in _conjuncts(node):
                bound = _bound(part, xy)
                if bound is not None:
                    ends[bound[:2]] = bound[2]
            if all((n, side) in ends for n in xy for side in ("lo", "hi")):
                return tuple((ends[(n, "lo")] + ends[(n, "hi")]) / 2 for n in xy)  # type: ignore[return-value]
    return None


def _conjuncts(f: Any) -> list[Any]:
    return _conjuncts(f.left) + _conjuncts(f.right) if isinstance(f, ast.And) else [f]


def _bound(c: Any, xy: tuple[str, str]) -> tuple[str, str, float] | None:
    """(signal, "lo" | "hi", value) of ``s >= v``, ``s <= v`` (or mirrored) on a position signal."""
    if not isinstance(c, ast.Compare) or c.op not in ("<", "<=", ">", ">="):
        return None
    if isinstance(c.left, ast.Name) and c.left.name in xy and isinstance(c.right, ast.Num):
        return c.left.name, ("lo" if c.op in (">", ">=") else "hi"), float(c.right.value)
    if isinstance(c.right, ast.Name) and c.right.name in xy and isinstance(c.left, ast.Num):
        return c.right.name, ("hi" if c.op in (">", ">=") else "lo"), float(c.left.value)
    return None
