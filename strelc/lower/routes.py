"""Exact simple-route counts R+ / R- for the counting semantics (``route_count = "simple"``).

A *route* here is a simple path tau from l (no repeated node) with at least one edge; each one
counts once, so every prefix of a longer route is a route of its own.  Reach counts the routes
whose length d_tau[i] is in the bound, by the sign of min(rho2(tau[i]), min_{j<i} rho1(tau[j]));
escape counts the routes whose endpoint has d_S(l, tau[i]) in the bound, by the sign of
min_{j<=i} rho(tau[j]) (docs/semantics.md, "Counting semantics").

The number of simple paths grows like (N-1)! on dense graphs, so this is for small teams:
an explicit level-by-level enumeration on the host, in NumPy, of states (source, visited set,
end, length, sign so far) with multiplicities.  States that agree on all of these have the same
continuations and are merged; with hops the length is the level, so the states are at most
N * 2^N * N per level (bitmask dynamic programming); with real weights only the lengths that
matter are kept (none for escape; "already admissible" once past the lower end of an unbounded
range).  Counts are integers and carry no gradient, like the ``targets`` counts.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from strelc.diagnostics import UnsupportedError

Array = Any
MAX_ROUTE_AGENTS = 12  # more agents: use route_count='targets'
MAX_ROUTE_STATES = 2_000_000  # live enumeration states of one graph (after merging)


def reach_route_counts(B: Any, rho1: Array | None, rho2: Array, adjacency: Array, weights: Array | None,
                       bound: Any) -> tuple[Array, Array]:
    """(R+, R-) of ``rho1 reach[bound] rho2`` per (*batch, T, N): admissible simple routes by value sign."""
    r2 = B.to_numpy(_host(B, rho2))
    adj = B.to_numpy(_host(B, adjacency)).astype(bool)
    head = np.broadcast_shapes(r2.shape[:-1], adj.shape[:-2])
    n = _check_size(r2.shape[-1])
    r2 = np.broadcast_to(r2, (*head, n)).reshape(-1, n)
    r1 = None if rho1 is None else np.broadcast_to(B.to_numpy(_host(B, rho1)), (*head, n)).reshape(-1, n)
    a = np.broadcast_to(adj, (*head, n, n)).reshape(-1, n, n)
    w = (np.ones_like(a, dtype=np.float64) if weights is None
         else np.broadcast_to(B.to_numpy(_host(B, weights)), (*head, n, n)).reshape(-1, n, n).astype(np.float64))
    plus = np.zeros(r2.shape)
    minus = np.zeros(r2.shape)
    for g in range(r2.shape[0]):
        ok1 = np.ones(n, bool) if r1 is None else r1[g] > 0
        plus[g], minus[g] = _count_reach(a[g], w[g], ok1, r2[g] > 0, bound)
    return _back(B, plus, head, n, rho2), _back(B, minus, head, n, rho2)


def escape_route_counts(B: Any, rho: Array, adjacency: Array, admissible: Array) -> tuple[Array, Array]:
    """(R+, R-) of ``escape[bound] rho`` per (*batch, T, N); ``admissible[l, l']``: d_S(l, l') in the bound."""
    r = B.to_numpy(_host(B, rho))
    adj = B.to_numpy(_host(B, adjacency)).astype(bool)
    adm = B.to_numpy(_host(B, admissible)).astype(bool)
    head = np.broadcast_shapes(r.shape[:-1], adj.shape[:-2], adm.shape[:-2])
    n = _check_size(r.shape[-1])
    r = np.broadcast_to(r, (*head, n)).reshape(-1, n)
    a = np.broadcast_to(adj, (*head, n, n)).reshape(-1, n, n)
    m = np.broadcast_to(adm, (*head, n, n)).reshape(-1, n, n)
    plus = np.zeros(r.shape)
    minus = np.zeros(r.shape)
    for g in range(r.shape[0]):
        plus[g], minus[g] = _count_escape(a[g], r[g] > 0, m[g])
    return _back(B, plus, head, n, rho), _back(B, minus, head, n, rho)


# ----------------------------------------------------------------------------------------------


def _host(B: Any, x: Array) -> Array:
    """``x`` without gradient, ready for a host copy; a backend whose data is not concrete during the
    call (jax under ``jit``) cannot give one, so it is refused."""
    if not B.concrete(x):
        raise UnsupportedError(
            "error: route_count='simple' counts routes on the host (NumPy) and cannot run under jax.jit; "
            "use the numpy or torch backend, or route_count='targets' (polynomial)")
    return B.stop_gradient(x)


def _check_size(n: int) -> int:
    if n > MAX_ROUTE_AGENTS:
        raise UnsupportedError(
            f"error: route_count='simple' enumerates simple routes, exponential in the team size; {n} agents "
            f"is more than {MAX_ROUTE_AGENTS}: use route_count='targets' (one best route per agent, polynomial)")
    return n


def _back(B: Any, counts: np.ndarray, head: tuple[int, ...], n: int, like: Array) -> Array:
    return B.asarray(counts.reshape(*head, n), like=like)


def _expand(adj: np.ndarray, mask: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(state index, next node) for every edge end -> j to a node j not yet on the route."""
    n = adj.shape[0]
    seen = ((mask[:, None] >> np.arange(n)[None, :]) & 1).astype(bool)
    s, j = np.nonzero(adj[end] & ~seen)
    return s, j


