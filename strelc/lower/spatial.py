"""Spatial kernels: reach and escape by dynamic programming over the graph (no route enumeration).

Notation (per batch entry and time step t; docs/semantics.md has the equations):
* ``D`` (..., N, N): route lengths, ``BIG`` where there is no route;
* ``Bt`` (..., N, N): for each pair (l, l') the best bottleneck of an admissible route
  l -> l' (min of rho1 over the route, endpoint excluded), ``-BIG`` where none is admissible;
* reach(l) = max_{l'} min(Bt[l, l'], rho2(l')); escape(l) = max_{l' : d_S(l, l') in bound} W[l, l'].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from strelc.diagnostics import UnsupportedError
from strelc.lower.config import Params
from strelc.lower.layout import from_agents, from_batch, to_agents, to_batch
from strelc.lower.reach_dense import ReachHint, dense_reach_nf
from strelc.lower.smooth import (
    BIG,
    broadcast_shapes,
    masked_smax,
    masked_smax_smin2,
    route_counts,
    sigma_dist_gt,
    sigma_dist_le,
    sigma_routes,
    smin2,
)
from strelc.lower.spatial_sparse import (
    np_capped_closure,
    np_fast_ok,
    np_reach_capped,
    np_shortest,
    np_sweep_blocks,
    np_symmetric,
    np_widest,
)

Array = Any
HALF = BIG / 2  # anything above is "no route"
BLOCK_MIN_N = 8  # below this many agents the dense sweep is as fast as the sparse-block one


@dataclass(frozen=True)
class Bound:
    """A distance range: lo <= f <= hi (open ends when ``lo_open``/``hi_open``); hi may be inf."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False

    def admits(self, d: Array) -> Array:
        """Mask of the lengths in the range (``d`` >= HALF means "no route" and is never admitted)."""
        ok = (d > self.lo) if self.lo_open else (d >= self.lo)
        if not math.isinf(self.hi):
            ok = ok & ((d < self.hi) if self.hi_open else (d <= self.hi))
        return ok & (d < HALF)

    @property
    def zero_ok(self) -> bool:
        """Is the empty route (length 0, i = 0) admissible?  (``f < 0`` admits nothing.)"""
        return self.lo == 0 and not self.lo_open and (self.hi > 0 or not self.hi_open)

    def hop_range(self) -> tuple[int, float]:
        """The integer hop counts k admitted: [kmin, kmax] (kmax may be inf)."""
        kmin = math.floor(self.lo) + 1 if self.lo_open else math.ceil(self.lo)
        if math.isinf(self.hi):
            return max(kmin, 0), math.inf
        kmax = math.ceil(self.hi) - 1 if self.hi_open else math.floor(self.hi)
        return max(kmin, 0), kmax


# ----------------------------------------------------------------------------------------------
# graph helpers


def _lengths(B: Any, adjacency: Array, weights: Array | None, like: Array, full: tuple[int, ...]) -> Array:
    """Direct-edge lengths D0 (full batch shape), BIG where there is no edge."""
    a = B.asarray(adjacency, like=like)
    w = a if weights is None else weights
    big = a * 0.0 + BIG
    return B.broadcast_to(B.where(adjacency, w, big), full)


def _full_shape(B: Any, node: Array, adjacency: Array) -> tuple[int, ...]:
    n = B.shape(node)[-1]
    head = broadcast_shapes(B.shape(node)[:-1], B.shape(adjacency)[:-2])
    return (*head, n, n)


def _eye(B: Any, n: int, like: Array = None) -> Array:
    """Boolean identity, on ``like``'s device (torch)."""
    return B.eye(n, like=like)


def closure(B: Any, D0: Array) -> Array:
    """Shortest non-empty route lengths (min-plus Floyd-Warshall); the diagonal is the shortest cycle."""
    n = B.shape(D0)[-1]

    def body(p: Any, D: Array) -> Array:
        return B.minimum(D, D[..., :, p][..., :, None] + D[..., p, :][..., None, :])

    return B.loop(n, body, D0)


