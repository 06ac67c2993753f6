"""Spatial operators: reach and escape, each an explicit table of forms over one definition.

The meaning is :func:`strelc.lower.definitions.reach_definition` and
:func:`strelc.lower.definitions.escape_definition` (docs/semantics.md, "Reach", "Escape").  The
fast forms are listed below in ``REACH_FORMS`` and ``ESCAPE_FORMS``, first match wins
(:mod:`strelc.lower.forms`).  Every form returns the same :class:`Parts` (the value where some
target is admissible, the admissible flag, and for counting R+, R-, d_S(l, l*)); the operator
then applies the one empty-set value (:func:`strelc.lower.definitions.empty_value`) and the one
counting finish, and turns +-BIG from infinite operands back into +-inf.

Notation (per batch entry and time step t):
* ``D`` (..., N, N): route lengths, ``BIG`` where there is no route;
* ``Bt`` (..., N, N): for each pair (l, l') the best bottleneck of an admissible route
  l -> l' (min of rho1 over the route, endpoint excluded), ``-BIG`` where none is admissible;
* reach(l) = max_{l'} min(Bt[l, l'], rho2(l')); escape(l) = max_{l' : d_S(l, l') in bound} W[l, l'].
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from strelc.lower.bound import Bound
from strelc.lower.config import Params
from strelc.lower.definitions import (
    check_reach,
    empty_value,
    enter,
    leave,
    lifted,
    link_definition,
    need_margin,
    sentinel_free,
)
from strelc.lower.forms import Form, always, select
from strelc.lower.layout import from_agents, from_batch, to_agents, to_batch
from strelc.lower.reach_const import groups_fit
from strelc.lower.reach_dense import ReachHint, const_plan_of, dense_reach_nf
from strelc.lower.smooth import (
    BIG,
    HALF,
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
    EMPTY_ROUTE,
    np_ball,
    np_ball_diagonal,
    np_ball_rows,
    np_capped_closure,
    np_chain,
    np_escape_far,
    np_reach_ball,
    np_reach_capped,
    np_shortest,
    np_sweep_ball,
    np_sweep_blocks,
    np_symmetric,
    np_widest,
    np_widest_witness,
)

Array = Any

#: Above this many agents, concrete data takes the sparse-block sweeps (NumPy's exact-size blocks,
#: eager torch's padded ones); up to it the dense sweep is as fast (benchmarks/monitor_kernels.py,
#: NumPy, geometric graphs: the two cross near 8 agents).
BLOCK_MIN_N = 8
#: From this many agents on, NumPy's exact reach and escape sweep only the pairs within the cap
#: (``np_ball``, ``np_chain_ball``): below it, the per-step Dijkstra that finds those pairs costs more
#: than the dense sweep saves (benchmarks/monitor.py at 100 agents: reach 50 -> 88 ms; at 300
#: agents the ball form is ahead, and at 1000 the dense (T, N, N) arrays no longer fit comfortably).
#: Eager torch's ``ball`` reach and the torch/jax ``witness`` escape start here too (not tuned for
#: them: at 300 agents torch's reach went from 7.3 s on ``blocks`` to 0.5 s, benchmarks/scale.py).
BALL_MIN_N = 200


class Parts(NamedTuple):
    """What every spatial form returns, per agent in its layout: the (smooth) value where ``anyok``
    (some target admissible), ``anyok``, and for counting R+, R- and d_S(l, l*) (None: no
    sigma_dist term)."""

    value: Array
    anyok: Array
    r_plus: Array | None = None
    r_minus: Array | None = None
    dist: Array | None = None


# ----------------------------------------------------------------------------------------------
# the reach


@dataclass(frozen=True)
class ReachProblem:
    """What the reach forms choose by: sizes, the bound, the parameters, the host-known operands,
    and what the backend declares about these arrays."""

    n: int
    somewhere: bool  # rho1 is None: no constraint on the route
    hops: bool  # no weights: every edge weighs 1
    bound: Bound
    params: Params
    hint: ReachHint | None
    concrete: bool  # B.concrete(...): the data can be read during the call
    tiny: float  # smallest normal number of the dtype (the host-table form's underflow test)
    grad_lengths: bool = False  # d_S(l, l*) must carry the gradient of the edge lengths (ReachArgs.want_lengths)


@dataclass(frozen=True)
class ReachArgs:
    """The operands of a reach form, in the form's layout: r1 (rho1, or +BIG for somewhere),
    ``rho1`` (None for somewhere), r2, the edge lengths D0, and whether d_S(l, l*) must carry the
    gradient of the edge lengths (counting with weights that may need one)."""

    r1: Array
    rho1: Array | None
    r2: Array
    D0: Array
    want_lengths: bool


def reach(B: Any, rho1: Array | None, rho2: Array, adjacency: Array, weights: Array | None,
          bound: Bound, params: Params, hint: ReachHint | None = None, agents_first: bool = False,
          force_form: str | None = None, margin: Array | None = None) -> Array:
    """rho1 reach[bound] rho2 at every (t, l); ``rho1=None`` means no constraint (somewhere).

    ``hint``: (rho1, rho2) per agent where known before the call (they read only attribute labels
    and constants; :func:`strelc.lower.evaluate.reach_hints`; rho2 may be None).  ``agents_first``:
    the arrays are in the layout of :mod:`strelc.lower.layout`, (N, T, K) and (N, N, T, K).
    ``force_form``: the name of a form of ``REACH_FORMS`` to use (tests).  ``margin``: each pair's
    signed link margin, read under counting with ``params.k_link`` (:func:`_link`).
    """
    check_reach(bound, weights is None)
    mapped = not sentinel_free(B, params, rho1, rho2)
    if mapped:
        rho1, rho2 = enter(B, params, rho1), enter(B, params, rho2)
    n = B.shape(adjacency)[0 if agents_first else -1]
    want = params.semantics == "counting" and weights is not None and B.may_need_grad(weights)
    problem = ReachProblem(n, rho1 is None, weights is None, bound, params, hint, B.concrete(rho2), B.tiny(rho2),
                           want)
    form = select(REACH_FORMS, problem, B, force_form)
    counts = None
    if params.semantics == "counting" and params.route_count == "simple":
        counts = _simple_reach_counts(B, agents_first, rho1, rho2, adjacency, weights, bound)
    if agents_first:
        full = (n, n, *broadcast_shapes(B.shape(rho2)[1:], B.shape(adjacency)[2:]))
        node = (n, *full[2:])
    else:
        full = _full_shape(B, rho2, adjacency)
        node = full[:-1]
    D0 = _lengths(B, adjacency, weights, rho2, full)
    r1 = B.broadcast_to(rho2 * 0.0 + BIG if rho1 is None else rho1, node)
    r2 = B.broadcast_to(rho2, node)
    here = "agents" if agents_first else "batch"
    r1m, r2m, D0m = (_move(B, x, here, form.layout, pair) for x, pair in ((r1, False), (r2, False), (D0, True)))
    args = ReachArgs(r1m, None if rho1 is None else r1m, r2m, D0m, want)
    parts = form.run(B, args, problem)
    axis = 0 if form.layout == "agents" else -1
    empty = empty_value(B, params, axis, args.rho1, args.r2)
    link = None
    if params.semantics == "counting" and params.k_link is not None:
        link = _move(B, _link(B, r1, r2, weights, margin, full, bound, params, agents_first), "batch", form.layout,
                     False)
    val = _finish(B, parts, empty, params, bound.reach_scale(weights is None), sigma_dist_le,
                  _layout(B, counts, "batch", form.layout), link)
    val = _to_caller(B, val, form.layout, here, full[:-3])
    return leave(B, params, val) if mapped else val


def _link(B: Any, r1: Array, r2: Array, weights: Array | None, margin: Array | None, full: tuple[int, ...],
          bound: Bound, params: Params, agents_first: bool) -> Array:
    """The link term (:func:`strelc.lower.definitions.link_definition`, the one form) batch-first:
    its sweep reads the agent axes as the last ones.  ``weights`` are read on every pair."""
    ones = B.full_like(r2, 1.0)
    lengths = B.broadcast_to((ones[None] if agents_first else ones[..., None]) if weights is None else weights, full)
    m = B.broadcast_to(need_margin(margin), full)
    if agents_first:
        r1, r2 = to_batch(B, r1, False), to_batch(B, r2, False)
        lengths, m = to_batch(B, lengths, True), to_batch(B, m, True)
    assert params.k_link is not None
    return link_definition(B, r1, r2, lengths, m, bound, params.k_link, weights is None)


def _move(B: Any, x: Array | None, have: str, want: str, pair: bool) -> Array | None:
    """An operand from layout ``have`` to ``want`` ("batch" or "agents")."""
    if x is None or have == want:
        return x
    return to_agents(B, x, pair) if want == "agents" else to_batch(B, x, pair)


def _layout(B: Any, counts: tuple[Array, Array] | None, have: str, want: str) -> tuple[Array, Array] | None:
    if counts is None or have == want:
        return counts
    return (_move(B, counts[0], have, want, False), _move(B, counts[1], have, want, False))


def _to_caller(B: Any, val: Array, have: str, want: str, head: tuple[int, ...] | None) -> Array:
    """A node result from the form's layout back to the caller's."""
    if have == want:
        return val
    if want == "batch":
        return from_agents(B, val, tuple(head or ()))
    return from_batch(B, val)


def _finish(B: Any, parts: Parts, empty: Array, params: Params, scale: float, sigma_dist: Any,
            counts: tuple[Array, Array] | None, link: Array | None = None) -> Array:
    """The value of a spatial operator from a form's parts: the empty-set value where nothing is
    admissible; counting: min(sigma_routes(R+, R-) * value, sigma_dist(d_S(l, l*) / scale)),
    R+ / R- from ``counts`` where given (route_count='simple'), value lifted by the ``link`` term
    where given (:func:`strelc.lower.definitions.lifted`)."""
    val = B.where(parts.anyok, parts.value, empty)
    if params.semantics != "counting":
        return val
    val = lifted(B, val, link)
    r_plus, r_minus = counts if counts is not None else (parts.r_plus, parts.r_minus)
    out = sigma_routes(B, r_plus, r_minus, params.k_R) * val
    f = parts.dist
    if scale == 0.0 or f is None:
        return out
    d_norm = B.where(parts.anyok, B.minimum(f, f * 0.0 + HALF) / scale, f * 0.0 + 2.0)
    return smin2(B, out, sigma_dist(B, d_norm, params.k_d), params.beta)


def _pair_parts(B: Any, Bt: Array, r2: Array, D: Array | None, params: Params, scale: float) -> Parts:
    """Batch-first parts from the pair bottlenecks Bt (-BIG: not admissible, +BIG: the empty route):
    the (smooth) max over admissible l' of min(Bt, rho2(l')); counting: the targets' counts and
    d_S(l, l*) (``D``: d_S, diagonal 0)."""
    beta = params.beta
    mask = Bt > -HALF
    target = r2[..., None, :]
    value = masked_smax_smin2(B, Bt, target, mask, beta, None)
    anyok = B.any(mask, -1)
    if params.semantics != "counting":
        return Parts(value, anyok)
    return _count_parts(B, value, anyok, B.minimum(Bt, target), mask, D, scale)


def _count_parts(B: Any, value: Array, anyok: Array, exact: Array, mask: Array, D: Array | None,
                 scale: float) -> Parts:
    """Counting parts, batch-first: R+ / R- over the admissible targets l' != l by the sign of
    ``exact``; d_S(l, l*) at the first best target l* (when the sigma_dist term is used)."""
    r_plus, r_minus = route_counts(B, exact, mask, B.eye(B.shape(mask)[-1], like=mask), -1)
    f = None
    if scale != 0.0 and D is not None:
        best = B.argmax(B.where(mask, exact, exact * 0.0 - BIG), -1)
        f = B.take_along_axis(D, best[..., None], -1)[..., 0]
    return Parts(value, anyok, r_plus, r_minus, f)


def _counting(params: Params) -> bool:
    return params.semantics == "counting"


def _with_diagonal(B: Any, Bt: Array, D: Array, bound: Bound, counting: bool) -> tuple[Array, Array]:
    """+BIG on Bt's diagonal when the empty route is admissible; d_S's diagonal 0 (counting only:
    nothing else reads d_S)."""
    eye = _eye(B, B.shape(D)[-1], D)
    if bound.zero_ok:
        Bt = B.where(eye, Bt * 0.0 + BIG, Bt)
    return Bt, (B.where(eye, D * 0.0, D) if counting else D)


def _reach_walks(B: Any, a: ReachArgs, p: ReachProblem) -> Parts:
    """Hops with a lower end >= 1: exact DP over walks of k edges (max-min matrix powers)."""
    kmin, kmax = p.bound.hop_range()
    eye = _eye(B, p.n, a.D0)
    Bt = _reach_hops_walks(B, a.r1, a.D0, eye, kmin, kmax)
    D = shortest_paths(B, a.D0) if _counting(p.params) else None
    return _pair_parts(B, Bt, a.r2, D, p.params, p.bound.reach_scale(p.hops))


def _reach_np_capped(B: Any, a: ReachArgs, p: ReachProblem) -> Parts:
    """NumPy, finite upper end: the capped sweep (or closure) on exact-size blocks per step (SciPy-free)."""
    Bt, D = np_reach_capped(a.rho1, a.D0, p.bound)
    return _pair_parts(B, Bt, a.r2, D, p.params, p.bound.reach_scale(p.hops))


def _reach_np_ball(B: Any, a: ReachArgs, p: ReachProblem) -> Parts:
    """NumPy, exact, finite upper end, symmetric lengths: the capped sweep on the pairs within the cap
    only (:func:`np_sweep_ball`) and the max per row over those pairs; no (N, N) pass after the
    lengths.  Directed lengths take :func:`_reach_np_capped` (the same values)."""
    bound = p.bound
    cap = max(float(bound.hi), 0.0)
    ball = np_ball(a.D0, cap)
    if ball is None:
        return _reach_np_capped(B, a, p)
    M, n = ball.M, ball.N
    head = B.shape(a.D0)[:-2]
    keys = ball.keys
    t, rest = np.divmod(keys, n * n)
    i, j = np.divmod(rest, n)
    D0v = a.D0.reshape(-1)[keys]
    if a.rho1 is None:
        order = np.broadcast_to(np.arange(n), (M, n))
        _, Dv = np_sweep_ball(ball, D0v, order, order, order, None, None, cap)
        Btv = np.where(bound.admits(Dv), BIG, -BIG)
    else:
        r1 = np.broadcast_to(a.r1, (*head, n)).reshape(M, n)
        order = np.argsort(-r1, axis=-1, kind="stable")  # = NumpyBackend.argsort(descending=True)
        vals = np.take_along_axis(r1, order, -1)
        Bt0 = np.where(bound.admits(D0v), r1[t, i], -BIG)
        swept, Dv = np_sweep_ball(ball, D0v, order, vals, r1, Bt0, bound.admits, cap)
        assert swept is not None
        Btv = swept
    if bound.zero_ok:
        Btv = np.where(np_ball_diagonal(ball), BIG, Btv)
    r2 = np.broadcast_to(a.r2, (*head, n)).reshape(M, n)
    mask = Btv > -HALF
    value, anyok = np_ball_rows(ball, np.minimum(Btv, r2[t, j]), mask)
    return Parts(value.reshape(*head, n), anyok.reshape(*head, n))


def _reach_ball(B: Any, a: ReachArgs, p: ReachProblem) -> Parts:
    """Finite upper end, any backend: the reach on the pairs within the cap only, K per agent.

    The pairs and, per pair, the agent whose rho1 bounds its best admissible route are integer
    structure without gradient, found on the host (:func:`np_reach_ball`: SciPy's Dijkstra and
    the capped sweep on those pairs, the pivots of the dense sweep); the values are then gathers
    of rho1 and rho2 at them and reductions over the K slots, so value and gradient are the dense
    form's with (..., N, K) arrays in place of (..., N, N) ones.  K: ``Params.ball`` where given
    (a traced backend needs it before the call), else the largest ball of the data.
    """
    head, n = B.shape(a.D0)[:-2], p.n
    counting = _counting(p.params)
    r1 = B.broadcast_to(a.r1, (*head, n))
    r2 = B.broadcast_to(a.r2, (*head, n))
    K = p.params.ball
    routes = counting and a.want_lengths and p.bound.reach_scale(p.hops) != 0.0
    slots = (*head, n, K)
    shapes = () if K is None else ((slots, np.int32), (slots, np.int32), *([(slots, a.D0.dtype)] if counting else []),
                                   *([(slots, np.int32)] * 2 if routes else []))
    fn = functools.partial(np_reach_ball, bound=p.bound, capacity=K, counting=counting, routes=routes)
    out = B.host(fn, None if a.rho1 is None else B.stop_gradient(r1), B.stop_gradient(a.D0),
                 shapes=shapes)
    tgt, piv = out[0], out[1]
    K = B.shape(tgt)[-1]

    def at(x: Array, idx: Array) -> Array:  # x[..., idx[..., l, k]] per batch entry
        return B.reshape(B.take_along_axis(x, B.reshape(idx, (*head, n * K)), -1), (*head, n, K))

    some = piv >= 0
    zero = r1[..., :, None] * 0.0
    Bt = B.where(some, B.minimum(r1[..., :, None], at(r1, B.where(some, piv, piv * 0))), zero - BIG)
    Bt = B.where(piv == EMPTY_ROUTE, zero + BIG, Bt)
    mask = Bt > -HALF
    target = at(r2, tgt)
    value = masked_smax_smin2(B, Bt, target, mask, p.params.beta, None)
    anyok = B.any(mask, -1)
    if not counting:
        return Parts(value, anyok)
    exact = B.minimum(Bt, target)
    me = tgt == B.reshape(B.arange(n, like=tgt), (n, 1))
    r_plus, r_minus = route_counts(B, exact, mask, me, -1)
    f = None
    if p.bound.reach_scale(p.hops) != 0.0:
        best = B.argmax(B.where(mask, exact, exact * 0.0 - BIG), -1)
        f = _at_slot(B, out[2], best)
        if routes:
            f = B.linearized(lambda D0, f, *_: f, _ball_route_length(B), a.D0, f, best, tgt, me, out[3], out[4])
    return Parts(value, anyok, r_plus, r_minus, f)


def _at_slot(B: Any, x: Array, slot: Array) -> Array:
    """x[..., l, slot[..., l]]: one slot per row."""
    return B.take_along_axis(x, B.expand_dims(slot, -1), -1)[..., 0]


def _ball_route_length(B: Any) -> Any:
    """d_S(l, tgt at slot best(l)) with the gradient of the edge lengths on one shortest route: the
    route walked back slot by slot (``pslot``), each edge pred -> tgt's length gathered from D0 and
    their sum added as sum - stop_gradient(sum) (:func:`strelc.lower.route_grad.route_lengths`, on
    the ball).  A route within the ball has at most K - 1 edges.  The route's structure (tgt, me, pred,
    pslot) comes in as arguments: jax's custom JVP must not close over the traced values of its jit."""

    def lin(D0: Array, f: Array, best: Array, tgt: Array, me: Array, pred: Array, pslot: Array) -> Array:
        head_n_k = B.shape(tgt)
        n, K = head_n_k[-2], head_n_k[-1]
        head = head_n_k[:-2]
        e = B.take_along_axis(B.reshape(D0, (*head, n * n)), B.reshape(pred * n + tgt, (*head, n * K)), -1)
        e = B.reshape(e, (*head, n, K))
        e = B.where(me, e * 0.0, e)

        def body(_: Any, carry: tuple[Array, Array]) -> tuple[Array, Array]:
            cur, total = carry
            return _at_slot(B, pslot, cur), total + _at_slot(B, e, cur)

        _, total = B.loop(K - 1, body, (best, f * 0.0))
        return f + (total - B.stop_gradient(total))

    return lin


