"""The decision of every operator: which operand, step or route attains a node's value.

Sub-formula values come from strelc's own NumPy monitor (exact robust semantics, the
definition's -inf for an empty set), so an explanation always explains the value the
monitor reports; this module only picks, for each max or min, the argument that attains it
(the first one on ties).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from strelc.checker.model import CheckedSpec
from strelc.diagnostics import StrelError
from strelc.explain.routes import escape_route, reach_route
from strelc.explain.tree import Explanation, Report, fmt_value
from strelc.lower.lower import dist_bound
from strelc.source import Source
from strelc.syntax import ast
from strelc.traces import Trace

_TEMPORAL_WORDS = {"F": "max", "O": "max", "G": "min", "H": "min"}


def explain_spec(spec: CheckedSpec, trace: Trace, t: int = 0, agent: int | None = None, *, source: Source | None = None,
            labels: tuple[str, ...] = (), note: str = "") -> Report:
    """Explain ``spec`` at step ``t`` and ``agent`` (0-based) of an unbatched NumPy trace.

    With ``agent=None`` the team value is explained: the agent with the least value decides it.
    """
    ev = _Evaluator(trace)
    root = ev.values(spec.formula)
    T, N = root.shape
    if not 0 <= t < T:
        raise StrelError(f"--at {t} is outside the trace (time steps 0..{T - 1})")
    team = None
    if agent is None:
        agent = int(np.argmin(root[t]))
        team = float(root[t, agent])
    elif not 0 <= agent < N:
        raise StrelError(f"--agent {agent + 1} is outside the team (agents 1..{N})")
    return Report(spec.name, t, agent, team, ev.explain(spec.formula, t, agent), note, source, labels)


class _Evaluator:
    """Exact robust values (T, N) of sub-formulas, one NumPy monitor per distinct sub-formula."""

    def __init__(self, trace: Trace) -> None:
        adj = np.asarray(trace.adjacency, dtype=bool)
        if adj.ndim != 3:
            raise StrelError(f"an explanation takes one trace, not a batch: adjacency has shape {adj.shape}, "
                             "expected (T, N, N)")
        self.trace = trace
        self.adj = adj
        self._cache: dict[Any, np.ndarray] = {}

    def values(self, f: ast.Formula) -> np.ndarray:
        if f not in self._cache:
            from strelc.lower.monitor import compile_monitor

            m = compile_monitor(CheckedSpec("explained", f, 0.0, 0.0, getattr(f, "span", None)), backend="numpy",  # type: ignore[arg-type]
                                semantics="robust", empty="definition")
            tr = self.trace
            r = m.robustness(tr.signals, tr.attributes, tr.adjacency, tr.edges, allow_nan=True)  # NaN: shown
            self._cache[f] = np.asarray(r.values, dtype=np.float64)
        return self._cache[f]

    def term(self, x: ast.Term) -> np.ndarray:
        """A term's values, read as the robustness of ``x > 0``."""
        return self.values(ast.Compare(">", x, ast.Num(0.0)))

    def weights(self, b: ast.DistBound, t: int) -> np.ndarray | None:
        return None if b.function == "hops" else np.asarray(self.trace.edges[b.function], dtype=np.float64)[t]

    # ------------------------------------------------------------------------- nodes
    def explain(self, f: ast.Formula, t: int, l: int, sign: int = 1) -> Explanation:
        v = float(self.values(f)[t, l])

        def node(why: str, children: tuple[Explanation, ...] = (), **kw: Any) -> Explanation:
            return Explanation(f, t, l, v, why, children, sign, **kw)

        if math.isnan(v):
            return node("not a number: a term is undefined here (strelc monitor reports where)")
        if isinstance(f, ast.BoolConst):
            return node("constant")
        if isinstance(f, ast.AttrTest):
            label = str(np.asarray(self.trace.attributes[f.attribute])[l])  # type: ignore[index]
            return node(f"the agent's {f.attribute} is {label}")
        if isinstance(f, ast.Compare):
            from strelc.syntax.printer import format_term

            sides = [f"{format_term(x)} = {fmt_value(float(self.term(x)[t, l]))}" for x in (f.left, f.right)
                     if not isinstance(x, ast.Num)]
            return node(", ".join(sides) or "constant comparison")
        if isinstance(f, ast.Not):
            return node("negation of", (self.explain(f.operand, t, l, -1),))
        if isinstance(f, (ast.And, ast.Or)):
            return self._chain(f, t, l, v, sign)
        if isinstance(f, ast.Implies):
            a, b = float(self.values(f.left)[t, l]), float(self.values(f.right)[t, l])
            if b == v:
                return node(f"max(!premise, conclusion): the conclusion decides (premise {fmt_value(a)})",
                            (self.explain(f.right, t, l),))
            return node(f"max(!premise, conclusion): the premise decides (conclusion {fmt_value(b)})",
                        (self.explain(f.left, t, l, -1),))
        if isinstance(f, ast.Iff):
            return self._iff(f, t, l, v, sign)
        if isinstance(f, ast.Temporal):
            return self._temporal(f, t, l, v, sign)
        if isinstance(f, ast.TemporalBinary):
            return self._until(f, t, l, v, sign)
        if isinstance(f, ast.Reach):
            return self._reach(f, f.bound, f.left, f.right, t, l, v, sign)
        if isinstance(f, ast.Spatial):
            return self._spatial(f, t, l, v, sign)
        if isinstance(f, ast.Escape):
            return self._escape(f, t, l, v, sign)
        if isinstance(f, ast.Surround):
            e = self.explain(surround_terms(f), t, l, sign)
            return Explanation(f, t, l, v, "the surround's definition: " + e.why, e.children, sign)
        raise TypeError(f"not a checked formula node: {f!r}")

    def _chain(self, f: ast.And | ast.Or, t: int, l: int, v: float, sign: int) -> Explanation:
        ops = flatten(f, type(f))
        vals = [float(self.values(g)[t, l]) for g in ops]
        k = vals.index(v)
        word = "min" if isinstance(f, ast.And) else "max"
        others = ", ".join(fmt_value(x) for i, x in enumerate(vals) if i != k)
        why = f"{word} of {len(ops)} operands: operand {k + 1} decides (others {others})"
        return Explanation(f, t, l, v, why, (self.explain(ops[k], t, l),), sign)

    def _iff(self, f: ast.Iff, t: int, l: int, v: float, sign: int) -> Explanation:
        a, b = float(self.values(f.left)[t, l]), float(self.values(f.right)[t, l])
        # min(max(-a, b), max(-b, a)): the operand equal (up to sign) to the value decides
        if -a == v:
            child = self.explain(f.left, t, l, -1)
        elif b == v:
            child = self.explain(f.right, t, l)
        elif -b == v:
            child = self.explain(f.right, t, l, -1)
        else:
            child = self.explain(f.left, t, l)
        return Explanation(f, t, l, v, f"min(max(-a, b), max(-b, a)) with a = {fmt_value(a)}, b = {fmt_value(b)}",
                           (child,), sign)

    def _temporal(self, f: ast.Temporal, t: int, l: int, v: float, sign: int) -> Explanation:
        x = self.values(f.operand)[:, l]
        steps = window(f.op in ("F", "G"), f.interval, t, len(x))
        vals = [float(x[s]) for s in steps]
        s = steps[vals.index(v)]
        why = f"{_TEMPORAL_WORDS[f.op]} over steps {steps[0]}..{steps[-1]}: step {s} decides"
        return Explanation(f, t, l, v, why, (self.explain(f.operand, s, l),), sign)

    def _until(self, f: ast.TemporalBinary, t: int, l: int, v: float, sign: int) -> Explanation:
        x1, x2 = self.values(f.left)[:, l], self.values(f.right)[:, l]
        T = len(x1)
        future = f.op == "U"

        def clip(s: int) -> int:
            return min(max(s, 0), T - 1)

        for k in offsets(future, f.interval, t, T):
            tp = t + k if future else t - k
            held = range(t, tp) if future else range(tp + 1, t + 1)
            cands = [(float(x2[clip(tp)]), f.right, clip(tp)), *((float(x1[clip(s)]), f.left, clip(s)) for s in held)]
            inner = min(c[0] for c in cands)
            if inner == v:
                _, g, s = next(c for c in cands if c[0] == inner)
                side = "the right side at step" if g is f.right else "the left side, held until then, at step"
                why = f"the best step is {clip(tp)}: {side} {s} decides"
                return Explanation(f, t, l, v, why, (self.explain(g, s, l),), sign)
        raise AssertionError("until: no step attains the value")  # the monitor's value is one of the candidates

    def _reach(self, f: ast.Formula, b: ast.DistBound, left: ast.Formula | None, right: ast.Formula, t: int, l: int,
               v: float, sign: int, negated: bool = False) -> Explanation:
        """reach (left None: somewhere; negated: everywhere, the min over endpoints of right)."""
        bound = dist_bound(b)
        x1 = None if left is None else self.values(left)[t]
        x2 = self.values(right)[t]
        ends = (lambda j: x2[j] <= v) if negated else (lambda j: x2[j] >= v)
        found = reach_route(self.adj[t], self.weights(b, t), bound, l,
                            (lambda j: True) if x1 is None else (lambda j: x1[j] >= v), ends)
        if found is None:
            return Explanation(f, t, l, v, f"no route from the agent has {describe(b)}: the "
                               f"{'min' if negated else 'max'} over no route", (), sign, None, None)
        route, length = found
        rv = (*(((j, float(x1[j])) for j in route[:-1]) if x1 is not None else ()), (route[-1], float(x2[route[-1]])))
        if rv[-1][1] == v:
            child = self.explain(right, t, route[-1])
            part = "its endpoint's value decides"
        else:
            j = next(j for j, x in rv[:-1] if x == v)
            assert left is not None
            child = self.explain(left, t, j)
            part = f"the left side at agent {j + 1} on the way is its bottleneck"
        word = "worst endpoint" if negated else "best route"
        why = f"{word} {' -> '.join(str(j + 1) for j in route)} ({b.function} {length:.4g}): {part}"
        if (v < 0) != negated:
            why += "; no route does better" if not negated else "; no endpoint is worse"
        return Explanation(f, t, l, v, why, (child,), sign, route, length, rv)

    def _spatial(self, f: ast.Spatial, t: int, l: int, v: float, sign: int) -> Explanation:
        return self._reach(f, f.bound, None, f.operand, t, l, v, sign, negated=f.op == "everywhere")

    def _escape(self, f: ast.Escape, t: int, l: int, v: float, sign: int) -> Explanation:
        x = self.values(f.operand)[t]
        found = escape_route(self.adj[t], self.weights(f.bound, t), dist_bound(f.bound), l, lambda j: x[j] >= v)
        if found is None:
            return Explanation(f, t, l, v, f"no agent at a shortest distance with {describe(f.bound)}: the max "
                               "over no route", (), sign)
        route, d = found
        rv = tuple((j, float(x[j])) for j in route)
        j = next(j for j, xv in rv if xv == v)
        path = " -> ".join(str(a + 1) for a in route)
        why = f"best escape {path} (shortest {f.bound.function} {d:.4g} to its end): agent {j + 1} is its bottleneck"
        return Explanation(f, t, l, v, why, (self.explain(f.operand, t, j),), sign, route, d, rv)


