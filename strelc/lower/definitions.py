"""The meaning of every operator, in one place (docs/semantics.md has the equations).

Two kinds of code live here.

* **The pieces every fast form calls**, so that each is written once: the value of a max over the
  empty set (:func:`empty_value`, with the one constant :data:`EMPTY_SET`), the refusal of the
  bounds no form supports (:func:`check_reach`), and the passage of infinities in and out of the
  kernels (:func:`enter`, :func:`leave`).  The bound's own tests are :class:`strelc.lower.bound.Bound`.
* **The definitions** (``*_definition``): plain, readable implementations of the equations,
  written against the backend primitives so that torch and jax can differentiate them, with no
  concern for speed.  Every registered form of an operator is tested against its definition on
  every backend it applies to (tests/test_forms.py).  They are not copied into generated modules.

The fast forms are in the operator modules' form tables: ``REACH_FORMS`` and ``ESCAPE_FORMS``
(:mod:`strelc.lower.spatial`), ``TEMPORAL_FORMS`` (:mod:`strelc.lower.temporal`).
"""

from __future__ import annotations

import math
from typing import Any

from strelc.diagnostics import StrelError, UnsupportedError
from strelc.lower.config import LINK_EDGE, Params
from strelc.lower.smooth import (
    BIG,
    HALF,
    broadcast_shapes,
    masked_smax,
    route_counts,
    sigma_ag,
    sigma_dist_gt,
    sigma_dist_le,
    sigma_routes,
    smax,
    smin,
    smin2,
)

Array = Any

# ------------------------------------------------------------------ the pieces the forms call

#: The value of a max over no admissible route under ``Params.empty = "definition"`` ([N22]: -inf;
#: the min of ``everywhere`` then gives +inf).  Every form takes it from :func:`empty_value`.
EMPTY_SET = -math.inf


def default_empty(params: Params) -> str:
    """The empty-set convention when ``params.empty`` is None: the definition's infinities under the
    exact boolean and robust semantics, the finite E where a gradient must flow (smooth max/min,
    counting)."""
    if params.empty is not None:
        return params.empty
    return "finite" if params.semantics == "counting" or params.beta is not None else "definition"


def empty_value(B: Any, params: Params, axis: int, *operands: Array | None) -> Array:
    """The value of a spatial max over no admissible route, per step, with ``axis`` (the agent axis
    of the operands) kept as size 1.

    ``definition``: :data:`EMPTY_SET`, a constant (no operand is read: the caller's ``where``
    broadcasts it).  ``finite``: E = min(-rho_max, every operand value at that step), negative (a
    violation) and never above a value a route of the same step could give; its (sub)gradient flows
    to the lowest operand value (docs/semantics.md, "Empty sets").
    """
    if default_empty(params) == "definition":
        return EMPTY_SET
    lows = [B.expand_dims(B.min(x, axis), axis) for x in operands if x is not None]
    e = lows[0]
    for x in lows[1:]:
        e = B.minimum(e, x)
    return B.minimum(e, e * 0.0 - params.rho_max)


def need_margin(margin: Array | None) -> Array:
    """The link margins ``Params.k_link`` reads, or the one-line error saying where they come from."""
    if margin is None:
        raise StrelError(f"k_link needs each pair's link margin: the edge attribute '{LINK_EDGE}' (a scenario's "
                         "rollouts carry it when [semantics] k_link is set; strelc.agents.edge_attributes computes it)")
    return margin


def check_reach(bound: Any, hops: bool) -> None:
    """Refuse the one bound no form supports: real weights with a lower end > 0 (walks, whose
    admissible lengths are unbounded in number; docs/semantics.md, "Reach")."""
    if not hops and bound.lo > 0:
        raise UnsupportedError(
            f"error: reach with a lower distance bound > 0 ({bound.lo}) on real edge weights is not supported: "
            "routes are walks, so admissible walk lengths are unbounded in number; use hops, or a lower bound of 0")


def enter(B: Any, params: Params, x: Array | None) -> Array | None:
    """An operand as the kernels take it: under ``empty = "definition"`` an operand may be +-inf (an
    inner empty set); the kernels mask with the finite +-BIG, so it enters as +-BIG (no gradient
    flows into an infinite value) and :func:`leave` turns the result back."""
    if x is None or default_empty(params) != "definition":
        return x
    return B.clip(x, -BIG, BIG)