def shortest_paths(B: Any, D0: Array) -> Array:
    """All-pairs shortest route lengths d_S (diagonal 0); BIG where unreachable."""
    n = B.shape(D0)[-1]
    return closure(B, B.where(_eye(B, n, D0), D0 * 0.0, D0))


def widest_paths(B: Any, W0: Array) -> Array:
    """Max-min closure: W[l, l'] = max over walks l -> l' of the min edge label (max-min Floyd-Warshall)."""
    n = B.shape(W0)[-1]

    def body(p: Any, W: Array) -> Array:
        return B.maximum(W, B.minimum(W[..., :, p][..., :, None], W[..., p, :][..., None, :]))

    return B.loop(n, body, W0)


def _maxmin_product(B: Any, X: Array, Y: Array) -> Array:
    """(X (x) Y)[l, l'] = max_x min(X[l, x], Y[x, l']); loop over the inner index."""
    n = B.shape(X)[-1]

    def body(x: Any, C: Array) -> Array:
        return B.maximum(C, B.minimum(X[..., :, x][..., :, None], Y[..., x, :][..., None, :]))

    return B.loop(n, body, X * 0.0 - BIG)


def _gather_pivot(B: Any, M: Array, p: Array) -> tuple[Array, Array]:
    """Column M[..., :, p] as (..., N, 1) and row M[..., p, :] as (..., 1, N) for a per-(batch, t) pivot p."""
    shape = B.shape(M)
    n = shape[-1]
    pi = p[..., None, None]
    col = B.take_along_axis(M, B.broadcast_to(pi, (*shape[:-2], n, 1)), -1)
    row = B.take_along_axis(M, B.broadcast_to(pi, (*shape[:-2], 1, n)), -2)
    return col, row


# ----------------------------------------------------------------------------------------------
# reach


def _reach_parts(B: Any, r1: Array, rho1: Array | None, D0: Array, weights: Array | None,
                 bound: Bound, eye: Array) -> tuple[Array, Array] | None:
    """(Bt, D_S) for the batch-first forms (hop walks, somewhere, NumPy's capped sweep and the
    sparse-block sweep on concrete data), or None where the dense kernel
    (:mod:`strelc.lower.reach_dense`) takes the reach.

    Bt[l, l']: best bottleneck of an admissible route l -> l' (see the module doc); D_S: d_S.
    """
    n = B.shape(D0)[-1]
    if weights is None:
        kmin, kmax = bound.hop_range()
        if kmin >= 1:
            return _reach_hops_walks(B, r1, D0, eye, kmin, kmax), shortest_paths(B, D0)
    elif bound.lo > 0:
        raise UnsupportedError(
            f"error: reach with a lower distance bound > 0 ({bound.lo}) on real edge weights is not supported: "
            "routes are walks, so admissible walk lengths are unbounded in number; use hops, or a lower bound of 0")
    finite = not math.isinf(bound.hi)
    if finite and n > BLOCK_MIN_N and np_fast_ok(B, D0, r1):
        return np_reach_capped(None if rho1 is None else r1, D0, bound)  # NumPy: same values, fewer passes
    if rho1 is None:
        D = closure(B, D0)
        Bt = B.where(bound.admits(D), D * 0.0 + BIG, D * 0.0 - BIG)
    elif finite and n > BLOCK_MIN_N and B.dynamic_size(r1[..., :1], -1) >= 0:  # concrete data (not jax)
        Bt, D = _reach_sorted_sweep(B, r1, D0, bound)
    else:
        return None
    if bound.zero_ok:
        Bt = B.where(eye, Bt * 0.0 + BIG, Bt)
    return Bt, B.where(eye, D * 0.0, D)


def _reach_sorted_sweep(B: Any, r1: Array, D0: Array, bound: Bound) -> tuple[Array, Array]:
    """Floyd-Warshall with pivots in decreasing rho1 order (lower bound 0, finite upper bound c).

    After the first m pivots, D[l, l'] is the shortest route whose interior lies in the top-m
    nodes, so every admissible pair gets bottleneck >= min(rho1(l), v_m) with v_m the m-th
    largest rho1; the first m at which a pair becomes admissible gives its exact best bottleneck.
    Only lengths <= c matter, so each pivot p only updates the block {l : D[l,p] <= c} x
    {l' : D[p,l'] <= c}; on concrete data (NumPy, eager torch) that block is gathered at its
    actual size, which makes sparse geometric graphs cheap.  (The dense form of the same sweep
    is :mod:`strelc.lower.reach_dense`.)
    """
    order = B.argsort(r1, -1, descending=True)
    vals = B.take_along_axis(r1, order, -1)
    row_l = r1[..., :, None]
    Bt = B.where(bound.admits(D0), row_l + D0 * 0.0, D0 * 0.0 - BIG)
    return _sweep(B, D0, order, vals, r1, Bt, bound, float(bound.hi))



