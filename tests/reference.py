"""A brute-force reference of the STREL semantics, written straight from the definitions.

This module shares no code with :mod:`strelc.lower`: it is the yardstick the fast,
dynamic-programming implementation is tested against, so it is deliberately slow and
literal.  Sources: Nenzi, Bartocci, Bortolussi, Loreti, LMCS 18(1) 2022 (canonical
reach/escape over walks) and Alsalehi et al., CDC 2021 (surround with its extra reach
term, the counting functions sigma_dist, sigma_routes, sigma_ag).

Routes are *walks* (nodes may repeat) that follow the directed edges of the step's
graph.  Spatial operators enumerate them explicitly, breadth first, as states
``(node, length so far, bottleneck so far)``: two walks that reach the same state have
the same continuations and the same values, so each distinct state is expanded once
(this is exact merging of identical states, not a dominance heuristic).  Lengths are
exact :class:`fractions.Fraction` sums of the edge weights (``hops``: 1 per edge), so
ties with the bound are decided exactly.  With an upper bound ``hi`` the walks stop
once longer than ``hi``; with no upper bound every length past ``lo`` is admissible
for good (weights are >= 0), so lengths saturate there and the search is finite.

When a spatial operator has no admissible endpoint the reference returns ``-inf``
(max over the empty set); ``everywhere`` then gives ``+inf``.  The tests map these to
the fast implementation's finite convention (see :func:`finite`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from fractions import Fraction
from itertools import pairwise
from typing import Any

import numpy as np

from strelc.lower.config import Params
from strelc.syntax import ast
from strelc.traces import Trace

INF = math.inf
Values = np.ndarray  # (T, N) float64


# ----------------------------------------------------------------------------- bounds


@dataclass(frozen=True)
class RefBound:
    """``lo (<|<=) f (<|<=) hi`` as exact fractions; ``hi=None`` means unbounded."""

    function: str
    lo: Fraction
    hi: Fraction | None
    lo_open: bool = False
    hi_open: bool = False

    def admits(self, d: Fraction | float) -> bool:
        if d == INF:
            return False
        if self.lo_open and not d > self.lo:
            return False
        if not self.lo_open and not d >= self.lo:
            return False
        if self.hi is None:
            return True
        return bool(d < self.hi) if self.hi_open else bool(d <= self.hi)

    def scale(self, escape: bool) -> float:
        """d of d_norm: hi for reach, lo for escape; on hops a nonzero end moves to the midpoint between
        the last admitted hop count and the first refused one (found by trying every count)."""
        end = self.lo if escape else self.hi
        if end is None or end <= 0 or self.function != "hops":
            return float(end) if end is not None else 0.0
        one_end = RefBound("hops", self.lo, None, self.lo_open) if escape else RefBound("hops", Fraction(0), self.hi,
                                                                                       hi_open=self.hi_open)
        ks = [k for k in range(int(end) + 3) if one_end.admits(Fraction(k))]
        return (min(ks) - 0.5) if escape else (max(ks) + 0.5)

    def past_hi(self, d: Fraction) -> bool:
        """True when no extension of a walk of length ``d`` can be admissible again."""
        if self.hi is None:
            return False
        return d >= self.hi if self.hi_open else d > self.hi


def _num(term: ast.Term | None) -> Fraction:
    assert isinstance(term, ast.Num), f"checked bounds are Num, got {term!r}"
    return Fraction(term.value)


def ref_bound(b: ast.DistBound) -> RefBound:
    hi = _num(b.hi)
    if b.op == "<=":
        return RefBound(b.function, Fraction(0), hi)
    if b.op == "<":
        return RefBound(b.function, Fraction(0), hi, hi_open=True)
    if b.op == ">":
        return RefBound(b.function, hi, None, lo_open=True)
    if b.op == ">=":
        return RefBound(b.function, hi, None)
    assert b.op == "in"
    return RefBound(b.function, _num(b.lo), hi)


def escape_bound_of_surround(b: ast.DistBound) -> RefBound:
    """The escape part of ``surround[f <= d]`` is ``escape[f > d]`` (``< d`` -> ``>= d``)."""
    hi = _num(b.hi)
    if b.op == "<=":
        return RefBound(b.function, hi, None, lo_open=True)
    if b.op == "<":
        return RefBound(b.function, hi, None)
    if b.op == "in":
        return RefBound(b.function, hi, None, lo_open=True)
    raise ValueError(f"surround needs an upper distance bound, got '{b.op}'")


# ------------------------------------------------------------------------------ graphs


def successors(trace: Trace, t: int, function: str) -> list[list[tuple[int, Fraction]]]:
    """Out-edges ``(j, weight)`` of every node at step ``t``, weights as exact fractions."""
    adj = np.asarray(trace.adjacency, dtype=bool)[t]
    n = adj.shape[0]
    w = None if function == "hops" else np.asarray(trace.edges[function], dtype=np.float64)[t]
    out: list[list[tuple[int, Fraction]]] = []
    for i in range(n):
        row = []
        for j in range(n):
            if adj[i, j]:
                wij = Fraction(1) if w is None else Fraction(float(w[i, j]))
                if wij < 0:
                    raise ValueError(f"negative edge weight {float(wij)} on {i}->{j} at step {t}")
                row.append((j, wij))
        out.append(row)
    return out


def shortest_distances(succ: list[list[tuple[int, Fraction]]], src: int) -> list[Fraction | float]:
    """d_S(src, .) by Bellman-Ford relaxation to a fixed point (exact fractions; inf if unreachable)."""
    n = len(succ)
    dist: list[Fraction | float] = [INF] * n
    dist[src] = Fraction(0)
    for _ in range(n):
        changed = False
        for i in range(n):
            if dist[i] == INF:
                continue
            for j, w in succ[i]:
                if dist[i] + w < dist[j]:
                    dist[j] = dist[i] + w
                    changed = True
        if not changed:
            break
    return dist


def walks(succ: list[list[tuple[int, Fraction]]], start: int, max_edges: int) -> Iterator[tuple[int, ...]]:
    """Every walk from ``start`` with at most ``max_edges`` edges (raw enumeration, for self-tests)."""
    stack: list[tuple[int, ...]] = [(start,)]
    while stack:
        w = stack.pop()
        yield w
        if len(w) - 1 < max_edges:
            for j, _ in succ[w[-1]]:
                stack.append((*w, j))


def simple_paths(succ: list[list[tuple[int, Fraction]]], start: int) -> Iterator[tuple[int, ...]]:
    """Every simple path (no repeated node) from ``start``, including the trivial one."""
    stack: list[tuple[int, ...]] = [(start,)]
    while stack:
        p = stack.pop()
        yield p
        for j, _ in succ[p[-1]]:
            if j not in p:
                stack.append((*p, j))


def walk_length(succ: list[list[tuple[int, Fraction]]], walk: tuple[int, ...]) -> list[Fraction]:
    """Prefix lengths d_tau[i] (i = 0..len-1) of a walk."""
    out = [Fraction(0)]
    for a, b in pairwise(walk):
        out.append(out[-1] + dict(succ[a])[b])
    return out


# ------------------------------------------------------------ spatial operators, robust

#: Length marker of a walk past the lower bound of an unbounded range: every extension stays admissible.
SAT = "admissible-forever"


def extend_length(length: Any, w: Fraction, bound: RefBound) -> Any:
    """The length after one more edge of weight ``w``: SAT once admissible for good, None past hi."""
    if length == SAT:
        return SAT
    l2 = length + w
    if bound.past_hi(l2):
        return None
    if bound.hi is None and bound.admits(l2):
        return SAT
    return l2



def reach_targets(succ: list[list[tuple[int, Fraction]]], l: int, rho1: np.ndarray | None, rho2: np.ndarray,
                  bound: RefBound) -> dict[int, float]:
    """Per admissible endpoint l': max over walks tau from l to l' = tau[i] with d_tau[i] in bound of
    min(rho2(l'), min_{j<i} rho1(tau[j])).  ``rho1=None``: no constraint along the walk (somewhere).
    """
    start = (l, Fraction(0), INF)  # (node, length or SAT, min rho1 over the strict prefix)
    seen = {start}
    frontier = [start]
    best: dict[int, float] = {}
    while frontier:
        nxt = []
        for node, length, bott in frontier:
            if length == SAT or bound.admits(length):
                best[node] = max(best.get(node, -INF), min(float(rho2[node]), bott))
            b2 = bott if rho1 is None else min(bott, float(rho1[node]))
            for j, w in succ[node]:
                l2 = extend_length(length, w, bound)
                if l2 is None:
                    continue
                s = (j, l2, b2)
                if s not in seen:
                    seen.add(s)
                    nxt.append(s)
        frontier = nxt
    return best


def reach_point(succ: list[list[tuple[int, Fraction]]], l: int, rho1: np.ndarray | None, rho2: np.ndarray,
                bound: RefBound) -> float:
    """reach at one (t, l): the best over all admissible endpoints; -inf when there is none."""
    return max(reach_targets(succ, l, rho1, rho2, bound).values(), default=-INF)


def escape_targets(succ: list[list[tuple[int, Fraction]]], l: int, rho: np.ndarray,
                   bound: RefBound) -> dict[int, float]:
    """Per endpoint l' with d_S(l, l') in bound: max over walks l -> l' of min_{j<=i} rho(tau[j])."""
    dist = shortest_distances(succ, l)
    start = (l, float(rho[l]))
    seen = {start}
    frontier = [start]
    best: dict[int, float] = {}
    while frontier:
        nxt = []
        for node, bott in frontier:
            if bound.admits(dist[node]):
                best[node] = max(best.get(node, -INF), bott)
            for j, _ in succ[node]:
                s = (j, min(bott, float(rho[j])))
                if s not in seen:
                    seen.add(s)
                    nxt.append(s)
        frontier = nxt
    return best


def escape_point(succ: list[list[tuple[int, Fraction]]], l: int, rho: np.ndarray, bound: RefBound) -> float:
    """escape at one (t, l): the best over all admissible endpoints; -inf when there is none."""
    return max(escape_targets(succ, l, rho, bound).values(), default=-INF)


def reach_simple_routes(succ: list[list[tuple[int, Fraction]]], l: int, rho1: np.ndarray | None, rho2: np.ndarray,
                        bound: RefBound) -> tuple[int, int]:
    """(R+, R-) for route_count='simple': every simple path p from l with >= 1 edge and length in
    bound, by the sign of min(rho2(p[-1]), min_{j < last} rho1(p[j])) (each prefix is its own path)."""
    plus = minus = 0
    for p in simple_paths(succ, l):
        if len(p) < 2 or not bound.admits(walk_length(succ, p)[-1]):
            continue
        v = min([float(rho2[p[-1]]), *(() if rho1 is None else (float(rho1[j]) for j in p[:-1]))])
        plus, minus = (plus + 1, minus) if v > 0 else (plus, minus + 1)
    return plus, minus


def escape_simple_routes(succ: list[list[tuple[int, Fraction]]], l: int, rho: np.ndarray,
                         bound: RefBound) -> tuple[int, int]:
    """(R+, R-) for route_count='simple': every simple path p from l with >= 1 edge and
    d_S(l, p[-1]) in bound, by the sign of min_j rho(p[j]) (endpoint included)."""
    dist = shortest_distances(succ, l)
    plus = minus = 0
    for p in simple_paths(succ, l):
        if len(p) < 2 or not bound.admits(dist[p[-1]]):
            continue
        v = min(float(rho[j]) for j in p)
        plus, minus = (plus + 1, minus) if v > 0 else (plus, minus + 1)
    return plus, minus


# ------------------------------------------------------------------- counting semantics


def sigma_dist_le(d_norm: float, k_d: float) -> float:
    """Paper eq. (9): -tanh(k_d (d_norm - 1))."""
    return -math.tanh(k_d * (d_norm - 1.0))


def sigma_dist_gt(d_norm: float, k_d: float) -> float:
    """Paper eq. (10): tanh(k_d (d_norm - 1))."""
    return math.tanh(k_d * (d_norm - 1.0))


def _sigmoid(z: float) -> float:
    """1 / (1 + e^{-z}) without overflow (route counts can be large with route_count='simple')."""
    if z >= 0:
        return 1.0 / (1.0 + math.exp(-z))
    e = math.exp(z)
    return e / (1.0 + e)


def sigma_routes(r_plus: int, r_minus: int, k_r: float) -> float:
    """Paper eq. (11): max(1/(1+e^{k_R R-}), 1/(1+e^{-k_R (R+ - R-)}))."""
    return max(_sigmoid(-k_r * r_minus), _sigmoid(k_r * (r_plus - r_minus)))


def sigma_ag(ag_plus: int, ag_minus: int, k_ag: float) -> float:
    """Paper eq. (12): max(1/(1+e^{-k_ag Ag-}), 1/(1+e^{k_ag (Ag- - Ag+)}))."""
    return max(1.0 / (1.0 + math.exp(-k_ag * ag_minus)), 1.0 / (1.0 + math.exp(k_ag * (ag_minus - ag_plus))))


# ---------------------------------------------------------------------------- evaluator


def held_end(a: int, b: float, T: int) -> int:
    """An interval end the loops can run to: past offset a + T every window only adds copies of
    the held edge sample, which change no max or min, so an infinite ``b`` stops there."""
    return int(min(b, a + T))


class Reference:
    """Evaluates a checked formula on one trace (no batch) to a (T, N) float array."""

    def __init__(self, trace: Trace, params: Params, empty: str = "inf") -> None:
        self.trace = trace
        self.params = params
        adj = np.asarray(trace.adjacency, dtype=bool)
        assert adj.ndim == 3, "the reference takes an unbatched trace"
        assert empty in ("inf", "strelc")
        self.T, self.N = adj.shape[0], adj.shape[1]
        self._succ: dict[tuple[int, str], list[list[tuple[int, Fraction]]]] = {}
        self.counting = params.semantics == "counting"
        self.atom = 1.0 if params.semantics == "boolean" else float(params.rho_max)
        self.empty = empty

    def succ(self, t: int, function: str) -> list[list[tuple[int, Fraction]]]:
        key = (t, function)
        if key not in self._succ:
            self._succ[key] = successors(self.trace, t, function)
        return self._succ[key]

    # -- terms ------------------------------------------------------------------------
    def term(self, x: ast.Term) -> np.ndarray:
        shape = (self.T, self.N)
        if isinstance(x, ast.Num):
            return np.full(shape, float(x.value))
        if isinstance(x, ast.Name):
            return np.asarray(self.trace.signals[x.name], dtype=np.float64).reshape(shape)
        if isinstance(x, ast.Neg):
            return -self.term(x.operand)
        if isinstance(x, ast.BinOp):
            a, b = self.term(x.left), self.term(x.right)
            with np.errstate(all="ignore"):
                return {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide, "^": np.power}[x.op](a, b)
        if isinstance(x, ast.Call):
            args = [self.term(a) for a in x.args]
            if x.func == "abs":
                return np.abs(args[0])
            if x.func in ("sqrt", "exp", "log", "sin", "cos"):
                with np.errstate(all="ignore"):
                    return getattr(np, x.func)(args[0])
            red = np.minimum if x.func == "min" else np.maximum
            out = args[0]
            for a in args[1:]:
                out = red(out, a)
            return out
        raise TypeError(f"not a term: {x!r}")

    # -- formulas ---------------------------------------------------------------------
    def __call__(self, f: ast.Formula) -> np.ndarray:
        return self.formula(f)

    def formula(self, f: ast.Formula) -> np.ndarray:
        T, N = self.T, self.N
        if isinstance(f, ast.BoolConst):
            return np.full((T, N), self.atom if f.value else -self.atom)
        if isinstance(f, ast.AttrTest):
            assert f.attribute is not None, "checked AttrTest has its attribute"
            labels = np.asarray(self.trace.attributes[f.attribute])
            row = np.where(labels == f.label, self.atom, -self.atom).astype(np.float64)
            return np.broadcast_to(row, (T, N)).copy()
        if isinstance(f, ast.Compare):
            g, r = self.term(f.left), self.term(f.right)
            if self.params.semantics == "boolean":
                holds = {"<": g < r, "<=": g <= r, ">": g > r, ">=": g >= r}[f.op]
                return np.where(holds, 1.0, -1.0)
            return g - r if f.op in (">", ">=") else r - g
        if isinstance(f, ast.Not):
            return -self.formula(f.operand)
        if isinstance(f, ast.And):
            return np.minimum(self.formula(f.left), self.formula(f.right))
        if isinstance(f, ast.Or):
            return np.maximum(self.formula(f.left), self.formula(f.right))
        if isinstance(f, ast.Implies):
            return np.maximum(-self.formula(f.left), self.formula(f.right))
        if isinstance(f, ast.Iff):
            a, b = self.formula(f.left), self.formula(f.right)
            return np.minimum(np.maximum(-a, b), np.maximum(-b, a))
        if isinstance(f, ast.Temporal):
            return self.temporal(f.op, f.interval.lo, f.interval.hi, self.formula(f.operand))
        if isinstance(f, ast.TemporalBinary):
            x1, x2 = self.formula(f.left), self.formula(f.right)
            return self.until(f.op, f.interval.lo, f.interval.hi, x1, x2)
        if isinstance(f, ast.Reach):
            return self.reach(self.formula(f.left), self.formula(f.right), ref_bound(f.bound))
        if isinstance(f, ast.Escape):
            return self.escape(self.formula(f.operand), ref_bound(f.bound))
        if isinstance(f, ast.Spatial):
            x = self.formula(f.operand)
            if f.op == "somewhere":
                return self.reach(None, x, ref_bound(f.bound))
            return -self.reach(None, -x, ref_bound(f.bound))
        if isinstance(f, ast.Surround):
            return self.formula(surround_expansion(f))
        raise TypeError(f"not a checked formula node: {f!r}")

    # -- temporal -----------------------------------------------------------------------
    def temporal(self, op: str, a: int, b: float, x: np.ndarray) -> np.ndarray:
        T = self.T
        b = held_end(a, b, T)
        out = np.empty_like(x)
        for t in range(T):
            if op in ("F", "G"):
                idx = [min(tp, T - 1) for tp in range(t + a, t + b + 1)]
            else:
                idx = [max(tp, 0) for tp in range(t - b, t - a + 1)]
            vals = x[idx]
            out[t] = vals.max(axis=0) if op in ("F", "O") else vals.min(axis=0)
        return out

    def until(self, op: str, a: int, b: float, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
        T, N = self.T, self.N
        b = held_end(a, b, T)
        out = np.full((T, N), -INF)
        for t in range(T):
            for l in range(N):
                best = -INF
                for k in range(a, b + 1):
                    if op == "U":
                        tp = t + k
                        between = [x1[min(s, T - 1), l] for s in range(t, tp)]
                        v = min([x2[min(tp, T - 1), l], *between])
                    else:
                        tp = t - k
                        between = [x1[max(s, 0), l] for s in range(tp + 1, t + 1)]
                        v = min([x2[max(tp, 0), l], *between])
                    best = max(best, v)
                out[t, l] = best
        return out

    # -- spatial ------------------------------------------------------------------------
    def empty_value(self, t: int, *xs: np.ndarray | None) -> float:
        """The value of a max over no admissible endpoint.

        ``inf`` convention: -inf.  ``strelc`` convention (docs/semantics.md): the finite
        min(-rho_max, every operand value at that step), i.e. never above any route's value.
        """
        if self.empty == "inf":
            return -INF
        return min([-self.atom, *(float(np.min(x[t])) for x in xs if x is not None)])

    def reach(self, rho1: np.ndarray | None, rho2: np.ndarray, bound: RefBound) -> np.ndarray:
        out = np.empty((self.T, self.N))
        for t in range(self.T):
            succ = self.succ(t, bound.function)
            r1 = None if rho1 is None else rho1[t]
            empty = self.empty_value(t, rho1, rho2)
            for l in range(self.N):
                best = reach_targets(succ, l, r1, rho2[t], bound)
                v = max(best.values(), default=empty)
                if self.counting:
                    scale = bound.scale(escape=False)
                    routes = (reach_simple_routes(succ, l, r1, rho2[t], bound)
                              if self.params.route_count == "simple" else None)
                    v = counted(v, best, l, shortest_distances(succ, l), scale, sigma_dist_le, self.params, routes)
                out[t, l] = v
        return out

    def escape(self, rho: np.ndarray, bound: RefBound) -> np.ndarray:
        out = np.empty((self.T, self.N))
        for t in range(self.T):
            succ = self.succ(t, bound.function)
            empty = self.empty_value(t, rho)
            for l in range(self.N):
                best = escape_targets(succ, l, rho[t], bound)
                v = max(best.values(), default=empty)
                if self.counting:
                    routes = (escape_simple_routes(succ, l, rho[t], bound)
                              if self.params.route_count == "simple" else None)
                    v = counted(v, best, l, shortest_distances(succ, l), bound.scale(escape=True), sigma_dist_gt,
                                self.params, routes)
                out[t, l] = v
        return out


def counted(value: float, best: dict[int, float], l: int, dist: list[Fraction | float], scale: float,
            sigma_dist: Callable[[float, float], float], params: Params,
            routes: tuple[int, int] | None = None) -> float:
    """The paper's counting robustness of one reach/escape at (t, l).

    R+ / R- count the admissible targets l' != l whose best route value is > 0 / <= 0 (one
    route per target: the best; ``targets``), or are given by ``routes`` (``simple``); the
    value is sigma_routes(R+, R-) times the plain value, then min'd with sigma_dist(d_S(l, l*) / d),
    l* the admissible target with the best value (lowest index among ties), d the bound (reach:
    hi, escape: lo, on hops moved half a hop outwards; no sigma_dist when d is 0 or unbounded; d_norm = 2
    when no target is admissible).
    """
    r_plus = sum(1 for j, v in best.items() if j != l and v > 0)
    r_minus = sum(1 for j, v in best.items() if j != l and v <= 0)
    if routes is not None:
        r_plus, r_minus = routes
    out = sigma_routes(r_plus, r_minus, params.k_R) * value
    if scale == 0.0:
        return out
    if best:
        top = max(best.values())
        star = min(j for j, v in best.items() if v == top)
        d_norm = float(dist[star]) / scale
    else:
        d_norm = 2.0
    return min(out, sigma_dist(d_norm, params.k_d))


def surround_expansion(f: ast.Surround) -> ast.Formula:
    """phi1 & !(phi1 reach[b] !(phi1 | phi2)) & !escape[> d] phi1 & phi1 reach[b] phi2.

    The classic surround (Bartocci et al. 2017; Nenzi et al. 2022) plus the paper's extra
    ``phi1 reach phi2`` term.  The paper (Sec. II-B) prints the escape term without its
    negation; read literally, an agent that cannot escape (i.e. one that is surrounded) would
    violate it, contradicting the paper's own Ex. 2, so the negation is a typo.
    """
    p1, p2, b = f.left, f.right, f.bound
    esc = escape_bound_of_surround(b)
    esc_ast = ast.DistBound(b.function, ">" if esc.lo_open else ">=", ast.Num(float(esc.lo)))
    return ast.And(
        ast.And(ast.And(p1, ast.Not(ast.Reach(b, p1, ast.Not(ast.Or(p1, p2))))), ast.Not(ast.Escape(esc_ast, p1))),
        ast.Reach(b, p1, p2),
    )


# --------------------------------------------------------------------------- public API


def evaluate(formula: ast.Formula, trace: Trace, params: Params | None = None, empty: str = "inf") -> np.ndarray:
    """The (T, N) values of a checked formula on an unbatched trace (exact max/min; beta is ignored).

    ``empty`` picks the value of a spatial max with no admissible endpoint: ``inf`` (-inf, the
    literal definition) or ``strelc`` (the finite convention of docs/semantics.md).
    """
    return Reference(trace, params or Params(), empty).formula(formula)


def team(values: np.ndarray, params: Params | None = None) -> np.ndarray:
    """(T,) team value: min over agents; times sigma_ag(Ag+, Ag-) for counting (Ag+: value > 0, Ag-: <= 0)."""
    p = params or Params()
    worst = values.min(axis=1)
    if p.semantics != "counting":
        return worst
    out = np.empty(values.shape[0])
    for t in range(values.shape[0]):
        ag_p = int((values[t] > 0).sum())
        ag_m = int((values[t] <= 0).sum())
        out[t] = sigma_ag(ag_p, ag_m, p.k_ag) * worst[t]
    return out


# --------------------------------------------------------------- direct boolean evaluator


class BoolReference:
    """Qualitative semantics with Python bools, from the existential/universal definitions."""

    def __init__(self, trace: Trace) -> None:
        self.trace = trace
        adj = np.asarray(trace.adjacency, dtype=bool)
        self.T, self.N = adj.shape[0], adj.shape[1]
        self.num = Reference(trace, Params(semantics="robust"))

    def __call__(self, f: ast.Formula) -> list[list[bool]]:
        return self.formula(f)

    def formula(self, f: ast.Formula) -> list[list[bool]]:
        T, N = self.T, self.N
        grid = [[False] * N for _ in range(T)]
        if isinstance(f, ast.BoolConst):
            return [[f.value] * N for _ in range(T)]
        if isinstance(f, ast.AttrTest):
            labels = list(np.asarray(self.trace.attributes[f.attribute]))
            return [[bool(labels[n] == f.label) for n in range(N)] for _ in range(T)]
        if isinstance(f, ast.Compare):
            g, r = self.num.term(f.left), self.num.term(f.right)
            ops: dict[str, Callable[[float, float], bool]] = {
                "<": lambda a, b: a < b, "<=": lambda a, b: a <= b, ">": lambda a, b: a > b, ">=": lambda a, b: a >= b}
            return [[bool(ops[f.op](float(g[t, n]), float(r[t, n]))) for n in range(N)] for t in range(T)]
        if isinstance(f, ast.Not):
            x = self.formula(f.operand)
            return [[not v for v in row] for row in x]
        if isinstance(f, (ast.And, ast.Or, ast.Implies, ast.Iff)):
            a, b = self.formula(f.left), self.formula(f.right)
            fn: Callable[[bool, bool], bool] = {
                ast.And: lambda p, q: p and q, ast.Or: lambda p, q: p or q,
                ast.Implies: lambda p, q: (not p) or q, ast.Iff: lambda p, q: p == q}[type(f)]
            return [[fn(a[t][n], b[t][n]) for n in range(N)] for t in range(T)]
        if isinstance(f, ast.Temporal):
            x = self.formula(f.operand)
            lo, hi = f.interval.lo, held_end(f.interval.lo, f.interval.hi, T)
            for t in range(T):
                if f.op in ("F", "G"):
                    ts = [min(s, T - 1) for s in range(t + lo, t + hi + 1)]
                else:
                    ts = [max(s, 0) for s in range(t - hi, t - lo + 1)]
                for n in range(N):
                    vals = [x[s][n] for s in ts]
                    grid[t][n] = any(vals) if f.op in ("F", "O") else all(vals)
            return grid
        if isinstance(f, ast.TemporalBinary):
            x1, x2 = self.formula(f.left), self.formula(f.right)
            lo, hi = f.interval.lo, held_end(f.interval.lo, f.interval.hi, T)
            for t in range(T):
                for n in range(N):
                    ok = False
                    for k in range(lo, hi + 1):
                        if f.op == "U":
                            tp = t + k
                            ok |= x2[min(tp, T - 1)][n] and all(x1[min(s, T - 1)][n] for s in range(t, tp))
                        else:
                            tp = t - k
                            ok |= x2[max(tp, 0)][n] and all(x1[max(s, 0)][n] for s in range(tp + 1, t + 1))
                    grid[t][n] = ok
            return grid
        if isinstance(f, ast.Reach):
            return self.reach(self.formula(f.left), self.formula(f.right), ref_bound(f.bound))
        if isinstance(f, ast.Spatial):
            x = self.formula(f.operand)
            if f.op == "somewhere":
                return self.reach(None, x, ref_bound(f.bound))
            notx = [[not v for v in row] for row in x]
            return [[not v for v in row] for row in self.reach(None, notx, ref_bound(f.bound))]
        if isinstance(f, ast.Escape):
            x = self.formula(f.operand)
            bound = ref_bound(f.bound)
            for t in range(T):
                succ = self.num.succ(t, bound.function)
                for n in range(N):
                    # exists a walk from n through x-nodes only (n included) to a node at d_S in bound
                    dist = shortest_distances(succ, n)
                    grid[t][n] = x[t][n] and any(bound.admits(dist[m]) for m in _closure(succ, n, x[t]))
            return grid
        if isinstance(f, ast.Surround):
            return self.formula(surround_expansion(f))
        raise TypeError(f"not a checked formula node: {f!r}")

    def reach(self, x1: list[list[bool]] | None, x2: list[list[bool]], bound: RefBound) -> list[list[bool]]:
        T, N = self.T, self.N
        grid = [[False] * N for _ in range(T)]
        for t in range(T):
            succ = self.num.succ(t, bound.function)
            for n in range(N):
                # (node, length) states of walks whose strict prefix satisfies x1
                start: tuple[int, Any] = (n, Fraction(0))
                seen = {start}
                stack = [start]
                found = False
                while stack and not found:
                    node, length = stack.pop()
                    if (length == SAT or bound.admits(length)) and x2[t][node]:
                        found = True
                        break
                    if x1 is not None and not x1[t][node]:
                        continue
                    for j, w in succ[node]:
                        l2 = extend_length(length, w, bound)
                        if l2 is None:
                            continue
                        if (j, l2) not in seen:
                            seen.add((j, l2))
                            stack.append((j, l2))
                grid[t][n] = found
        return grid


def _closure(succ: list[list[tuple[int, Fraction]]], n: int, ok: list[bool]) -> set[int]:
    """Nodes reachable from n by walks whose every node satisfies ``ok`` (n included)."""
    if not ok[n]:
        return set()
    seen = {n}
    stack = [n]
    while stack:
        i = stack.pop()
        for j, _ in succ[i]:
            if ok[j] and j not in seen:
                seen.add(j)
                stack.append(j)
    return seen


def evaluate_bool(formula: ast.Formula, trace: Trace) -> np.ndarray:
    """(T, N) bool verdicts from the direct Python-bool evaluator."""
    return np.asarray(BoolReference(trace)(formula), dtype=bool).reshape(
        np.asarray(trace.adjacency).shape[0], np.asarray(trace.adjacency).shape[1])


# ------------------------------------------------------------------- smooth error bound


def flatten(f: ast.Formula, cls: type) -> list[ast.Formula]:
    """Operands of a chain of ``cls`` (And/Or) nodes, left to right."""
    if isinstance(f, cls):
        return [*flatten(f.left, cls), *flatten(f.right, cls)]  # type: ignore[attr-defined]
    return [f]


# ------------------------------------------------------------- random small instances
# Hypothesis strategies for the conformance tests (tests/strategies.py may offer more).

SIGNALS = ("x", "y")
LABELS = ("a", "b", "c")
WEIGHTS = (0.5, 1.0, 1.5, 2.0)
# the distance bounds the checker accepts per operator (strelc/checker/resolve.py)
REACH_OPS = ("<=", "<", "in")
ESCAPE_OPS = (">", ">=", "in")
SURROUND_OPS = ("<=", "<")


def _strategies() -> Any:
    from hypothesis import strategies as st

    half = st.integers(0, 6).map(lambda k: k / 2)  # 0, 0.5, ..., 3 (ties with route lengths)

    @st.composite
    def bounds(draw: Any, ops: tuple[str, ...] = ("<=", "<", ">", ">=", "in")) -> ast.DistBound:
        fn = draw(st.sampled_from(("hops", "w")))
        op = draw(st.sampled_from(ops))
        if op == "in":
            a, b = sorted((draw(half), draw(half)))
            if fn == "w" and ops == REACH_OPS:
                a = 0.0  # reach on real weights with a lower bound > 0 is unsupported (walks, unbounded)
            return ast.DistBound(fn, "in", ast.Num(b), ast.Num(a))
        return ast.DistBound(fn, op, ast.Num(draw(half)))

    @st.composite
    def intervals(draw: Any) -> ast.Interval:
        a = draw(st.integers(0, 2))
        if draw(st.integers(0, 4)) == 0:  # to the end of the trace: [a, inf], untimed when a = 0
            return ast.Interval(a, INF)
        return ast.Interval(a, a + draw(st.integers(0, 2)))

    terms = st.one_of(
        st.sampled_from(SIGNALS).map(ast.Name),
        st.builds(lambda s, c: ast.BinOp("+", ast.Name(s), ast.Num(c)), st.sampled_from(SIGNALS), half),
        st.builds(lambda s: ast.Call("abs", (ast.Name(s),)), st.sampled_from(SIGNALS)),
    )
    atoms = st.one_of(
        st.builds(ast.Compare, st.sampled_from(("<", "<=", ">", ">=")), terms,
                  st.integers(-4, 4).map(lambda k: ast.Num(k / 4))),
        st.builds(ast.AttrTest, st.just("role"), st.sampled_from(LABELS)),
        st.builds(ast.BoolConst, st.booleans()),
    )

    def extend(sub: Any) -> Any:
        return st.one_of(
            st.builds(ast.Not, sub),
            st.builds(ast.And, sub, sub),
            st.builds(ast.Or, sub, sub),
            st.builds(ast.Implies, sub, sub),
            st.builds(ast.Iff, sub, sub),
            st.builds(ast.Temporal, st.sampled_from(("F", "G", "O", "H")), intervals(), sub),
            st.builds(ast.TemporalBinary, st.sampled_from(("U", "S")), intervals(), sub, sub),
            st.builds(ast.Reach, bounds(REACH_OPS), sub, sub),
            st.builds(ast.Escape, bounds(ESCAPE_OPS), sub),
            st.builds(ast.Spatial, st.sampled_from(("somewhere", "everywhere")), bounds(REACH_OPS), sub),
            st.builds(ast.Surround, bounds(SURROUND_OPS), sub, sub),
        )

    formulas = st.recursive(atoms, extend, max_leaves=5)

    @st.composite
    def traces(draw: Any, max_n: int = 5, max_t: int = 5) -> Trace:
        n = draw(st.integers(2, max_n))
        t = draw(st.integers(1, max_t))
        seed = draw(st.integers(0, 2**31 - 1))
        p = draw(st.sampled_from((0.3, 0.5, 0.8)))
        return random_trace(np.random.default_rng(seed), n, t, p)

    return formulas, traces, bounds, atoms


def random_trace(rng: np.random.Generator, n: int, t: int, p: float = 0.5) -> Trace:
    """Symmetric random graphs (no self loops), weights in {0.5, 1, 1.5, 2}, signals on a 0.25 grid."""
    upper = np.triu(rng.random((t, n, n)) < p, k=1)
    adj = upper | upper.transpose(0, 2, 1)
    w = rng.choice(np.array(WEIGHTS), size=(t, n, n))
    w = np.triu(w, k=1)
    w = w + w.transpose(0, 2, 1)
    w = np.where(adj, w, 0.0)
    signals = {s: rng.integers(-8, 9, size=(t, n)) / 4.0 for s in SIGNALS}
    role = rng.choice(np.array(LABELS), size=n)
    return Trace(signals=signals, attributes={"role": role}, adjacency=adj, edges={"w": w})


# ------------------------------------------------------------------- smooth error bound


def smooth_error_bound(f: ast.Formula, n_agents: int, beta: float, counting: bool = False,
                       n_steps: int | None = None) -> float:
    """A conservative bound on |smooth - exact| for the fast implementation's smoothing.

    Every (smooth) max/min is 1-Lipschitz in the sup norm and a log-sum-exp over n values is
    within ln(n)/beta of the exact max, so the error of a node is at most its own ln(n)/beta plus
    the largest error among its operands.  Smoothed: n-ary &/| (flattened chains), -> / <-> (as
    their |/& expansions, which bounds any flattening), temporal windows, until/since (one smin
    over the prefix and x2, one smax over the window), and the outer aggregation of reach and
    escape (min(bottleneck, rho2): 2 values; max over at most N endpoints; counting: one more
    binary min with sigma_dist).  The inner path bottleneck is exact.  A window to ``inf`` has
    max(a, T - 1) - a + 1 samples on a trace of ``n_steps`` = T steps (the fast form's clipping).
    """
    ln2 = math.log(2.0)
    lnN = math.log(max(n_agents, 1))
    extra = ln2 if counting else 0.0

    def top(iv: ast.Interval) -> float:
        if math.isinf(iv.hi) and n_steps is not None:
            return max(iv.lo, n_steps - 1)
        return iv.hi

    def err(g: ast.Formula) -> float:
        if isinstance(g, (ast.BoolConst, ast.AttrTest, ast.Compare)):
            return 0.0
        if isinstance(g, ast.Not):
            return err(g.operand)
        if isinstance(g, (ast.And, ast.Or)):
            ops = flatten(g, type(g))
            return math.log(len(ops)) + max(err(x) for x in ops)
        if isinstance(g, ast.Implies):
            return ln2 + max(err(g.left), err(g.right))
        if isinstance(g, ast.Iff):
            return 2 * ln2 + max(err(g.left), err(g.right))
        if isinstance(g, ast.Temporal):
            return math.log(top(g.interval) - g.interval.lo + 1) + err(g.operand)
        if isinstance(g, ast.TemporalBinary):
            a, b = g.interval.lo, top(g.interval)
            return math.log(b - a + 1) + math.log(b + 1) + max(err(g.left), err(g.right))
        if isinstance(g, ast.Reach):
            return ln2 + lnN + extra + max(err(g.left), err(g.right))
        if isinstance(g, ast.Spatial):
            return ln2 + lnN + extra + err(g.operand)
        if isinstance(g, ast.Escape):
            return lnN + extra + err(g.operand)
        if isinstance(g, ast.Surround):
            return err(surround_expansion(g))
        raise TypeError(f"not a checked formula node: {g!r}")

    return err(f) / beta