def leave(B: Any, params: Params, v: Array) -> Array:
    """A spatial value as the caller sees it: +-BIG (from an infinite operand) back to +-inf."""
    if default_empty(params) != "definition":
        return v
    inf = B.full_like(v, math.inf)
    return B.where(v >= HALF, inf, B.where(v <= -HALF, -inf, v))


def sentinel_free(B: Any, params: Params, *operands: Array | None) -> bool:
    """Can :func:`enter` and :func:`leave` be skipped?  They change nothing when every operand lies
    strictly inside (-HALF, HALF): ``enter``'s clip is then the identity and no value reaches +-HALF
    (a spatial value is an operand value, a smooth max of them, or the empty-set value, which
    ``leave`` keeps).  Asked only of concrete data (two reductions per operand); a traced operand
    (jax under ``jit``) may hold anything, so there the answer is no."""
    if default_empty(params) != "definition":
        return True  # enter and leave are the identity
    for x in operands:
        if x is None:
            continue
        if not B.concrete(x):
            return False
        flat = B.reshape(x, (-1,))
        if B.shape(flat)[0] == 0:
            continue
        if not (bool(B.max(flat, 0) < HALF) and bool(B.min(flat, 0) > -HALF)):  # NaN: not free
            return False
    return True


# ------------------------------------------------------------------------------ definitions


def full_shape_definition(B: Any, node: Array, adjacency: Array) -> tuple[int, ...]:
    n = B.shape(node)[-1]
    return (*broadcast_shapes(B.shape(node)[:-1], B.shape(adjacency)[:-2]), n, n)


def lengths_definition(B: Any, adjacency: Array, weights: Array | None, like: Array, full: tuple[int, ...]) -> Array:
    a = B.asarray(adjacency, like=like)
    return B.broadcast_to(B.where(adjacency, a if weights is None else weights, a * 0.0 + BIG), full)


def shortest_definition(B: Any, D0: Array, allowed: Array | None = None) -> Array:
    """Shortest non-empty route lengths with every interior node in ``allowed`` (all when None):
    Floyd-Warshall, one pivot per node; BIG where there is no route."""
    n = B.shape(D0)[-1]
    D = D0
    for p in range(n):
        via = B.minimum(D, D[..., :, p][..., :, None] + D[..., p, :][..., None, :])
        D = via if allowed is None else B.where(allowed[..., p][..., None, None], via, D)
    return D


def bottleneck_definition(B: Any, r1: Array, D0: Array, bound: Any, hops: bool) -> Array:
    """Bt[l, l']: the best min_{j<i} rho1(tau[j]) over the routes tau from l to l' = tau[i] whose
    length d_tau[i] is in the bound; -BIG where there is none, +BIG for the empty route.

    Lower end 0: a route exists with its interior among {x : rho1(x) >= v} and its length in the
    bound iff the shortest such route's is, so Bt is the max over the thresholds v (each node's
    rho1, and +inf for a direct edge) of min(rho1(l), v) where that shortest length is admitted.
    Hops with a lower end kmin >= 1: walks of exactly k edges (max-min matrix powers), k from kmin
    to min(kmax, kmin + N - 1) (a longer walk has a cycle whose removal keeps >= kmin edges and
    raises no min).
    """
    n = B.shape(D0)[-1]
    edge = D0 < HALF
    row = r1[..., :, None] + D0 * 0.0
    none = D0 * 0.0 - BIG
    if bound.needs_walks(hops):
        kmin, kmax = bound.hop_range()
        one = B.where(edge, row, none)  # one edge: the start is in the min, the endpoint is not
        walk, best = one, none
        for k in range(1, int(min(kmax, kmin + n - 1)) + 1):
            if k >= kmin:
                best = B.maximum(best, walk)
            nxt = none
            for x in range(n):
                nxt = B.maximum(nxt, B.minimum(walk[..., :, x][..., :, None], one[..., x, :][..., None, :]))
            walk = nxt
        return best
    Bt = B.where(bound.admits(D0), row, none)  # direct edges: no interior
    for c in range(n):
        v = r1[..., c]
        D = shortest_definition(B, D0, r1 >= v[..., None])
        Bt = B.maximum(Bt, B.where(bound.admits(D), B.minimum(row, v[..., None, None] + D0 * 0.0), none))
    if bound.zero_ok:
        Bt = B.where(B.eye(n, like=D0), Bt * 0.0 + BIG, Bt)
    return Bt