def _reach_closure(B: Any, a: ReachArgs, p: ReachProblem) -> Parts:
    """somewhere (no rho1): admissible iff the shortest route is; Bt = +BIG there."""
    D = closure(B, a.D0)
    Bt = B.where(p.bound.admits(D), D * 0.0 + BIG, D * 0.0 - BIG)
    Bt, D = _with_diagonal(B, Bt, D, p.bound, _counting(p.params))
    return _pair_parts(B, Bt, a.r2, D, p.params, p.bound.reach_scale(p.hops))


def _reach_blocks(B: Any, a: ReachArgs, p: ReachProblem) -> Parts:
    """The sorted-pivot sweep on padded sparse blocks (concrete data, e.g. eager torch)."""
    Bt, D = _reach_sorted_sweep(B, a.r1, a.D0, p.bound, "generic")
    Bt, D = _with_diagonal(B, Bt, D, p.bound, _counting(p.params))
    return _pair_parts(B, Bt, a.r2, D, p.params, p.bound.reach_scale(p.hops))


def _dense(variant: str) -> Any:
    def run(B: Any, a: ReachArgs, p: ReachProblem) -> Parts:
        """The dense reach nodes-first (:mod:`strelc.lower.reach_dense`); agents-first (N, T, K) is a reshape."""
        n, _, T, K = B.shape(a.D0)
        M = T * K
        d = dense_reach_nf(B, B.reshape(a.r1, (n, M)), B.reshape(a.r2, (n, M)), B.reshape(a.D0, (n, n, M)),
                           p.bound, p.params.beta, _counting(p.params), a.want_lengths, p.hint, variant)

        def back(x: Array | None) -> Array | None:
            return None if x is None else B.reshape(x, (n, T, K))

        return Parts(back(d.value), back(d.anyok), back(d.r_plus), back(d.r_minus), back(d.dist))

    run.__name__ = f"_reach_dense_{variant}"
    return run