def _sweep(B: Any, D0: Array, order: Array, vals: Array, r1: Array, Bt: Array | None, bound: Bound,
           cap: float | None) -> tuple[Array, Array]:
    """The sorted-pivot sweep of :func:`_reach_sorted_sweep` (``Bt=None``: shortest lengths only)."""
    shape = B.shape(D0)
    n = shape[-1]
    concrete = B.dynamic_size(order[..., :1], -1) >= 0  # jax answers -1: keep shapes static, sweep densely
    if cap is not None and concrete and n > BLOCK_MIN_N:
        if np_fast_ok(B, D0, order, r1, Bt):  # exact-size blocks per step (same bits)
            return np_sweep_blocks(D0, order, vals, r1, Bt, bound.admits, cap)
        return _sweep_blocks(B, D0, order, vals, r1, Bt, bound, cap)

    def body(m: Any, carry: tuple[Array, Array | None]) -> tuple[Array, Array | None]:
        D, Bt = carry
        col, row = _gather_pivot(B, D, order[..., m])
        D = B.minimum(D, col + row)
        if Bt is not None:
            bott = B.minimum(r1[..., :, None], vals[..., m][..., None, None])
            Bt = B.maximum(Bt, B.where(bound.admits(D), bott + D * 0.0, D * 0.0 - BIG))
        return D, Bt

    D, Bt = B.loop(n, body, (D0, Bt))
    return Bt, D


def _sweep_blocks(B: Any, D0: Array, order: Array, vals: Array, r1: Array, Bt: Array | None, bound: Bound,
                  cap: float) -> tuple[Array, Array]:
    """Sparse-block form of the sweep: only pairs through the pivot with both halves <= cap change."""
    shape = B.shape(D0)
    n = shape[-1]
    M = 1
    for s in shape[:-2]:
        M *= s
    D = B.reshape(D0, (M, n, n)) + 0.0  # owned copy (updated in place on numpy)
    Bt_f = None if Bt is None else B.reshape(Bt, (M, n, n)) + 0.0
    order_f = B.reshape(order, (M, n))
    vals_f = B.reshape(vals, (M, n))
    r1_f = B.reshape(B.broadcast_to(r1, shape[:-1]), (M, n))
    ar = B.arange(M, like=D0)
    base = ar[:, None, None] * (n * n)
    Df = B.reshape(D, (M * n * n,))
    Bf = None if Bt_f is None else B.reshape(Bt_f, (M * n * n,))
    for m in range(n):
        D = B.reshape(Df, (M, n, n))
        p = order_f[:, m]
        colp = D[ar, :, p]
        rowp = D[ar, p, :]
        zero = colp * 0.0
        f_in = B.where(colp <= cap, zero + 1.0, zero)
        f_out = B.where(rowp <= cap, zero + 1.0, zero)
        kin = B.dynamic_size(B.sum(f_in, -1), n)
        kout = B.dynamic_size(B.sum(f_out, -1), n)
        if kin == 0 or kout == 0:
            continue
        iin = B.argsort(f_in, -1, descending=True)[:, :kin]
        iout = B.argsort(f_out, -1, descending=True)[:, :kout]
        cand = B.take_along_axis(colp, iin, -1)[:, :, None] + B.take_along_axis(rowp, iout, -1)[:, None, :]
        flat = base + iin[:, :, None] * n + iout[:, None, :]
        sub = B.minimum(B.take(Df, flat, 0), cand)
        Df = B.update_at(Df, (flat,), sub)
        if Bf is not None:
            bott = B.minimum(B.take_along_axis(r1_f, iin, -1), vals_f[:, m][:, None])[:, :, None]
            old = B.take(Bf, flat, 0)
            Bf = B.update_at(Bf, (flat,), B.maximum(old, B.where(bound.admits(sub), bott + sub * 0.0, old)))
    D = B.reshape(Df, shape)
    return (None if Bf is None else B.reshape(Bf, shape)), D


