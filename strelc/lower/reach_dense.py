"""The dense reach kernel (jax, torch, small graphs on NumPy), in a nodes-first layout.

Arrays here put the agent axes first and every batch axis (batch..., T) flattened into one last
axis M: pair arrays are (N, N, M), node arrays (N, M).  Elementwise work and the reductions over
targets then run along M, the long axis, not along N (7 in the case study): on XLA's CPU backend
that is about twice as fast as the (..., N, N) layout, and NumPy gains the same way.  The
``dense*`` forms of :data:`strelc.lower.spatial.REACH_FORMS` get there from the agents-first
layout of :mod:`strelc.lower.layout` by a reshape.

The sorted-pivot sweep (see :func:`strelc.lower.spatial._reach_sorted_sweep` for the argument)
runs without gradient and gives, per pair, the node whose rho1 bounds the best admissible route;
values and gradients then come from plain arrays of rho1 and rho2, never through the sweep.
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import numpy as np

from strelc.lower.reach_const import ConstPlan, const_plan, const_reach, pivot_groups
from strelc.lower.route_grad import predecessors, relax, route_lengths
from strelc.lower.smooth import BIG, HALF, masked_smax_smin2, route_counts

Array = Any
ReachHint = tuple[tuple[float, ...], tuple[float, ...] | None]  # (rho1, rho2) per agent, host-known


@functools.lru_cache(maxsize=256)
def const_plan_of(hint: ReachHint, beta: float | None, zero_ok: bool, tiny: float) -> ConstPlan | None:
    """The host tables of the ``const`` variant for both operands known (cached: the hint is static)."""
    h1, h2 = hint
    return None if h2 is None else const_plan(h1, h2, beta, zero_ok, tiny)


class DenseReach(NamedTuple):
    """Per agent, nodes-first (N, M): the smooth or exact reach value where ``anyok`` (some target
    admissible), and for counting R+, R- and d_S(l, l*) to the best target l* (else None)."""

    value: Array
    anyok: Array
    r_plus: Array | None
    r_minus: Array | None
    dist: Array | None


def dense_reach_nf(B: Any, r1n: Array, r2n: Array, Dn0: Array, bound: Any, beta: float | None, counting: bool,
                   want_lengths: bool, hint: ReachHint | None, variant: str = "sorted") -> DenseReach:
    """The dense reach nodes-first: r1n, r2n (N, M), Dn0 (N, N, M); the parts come back (N, M).

    ``variant`` (a form of ``spatial.REACH_FORMS``): ``sorted`` (the pivot order sorted per entry),
    ``static`` (rho1 known on the host, ``hint[0]``: the order is a constant, :func:`_static_sweep`),
    ``const`` (both operands known: the reach needs only the graph, :mod:`strelc.lower.reach_const`).
    ``want_lengths``: d_S(l, l*) carries the gradient of the edge lengths on one shortest route.
    """
    n = B.shape(Dn0)[0]
    if variant == "const":
        assert hint is not None and hint[1] is not None
        p = const_plan_of(hint, beta, bound.zero_ok, B.tiny(Dn0))
        assert p is not None
        c = const_reach(B, Dn0, bound, beta, p, bound.zero_ok, want_lengths and counting)
        anyok = c.anyok > 0.5
        if not counting:
            return DenseReach(c.value, anyok, None, None, None)
        return DenseReach(c.value, anyok, c.r_plus, c.r_minus, c.dist)
    Dsg = B.stop_gradient(Dn0)
    if variant == "static":
        assert hint is not None
        Bt, D = _static_sweep(B, r1n, Dsg, bound, hint[0])
    else:
        Bt, D = _sorted_sweep(B, r1n, Dsg, bound)
    Bt = Bt + Dn0 * 0.0  # the edge lengths stay in the graph (zero gradient, not none: torch's .grad is set)
    eye = B.expand_dims(B.eye(n, like=Dn0), -1)
    if bound.zero_ok:
        Bt = B.where(eye, Bt * 0.0 + BIG, Bt)
    D = B.where(eye, D * 0.0, D)
    mask = Bt > -HALF
    target = B.expand_dims(r2n, 0)
    value = masked_smax_smin2(B, Bt, target, mask, beta, None, axis=1)
    anyok = B.any(mask, 1)
    if not counting:
        return DenseReach(value, anyok, None, None, None)
    exact = B.minimum(Bt, target)
    r_plus, r_minus = route_counts(B, exact, mask, eye, 1)
    best = B.argmax(B.where(mask, exact, exact * 0.0 - BIG), 1)

    def value_at_best(Dn0: Array, D: Array, best: Array) -> Array:
        return B.take_along_axis(D, B.expand_dims(best, 1), 1)[:, 0]

    def lengths(Dn0: Array, D: Array, best: Array) -> Array:
        return route_lengths(B, Dn0, value_at_best(Dn0, D, best), best, predecessors(B, B.stop_gradient(Dn0)))

    if want_lengths and n > 1 and not math.isinf(bound.hi):
        f = B.linearized(value_at_best, lengths, Dn0, D, best)
    else:
        f = value_at_best(Dn0, D, best)
    return DenseReach(value, anyok, r_plus, r_minus, f)


def _static_sweep(B: Any, r1: Array, D: Array, bound: Any, hint: tuple[float, ...]) -> tuple[Array, Array]:
    """The sorted-pivot sweep when rho1 is known on the host (``hint``: its value per agent, the same
    at every batch entry and step, e.g. an attribute test such as ``endDevice``).

    The pivot order is then a constant: no sort, and each pivot's row and column are plain slices,
    not per-entry gathers.  Pivots with equal rho1 form a group; a pair first admissible after
    group g has bottleneck min(rho1(l), v_g), v_g read from ``r1`` itself (the same bits as the
    dynamic sweep, whose pivot at that point has the same value).  (A loop, not unrolled code:
    XLA would fuse an unrolled sweep into each consumer and recompute earlier pivots there.)
    """
    n = len(hint)
    order, ends = pivot_groups(hint)
    ar = B.arange(n, like=D)
    porder = B.take(ar, np.asarray(order), 0)
    pend = B.take(ar, np.asarray(order)[np.asarray(ends)], 0)  # the last pivot (node) of each group
    row_l = B.expand_dims(r1, 1)

    def body(m: Any, carry: tuple[Array, Array]) -> tuple[Array, Array]:
        D, Bt = carry
        p = porder[m]
        D, _ = relax(B, D, None, p)
        new = (Bt < -HALF) & bound.admits(D) & B.any(pend == p, -1)
        return D, B.where(new, B.minimum(row_l, r1[p]), Bt)

    D, Bt = B.loop(n, body, (D, D * 0.0 - BIG))
    return Bt, D


#: Up to this many agents the pivot order comes from pairwise comparisons (N^2 M elementwise work);
#: above, from a sort.  XLA's CPU sort over a short axis is slow: 0.46 ms of the 7 ms of
#: ``(x > 0) reach[dist <= 2] (y > 0)`` on the case study x64, against about 0.03 ms here.
RANK_MAX_N = 16


def descending_order(B: Any, r: Array) -> Array:
    """The stable descending argsort of ``r`` (N, M) along axis 0: order[m] is the agent of rank m
    (larger first, ties by index), as ``B.argsort(r, 0, descending=True)``."""
    n = B.shape(r)[0]
    if n > RANK_MAX_N:
        return B.argsort(r, 0, descending=True)
    ar = B.arange(n, like=r)
    a = B.expand_dims(r, 1)  # (l, ., M): r[l]
    b = B.expand_dims(r, 0)  # (., j, M): r[j]
    earlier = B.reshape(ar, (1, n, 1)) < B.reshape(ar, (n, 1, 1))  # j < l
    ahead = (b > a) | ((b == a) & earlier)  # j ranks before l
    zero = r * 0.0
    rank = B.sum(B.where(ahead, B.expand_dims(zero, 0) + 1.0, B.expand_dims(zero, 0)), 1)  # (l, M)
    m = B.reshape(ar, (n, 1, 1))
    hit = B.expand_dims(rank, 0) == m  # (m, l, M)
    return B.max(B.where(hit, B.reshape(ar, (1, n, 1)), B.reshape(ar, (1, n, 1)) * 0), 1)  # (max keeps the int dtype)


def _sorted_sweep(B: Any, r1: Array, D: Array, bound: Any) -> tuple[Array, Array]:
    """Pivots in decreasing rho1 order, per batch entry: piv[l, l'] is the node whose rho1 bounds the
    best admissible route (l for an admissible direct edge, N for none); Bt = min(rho1(l), rho1(piv))."""
    shape = B.shape(D)
    n = shape[0]
    order = descending_order(B, B.stop_gradient(r1))  # (N, M)
    rows = B.broadcast_to(B.reshape(B.arange(n, like=D), (n, 1, 1)), shape)
    piv = B.where(bound.admits(D), rows, rows * 0 + n)

    def body(m: Any, carry: tuple[Array, Array]) -> tuple[Array, Array]:
        D, piv = carry
        p = B.expand_dims(B.expand_dims(order[m], 0), 0)  # (1, 1, M)
        col = B.take_along_axis(D, B.broadcast_to(p, (n, 1, shape[2])), 1)
        row = B.take_along_axis(D, B.broadcast_to(p, (1, n, shape[2])), 0)
        D = B.minimum(D, col + row)
        return D, B.where((piv == n) & bound.admits(D), B.broadcast_to(p, shape), piv)

    D, piv = B.loop(n, body, (D, piv))
    ok = piv < n
    g = B.take_along_axis(B.broadcast_to(B.expand_dims(r1, 0), shape), B.where(ok, piv, piv * 0), 1)
    return B.where(ok, B.minimum(B.broadcast_to(B.expand_dims(r1, 1), shape), g), g * 0.0 - BIG), D