def _hinted(p: ReachProblem) -> bool:
    return p.hint is not None and len(p.hint[0]) == p.n


def _const_ok(p: ReachProblem, B: Any) -> bool:
    return (_hinted(p) and not p.somewhere and p.hint[1] is not None and len(p.hint[1]) == p.n  # type: ignore[index]
            and groups_fit(p.hint[0], p.hint[1])  # type: ignore[index]
            and (p.params.beta is None or const_plan_of(p.hint, p.params.beta, p.bound.zero_ok, p.tiny) is not None))


def _routes(p: ReachProblem) -> bool:
    """Shortest routes decide admissibility (every form but the walks)."""
    return not p.bound.needs_walks(p.hops)


def _exact_reach(p: ReachProblem) -> bool:
    return p.params.beta is None and not _counting(p.params)


def _sparse(p: ReachProblem) -> bool:
    return _routes(p) and p.bound.finite and p.n > BLOCK_MIN_N


def _ball_ok(p: ReachProblem, B: Any) -> bool:
    """The ball form: arrays that are not the host's, a finite upper end, and a capacity given or data
    to size it by."""
    return (not B.host_arrays and _routes(p) and p.bound.finite
            and (p.params.ball is not None or (p.concrete and p.n >= BALL_MIN_N)))


#: The reach forms, first match wins.  Shapes and capabilities only: the host-known operands
#: (``hint``) are static arguments of the call, not data.
REACH_FORMS: tuple[Form, ...] = (
    Form("walks", lambda p, B: p.bound.needs_walks(p.hops), _reach_walks),
    Form("np_capped", lambda p, B: B.host_arrays and _sparse(p) and (p.n < BALL_MIN_N or not _exact_reach(p)),
         _reach_np_capped),
    Form("np_ball", lambda p, B: B.host_arrays and _sparse(p) and _exact_reach(p), _reach_np_ball),
    Form("ball", _ball_ok, _reach_ball),
    Form("closure", lambda p, B: _routes(p) and p.somewhere, _reach_closure),
    Form("blocks", lambda p, B: p.concrete and _sparse(p) and not p.somewhere, _reach_blocks),
    Form("dense_const", lambda p, B: _routes(p) and _const_ok(p, B), _dense("const"), "agents"),
    Form("dense_static", lambda p, B: _routes(p) and _hinted(p) and not p.somewhere, _dense("static"), "agents"),
    Form("dense", lambda p, B: _routes(p), _dense("sorted"), "agents"),
)