def _reach_hops_walks(B: Any, r1: Array, D0: Array, eye: Array, kmin: int, kmax: float) -> Array:
    """Exact DP over walks of exactly k edges, kmin <= k <= kmax (max-min matrix powers)."""
    A1 = B.where(D0 < HALF, r1[..., :, None] + D0 * 0.0, D0 * 0.0 - BIG)  # one edge: start in the rho1-min
    if kmax < kmin:  # no integer hop count in the range, e.g. hops in [1.5, 1.5]
        return A1 * 0.0 - BIG
    Bk = A1
    for _ in range(kmin - 1):
        Bk = _maxmin_product(B, Bk, A1)
    if math.isinf(kmax):
        S = widest_paths(B, A1)
        S = B.where(eye, S * 0.0 + BIG, S)  # the empty suffix
        return _maxmin_product(B, Bk, S)
    Bt = Bk
    for _ in range(int(kmax) - kmin):
        Bk = _maxmin_product(B, Bk, A1)
        Bt = B.maximum(Bt, Bk)
    return Bt


def _empty_value(B: Any, params: Params, *xs: Array | None) -> Array:
    """Value of a max over no admissible route (*batch, T, 1): min(-rho_max, every value at that step).

    Finite and negative (a violation), never above any value a route could give.  The gradient
    flows through the min (a subgradient: to the lowest operand value, or none when -rho_max is
    lower), so autodiff agrees with finite differences of this value.
    """
    lows = [B.min(x, -1)[..., None] for x in xs if x is not None]
    e = lows[0]
    for x in lows[1:]:
        e = B.minimum(e, x)
    return B.minimum(e, e * 0.0 - params.rho_max)


def reach(B: Any, rho1: Array | None, rho2: Array, adjacency: Array, weights: Array | None,
          bound: Bound, params: Params, hint: ReachHint | None = None, agents_first: bool = False) -> Array:
    """rho1 reach[bound] rho2 at every (t, l); ``rho1=None`` means no constraint (somewhere).

    ``hint``: (rho1, rho2) per agent where known before the call (they read only attribute labels
    and constants; :func:`strelc.lower.evaluate.reach_hints`; rho2 may be None): a known rho1 fixes
    the pivot order, both known leave only the graph to the call.  ``agents_first``: the arrays
    are in the layout of :mod:`strelc.lower.layout`, (N, T, K) and (N, N, T, K).
    """
    if agents_first:
        return _reach_agents_first(B, rho1, rho2, adjacency, weights, bound, params, hint)
    beta = None if params.semantics == "boolean" else params.beta
    counting = params.semantics == "counting"
    full = _full_shape(B, rho2, adjacency)
    D0 = _lengths(B, adjacency, weights, rho2, full)
    r1 = B.broadcast_to(rho2 * 0.0 + BIG if rho1 is None else rho1, full[:-1])
    eye = _eye(B, full[-1], D0)
    empty = _empty_value(B, params, rho1, rho2)
    scale = bound.hi if not math.isinf(bound.hi) else 0.0
    counts = _simple_reach_counts(B, params, rho1, rho2, adjacency, weights, bound)
    parts = _reach_parts(B, r1, rho1, D0, weights, bound, eye)
    if parts is None:  # the dense kernel, which runs agents first (nodes-first is then a reshape)
        af = _reach_dense(B, to_agents(B, r1, False), to_agents(B, B.broadcast_to(rho2, full[:-1]), False),
                          to_agents(B, D0, True), counting and _may_need_grad(weights), bound, params, hint,
                          None if counts is None else tuple(to_agents(B, c, False) for c in counts))
        return from_agents(B, af, full[:-3])
    Bt, D = parts
    mask = Bt > -HALF
    target = rho2[..., None, :]
    val = masked_smax_smin2(B, Bt, target, mask, beta, empty)
    if not counting:
        return val
    return _counting(B, val, B.minimum(Bt, target), mask, D, scale, sigma_dist_le, params, beta, counts)