def reach_definition(B: Any, rho1: Array | None, rho2: Array, adjacency: Array, weights: Array | None,
                     bound: Any, params: Params, margin: Array | None = None) -> Array:
    """rho1 reach[bound] rho2 (rho1 None: somewhere), (*batch, T, N), batch-first.

    reach(l) = max over l' with an admissible route of min(Bt[l, l'], rho2(l')) (smooth: smax_beta
    of smin_beta); counting: min(sigma_routes(R+, R-) * reach, sigma_dist^<=(d_S(l, l*) / d)), d = Bound.reach_scale.
    """
    check_reach(bound, weights is None)
    rho1, rho2 = enter(B, params, rho1), enter(B, params, rho2)
    beta = params.beta
    full = full_shape_definition(B, rho2, adjacency)
    D0 = lengths_definition(B, adjacency, weights, rho2, full)
    r1 = B.broadcast_to(rho2 * 0.0 + BIG if rho1 is None else rho1, full[:-1])
    r2 = B.broadcast_to(rho2, full[:-1])
    Bt = bottleneck_definition(B, r1, D0, bound, weights is None)
    mask = Bt > -HALF
    value = masked_smax(B, smin2(B, Bt, r2[..., None, :], beta), mask, -1, beta,
                        empty_value(B, params, -1, rho1, rho2))
    if params.semantics == "counting":
        exact = B.minimum(Bt, r2[..., None, :])
        counts = None
        if params.route_count == "simple":
            from strelc.lower.routes import reach_route_counts
            counts = reach_route_counts(B, rho1, rho2, adjacency, weights, bound)
        if params.k_link is not None:
            lengths = B.broadcast_to(D0 * 0.0 + 1.0 if weights is None else weights, full)
            value = lifted(B, value, link_definition(B, r1, r2, lengths, B.broadcast_to(need_margin(margin), full),
                                                     bound, params.k_link, weights is None))
        value = counted_definition(B, value, exact, mask, D0, bound.reach_scale(weights is None), sigma_dist_le,
                                   params, counts)
    return leave(B, params, value)


def escape_definition(B: Any, rho: Array, adjacency: Array, weights: Array | None, bound: Any,
                      params: Params) -> Array:
    """escape[bound] rho, (*batch, T, N), batch-first: max over l' with d_S(l, l') in the bound of
    W[l, l'], the best min_{j<=i} rho(tau[j]) over routes l -> l' (endpoints included); counting:
    min(sigma_routes(R+, R-) * escape, sigma_dist^>(d_S(l, l*) / d)), d = Bound.escape_scale."""
    rho = enter(B, params, rho)
    beta = params.beta
    full = full_shape_definition(B, rho, adjacency)
    n = full[-1]
    eye = B.eye(n, like=rho)
    D0 = lengths_definition(B, adjacency, weights, rho, full)
    r = B.broadcast_to(rho, full[:-1])
    D = shortest_definition(B, B.where(eye, D0 * 0.0, D0))
    W = B.where(D0 < HALF, B.minimum(r[..., :, None], r[..., None, :]), D0 * 0.0 - BIG)
    W = B.where(eye, r[..., :, None] + D0 * 0.0, W)
    for p in range(n):  # widest paths: max over routes of the min label
        W = B.maximum(W, B.minimum(W[..., :, p][..., :, None], W[..., p, :][..., None, :]))
    mask = bound.admits(D)
    value = masked_smax(B, W, mask, -1, beta, empty_value(B, params, -1, rho))
    if params.semantics == "counting":
        counts = None
        if params.route_count == "simple":
            from strelc.lower.routes import escape_route_counts
            counts = escape_route_counts(B, r, adjacency, mask)
        value = counted_definition(B, value, W, mask, D0, bound.escape_scale(weights is None), sigma_dist_gt, params,
                                    counts, D)
    return leave(B, params, value)


