"""Witness routes: a walk that attains a spatial operator's value, found by a search on the
graph of one step thresholded at that value (a route whose every operand is >= v attains v
when v is the max).  Searches go breadth first (hops) or shortest first (weights), so the
route shown is a shortest one among those that attain the value.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable

import numpy as np

from strelc.lower.bound import Bound

Route = tuple[tuple[int, ...], float]  # agents, length


def _out(adj: np.ndarray, w: np.ndarray | None, i: int) -> list[tuple[int, float]]:
    return [(int(j), 1.0 if w is None else float(w[i, j])) for j in np.flatnonzero(adj[i])]


def admits(bound: Bound, d: float) -> bool:
    return bool(bound.admits(np.float64(d)))


def reach_route(adj: np.ndarray, w: np.ndarray | None, bound: Bound, start: int,
                passes: Callable[[int], bool], ends: Callable[[int], bool]) -> Route | None:
    """A walk from ``start`` with an admissible length whose strict prefix ``passes`` and whose
    endpoint ``ends``; None when there is none.

    Hops search states (agent, hop count) with the count capped where every longer walk is
    alike to the bound, so lower bounds > 0 (walks that go out and back) are found; weights
    (lower bound 0, the only reach the checker allows on them) need the shortest length only.
    """
    if w is None:
        kmin, kmax = bound.hop_range()
        cap = int(kmax) if math.isfinite(kmax) else kmin
        key: Callable[[int, float], tuple[int, float]] = lambda j, d: (j, min(d, cap))  # noqa: E731
    else:
        cap = math.inf  # type: ignore[assignment]
        key = lambda j, d: (j, 0.0)  # noqa: E731
    best: dict[tuple[int, float], float] = {key(start, 0.0): 0.0}
    parent: dict[tuple[int, float], tuple[int, float] | None] = {key(start, 0.0): None}
    heap: list[tuple[float, int, float]] = [(0.0, start, 0.0)]
    while heap:
        d, node, dk = heapq.heappop(heap)
        k = key(node, dk)
        if best.get(k, math.inf) < d:
            continue
        if ends(node) and admits(bound, d):
            return _path(parent, k), d
        if not passes(node):
            continue
        for j, wj in _out(adj, w, node):
            d2 = d + wj
            if w is None and math.isfinite(kmax) and d2 > kmax:
                continue
            if w is not None and not admits(bound, d2) and d2 > bound.hi:
                continue
            k2 = key(j, d2)
            if d2 < best.get(k2, math.inf):
                best[k2] = d2
                parent[k2] = k
                heapq.heappush(heap, (d2, j, d2))
    return None


def _path(parent: dict, k: tuple[int, float]) -> tuple[int, ...]:
    out = []
    cur: tuple[int, float] | None = k
    while cur is not None:
        out.append(cur[0])
        cur = parent[cur]
    return tuple(reversed(out))


def shortest(adj: np.ndarray, w: np.ndarray | None, start: int) -> list[float]:
    """d_S(start, .) over the whole graph (inf where unreachable)."""
    dist = [math.inf] * adj.shape[0]
    dist[start] = 0.0
    heap = [(0.0, start)]
    while heap:
        d, i = heapq.heappop(heap)
        if d > dist[i]:
            continue
        for j, wj in _out(adj, w, i):
            if d + wj < dist[j]:
                dist[j] = d + wj
                heapq.heappush(heap, (d + wj, j))
    return dist


def escape_route(adj: np.ndarray, w: np.ndarray | None, bound: Bound, start: int,
                 passes: Callable[[int], bool]) -> tuple[tuple[int, ...], float] | None:
    """A walk from ``start`` through agents that all ``pass`` (both ends included) to an agent whose
    shortest distance d_S from ``start`` is admissible; returns the route and that d_S."""
    if not passes(start):
        return None
    dist = shortest(adj, w, start)
    parent: dict[int, int | None] = {start: None}
    frontier = [start]
    while frontier:
        nxt = []
        for i in frontier:
            if admits(bound, dist[i]):
                route = [i]
                while parent[route[-1]] is not None:
                    route.append(parent[route[-1]])  # type: ignore[arg-type]
                return tuple(reversed(route)), dist[i]
            for j, _ in _out(adj, w, i):
                if j not in parent and passes(j):
                    parent[j] = i
                    nxt.append(j)
        frontier = nxt
    return None