def _reach_agents_first(B: Any, rho1: Array | None, rho2: Array, adjacency: Array, weights: Array | None,
                        bound: Bound, params: Params, hint: ReachHint | None) -> Array:
    """:func:`reach` in the agents-first layout: the dense kernel takes it as a reshape to nodes-first;
    the cases the batch-first code serves (hop walks, somewhere, exact route counts, concrete data
    on larger teams) move their arrays to (K, T, N[, N]) and back."""
    n, _, T, K = B.shape(adjacency)
    node = (n, T, K)
    finite = not math.isinf(bound.hi)
    batch_first = (rho1 is None or params.route_count == "simple"
                   or (weights is None and bound.hop_range()[0] >= 1) or (weights is not None and bound.lo > 0)
                   or (finite and n > BLOCK_MIN_N and B.dynamic_size(rho2[:1, :1, :1], -1) >= 0))
    if batch_first:
        out = reach(B, to_batch(B, rho1, False), to_batch(B, rho2, False), to_batch(B, adjacency, True),
                    to_batch(B, weights, True), bound, params, hint)
        return from_batch(B, out)
    D0 = _lengths(B, adjacency, weights, rho2, (n, n, T, K))
    return _reach_dense(B, B.broadcast_to(rho1, node), B.broadcast_to(rho2, node), D0,
                        params.semantics == "counting" and _may_need_grad(weights), bound, params, hint)


def _reach_dense(B: Any, r1: Array, r2: Array, D0: Array, want_lengths: bool, bound: Bound, params: Params,
                 hint: ReachHint | None, counts: tuple[Array, Array] | None = None) -> Array:
    """The dense reach (:mod:`strelc.lower.reach_dense`) in the agents-first layout: r1, r2 (N, T, K),
    D0 (N, N, T, K) edge lengths, ``counts`` (R+, R-) (N, T, K) or None; the value (N, T, K)."""
    n, _, T, K = B.shape(D0)
    M = T * K
    beta = None if params.semantics == "boolean" else params.beta
    counting = params.semantics == "counting"
    empty = B.minimum(B.minimum(B.min(r1, 0), B.min(r2, 0)), B.min(r1, 0) * 0.0 - params.rho_max)  # (T, K)
    d = dense_reach_nf(B, B.reshape(r1, (n, M)), B.reshape(r2, (n, M)), B.reshape(D0, (n, n, M)), bound, beta,
                       counting, want_lengths, hint)
    val = B.where(d.anyok, d.value, B.reshape(empty, (1, M)))
    if counting:
        scale = bound.hi if not math.isinf(bound.hi) else 0.0
        flat = None if counts is None else (B.reshape(counts[0], (n, M)), B.reshape(counts[1], (n, M)))
        val = _count_finish(B, val, d.r_plus, d.r_minus, d.dist, d.anyok, scale, sigma_dist_le, params, beta, flat)
    return B.reshape(val, (n, T, K))


def _may_need_grad(x: Array | None) -> bool:
    """Could ``x`` carry a gradient?  False for None, NumPy arrays and torch tensors without requires_grad."""
    if x is None or isinstance(x, (int, float)) or type(x).__module__ == "numpy":
        return False
    return bool(getattr(x, "requires_grad", True))  # jax tracers: unknown, so yes