def counted_definition(B: Any, value: Array, exact: Array, mask: Array, D0: Array, scale: float, sigma_dist: Any,
             params: Params, counts: tuple[Array, Array] | None, D: Array | None = None) -> Array:
    """min(sigma_routes(R+, R-) * value, sigma_dist(d_S(l, l*) / scale)): R+ / R- the admissible
    targets l' != l by the sign of their best value (or ``counts``), l* the first best target, no
    sigma_dist when scale is 0, d_norm = 2 where nothing is admissible."""
    n = B.shape(mask)[-1]
    eye = B.eye(n, like=mask)
    r_plus, r_minus = route_counts(B, exact, mask, eye, -1) if counts is None else counts
    out = sigma_routes(B, r_plus, r_minus, params.k_R) * value
    if scale == 0.0:
        return out
    if D is None:
        D = shortest_definition(B, B.where(eye, D0 * 0.0, D0))
    best = B.argmax(B.where(mask, exact, exact * 0.0 - BIG), -1)
    f = B.take_along_axis(D, best[..., None], -1)[..., 0]
    d_norm = B.where(B.any(mask, -1), B.minimum(f, f * 0.0 + HALF) / scale, f * 0.0 + 2.0)
    return smin2(B, out, sigma_dist(B, d_norm, params.k_d), params.beta)


def link_definition(B: Any, r1: Array, r2: Array, lengths: Array, margin: Array, bound: Any, k_link: float,
                    hops: bool) -> Array:
    """The link term of the counting reach (beyond the paper; docs/semantics.md, "Link margins"),
    (..., N), batch-first: the best route over *every* pair of agents, a pair scoring k_link x its
    signed margin (> 0 on the step's edges, < 0 on a missing link, graded by its rule), and the
    bound's upper end scoring k_link x (hi - length) (soft: a route a little too long is graded too):

        link(l) = max_{tau from l, d_tau[i] admitted by the lower end}
                  min( rho2(tau[i]), min_{j<i} rho1(tau[j]), min_{j<i} k_link m(tau[j], tau[j+1]),
                       k_link (hi - d_tau[i]) )

    (no length term when hi = inf; the empty route, value rho2(l), where the bound admits 0).
    ``r1`` (..., N) rho1 (+BIG for somewhere), ``r2`` rho2, ``lengths`` (..., N, N) the edge weight
    of every pair (ones for ``hops``), ``margin`` (..., N, N).  -BIG where no route is admitted.

    The start and every interior agent of a route are the tails of its pairs, so the rho1-min
    folds into the pairs: e(a, b) = min(rho1(a), k_link m(a, b)).  One sweep inserts the pairs in
    decreasing e: after those of value >= v, D holds the shortest non-empty route over them, which
    is the best route whose pairs are all >= v (a shorter one only raises k_link (hi - d)), so
    link is the max over the sweep of min(v, k_link (hi - D), rho2(l')).  A pair (a, b) enters by
    D = min(D, Dz[l, a] + w(a, b) + Dz[b, l']), Dz = D with a zero diagonal (the empty prefix or
    suffix).  The lengths carry their gradient through the min-plus sums (to the edges of the
    shortest route).  N^2 insertions of O(N^2) work per step: meant for small teams (the case
    study's 7 agents).
    """
    if bound.needs_walks(hops):
        raise UnsupportedError("error: k_link supports reach with a lower distance bound of 0 only")
    shape = B.shape(margin)
    n = shape[-1]
    eye = B.eye(n, like=margin)
    big = margin * 0.0 + BIG
    pair_v = B.where(eye, -big, B.minimum(r1[..., :, None] + margin * 0.0, margin * k_link))  # no self pairs
    w = B.where(eye, big, lengths)
    head = shape[:-2]
    flat = B.reshape(pair_v, (*head, n * n))
    order = B.argsort(B.stop_gradient(flat), -1, descending=True)[..., : n * n - n]  # the self pairs sort last
    vals = B.take_along_axis(flat, order, -1)
    w_flat = B.reshape(w, (*head, n * n))
    ar = B.arange(n, like=margin)
    zero_node = r1 * 0.0

    def col(D: Array, j: Array) -> Array:  # D[..., :, j] per batch entry, (..., N)
        return B.take_along_axis(D, B.broadcast_to(j[..., None, None], (*head, n, 1)), -1)[..., 0]

    def row(D: Array, j: Array) -> Array:  # D[..., j, :], (..., N)
        return B.take_along_axis(D, B.broadcast_to(j[..., None, None], (*head, 1, n)), -2)[..., 0, :]

    def body(m: Any, carry: tuple[Array, Array]) -> tuple[Array, Array]:
        D, best = carry
        e, v = order[..., m], vals[..., m]
        a, b = e // n, e % n
        to_a = B.where(ar == a[..., None], zero_node, col(D, a))
        from_b = B.where(ar == b[..., None], zero_node, row(D, b))
        wab = B.take_along_axis(w_flat, e[..., None], -1)  # (..., 1)
        D = B.minimum(D, to_a[..., :, None] + wab[..., None] + from_b[..., None, :])
        gain = B.minimum(v[..., None, None] + D * 0.0, r2[..., None, :] + D * 0.0)
        if bound.finite:
            gain = B.minimum(gain, (float(bound.hi) - B.minimum(D, D * 0.0 + HALF)) * k_link)
        ok = B.logical_and(D < HALF, bound.admits_lower(D))
        return D, B.maximum(best, B.max(B.where(ok, gain, D * 0.0 - BIG), -1))

    _, link = B.loop(n * n - n, body, (big, zero_node - BIG))
    return B.maximum(link, r2) if bound.zero_ok else link  # the empty route