def _merge(cols: list[np.ndarray], mult: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Merge states equal in every column, adding their multiplicities."""
    if len(mult) == 0:
        return cols, mult
    key = np.stack([c.astype(np.float64) for c in cols], -1)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    total = np.bincount(inv.reshape(-1), weights=mult, minlength=len(uniq))
    return [uniq[:, i].astype(c.dtype) for i, c in enumerate(cols)], total


def _too_many(count: int) -> None:
    if count > MAX_ROUTE_STATES:
        raise UnsupportedError(
            f"error: route_count='simple': more than {MAX_ROUTE_STATES} partial simple routes on one graph "
            "(dense graph, real weights, long bound); use route_count='targets' (polynomial)")


def _count_reach(adj: np.ndarray, w: np.ndarray, ok1: np.ndarray, ok2: np.ndarray,
                 bound: Any) -> tuple[np.ndarray, np.ndarray]:
    """R+ / R- per source on one graph: simple routes of >= 1 edge with length in ``bound``.

    State ``good``: every node before the end has rho1 > 0; a route counts in R+ when it is
    good and its end has rho2 > 0.  ``sat``: the length already passed the lower end of an
    unbounded range, so every extension is admissible and the length is forgotten.
    """
    n = adj.shape[0]
    hi = float(bound.hi)
    unbounded = math.isinf(hi)
    src, mask, end, mult, plus, minus = _start(n)
    length = np.zeros(n)
    good = np.ones(n, bool)
    sat = np.zeros(n, bool)
    while len(mult):
        s, j = _step(adj, mask, end)
        length_j = length[s] + w[end[s], j]
        keep = np.ones(len(s), bool) if unbounded else (length_j < hi if bound.hi_open else length_j <= hi)
        s, j, length_j = s[keep], j[keep], length_j[keep]
        good_j = good[s] & ok1[end[s]]
        adm = sat[s] | np.asarray(bound.admits(length_j), bool)
        pos = adm & good_j & ok2[j]
        np.add.at(plus, src[s][pos], mult[s][pos])
        np.add.at(minus, src[s][adm & ~pos], mult[s][adm & ~pos])
        sat_j = adm if unbounded else np.zeros(len(s), bool)
        length_j = np.where(sat_j, 0.0, length_j)
        cols, mult = _merge([src[s], mask[s] | (np.int64(1) << j), j, length_j, good_j, sat_j], mult[s])
        src, mask, end, length, good, sat = cols
    return plus, minus


def _count_escape(adj: np.ndarray, ok: np.ndarray, adm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R+ / R- per source on one graph: simple routes of >= 1 edge to an admissible end, by the sign of their min."""
    src, mask, end, mult, plus, minus = _start(adj.shape[0])
    good = ok.copy()
    while len(mult):
        s, j = _step(adj, mask, end)
        good_j = good[s] & ok[j]
        a = adm[src[s], j]
        np.add.at(plus, src[s][a & good_j], mult[s][a & good_j])
        np.add.at(minus, src[s][a & ~good_j], mult[s][a & ~good_j])
        cols, mult = _merge([src[s], mask[s] | (np.int64(1) << j), j, good_j], mult[s])
        src, mask, end, good = cols
    return plus, minus


def _start(n: int) -> tuple[np.ndarray, ...]:
    """The one-node routes of every source: (src, visited mask, end, multiplicity, R+, R-)."""
    src = np.arange(n)
    return src, (np.int64(1) << src).astype(np.int64), src.copy(), np.ones(n), np.zeros(n), np.zeros(n)


def _step(adj: np.ndarray, mask: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(route, next node) pairs of every one-edge extension to an unvisited node, within the route budget."""
    s, j = _expand(adj, mask, end)
    _too_many(len(s))
    return s, j
