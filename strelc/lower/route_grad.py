"""The gradient of a shortest-route length d_S(l, j) with respect to the edge lengths: 1 on the
edges of one shortest route l -> j, 0 elsewhere (an envelope argument: the route that attains
the minimum is locally fixed; docs/lowering.md, "What the gradient means").  Nodes-first layout
(:mod:`strelc.lower.reach_dense`): pair arrays (N, N, M), node arrays (N, M).
"""

from __future__ import annotations

from typing import Any

Array = Any


def route_lengths(B: Any, D0: Array, f: Array, best: Array, pred: Array) -> Array:
    """``f`` = d_S(l, best(l)) (N, M) with the gradient of the edge lengths on one shortest route.

    ``pred[l, j]``: the node before j on a shortest route l -> j (found without gradient).  Walking
    it back from best(l) to l gives the route's edges, whose lengths are gathered at once and
    added as their sum minus its stop_gradient (0 in value).  Called only under differentiation
    (``B.linearized``).
    """
    n, _, M = B.shape(D0)
    l = B.broadcast_to(B.reshape(B.arange(n, like=D0), (n, 1)), (n, M))
    cur = best
    edges, used = [], []
    for _ in range(n - 1):
        on = cur != l
        prev = B.take_along_axis(pred, B.expand_dims(cur, 1), 1)[:, 0]
        edges.append(prev * n + cur)
        used.append(on)
        cur = B.where(on, prev, cur)
    w = B.take_along_axis(B.reshape(D0, (n * n, M)), B.concat(edges, 0), 0)  # (steps * N, M)
    w = B.where(B.concat(used, 0), w, w * 0.0)
    lin = B.sum(B.reshape(w, (n - 1, n, M)), 0)
    return f + (lin - B.stop_gradient(lin))


def predecessors(B: Any, D0: Array) -> Array:
    """pred[l, j]: the node before j on a shortest route l -> j (Floyd-Warshall with path tracking).

    O(N^2 M) memory, where the one-shot argmin_k D[l, k] + D0[k, j] would hold N^3 M (800 MB for
    100 agents x 100 steps) for the same time on small graphs.
    """
    n = B.shape(D0)[0]

    def body(p: Any, carry: tuple[Array, Array]) -> tuple[Array, Array]:
        D, pred = carry
        return relax(B, D, pred, p)

    return B.loop(n, body, (D0, initial_predecessors(B, D0)))[1]


def initial_predecessors(B: Any, D: Array) -> Array:
    """pred[l, j] = l for pair arrays (N, N, M): every route is its direct edge before any pivot."""
    shape = B.shape(D)
    return B.broadcast_to(B.reshape(B.arange(shape[0], like=D), (shape[0], 1, 1)), shape)


def relax(B: Any, D: Array, pred: Array | None, k: Any) -> tuple[Array, Array | None]:
    """One Floyd-Warshall pivot ``k`` on (N, N, M) lengths ``D``; ``pred`` (or None: no tracking)
    takes pred[k, j] where the route through k is strictly shorter."""
    via = B.expand_dims(D[:, k], 1) + B.expand_dims(D[k], 0)
    if pred is not None:
        pred = B.where(via < D, B.broadcast_to(B.expand_dims(pred[k], 0), B.shape(D)), pred)
    return B.minimum(D, via), pred