# ----------------------------------------------------------------------------------------------
# the escape


@dataclass(frozen=True)
class EscapeProblem:
    """What the escape forms choose by."""

    n: int
    bound: Bound
    params: Params
    concrete: bool  # B.concrete(...)
    undirected: bool | None  # the adjacency is symmetric (asked only of host arrays; None elsewhere)


@dataclass(frozen=True)
class EscapeArgs:
    """The operands of an escape form, batch-first: r (rho, full node shape), the adjacency, D0."""

    r: Array
    adjacency: Array
    D0: Array


def escape(B: Any, rho: Array, adjacency: Array, weights: Array | None, bound: Bound, params: Params,
           agents_first: bool = False, force_form: str | None = None) -> Array:
    """escape[bound] rho at every (t, l): max over l' with d_S(l, l') in bound of the widest-path value W[l, l'].

    ``agents_first``: the arrays are in the layout of :mod:`strelc.lower.layout` (every escape form is
    batch-first: they are moved there and back).  ``force_form``: a form of ``ESCAPE_FORMS`` (tests).
    """
    if agents_first:
        return from_batch(B, escape(B, to_batch(B, rho, False), to_batch(B, adjacency, True),
                                    to_batch(B, weights, True), bound, params, force_form=force_form))
    mapped = not sentinel_free(B, params, rho)
    if mapped:
        rho = enter(B, params, rho)
    full = _full_shape(B, rho, adjacency)
    n = full[-1]
    undirected = np_symmetric(adjacency) if B.host_arrays and n > BLOCK_MIN_N else None
    problem = EscapeProblem(n, bound, params, B.concrete(rho), undirected)
    form = select(ESCAPE_FORMS, problem, B, force_form)
    args = EscapeArgs(B.broadcast_to(rho, full[:-1]), adjacency, _lengths(B, adjacency, weights, rho, full))
    parts = form.run(B, args, problem)
    counts = None
    if _counting(params) and params.route_count == "simple":
        counts = parts.r_plus, parts.r_minus
    val = _finish(B, parts, empty_value(B, params, -1, rho), params, bound.escape_scale(weights is None), sigma_dist_gt,
                  counts)
    return leave(B, params, val) if mapped else val


