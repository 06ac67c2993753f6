"""The dense reach when both operands are known before the call (attribute tests such as
``endDevice reach[dist <= 2] router``), in the nodes-first layout of :mod:`strelc.lower.reach_dense`.

Then rho1 and rho2 are constants per agent, so the only thing the graph decides is *which*
targets are admissible and after which pivot group of the sorted sweep (the group fixes the
bottleneck, see :func:`strelc.lower.reach_dense._static_sweep`).  The sweep records that group as a
small code per pair; every value that depends on it is a host table indexed by (code, l, l'):

* the smooth term e^{beta (smin2(Bt, rho2(l')) - K_l)} of the outer log-sum-exp (K_l a host upper
  bound of row l's terms), so the reach value is K_l + ln sum_{l'} X[code, l, l'] / beta with no
  exponential on the pair grid;
* the exact value min(Bt, rho2(l')), whose sign gives R+ / R- and whose argmax gives the best
  target l*.

Same equations as the general kernel (docs/lowering.md, "Host-known operands"); the values agree
to rounding (tests/test_reach_const.py).  Only d_S(l, l*) carries a gradient (the edge lengths on
one shortest route); its predecessors are tracked in the same sweep, which runs only under
differentiation (``B.linearized``), so value-only calls pay nothing for them.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from strelc.lower.route_grad import initial_predecessors, relax, route_lengths
from strelc.lower.smooth import BIG, HALF, route_counts

Array = Any
MAX_GROUPS = 8  # more distinct rho1 values: the general kernel (each code costs a select per table)


class ConstPlan(NamedTuple):
    """The host part: pivot order, the group each pivot ends (or -1), and the tables (codes, N, N)."""

    order: tuple[int, ...]
    ends: tuple[int, ...]
    shift: np.ndarray  # K_l (N,)
    terms: np.ndarray  # X (codes, N, N); the last code is "not admissible" (0)
    exact: np.ndarray  # min(Bt, rho2) (codes, N, N), -BIG where not admissible


def pivot_groups(h1: tuple[float, ...]) -> tuple[list[int], list[bool]]:
    """The static sweep's pivot order (decreasing rho1, ties in index order, as a stable argsort) and,
    per position, whether it ends a group of equal rho1."""
    n = len(h1)
    order = sorted(range(n), key=lambda i: -h1[i])
    return order, [m == n - 1 or h1[order[m + 1]] != h1[order[m]] for m in range(n)]


def groups_fit(h1: tuple[float, ...], h2: tuple[float, ...]) -> bool:
    """At most ``MAX_GROUPS`` distinct rho1 values (the sweep's groups) and every value finite: the
    tables' first condition, which under exact semantics is the only one."""
    return len(set(h1)) <= MAX_GROUPS and bool(np.all(np.isfinite(h1)) and np.all(np.isfinite(h2)))


def const_plan(h1: tuple[float, ...], h2: tuple[float, ...], beta: float | None, zero_ok: bool,
               tiny: float) -> ConstPlan | None:
    """The tables, or None where the host form cannot give the general kernel's value (too many
    groups, or a term that would underflow: beta times the spread of a row above ln(1/tiny))."""
    if not groups_fit(h1, h2):
        return None
    n = len(h1)
    r1 = np.asarray(h1, dtype=np.float64)
    r2 = np.asarray(h2, dtype=np.float64)
    order, last = pivot_groups(h1)
    group_vals = [h1[order[m]] for m in range(n) if last[m]]
    ends, g = [], 0
    for m in range(n):
        ends.append(g if last[m] else -1)
        g += last[m]
    bt = [np.minimum(r1, v)[:, None] + np.zeros((1, n)) for v in group_vals]  # Bt of each group (N, N)
    if zero_ok:  # the empty route: its own code, Bt = BIG (smin2(BIG, rho2) = rho2)
        bt.append(np.where(np.eye(n, dtype=bool), BIG, -BIG))
    a = np.stack(bt)  # (codes - 1, N, N)
    b = np.broadcast_to(r2[None, None, :], a.shape)
    exact = np.minimum(a, b)
    admissible = a > -HALF
    if zero_ok:
        admissible[:-1] &= ~np.eye(n, dtype=bool)  # the diagonal takes the empty-route code
    if beta is None:
        shift = np.zeros(n)
        terms = np.zeros(a.shape)
    else:
        gap = np.where(np.abs(a) < HALF, np.abs(a - b), BIG)
        lo = np.where(admissible, exact, -np.inf)
        shift = lo.max(axis=(0, 2))
        shift = np.where(np.isfinite(shift), shift, 0.0)
        expo = (exact - shift[None, :, None]) * beta
        low = np.where(admissible, expo, 0.0).min()
        if low - math.log(2.0) < 0.9 * math.log(tiny):  # a term below the normal range of the dtype
            return None
        with np.errstate(over="ignore", under="ignore"):
            terms = np.where(admissible, np.exp(np.minimum(expo, 0.0)) / (np.exp(-beta * gap) + 1.0), 0.0)
    exact = np.where(admissible, exact, -BIG)
    none = np.zeros((1, n, n))
    return ConstPlan(tuple(order), tuple(ends), shift, np.concatenate([terms, none]),
                     np.concatenate([exact, none - BIG]))


class ConstReach(NamedTuple):
    """Nodes-first (N, M) parts: value where ``anyok`` (float 0/1), R+, R-, d_S(l, l*)."""

    value: Array
    anyok: Array
    r_plus: Array
    r_minus: Array
    dist: Array


def const_reach(B: Any, Dn0: Array, bound: Any, beta: float | None, p: ConstPlan, zero_ok: bool,
                want_lengths: bool) -> ConstReach:
    """The reach parts from the edge lengths Dn0 (N, N, M) alone (rho1, rho2 are in the plan)."""
    if want_lengths and B.shape(Dn0)[0] > 1 and not math.isinf(bound.hi):
        return ConstReach(*B.linearized(lambda D0: _const_run(B, D0, bound, beta, p, zero_ok, False),
                                        lambda D0: _const_run(B, D0, bound, beta, p, zero_ok, True), Dn0))
    return _const_run(B, Dn0, bound, beta, p, zero_ok, False)


def _const_run(B: Any, Dn0: Array, bound: Any, beta: float | None, p: ConstPlan, zero_ok: bool,
               track: bool) -> ConstReach:
    n = B.shape(Dn0)[0]
    none = len(p.terms) - 1
    code, D, pred = _code_sweep(B, B.stop_gradient(Dn0), bound, p, none, track)
    eye = B.expand_dims(B.eye(n, like=Dn0), -1)
    if zero_ok:
        code = B.where(eye, code * 0.0 + (none - 1), code)
    D = B.where(eye, D * 0.0, D)
    exact = _code_select(B, code, p.exact, Dn0)
    best = B.argmax(exact, 1)
    ok = exact > -HALF
    r_plus, r_minus = route_counts(B, exact, ok, eye, 1)
    anyok = B.where(B.any(ok, 1), r_plus * 0.0 + 1.0, r_plus * 0.0)
    if beta is None:
        value = B.max(exact, 1)
    else:
        total = B.sum(_code_select(B, code, p.terms, Dn0), 1)
        shift = B.expand_dims(B.asarray(p.shift, like=Dn0), -1)
        value = shift + B.log(B.where(anyok > 0.5, total, total * 0.0 + 1.0)) / beta
    value = value + B.expand_dims(Dn0[0, 0], 0) * 0.0  # the edge lengths stay in the graph (torch's .grad is set)
    cols = B.reshape(B.arange(n, like=Dn0), (1, n, 1))
    f = B.sum(B.where(cols == B.expand_dims(best, 1), D, D * 0.0), 1)  # D[l, best(l)]: a select, not a gather
    if track:
        f = route_lengths(B, Dn0, f, best, pred)
    return ConstReach(value, anyok, r_plus, r_minus, f)


def _code_select(B: Any, code: Array, table: np.ndarray, like: Array) -> Array:
    """table[code[l, l', m], l, l'] by a chain of selects (codes are few and small)."""
    t = [B.expand_dims(B.asarray(table[c], like=like), -1) for c in range(len(table))]
    out = t[-1] + code * 0.0
    for c in range(len(table) - 2, -1, -1):
        out = B.where(code == c, t[c] + out * 0.0, out)
    return out


def _code_sweep(B: Any, D: Array, bound: Any, p: ConstPlan, none: int,
                track: bool) -> tuple[Array, Array, Array | None]:
    """The static sorted sweep, recording per pair the group after which it became admissible
    (``none`` if never) and, when ``track``, the predecessor of l' on a shortest route l -> l'."""
    n = B.shape(D)[0]
    ar = B.arange(n, like=D)
    porder = B.take(ar, np.asarray(p.order), 0)
    ends = B.asarray(np.asarray(p.ends, dtype=np.float64), like=D)
    code = B.full_like(D, float(none))  # (not D * 0 + none, which XLA would compute from D)
    pred = initial_predecessors(B, D) if track else None

    def body(m: Any, carry: tuple[Array, Array, Array | None]) -> tuple[Array, Array, Array | None]:
        D, code, pred = carry
        D, pred = relax(B, D, pred, porder[m])
        e = ends[m]
        new = (code == none) & bound.admits(D) & (e >= 0)
        return D, B.where(new, code * 0.0 + e, code), pred

    D, code, pred = B.loop(n, body, (D, code, pred))
    return code, D, pred