def offsets(future: bool, iv: ast.Interval, t: int, T: int) -> range:
    """The offsets k in [a, b] a window reads at t (``b = inf``: up to the trace's end, at least a)."""
    lo, hi = int(iv.lo), iv.hi
    if math.isinf(hi):  # type: ignore[arg-type]
        hi = max((T - 1 - t) if future else t, lo)
    return range(lo, int(hi) + 1)


def window(future: bool, iv: ast.Interval, t: int, T: int) -> list[int]:
    """The steps a temporal window reads at t, clipped to the trace (held samples, docs/semantics.md)."""
    steps = [min(t + k, T - 1) if future else max(t - k, 0) for k in offsets(future, iv, t, T)]
    return list(dict.fromkeys(steps))


def describe(b: ast.DistBound) -> str:
    from strelc.syntax.printer import format_term

    if b.op == "in":
        assert b.lo is not None
        return f"{b.function} in [{format_term(b.lo)}, {format_term(b.hi)}]"
    return f"{b.function} {b.op} {format_term(b.hi)}"


def flatten(f: ast.Formula, cls: type) -> list[ast.Formula]:
    """The operands of a chain of ``cls`` (And / Or), left to right, as the lowering flattens them."""
    if isinstance(f, cls):
        return [*flatten(f.left, cls), *flatten(f.right, cls)]  # type: ignore[arg-type, attr-defined, union-attr]
    return [f]


def surround_terms(f: ast.Surround) -> ast.Formula:
    """``phi1 & !(phi1 reach[b] !(phi1 | phi2)) & !escape[> d] phi1 & phi1 reach[b] phi2``: the
    surround as the conjunction strelc.lower lowers it to (docs/semantics.md), carrying its span."""
    p1, p2, b, sp = f.left, f.right, f.bound, f.span
    esc = ast.DistBound(b.function, ">" if b.op in ("<=", "in") else ">=", b.hi, None, b.span)
    parts = [p1, ast.Not(ast.Reach(b, p1, ast.Not(ast.Or(p1, p2, sp), sp), sp), sp),
             ast.Not(ast.Escape(esc, p1, sp), sp), ast.Reach(b, p1, p2, sp)]
    out = parts[0]
    for g in parts[1:]:
        out = ast.And(out, g, sp)
    return out


def labels_of(attributes: Mapping[str, Any], n: int) -> tuple[str, ...]:
    """Per-agent label text (``router``, ``a,b`` with several attributes) for the rendered tree."""
    names = list(attributes)
    return tuple(",".join(str(np.asarray(attributes[a])[j]) for a in names) for j in range(n))