def _escape_spanning(B: Any, a: EscapeArgs, p: EscapeProblem) -> Parts:
    """NumPy, undirected graphs: W by a maximum spanning forest, d_S by the capped sweep, exact up to
    the bound's largest finite end (with hi = inf, connectivity comes from W); counting with
    hi = inf needs the exact d_S at the best (far) target: SciPy's Floyd-Warshall, the generic
    closure's bits (:mod:`strelc.lower.spatial_sparse`)."""
    bound = p.bound
    W = np_widest(a.r, a.adjacency)
    if _counting(p.params) and bound.lo > 0 and not bound.finite:
        D = np_shortest(a.D0)
        mask = bound.admits(D)
    else:
        D = np_capped_closure(a.D0, bound.cap, zero_diag=True)  # cap 0 still sees routes of zero-length edges
        # Dc > cap means d_S > lo when hi = inf: only the lower end needs testing
        mask = bound.admits(D) if bound.finite else bound.admits_lower(D) & (W > -HALF)
    return _escape_parts(B, W, mask, D, a, p)


def _escape_chain(ball: bool) -> Any:
    def run(B: Any, a: EscapeArgs, p: EscapeProblem) -> Parts:
        """NumPy, undirected graphs, exact, no upper end: the spanning-forest chain and a short scan
        from each node for its first target outside the lower end (:func:`np_escape_far`); no pair
        matrix W.  d_S is needed only up to the lower end (the capped sweep, on every pair or on the
        ball pairs only), to find the near pairs."""
        bound = p.bound
        c = np_chain(a.r, a.adjacency)
        zero = bool(bound.admits_lower(0.0))
        near = np.zeros(0, dtype=np.intp) if zero else _near_pairs(a.D0, bound, ball)
        value, ok, _ = np_escape_far(c, near, zero)
        return Parts(value.reshape(*c.head, p.n), ok.reshape(*c.head, p.n))

    run.__name__ = f"_escape_chain{'_ball' if ball else ''}"
    return run


