"""Checked spec -> IR graph: the one place (with kernels.py) where STREL meaning lives.

Expansions done here (docs/semantics.md, "Lowering"):

* ``a -> b`` = ``!a | b``; ``a <-> b`` = ``(!a | b) & (!b | a)``;
* nested ``&`` / ``|`` chains become one n-ary (smooth) min / max;
* ``somewhere[b] phi`` = ``true reach[b] phi`` (a reach with no phi1 constraint);
* ``everywhere[b] phi`` = ``!somewhere[b] !phi``;
* ``phi1 surround[<= d] phi2`` = ``phi1 & !(phi1 reach[<= d] !(phi1 | phi2)) & !escape[> d] phi1
  & phi1 reach[<= d] phi2`` — the classic definition (Bartocci et al. 2017) plus the paper's
  extra reach term.  The paper prints the escape term without its negation; read literally,
  an agent truly surrounded could never satisfy it, so we keep the classic ``!escape``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Literal

from strelc.checker.model import CheckedSpec, Declarations
from strelc.diagnostics import UnsupportedError
from strelc.lower import ir
from strelc.lower.bound import Bound
from strelc.syntax import ast


def lower_spec(spec: CheckedSpec, decls: Declarations | None = None,
               lets: Sequence[CheckedSpec] = ()) -> ir.Graph:
    """The IR graph of one checked spec (``graph.root`` is the formula).

    ``lets``: the program's checked lets; the nodes of their bodies keep the let's name
    (``graph.names``, for generated code)."""
    lw = _Lowerer(ir.Graph(), decls, {id(let.formula): let.name for let in lets})
    lw.graph.root = lw.formula(spec.formula)
    lw.graph.names.setdefault(lw.graph.root, spec.name)
    return lw.graph


def lower_formula(formula: ast.Formula, decls: Declarations | None = None) -> ir.Graph:
    """Lower a bare (normalised) formula; handy for tests that build ASTs by hand."""
    lw = _Lowerer(ir.Graph(), decls)
    lw.graph.root = lw.formula(formula)
    return lw.graph


def dist_bound(b: ast.DistBound) -> Bound:
    """The kernel Bound of a checked ``f op d`` / ``f in [lo, hi]``."""
    hi = _num(b.hi)
    if b.op == "<=":
        return Bound(0.0, hi)
    if b.op == "<":
        return Bound(0.0, hi, hi_open=True)
    if b.op == ">":
        return Bound(hi, math.inf, lo_open=True)
    if b.op == ">=":
        return Bound(hi, math.inf)
    assert b.lo is not None, "checked 'in' bound without lo"
    return Bound(_num(b.lo), hi)


def _num(t: ast.Term) -> float:
    if isinstance(t, ast.Num):
        return float(t.value)
    raise AssertionError(f"unfolded distance bound {t!r} reached the lowering")  # the checker folds bounds


class _Lowerer:
    def __init__(self, graph: ir.Graph, decls: Declarations | None, lets: Mapping[int, str] | None = None) -> None:
        self.graph = graph
        self.constants = dict(decls.constants) if decls is not None else {}
        self.lets = lets or {}

    # -- helpers that keep the graph canonical ------------------------------------
    def add(self, node: ir.Node) -> int:
        return self.graph.add(node)

    def neg(self, i: int) -> int:
        node = self.graph[i]
        if isinstance(node, ir.Neg):
            return node.x
        if isinstance(node, ir.Truth):
            return self.add(ir.Truth(not node.value))
        return self.add(ir.Neg(i))

    def nary(self, kind: type[ir.NaryMax] | type[ir.NaryMin], args: list[int]) -> int:
        flat: list[int] = []
        for a in args:
            node = self.graph[a]
            flat.extend(node.args if isinstance(node, kind) else (a,))
        if len(flat) == 1:
            return flat[0]
        return self.add(kind(tuple(flat)))

    # -- terms --------------------------------------------------------------------
    def term(self, t: ast.Term) -> int:
        if isinstance(t, ast.Num):
            return self.add(ir.Const(float(t.value)))
        if isinstance(t, ast.Name):
            if t.name in self.constants:
                i = self.add(ir.Const(float(self.constants[t.name])))
                self.graph.names.setdefault(i, t.name)
                return i
            return self.add(ir.Signal(t.name))
        if isinstance(t, ast.Neg):
            x = self.term(t.operand)
            node = self.graph[x]
            if isinstance(node, ir.Const):
                return self.add(ir.Const(-node.value))
            return self.add(ir.Arith("neg", (x,)))
        if isinstance(t, ast.BinOp):
            return self.arith(t.op, (self.term(t.left), self.term(t.right)))
        if isinstance(t, ast.Call):
            op: ir.ArithOp = "^" if t.func == "pow" else t.func  # the checker already writes pow(a, b) as a ^ b
            return self.arith(op, tuple(self.term(a) for a in t.args))
        raise AssertionError(f"unknown term node {t!r}")

    def arith(self, op: ir.ArithOp, args: tuple[int, ...]) -> int:
        """An Arith node, folded to a Const when every operand is constant."""
        nodes = [self.graph[a] for a in args]
        if all(isinstance(n, ir.Const) for n in nodes):
            vals = [n.value for n in nodes]  # type: ignore[union-attr]
            try:
                return self.add(ir.Const(float(_FOLD[op](*vals))))
            except (ArithmeticError, ValueError):
                pass  # keep it for run time (e.g. 1/0 -> inf, as the array library says)
        return self.add(ir.Arith(op, args))

    # -- formulas -----------------------------------------------------------------
    def formula(self, f: ast.Formula) -> int:
        i = self._formula(f)
        self.graph.origins.setdefault(i, f)
        if id(f) in self.lets:
            self.graph.names.setdefault(i, self.lets[id(f)])
        return i

    def _formula(self, f: ast.Formula) -> int:
        if isinstance(f, ast.BoolConst):
            return self.add(ir.Truth(bool(f.value)))
        if isinstance(f, ast.AttrTest):
            assert f.attribute is not None, "checked AttrTest without its attribute"
            return self.add(ir.Attr(f.attribute, f.label))
        if isinstance(f, ast.Compare):
            left, right = self.term(f.left), self.term(f.right)
            op: Literal[">", "<"] = ">" if f.op in (">", ">=") else "<"
            return self.add(ir.Cmp(op, f.op in (">", "<"), left, right))
        if isinstance(f, ast.Not):
            return self.neg(self.formula(f.operand))
        if isinstance(f, ast.And):
            return self.nary(ir.NaryMin, [self.formula(x) for x in _chain(f, ast.And)])
        if isinstance(f, ast.Or):
            return self.nary(ir.NaryMax, [self.formula(x) for x in _chain(f, ast.Or)])
        if isinstance(f, ast.Implies):
            return self.nary(ir.NaryMax, [self.neg(self.formula(f.left)), self.formula(f.right)])
        if isinstance(f, ast.Iff):
            a, b = self.formula(f.left), self.formula(f.right)
            return self.nary(ir.NaryMin, [self.nary(ir.NaryMax, [self.neg(a), b]),
                                          self.nary(ir.NaryMax, [self.neg(b), a])])
        if isinstance(f, ast.Temporal):
            reduce: Literal["max", "min"] = "max" if f.op in ("F", "O") else "min"
            past = f.op in ("O", "H")
            lo, hi = _steps(f.interval)
            return self.add(ir.Temporal(reduce, lo, hi, past, self.formula(f.operand)))
        if isinstance(f, ast.TemporalBinary):
            lo, hi = _steps(f.interval)
            return self.add(ir.Until(lo, hi, f.op == "S", self.formula(f.left), self.formula(f.right)))
        if isinstance(f, ast.Reach):
            return self.add(ir.Reach(dist_bound(f.bound), _fn(f.bound), self.formula(f.left), self.formula(f.right)))
        if isinstance(f, ast.Escape):
            return self.add(ir.Escape(dist_bound(f.bound), _fn(f.bound), self.formula(f.operand)))
        if isinstance(f, ast.Spatial):
            x = self.formula(f.operand)
            if f.op == "somewhere":
                return self.add(ir.Reach(dist_bound(f.bound), _fn(f.bound), None, x))
            some = self.add(ir.Reach(dist_bound(f.bound), _fn(f.bound), None, self.neg(x)))
            return self.neg(some)
        if isinstance(f, ast.Surround):
            return self.surround(f)
        if isinstance(f, ast.Ref):
            raise AssertionError(f"unresolved let reference '{f.name}' reached the lowering")
        raise AssertionError(f"unknown formula node {f!r}")

    def surround(self, f: ast.Surround) -> int:
        b, fn = f.bound, _fn(f.bound)
        if b.op not in ("<=", "<", "in"):
            raise UnsupportedError(f"surround needs an upper distance bound (<=, < or in), got '{b.op}'")
        bound = dist_bound(b)
        beyond = Bound(bound.hi, math.inf, lo_open=not bound.hi_open)
        p1, p2 = self.formula(f.left), self.formula(f.right)
        outside = self.neg(self.nary(ir.NaryMax, [p1, p2]))
        leaks = self.add(ir.Reach(bound, fn, p1, outside))
        escapes = self.add(ir.Escape(beyond, fn, p1))
        reaches = self.add(ir.Reach(bound, fn, p1, p2))
        return self.nary(ir.NaryMin, [p1, self.neg(leaks), self.neg(escapes), reaches])


_FOLD: dict[str, Callable[..., float]] = {
    "+": lambda a, b: a + b,
    "-": lambda a, b: a - b,
    "*": lambda a, b: a * b,
    "/": lambda a, b: a / b,
    "^": lambda a, b: a**b,
    "abs": abs,
    "sqrt": lambda a: math.sqrt(a) if a > 0 else 0.0,
    "min": min,
    "max": max,
    "exp": math.exp,
    "log": math.log,
    "sin": math.sin,
    "cos": math.cos,
}


def _steps(iv: ast.Interval) -> tuple[float, float]:
    """A checked interval's ends, numbers (the checker resolves names): whole numbers of steps, or
    times in the trace's units (strelc.lower.sampled), and hi may be math.inf."""
    lo, hi = iv.lo, iv.hi
    if isinstance(lo, str) or isinstance(hi, str):
        raise AssertionError(f"unresolved interval end in [{lo}, {hi}] reached the lowering")
    return _whole(lo), _whole(hi)


def _whole(v: float) -> float:
    """A whole number as an int (steps read, and generated code prints, as 3, not 3.0)."""
    return int(v) if not math.isinf(v) and float(v).is_integer() else float(v)


def _fn(b: ast.DistBound) -> str | None:
    return None if b.function == "hops" else b.function


def _chain(f: ast.Formula, kind: type[ast.And] | type[ast.Or]) -> list[ast.Formula]:
    """Operands of a nested chain of one binary connective, left to right."""
    out: list[ast.Formula] = []
    stack: list[ast.Formula] = [f]
    while stack:
        g = stack.pop()
        if isinstance(g, kind):
            stack.append(g.right)
            stack.append(g.left)
        else:
            out.append(g)
    return out