def lifted(B: Any, value: Array, link: Array | None) -> Array:
    """The reach value the counting finish multiplies by sigma_routes: max(value, min(link, 0)) with
    the link term, ``value`` itself without.  A satisfied reach keeps its value, a violated one can
    only rise and stays <= 0, so the sign (and the verdict) never changes."""
    if link is None:
        return value
    return B.maximum(value, B.minimum(link, link * 0.0))


def window_definition(T: int, t: int, k: int, past: bool) -> int:
    """The sample a window at step t reads at offset k: t + k (t - k for past operators), held at
    the trace's ends (docs/semantics.md, "Finite traces")."""
    return min(max(t - k if past else t + k, 0), T - 1)


def offsets_definition(T: int, lo: int, hi: float) -> tuple[int, int]:
    """The offsets [lo, hi] a trace of T steps can tell apart (an unbounded hi is clipped to T - 1)."""
    return int(lo), int(max(lo, T - 1) if math.isinf(hi) or hi > max(lo, T - 1) else hi)


def temporal_definition(B: Any, x: Array, lo: int, hi: float, *, past: bool, reduce: str,
                        beta: float | None) -> Array:
    """F/O (reduce 'max') and G/H ('min'): at each t, the (smooth) reduce of x over the window."""
    T = B.shape(x)[-2]
    lo, hi = offsets_definition(T, lo, hi)
    rows = []
    for t in range(T):
        win = B.stack([x[..., window_definition(T, t, k, past), :] for k in range(lo, hi + 1)], -1)
        rows.append(smax(B, win, -1, beta) if reduce == "max" else smin(B, win, -1, beta))
    return B.stack(rows, -2)


def until_definition(B: Any, x1: Array, x2: Array, lo: int, hi: float, *, past: bool, beta: float | None) -> Array:
    """x1 U[lo,hi] x2 (past: since) at t = max_{k in [lo,hi]} min(x2(t+k), min_{0<=j<k} x1(t+j))."""
    T = B.shape(x1)[-2]
    lo, hi = offsets_definition(T, lo, hi)
    rows = []
    for t in range(T):
        cands = []
        for k in range(lo, hi + 1):
            terms = [x2[..., window_definition(T, t, k, past), :]]
            terms += [x1[..., window_definition(T, t, j, past), :] for j in range(k)]
            cands.append(smin(B, B.stack(terms, -1), -1, beta))
        rows.append(smax(B, B.stack(cands, -1), -1, beta))
    return B.stack(rows, -2)


def team_definition(B: Any, values: Array, params: Params) -> Array:
    """The team value (*batch, T): the (smooth) min over agents; counting: sigma_ag(Ag+, Ag-) times
    it, Ag+ / Ag- the agents with value > 0 / <= 0 (exact signs, no gradient)."""
    low = smin(B, values, -1, params.beta)
    if params.semantics != "counting":
        return low
    pos = B.stop_gradient(B.where(values > 0, values * 0.0 + 1.0, values * 0.0))
    ag_plus = B.sum(pos, -1)
    return sigma_ag(B, ag_plus, B.shape(values)[-1] - ag_plus, params.k_ag) * low