def _escape_witness(B: Any, a: EscapeArgs, p: EscapeProblem) -> Parts:
    """Exact, no upper end, any backend: escape(l) = rho(w(l)) for the witness w(l), the node whose
    value the best admissible target's widest path has (integer structure, found on the host by
    :func:`_witness_host`: the spanning-forest chain and its scan, as ``np_chain_ball``); the value
    is one gather of rho, so the gradient flows to that node.  (N,)-sized results per step: no
    (N, N) array on the device."""
    fn = functools.partial(_witness_host, bound=p.bound)
    shape = B.shape(a.r)
    (wit,) = B.host(fn, B.stop_gradient(a.r), a.adjacency, B.stop_gradient(a.D0), shapes=((shape, np.int32),))
    some = wit >= 0
    return Parts(B.take_along_axis(a.r, B.where(some, wit, wit * 0), -1), some)


def _witness_host(r: np.ndarray, adjacency: np.ndarray, D0: np.ndarray, bound: Bound) -> tuple[np.ndarray]:
    """The witness of :func:`_escape_witness` per (..., l), -1 where no target is admissible: on an
    undirected graph from the chain (:func:`np_escape_far`), else from the dense widest paths with
    witnesses (:func:`np_widest_witness`, N^3 per step) and d_S (:func:`np_shortest`)."""
    n = r.shape[-1]
    head = r.shape[:-1]
    adjacency = np.asarray(adjacency, dtype=bool)
    D0 = np.broadcast_to(np.asarray(D0, dtype=np.float64), (*head, n, n))
    if np_symmetric(adjacency):
        zero = bool(bound.admits_lower(0.0))
        near = np.zeros(0, dtype=np.intp) if zero else _near_pairs(D0, bound, True)
        _, ok, wit = np_escape_far(np_chain(np.asarray(r, dtype=np.float64), adjacency), near, zero)
    else:
        W, Wn = np_widest_witness(np.asarray(r, dtype=np.float64), adjacency)
        mask = bound.admits(np_shortest(D0))
        best = np.argmax(np.where(mask, W, -np.inf), -1)[..., None]
        ok = mask.any(-1)
        wit = np.take_along_axis(Wn, best, -1)[..., 0]
    return (np.where(ok.reshape(*head, n), wit.reshape(*head, n), -1).astype(np.int32),)