def escape(B: Any, rho: Array, adjacency: Array, weights: Array | None, bound: Bound, params: Params,
           agents_first: bool = False) -> Array:
    """escape[bound] rho at every (t, l): max over l' with d_S(l, l') in bound of the widest-path value W[l, l'].

    ``agents_first``: the arrays are in the layout of :mod:`strelc.lower.layout` (moved to
    batch-first here and back: the escape kernels are written for it)."""
    if agents_first:
        return from_batch(B, escape(B, to_batch(B, rho, False), to_batch(B, adjacency, True),
                                    to_batch(B, weights, True), bound, params))
    beta = None if params.semantics == "boolean" else params.beta
    full = _full_shape(B, rho, adjacency)
    n = full[-1]
    eye = _eye(B, n, rho)
    D0 = _lengths(B, adjacency, weights, rho, full)
    r = B.broadcast_to(rho, full[:-1])
    empty = _empty_value(B, params, rho)
    if n > BLOCK_MIN_N and np_fast_ok(B, r, D0) and np_symmetric(adjacency):
        W, mask, D = _escape_np_parts(B, r, adjacency, D0, bound, eye, params.semantics == "counting")
        val = masked_smax(B, W, mask, -1, beta, empty)
        if params.semantics != "counting":
            return val
        return _counting(B, val, W, mask, D, bound.lo, sigma_dist_gt, params, beta,
                         _simple_escape_counts(B, params, r, adjacency, mask))
    if beta is None and params.semantics != "counting":
        Dc, cap = _capped_distances(B, D0, bound, eye)
        # Dc is exact where <= cap; beyond, only "farther than cap" is known, which with an
        # infinite hi is all the bound needs (reachability itself comes from the connectivity C).
        near = Dc <= cap
        ok = bound.admits(Dc) if not math.isinf(bound.hi) else B.logical_not(near & B.logical_not(bound.admits(Dc)))
        acc = _escape_value_sorted(B, r, adjacency, ok, full)
        return B.where(acc > -HALF, acc, empty)
    D = shortest_paths(B, D0)
    mask = bound.admits(D)
    W0 = B.where(D0 < HALF, B.minimum(r[..., :, None], r[..., None, :]), D0 * 0.0 - BIG)
    W0 = B.where(eye, r[..., :, None] + D0 * 0.0, W0)
    W = widest_paths(B, W0)
    val = masked_smax(B, W, mask, -1, beta, empty)
    if params.semantics != "counting":
        return val
    return _counting(B, val, W, mask, D, bound.lo, sigma_dist_gt, params, beta,
                     _simple_escape_counts(B, params, r, adjacency, mask))


def _escape_np_parts(B: Any, r: Array, adjacency: Array, D0: Array, bound: Bound, eye: Array,
                     counting: bool) -> tuple[Array, Array, Array]:
    """NumPy, undirected graphs: (W, admissible mask, d_S) without the dense closures (spatial_sparse.py).

    W by a maximum spanning forest; d_S by the capped sweep, exact up to the bound's largest finite
    end (with hi = inf, connectivity comes from W); counting with hi = inf needs the exact d_S at
    the best (far) target: SciPy's Floyd-Warshall, the generic closure's bits.
    """
    W = np_widest(r, adjacency)
    if counting and bound.lo > 0 and math.isinf(bound.hi):
        D = np_shortest(D0)
        return W, bound.admits(D), D
    cap = max(float(bound.hi if not math.isinf(bound.hi) else bound.lo), 0.0)
    Dc = np_capped_closure(D0, cap, zero_diag=True)  # cap 0 still sees routes of zero-length edges
    if math.isinf(bound.hi):  # Dc > cap means d_S > lo: only the lower end needs testing
        mask = ((Dc > bound.lo) if bound.lo_open else (Dc >= bound.lo)) & (W > -HALF)
    else:
        mask = bound.admits(Dc)
    return W, mask, Dc


def _capped_distances(B: Any, D0: Array, bound: Bound, eye: Array) -> tuple[Array, float]:
    """d_S exact wherever it is <= cap, the largest finite end of the bound (all the bound can tell apart)."""
    D0 = B.where(eye, D0 * 0.0, D0)
    cap = max(float(bound.hi if not math.isinf(bound.hi) else bound.lo), 0.0)  # cap 0: zero-length routes
    order = B.argsort(D0[..., 0, :] * 0.0, -1)  # any pivot order will do
    _, D = _sweep(B, D0, order, order, order, None, bound, float(cap))
    return D, float(cap)