def _near_pairs(D0: Array, bound: Bound, on_ball: bool) -> Array:
    """Sorted flat keys of the pairs whose d_S the bound's lower end refuses (d_S exact up to cap = lo,
    the capped sweep in index order from a zero diagonal; on the ball pairs where the lengths are
    symmetric)."""
    n = D0.shape[-1]
    ball = np_ball(D0, bound.cap) if on_ball else None
    if ball is None:
        D = np_capped_closure(D0, bound.cap, zero_diag=True)
        return np.flatnonzero(np.logical_not(bound.admits_lower(D)))  # D > cap is admitted (cap = lo)
    D0v = np.where(np_ball_diagonal(ball), 0.0, D0.reshape(-1)[ball.keys])
    order = np.broadcast_to(np.arange(n), (ball.M, n))
    _, Dv = np_sweep_ball(ball, D0v, order, order, order, None, None, bound.cap)
    return ball.keys[np.logical_not(bound.admits_lower(Dv))]


def _escape_sorted(blocks: str) -> Any:
    def run(B: Any, a: EscapeArgs, p: EscapeProblem) -> Parts:
        """Exact (robust, beta unset): pivots in decreasing rho on boolean connectivity, d_S only up
        to the distance cap (:func:`_escape_value_sorted`, :func:`_capped_distances`)."""
        bound = p.bound
        Dc = _capped_distances(B, a.D0, bound, blocks)
        # Dc is exact where <= cap; beyond, only "farther than cap" is known, which with an
        # infinite hi is all the bound needs (reachability itself comes from the connectivity C).
        near = Dc <= bound.cap
        ok = bound.admits(Dc) if bound.finite else B.logical_not(near & B.logical_not(bound.admits(Dc)))
        acc = _escape_value_sorted(B, a.r, a.adjacency, ok, B.shape(a.D0))
        return Parts(acc, acc > -HALF)

    run.__name__ = f"_escape_sorted_{blocks}"
    return run


def _escape_closures(B: Any, a: EscapeArgs, p: EscapeProblem) -> Parts:
    """The general form: d_S by the min-plus closure, W by the max-min closure (Floyd-Warshall)."""
    r = a.r
    eye = _eye(B, p.n, r)
    D = shortest_paths(B, a.D0)
    W0 = B.where(a.D0 < HALF, B.minimum(r[..., :, None], r[..., None, :]), a.D0 * 0.0 - BIG)
    W0 = B.where(eye, r[..., :, None] + a.D0 * 0.0, W0)
    return _escape_parts(B, widest_paths(B, W0), p.bound.admits(D), D, a, p)


def _escape_parts(B: Any, W: Array, mask: Array, D: Array, a: EscapeArgs, p: EscapeProblem) -> Parts:
    value = masked_smax(B, W, mask, -1, p.params.beta, None)
    anyok = B.any(mask, -1)
    if not _counting(p.params):
        return Parts(value, anyok)
    parts = _count_parts(B, value, anyok, W, mask, D, p.bound.lo)
    if p.params.route_count == "simple":
        from strelc.lower.routes import escape_route_counts

        return parts._replace(**dict(zip(("r_plus", "r_minus"), escape_route_counts(B, a.r, a.adjacency, mask),
                                         strict=True)))
    return parts


def _exact(p: EscapeProblem) -> bool:
    return p.params.beta is None and not _counting(p.params)


def _chain_ok(p: EscapeProblem, B: Any) -> bool:
    return B.host_arrays and p.n > BLOCK_MIN_N and bool(p.undirected) and _exact(p) and not p.bound.finite