def _escape_value_sorted(B: Any, r: Array, adjacency: Array, mask: Array, full: tuple[int, ...]) -> Array:
    """Exact escape without the pair matrix W: pivots in decreasing rho order on boolean connectivity.

    C_m[l, l'] says some walk l -> l' has its interior among the top-m nodes, so its bottleneck is
    >= min(rho(l), rho(l'), v_m); columns are kept in rho-sorted order so the best admissible
    l' of each row is the first set bit (one argmax).  escape(l) = max_m min(rho(l), v_m, R_m(l)).
    """
    n = full[-1]
    order = B.argsort(r, -1, descending=True)
    vals = B.take_along_axis(r, order, -1)
    cols = B.broadcast_to(order[..., None, :], full)
    C = B.take_along_axis(B.logical_or(B.broadcast_to(adjacency, full), _eye(B, n, r)), cols, -1)
    adm = B.take_along_axis(mask, cols, -1)
    vrows = B.broadcast_to(vals[..., None, :], full)

    def best(C: Array, v: Array) -> Array:
        ok = B.logical_and(C, adm)
        j = B.argmax(ok, -1)[..., None]
        hit = B.take_along_axis(ok, j, -1)[..., 0]
        R = B.where(hit, B.take_along_axis(vrows, j, -1)[..., 0], r * 0.0 - BIG)
        return B.minimum(B.minimum(r, v), R)

    def body(m: Any, carry: tuple[Array, Array]) -> tuple[Array, Array]:
        C, acc = carry
        p = order[..., m]
        row = B.take_along_axis(C, B.broadcast_to(p[..., None, None], (*full[:-2], 1, n)), -2)
        C = B.logical_or(C, B.logical_and(C[..., :, m][..., :, None], row))
        return C, B.maximum(acc, best(C, vals[..., m][..., None]))

    _, acc = B.loop(n, body, (C, best(C, r * 0.0 + BIG)))
    return acc


def _simple_reach_counts(B: Any, params: Params, rho1: Array | None, rho2: Array, adjacency: Array,
                         weights: Array | None, bound: Bound) -> tuple[Array, Array] | None:
    """(R+, R-) over every admissible simple route (route_count='simple', strelc/lower/routes.py); else None."""
    if params.route_count != "simple":
        return None
    from strelc.lower.routes import reach_route_counts

    return reach_route_counts(B, rho1, rho2, adjacency, weights, bound)


def _simple_escape_counts(B: Any, params: Params, rho: Array, adjacency: Array,
                          mask: Array) -> tuple[Array, Array] | None:
    """(R+, R-) over every simple route to an admissible agent (route_count='simple'); else None."""
    if params.route_count != "simple":
        return None
    from strelc.lower.routes import escape_route_counts

    return escape_route_counts(B, rho, adjacency, mask)


def _counting(B: Any, val: Array, exact: Array, mask: Array, D: Array, scale: float, sigma_dist: Any,
              params: Params, beta: float | None, counts: tuple[Array, Array] | None = None) -> Array:
    """min(sigma_routes(R+, R-) * val, sigma_dist(d_S(l, l*) / d)) with l* the best admissible target.

    R+ / R- count the admissible targets l' != l by the sign of their best value ('targets'),
    unless ``counts`` gives them (route_count='simple').
    """
    r_plus, r_minus = route_counts(B, exact, mask, _eye(B, B.shape(mask)[-1], mask), -1)
    f = None
    if scale != 0.0:
        best = B.argmax(B.where(mask, exact, exact * 0.0 - BIG), -1)
        f = B.take_along_axis(D, best[..., None], -1)[..., 0]
    return _count_finish(B, val, r_plus, r_minus, f, B.any(mask, -1), scale, sigma_dist, params, beta, counts)


def _count_finish(B: Any, val: Array, r_plus: Array, r_minus: Array, f: Array | None, anyok: Array, scale: float,
                  sigma_dist: Any, params: Params, beta: float | None,
                  counts: tuple[Array, Array] | None) -> Array:
    """The counting value from per-agent parts: R+, R- (or ``counts``), d_S(l, l*) = ``f``, the plain value."""
    if counts is not None:
        r_plus, r_minus = counts
    out = sigma_routes(B, r_plus, r_minus, params.k_R) * val
    if scale == 0.0 or f is None:
        return out
    d_norm = B.where(anyok, B.minimum(f, f * 0.0 + HALF) / scale, f * 0.0 + 2.0)
    return smin2(B, out, sigma_dist(B, d_norm, params.k_d), beta)