#: The escape forms, first match wins.
ESCAPE_FORMS: tuple[Form, ...] = (
    Form("np_chain", lambda p, B: _chain_ok(p, B) and p.n < BALL_MIN_N, _escape_chain(False)),
    Form("np_chain_ball", _chain_ok, _escape_chain(True)),
    Form("np_spanning", lambda p, B: B.host_arrays and p.n > BLOCK_MIN_N and bool(p.undirected), _escape_spanning),
    Form("sorted_np_blocks", lambda p, B: _exact(p) and B.host_arrays and p.n > BLOCK_MIN_N, _escape_sorted("np")),
    Form("witness", lambda p, B: not B.host_arrays and _exact(p) and not p.bound.finite and p.n >= BALL_MIN_N,
         _escape_witness),
    Form("sorted_blocks", lambda p, B: _exact(p) and p.concrete and p.n > BLOCK_MIN_N, _escape_sorted("generic")),
    Form("sorted", lambda p, B: _exact(p), _escape_sorted("dense")),
    Form("closures", always, _escape_closures),
)


def _simple_reach_counts(B: Any, agents_first: bool, rho1: Array | None, rho2: Array, adjacency: Array,
                         weights: Array | None, bound: Bound) -> tuple[Array, Array]:
    """(R+, R-) over every admissible simple route (route_count='simple', strelc/lower/routes.py),
    batch-first."""
    from strelc.lower.routes import reach_route_counts

    if agents_first:
        rho1, rho2 = to_batch(B, rho1, False), to_batch(B, rho2, False)
        adjacency, weights = to_batch(B, adjacency, True), to_batch(B, weights, True)
    return reach_route_counts(B, rho1, rho2, adjacency, weights, bound)


# ----------------------------------------------------------------------------------------------
# sweeps and closures the forms share


def _lengths(B: Any, adjacency: Array, weights: Array | None, like: Array, full: tuple[int, ...]) -> Array:
    """Direct-edge lengths D0 (full batch shape), BIG where there is no edge (a scalar in the
    ``where``: it takes the lengths' dtype, one pass over the pairs instead of three)."""
    w = B.asarray(adjacency, like=like) if weights is None else weights
    return B.broadcast_to(B.where(adjacency, w, BIG), full)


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


def _reach_sorted_sweep(B: Any, r1: Array, D0: Array, bound: Bound, blocks: str) -> tuple[Array, Array]:
    """Floyd-Warshall with pivots in decreasing rho1 order (lower bound 0, finite upper bound c).

    After the first m pivots, D[l, l'] is the shortest route whose interior lies in the top-m
    nodes, so every admissible pair gets bottleneck >= min(rho1(l), v_m) with v_m the m-th
    largest rho1; the first m at which a pair becomes admissible gives its exact best bottleneck.
    Only lengths <= c matter, so each pivot p only updates the block {l : D[l,p] <= c} x
    {l' : D[p,l'] <= c}; on concrete data (NumPy, eager torch) that block is gathered at its
    actual size, which makes sparse geometric graphs cheap.  (The dense form of the same sweep
    is :mod:`strelc.lower.reach_dense`.)  ``blocks``: "np" or "generic" (:func:`_sweep`).
    """
    order = B.argsort(r1, -1, descending=True)
    vals = B.take_along_axis(r1, order, -1)
    row_l = r1[..., :, None]
    Bt = B.where(bound.admits(D0), row_l + D0 * 0.0, D0 * 0.0 - BIG)
    return _sweep(B, D0, order, vals, r1, Bt, bound, float(bound.hi), blocks)


def _sweep(B: Any, D0: Array, order: Array, vals: Array, r1: Array, Bt: Array | None, bound: Bound,
           cap: float, blocks: str) -> tuple[Array | None, Array]:
    """The capped sorted-pivot sweep of :func:`_reach_sorted_sweep` (``Bt=None``: shortest lengths only).

    ``blocks``: "np" (NumPy's exact-size blocks per step, :func:`np_sweep_blocks`, the same bits),
    "generic" (blocks padded to the largest step, any concrete backend), "dense" (every pair at
    every pivot, static shapes; lengths only).
    """
    if blocks == "np":
        return np_sweep_blocks(D0, order, vals, r1, Bt, bound.admits, cap)
    if blocks == "generic":
        return _sweep_blocks(B, D0, order, vals, r1, Bt, bound, cap)
    assert Bt is None, "the dense sweep computes lengths only (the dense reach is reach_dense.py)"

    def body(m: Any, D: Array) -> Array:
        col, row = _gather_pivot(B, D, order[..., m])
        return B.minimum(D, col + row)

    return None, B.loop(B.shape(D0)[-1], body, D0)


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


def _capped_distances(B: Any, D0: Array, bound: Bound, blocks: str) -> Array:
    """d_S exact wherever it is <= the bound's cap, its largest finite end (all the bound can tell
    apart); any pivot order will do, so pivots go in index order."""
    D0 = B.where(_eye(B, B.shape(D0)[-1], D0), D0 * 0.0, D0)
    order = B.broadcast_to(B.arange(B.shape(D0)[-1], like=D0), B.shape(D0)[:-1])
    _, D = _sweep(B, D0, order, order, order, None, bound, bound.cap, blocks)
    return D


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
