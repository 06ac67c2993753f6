"""NumPy/SciPy fast paths of the spatial kernels for large sparse graphs (same values as spatial.py).

They are forms of the tables in spatial.py that apply where ``B.host_arrays`` (NumPy's own
backend); tests/test_forms.py compares them with the definition.

* :func:`np_sweep_blocks` is the capped sorted-pivot sweep of ``spatial._sweep_blocks`` with
  each pivot's block gathered at its exact size per time step (``nonzero`` plus a segmented
  cross product) instead of padded to the largest step, and only the pairs whose candidate is
  <= cap and strictly shorter are written: the same additions in the same order, so every
  length <= cap and every bottleneck has the same bits (lengths > cap may stay larger: the
  bound cannot tell them apart).
* :func:`np_widest` is the widest-path (max-min) matrix W of an undirected graph by a maximum
  spanning forest (SciPy, one call for all steps) and Kruskal merging of its edges, vectorised
  over steps: the bottleneck of a maximum spanning tree's path is the max-min over all routes,
  and W only ever holds values of rho, so it equals the Floyd-Warshall closure exactly.
* :func:`np_shortest` is d_S by SciPy's Floyd-Warshall (the generic closure's sums), for the one
  place that needs exact distances beyond every finite end of a bound (counting escape with
  ``hi = inf``: d_S at the best target).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, NamedTuple

import numpy as np

from strelc.lower.smooth import BIG, HALF

Array = Any


def _cross(X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All (t, i, j) with X[t, i] and Y[t, j], grouped by t then i: a segmented cross product."""
    ti, ii = np.nonzero(X)
    tj, jj = np.nonzero(Y)
    cy = np.bincount(tj, minlength=X.shape[0])
    ystart = np.cumsum(cy) - cy
    reps = cy[ti]
    total = int(reps.sum())
    if total == 0:
        e = np.zeros(0, dtype=np.intp)
        return e, e, e
    xi = np.repeat(np.arange(len(ti)), reps)
    starts = np.cumsum(reps) - reps
    off = np.arange(total) - np.repeat(starts, reps)
    t = ti[xi]
    return t, ii[xi], jj[ystart[t] + off]


def _cross_upper(X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All (t, i, j) with X[t, i] and X[t, j] and i <= j (in the order of ``nonzero``)."""
    ti, ii = np.nonzero(X)
    c = np.bincount(ti, minlength=X.shape[0])
    q = np.arange(len(ti)) - (np.cumsum(c) - c)[ti]
    reps = c[ti] - q
    total = int(reps.sum())
    xi = np.repeat(np.arange(len(ti)), reps)
    yi = xi + (np.arange(total) - np.repeat(np.cumsum(reps) - reps, reps))
    return ti[xi], ii[xi], ii[yi]


def np_sweep_blocks(D0: np.ndarray, order: np.ndarray, vals: np.ndarray, r1: np.ndarray, Bt: np.ndarray | None,
                    admits: Any, cap: float) -> tuple[np.ndarray | None, np.ndarray]:
    """``spatial._sweep_blocks`` on ndarrays: (Bt, D), D exact where <= cap and > cap elsewhere.

    A bottleneck only changes where the length strictly improves: an admissible length met
    again at a later pivot was already credited with a larger pivot value.
    """
    shape = D0.shape
    n = shape[-1]
    M = int(np.prod(shape[:-2], dtype=np.int64))
    Df = np.array(D0, dtype=np.float64, order="C").reshape(M * n * n)
    Bf = None if Bt is None else np.array(np.broadcast_to(Bt, shape), dtype=np.float64, order="C").reshape(M * n * n)
    order_f = np.broadcast_to(order, shape[:-1]).reshape(M, n)
    vals_f = np.broadcast_to(vals, shape[:-1]).reshape(M, n)
    r1_f = np.broadcast_to(r1, shape[:-1]).reshape(M, n)
    D = Df.reshape(M, n, n)
    ar = np.arange(M)
    # Symmetric lengths stay symmetric bit for bit (D[i,p] + D[p,j] = D[j,p] + D[p,i]): then the
    # pivot's column is its row and only pairs i <= j need computing.
    sym = bool(np.array_equal(D, np.swapaxes(D, -1, -2)))
    r1v = r1_f.ravel()
    for m in range(n):
        p = order_f[:, m]
        rowp = D[ar, p]
        if sym:
            t, i, j = _cross_upper(rowp <= cap)
            colv = rowp.ravel()
        else:
            colp = D[ar, :, p]
            t, i, j = _cross(colp <= cap, rowp <= cap)
            colv = colp.ravel()
        if len(t) == 0:
            continue
        tn = t * n
        cand = colv[tn + i] + rowp.ravel()[tn + j]
        keep = np.flatnonzero(cand <= cap)  # a longer candidate changes nothing the bound can see
        flat = (tn[keep] + i[keep]) * n + j[keep]
        better = np.flatnonzero(cand[keep] < Df[flat])
        if len(better) == 0:
            continue
        keep = keep[better]
        sub, flat, tk, ik, jk = cand[keep], flat[better], tn[keep], i[keep], j[keep]
        src = ik
        if sym:
            flat = np.concatenate([flat, (tk + jk) * n + ik])
            sub = np.concatenate([sub, sub])
            src = np.concatenate([ik, jk])
            tk = np.concatenate([tk, tk])
        Df[flat] = sub
        if Bf is not None:
            bott = np.minimum(r1v[tk + src], vals_f[:, m][tk // n])
            oldb = Bf[flat]
            Bf[flat] = np.maximum(oldb, np.where(admits(sub), bott, oldb))
    return (None if Bf is None else Bf.reshape(shape)), Df.reshape(shape)


def np_symmetric(adjacency: np.ndarray) -> bool:
    """Is every step's graph undirected (the spanning-forest method needs it)?"""
    a = np.asarray(adjacency, dtype=bool)
    return bool(np.array_equal(a, np.swapaxes(a, -1, -2)))


class Chain(NamedTuple):
    """Every step's nodes in one sequence whose junctions give the widest-path values: W between the
    nodes at positions i < j is min(junction[i+1..j]) (-BIG across components), W[l, l] = r(l).

    ``pos`` (M, N): the node at each position; ``inv``: the position of each node; ``junction``
    (M, N): the value between positions j - 1 and j (+BIG at j = 0); ``linked`` (M, N): positions
    j - 1 and j are in one component (told apart from the values, which may be -inf); ``r`` (M, N):
    the node values; ``head``: the batch shape the M steps flatten; ``jnode`` (M, N): the node whose
    value each junction is (an end of the forest edge merged there; -1 at j = 0 and between
    components), the witness a gradient of W flows to.
    """

    pos: np.ndarray
    inv: np.ndarray
    junction: np.ndarray
    linked: np.ndarray
    r: np.ndarray
    head: tuple[int, ...]
    jnode: np.ndarray


def np_chain(r: np.ndarray, adjacency: np.ndarray) -> Chain:
    """The :class:`Chain` of an undirected graph (see :func:`np_symmetric`) by a maximum spanning
    forest (SciPy, one call for all steps) and Kruskal merging of its edges, vectorised over steps.

    The bottleneck of a maximum spanning tree's path is the max-min over all routes, and Kruskal
    merging that appends one component's node list to the other's, with the merge value on the
    junction, orders the nodes so that W between two of them is the least junction between their
    positions (a Cartesian tree).  ``r`` is (..., N), broadcast against the adjacency's batch shape.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import minimum_spanning_tree

    n = r.shape[-1]
    head = np.broadcast_shapes(r.shape[:-1], adjacency.shape[:-2])
    M = int(np.prod(head, dtype=np.int64))
    rf = np.broadcast_to(r, (*head, n)).reshape(M, n)
    af = np.broadcast_to(adjacency, (*head, n, n)).reshape(M, n, n)
    ar = np.arange(M)
    t, i, j = np.nonzero(af)
    up = i < j  # each undirected edge once
    t, i, j = t[up], i[up], j[up]
    lab = np.broadcast_to(np.arange(n), (M, n)).copy()
    headc, tailc = lab.copy(), lab.copy()
    nxt = np.full((M, n), -1)
    hj = np.full((M, n), -BIG)
    hn = np.full((M, n), -1)
    merged = np.zeros((M, n), dtype=bool)
    if len(t):
        _, rank = np.unique(rf, return_inverse=True)
        rank = rank.reshape(M, n)
        erank = np.minimum(rank[t, i], rank[t, j])
        # A maximum spanning forest of the edge values min(r_i, r_j), via integer ranks (no rounding, > 0).
        key = (int(rank.max()) + 1 - erank).astype(np.float64)
        g = coo_matrix((key, (t * n + i, t * n + j)), shape=(M * n, M * n)).tocsr()
        tree = minimum_spanning_tree(g).tocoo()
        u, v = tree.row.astype(np.intp), tree.col.astype(np.intp)
        tt, u, v = u // n, u % n, v % n
        val = np.minimum(rf[tt, u], rf[tt, v])
        low = np.where(rf[tt, u] <= rf[tt, v], u, v)
        srt = np.lexsort((-val, tt))  # by step, then value decreasing
        tt, u, v, val, low = tt[srt], u[srt], v[srt], val[srt], low[srt]
        cnt = np.bincount(tt, minlength=M)
        kth = np.arange(len(tt)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        rnd = np.argsort(kth, kind="stable")  # round k merges the k-th edge of every step: one slice each
        tt, u, v, val, low = tt[rnd], u[rnd], v[rnd], val[rnd], low[rnd]
        ends = np.cumsum(np.bincount(kth))
        # Kruskal on the forest edges, each component a linked list of its nodes: B's list is appended
        # to A's with the merge value on the junction.
        for k in range(len(ends)):
            sel = slice(ends[k - 1] if k else 0, ends[k])
            ts, vk = tt[sel], val[sel]
            la, lb = lab[ts, u[sel]], lab[ts, v[sel]]
            ta = tailc[ts, la]
            nxt[ts, ta] = headc[ts, lb]
            hj[ts, ta] = vk
            hn[ts, ta] = low[sel]
            merged[ts, ta] = True
            tailc[ts, la] = tailc[ts, lb]
            L = lab[ts]
            lab[ts] = np.where(L == lb[:, None], la[:, None], L)
    # Chain the components of each step (junction -BIG: not connected).
    rt, rc = np.nonzero(lab == np.arange(n))
    same_t = rt[1:] == rt[:-1]
    ta = tailc[rt[:-1][same_t], rc[:-1][same_t]]
    nxt[rt[:-1][same_t], ta] = headc[rt[1:][same_t], rc[1:][same_t]]
    first = np.ones(len(rt), dtype=bool)
    first[1:] = ~same_t
    pos = np.empty((M, n), dtype=np.intp)
    pos[rt[first], 0] = headc[rt[first], rc[first]]
    for k in range(1, n):
        pos[:, k] = nxt[ar, pos[:, k - 1]]
    hseq = hj[ar[:, None], pos]  # junction after position k
    junction = np.concatenate([np.full((M, 1), BIG), hseq[:, :-1]], 1)
    jnode = np.concatenate([np.full((M, 1), -1), hn[ar[:, None], pos][:, :-1]], 1)
    linked = np.concatenate([np.zeros((M, 1), dtype=bool), merged[ar[:, None], pos][:, :-1]], 1)
    inv = np.empty_like(pos)
    inv[ar[:, None], pos] = np.arange(n)
    return Chain(pos, inv, junction, linked, rf, tuple(head), jnode)


def np_widest(r: np.ndarray, adjacency: np.ndarray) -> np.ndarray:
    """W[..., l, l'] = max over walks l -> l' of the min of r along it (ends included); -BIG if none.

    ``adjacency`` must be symmetric (see :func:`np_symmetric`); ``r`` is (..., N), broadcast
    against the adjacency's batch shape.  Read off the :class:`Chain`: W only ever holds values of
    r, so it equals the Floyd-Warshall closure exactly.
    """
    c = np_chain(r, adjacency)
    M, n = c.pos.shape
    ar = np.arange(M)
    tri = np.arange(n)[None, :] > np.arange(n)[:, None]
    Ws = np.minimum.accumulate(np.where(tri, c.junction[:, None, :], BIG), axis=-1)  # i < j: min of junction[i+1..j]
    Ws = np.ascontiguousarray(np.minimum(Ws, np.swapaxes(Ws, -1, -2)))
    Ws.reshape(M, n * n)[:, :: n + 1] = c.r[ar[:, None], c.pos]
    idx = (ar[:, None, None] * n + c.inv[:, :, None]) * n + c.inv[:, None, :]
    W = Ws.reshape(-1)[idx]
    return W.reshape(*c.head, n, n)


def np_escape_far(c: Chain, near: np.ndarray, zero_admitted: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact escape with no upper end, from the :class:`Chain`, without the pair matrix W: (value,
    admissible flag, witness: the node whose value it is, -1 where none is admissible) per (step,
    node), (M, N).

    The admissible targets of l are the nodes of its component outside its *near set* (the nodes
    the bound's lower end refuses), and l itself where ``zero_admitted``.  Along the chain, W(l, .)
    only falls moving away from l's position, so the best admissible target on each side is the
    first one met: a scan of at most |near set| + 1 positions each way (the near sets of sparse
    graphs are small).  ``near``: sorted flat indices (t * N + l) * N + x of the near pairs.
    """
    M, n = c.pos.shape
    if zero_admitted:  # W(l, l) = r(l) is the largest value of the row
        return c.r.copy(), np.ones((M, n), dtype=bool), np.broadcast_to(np.arange(n), (M, n)).copy()
    pos = c.pos.ravel()
    junction = c.junction.ravel()
    jnode = c.jnode.ravel()
    linked = c.linked.ravel()
    row = np.arange(M * n) // n * n  # the flat index of each position's step start
    best = np.full(M * n, -np.inf)  # read only where found
    found = np.zeros(M * n, dtype=bool)
    bestn = np.full(M * n, -1)
    for step in (1, -1):
        at = np.arange(M * n)  # the live scans, by their start position (flat), compacted as they end
        src = pos * n + row * n  # (t * N + l) * N: the start's row in the flat pair index
        w = np.full(M * n, BIG)
        wn = np.full(M * n, -1)
        j = at % n
        while len(at):
            j = j + step
            inside = (j >= 0) & (j < n)
            at, j, src, w, wn = at[inside], j[inside], src[inside], w[inside], wn[inside]
            # the junction crossed between positions j - step and j
            crossed = row[at] + (j if step > 0 else j + 1)
            lower = (junction[crossed] < w) | (wn < 0)
            w = np.where(lower, junction[crossed], w)
            wn = np.where(lower, jnode[crossed], wn)
            conn = linked[crossed]
            at, j, src, w, wn = at[conn], j[conn], src[conn], w[conn], wn[conn]
            key = src + pos[row[at] + j]
            k = np.minimum(np.searchsorted(near, key), max(len(near) - 1, 0))
            is_near = near[k] == key if len(near) else np.zeros(len(key), dtype=bool)
            hit = ~is_near
            ah = at[hit]
            better = ~found[ah] | (w[hit] > best[ah])
            best[ah[better]] = w[hit][better]
            bestn[ah[better]] = wn[hit][better]
            found[ah] = True
            at, j, src, w, wn = at[is_near], j[is_near], src[is_near], w[is_near], wn[is_near]
    value = np.empty((M, n))
    ok = np.empty((M, n), dtype=bool)
    witness = np.empty((M, n), dtype=np.intp)
    rows = np.arange(M)[:, None]
    value[rows, c.pos] = best.reshape(M, n)
    ok[rows, c.pos] = found.reshape(M, n)
    witness[rows, c.pos] = bestn.reshape(M, n)
    return value, ok, witness


def np_shortest(D0: np.ndarray) -> np.ndarray:
    """All-pairs shortest route lengths d_S (diagonal 0, BIG where unreachable): SciPy's Floyd-Warshall per step.

    It relaxes pivots 0..N-1 in place, which is ``spatial.shortest_paths`` in C: the same sums, the
    same bits.  Zero-length edges stay edges (explicit zeros of the sparse input).
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import floyd_warshall

    shape = D0.shape
    n = shape[-1]
    flat = D0.reshape(-1, n, n)
    out = np.empty(flat.shape, dtype=np.float64)
    edge = (flat < BIG / 2) & ~np.eye(n, dtype=bool)
    for k in range(flat.shape[0]):
        i, j = np.nonzero(edge[k])
        d = floyd_warshall(csr_matrix((flat[k][i, j], (i, j)), shape=(n, n)), directed=True)
        out[k] = np.where(np.isinf(d), BIG, d)
    return out.reshape(shape)


def np_capped_closure(D0: np.ndarray, cap: float, zero_diag: bool = False) -> np.ndarray:
    """Shortest non-empty route lengths, exact wherever <= cap (> cap elsewhere): the capped sweep, pivots 0..N-1.

    ``zero_diag``: start from lengths 0 on the diagonal (then the result is d_S).
    """
    n = D0.shape[-1]
    if zero_diag:
        D0 = np.array(D0, dtype=np.float64, order="C")
        D0.reshape(-1, n * n)[:, :: n + 1] = 0.0
    order = np.broadcast_to(np.arange(n), D0.shape[:-1])
    _, D = np_sweep_blocks(D0, order, order, order, None, None, cap)
    return D


def np_reach_capped(r1: np.ndarray | None, D0: np.ndarray, bound: Any) -> tuple[np.ndarray, np.ndarray]:
    """(Bt, D) of the batch-first reach forms for a lower bound 0 and a finite upper bound, in few passes.

    The generic code's steps (sorted sweep, or the closure for ``r1=None``; +BIG on the diagonal
    when the empty route is admissible; d_S with diagonal 0), with the diagonal written in place.
    """
    n = D0.shape[-1]
    cap = max(float(bound.hi), 0.0)
    if r1 is None:
        D = np_capped_closure(D0, cap)
        Bt = np.where(bound.admits(D), BIG, -BIG)
    else:
        order = np.argsort(-r1, axis=-1, kind="stable")  # = NumpyBackend.argsort(descending=True)
        vals = np.take_along_axis(r1, order, -1)
        Bt0 = np.where(bound.admits(D0), r1[..., :, None], -BIG)
        swept, D = np_sweep_blocks(D0, order, vals, r1, Bt0, bound.admits, cap)
        assert swept is not None
        Bt = swept
    if bound.zero_ok:
        Bt.reshape(-1, n * n)[:, :: n + 1] = BIG
    D.reshape(-1, n * n)[:, :: n + 1] = 0.0
    return Bt, D


# ----------------------------------------------------------------------------------------------
# the capped sweep on the pairs within the cap only (no (N, N) work per pivot)


class Ball(NamedTuple):
    """The pairs (t, i, j) with d_S(i, j) <= cap (a superset: a margin of 1e-9 relative covers any
    summation order), diagonal included, as sorted flat keys (t * N + i) * N + j; ``start``: the first
    key of each row (t, i), M * N + 1 entries (every row holds at least its diagonal); ``mirror``: the
    index of (t, j, i) for each key; ``at``: the index of each flat pair among the keys (-1 if none),
    int32, the one (M, N, N) array (a quarter of the lengths' bytes); ``M``, ``N``."""

    keys: np.ndarray
    start: np.ndarray
    mirror: np.ndarray
    at: np.ndarray
    M: int
    N: int


def np_ball(D0: np.ndarray, cap: float) -> Ball | None:
    """The :class:`Ball` of symmetric edge lengths ``D0`` (..., N, N) (BIG: no edge) by SciPy's
    Dijkstra with a distance limit, one call per step; None where the lengths are not symmetric."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    n = D0.shape[-1]
    flat = D0.reshape(-1, n, n)
    M = flat.shape[0]
    t, i, j = np.nonzero(flat < BIG / 2)
    w = flat[t, i, j]
    mk = (t * n + j) * n + i
    order = np.argsort(mk, kind="stable")
    if not np.array_equal(mk[order], (t * n + i) * n + j) or not np.array_equal(w[order], w):
        return None  # directed (or asymmetric weights): the dense sweep handles it
    limit = cap * (1.0 + 1e-9) + 1e-290  # also past a few zero-length edges (1e-300 each, below)
    ends = np.searchsorted(t, np.arange(M + 1))
    keys = []
    for s in range(M):
        a, b = ends[s], ends[s + 1]
        g = csr_matrix((w[a:b], (i[a:b], j[a:b])), shape=(n, n))
        g.data[g.data == 0.0] = 1e-300  # an explicit zero-length edge stays an edge
        d = dijkstra(g, directed=True, limit=limit)
        keys.append(np.flatnonzero(d <= limit) + s * n * n)
    k = np.concatenate(keys)
    start = np.searchsorted(k, np.arange(M * n + 1) * n)
    tt, rest = np.divmod(k, n * n)
    ii, jj = np.divmod(rest, n)
    at = np.full(M * n * n, -1, dtype=np.int32 if len(k) < 2**31 else np.int64)
    at[k] = np.arange(len(k))
    mirror = at[(tt * n + jj) * n + ii].astype(np.intp)
    return Ball(k, start, mirror, at, M, n)


def _segments(start: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(index of every entry of the given rows, the position of its row in ``rows``): a segmented arange."""
    a, b = start[rows], start[rows + 1]
    cnt = b - a
    owner = np.repeat(np.arange(len(rows)), cnt)
    idx = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt) + a[owner]
    return idx, owner


def np_sweep_ball(ball: Ball, D0v: np.ndarray, order: np.ndarray, vals: np.ndarray, r1: np.ndarray,
                  Bt0: np.ndarray | None, admits: Any, cap: float) -> tuple[np.ndarray | None, np.ndarray]:
    """:func:`np_sweep_blocks` (symmetric lengths) on the ball pairs only: (Bt, D) per key of ``ball``.

    A pair whose length is <= cap at some pivot is in the ball, so each pivot reads only its own
    ball row (instead of a full row of every step) and writes only ball pairs: the same additions
    in the same order, the same bits as the dense sweep on every pair it holds.
    ``D0v``, ``Bt0``: the starting lengths and bottlenecks per key (None: lengths only); ``order``,
    ``vals``, ``r1`` (M, N).
    """
    keys, start, mirror, at, M, n = ball
    Dv = np.array(D0v, dtype=np.float64)
    Bv = None if Bt0 is None else np.array(Bt0, dtype=np.float64)
    row_t = np.arange(M)
    r1v = np.broadcast_to(r1, (M, n)).reshape(-1)
    vals_f = np.broadcast_to(vals, (M, n))
    order_f = np.broadcast_to(order, (M, n))
    for m in range(n):
        p = order_f[:, m]
        idx, owner = _segments(start, row_t * n + p)
        near = Dv[idx] <= cap
        idx, owner = idx[near], owner[near]
        if len(idx) == 0:
            continue
        jcol = keys[idx] % n
        # pairs (a, b), a <= b, of the pivot's near entries in one step
        c = np.bincount(owner, minlength=M)
        first = np.cumsum(c) - c
        q = np.arange(len(idx)) - first[owner]
        reps = c[owner] - q
        xa = np.repeat(np.arange(len(idx)), reps)
        xb = xa + (np.arange(int(reps.sum())) - np.repeat(np.cumsum(reps) - reps, reps))
        cand = Dv[idx[xa]] + Dv[idx[xb]]
        keep = cand <= cap
        xa, xb, cand = xa[keep], xb[keep], cand[keep]
        ts = owner[xa]
        ia, jb = jcol[xa], jcol[xb]
        pos = at[(ts * n + ia) * n + jb]  # >= 0: a pair this short is in the ball
        better = cand < Dv[pos]
        if not better.any():
            continue
        pos, sub, ts, ia, jb = pos[better], cand[better], ts[better], ia[better], jb[better]
        pos2 = np.concatenate([pos, mirror[pos]])
        sub2 = np.concatenate([sub, sub])
        src = np.concatenate([ia, jb])
        ts2 = np.concatenate([ts, ts])
        Dv[pos2] = sub2
        if Bv is not None:
            bott = np.minimum(r1v[ts2 * n + src], vals_f[ts2, m])
            oldb = Bv[pos2]
            Bv[pos2] = np.maximum(oldb, np.where(admits(sub2), bott, oldb))
    return Bv, Dv


def np_ball_diagonal(ball: Ball) -> np.ndarray:
    """Which keys of ``ball`` are (t, i, i)."""
    rest = ball.keys % (ball.N * ball.N)
    return rest // ball.N == rest % ball.N


def np_ball_rows(ball: Ball, x: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row (t, i): (max of ``x`` over its keys where ``mask``, -BIG where none; whether any), (M, N)."""
    filled = np.where(mask, x, -BIG)
    top = np.maximum.reduceat(filled, ball.start[:-1])
    anyok = np.logical_or.reduceat(mask, ball.start[:-1])
    return top.reshape(ball.M, ball.N), anyok.reshape(ball.M, ball.N)


# ----------------------------------------------------------------------------------------------
# the structure of the ball reach, for the differentiable backends (spatial._reach_ball)

class BallOverflow(ValueError):
    """A row of the ball reach needs more slots than ``Params.ball`` gives: never a truncated value."""


_NEED = re.compile(r"ball capacity \d+ is too small.*?compile with ball=(\d+) or more")
_NEEDS: list[list[int]] = []  # the open :func:`ball_needs` recorders


def ball_overflow_need(e: BaseException) -> int | None:
    """The capacity a :class:`BallOverflow` asks for, also when jax re-raised it from its host callback as
    its own runtime error (the message kept, the type lost); None for any other error."""
    m = _NEED.search(str(e)) if isinstance(e, BallOverflow) or type(e).__name__ == "JaxRuntimeError" else None
    return None if m is None else int(m.group(1))


@contextmanager
def ball_needs() -> Iterator[list[int]]:
    """Record the largest ball each ball reach computed inside the block needs (a list of ints): what a
    capacity is sized by."""
    got: list[int] = []
    _NEEDS.append(got)
    try:
        yield got
    finally:
        _NEEDS.remove(got)


#: ``piv`` codes of :func:`np_reach_ball`: the empty route (bottleneck +BIG), no admissible route.
EMPTY_ROUTE = -1
NO_ROUTE = -2


def np_reach_ball(r1: np.ndarray | None, D0: np.ndarray, bound: Any, capacity: int | None,
                  counting: bool, routes: bool = False) -> tuple[np.ndarray, ...]:
    """The integer structure of a reach on the pairs within the cap, K slots per (..., l):
    (tgt, piv[, dist[, pred, pslot]]).

    ``tgt[..., l, k]``: the k-th agent within the cap of l (agents in index order, l itself
    included; padding slots hold l); ``piv``: the agent whose rho1 bounds the best admissible
    route l -> tgt (l itself for a direct edge), :data:`EMPTY_ROUTE` for the empty route (zero_ok),
    :data:`NO_ROUTE` where none is admissible or the slot is padding; ``dist`` (``counting``):
    d_S(l, tgt), 0 on the diagonal; ``routes``: ``pred``, the agent before tgt on one shortest
    route l -> tgt (SciPy's Dijkstra; l on the diagonal and in padding), and ``pslot``, its slot in
    the row (the diagonal's slot there), which walk that route back.

    The pivots come from the capped sorted-pivot sweep on the ball pairs (:func:`np_sweep_ball`;
    :func:`np_sweep_blocks` on every pair for asymmetric lengths) with each pair's bottleneck
    replaced by the rank of the pivot that first admits it, so ``piv`` is the pivot of the dense
    sweep (``reach_dense._sorted_sweep``): values and gradients taken from rho1 and rho2 at these
    indices are the dense form's.  ``r1`` (..., N) or None (somewhere);
    ``D0`` (..., N, N), BIG where there is no edge.  K = ``capacity`` (an error when some row needs
    more), or the largest row where None.
    """
    dtype = np.asarray(D0).dtype
    D0 = np.asarray(D0, dtype=np.float64)
    n = D0.shape[-1]
    head = np.broadcast_shapes(D0.shape[:-2], () if r1 is None else np.shape(r1)[:-1])
    M = int(np.prod(head, dtype=np.int64))
    flat = np.broadcast_to(D0, (*head, n, n)).reshape(M, n, n)
    cap = max(float(bound.hi), 0.0)
    ball = np_ball(flat, cap)
    order = np.broadcast_to(np.arange(n), (M, n))
    if r1 is not None:
        order = np.argsort(-np.broadcast_to(r1, (*head, n)).reshape(M, n), axis=-1, kind="stable")
    # the "bottleneck" of a pair: +1 for a direct edge, -m for the m-th pivot, -BIG for none
    ranks = np.broadcast_to(-np.arange(n, dtype=np.float64), (M, n))
    big = np.full((M, n), BIG)
    if ball is not None:
        keys, start = ball.keys, ball.start
        D0v = flat.reshape(-1)[keys]
        Bt0 = None if r1 is None else np.where(bound.admits(D0v), 1.0, -BIG)
        Bv, Dv = np_sweep_ball(ball, D0v, order, ranks, big, Bt0, bound.admits, cap)
    else:  # directed lengths: the sweep on every pair, then the pairs within the cap
        Bt0 = None if r1 is None else np.where(bound.admits(flat), 1.0, -BIG)
        Bf, Df = np_sweep_blocks(flat, order, ranks, big, Bt0, bound.admits, cap)
        near = Df <= cap * (1.0 + 1e-9)
        near.reshape(M, n * n)[:, :: n + 1] = True
        keys = np.flatnonzero(near)
        start = np.searchsorted(keys, np.arange(M * n + 1) * n)
        Dv = Df.reshape(-1)[keys]
        Bv = None if Bf is None else Bf.reshape(-1)[keys]
    row = keys // n  # t * N + l
    t, l, j = row // n, row % n, keys % n
    if Bv is None:  # somewhere: admissible iff the shortest route is
        piv = np.where(bound.admits(Dv), l, NO_ROUTE)
    else:
        m = np.clip(-Bv, 0, n - 1).astype(np.intp)
        piv = np.where(Bv > 0.5, l, np.where(Bv > -HALF, order[t, m], NO_ROUTE))
    diag = l == j
    if bound.zero_ok:
        piv = np.where(diag, EMPTY_ROUTE, piv)
    count = np.diff(start)
    need = int(count.max()) if len(count) else 1
    K = need if capacity is None else int(capacity)
    for got in _NEEDS:
        got.append(need)
    if need > K:
        worst = int(np.argmax(count))
        raise BallOverflow(f"ball capacity {K} is too small: agent {worst % n} has {need} agents within the "
                           f"reach's bound {cap:g} (at flat step {worst // n}); compile with ball={need} or more")
    slot = np.arange(len(keys)) - start[row]
    at = row * K + slot
    tgt = np.broadcast_to(np.arange(n, dtype=np.int32)[:, None], (M, n, K)).copy().reshape(-1)
    tgt[at] = j
    pv = np.full(M * n * K, NO_ROUTE, dtype=np.int32)
    pv[at] = piv
    out = [tgt.reshape(*head, n, K), pv.reshape(*head, n, K)]
    if counting:
        d = np.full(M * n * K, BIG)
        d[at] = np.where(diag, 0.0, Dv)
        out.append(d.astype(dtype).reshape(*head, n, K))
    if routes:
        pred = np.where(diag, l, _predecessors(flat, cap)[t, l, j])
        pred = np.where(pred < 0, l, pred)  # not found within the cap (rounding at its edge): no edge to credit
        pk = row * n + pred
        where = np.minimum(np.searchsorted(keys, pk), len(keys) - 1)
        rows = np.arange(M * n)
        dslot = np.searchsorted(keys, rows * n + rows % n) - start[:-1]  # the diagonal's slot (every row holds it)
        ps = np.where(keys[where] == pk, where - start[row], dslot[row])
        pr = np.broadcast_to(np.arange(n, dtype=np.int32)[:, None], (M, n, K)).copy().reshape(-1)
        pr[at] = pred
        pz = np.broadcast_to(dslot.astype(np.int32)[:, None], (M * n, K)).copy().reshape(-1)
        pz[at] = ps
        out += [pr.reshape(*head, n, K), pz.reshape(*head, n, K)]
    return tuple(out)


def _predecessors(flat: np.ndarray, cap: float) -> np.ndarray:
    """P[t, l, j]: the agent before j on one shortest route l -> j within the cap (-9999: none), SciPy's
    Dijkstra per step (zero-length edges kept as edges)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    M, n, _ = flat.shape
    out = np.empty((M, n, n), dtype=np.int32)
    off = ~np.eye(n, dtype=bool)
    for s in range(M):
        i, j = np.nonzero((flat[s] < BIG / 2) & off)
        g = csr_matrix((np.where(flat[s][i, j] == 0.0, 1e-300, flat[s][i, j]), (i, j)), shape=(n, n))
        _, P = dijkstra(g, directed=True, limit=cap * (1.0 + 1e-9) + 1e-290, return_predecessors=True)
        out[s] = P
    return out


def np_ball_capacity(D0: np.ndarray, cap: float) -> int:
    """The most agents within ``cap`` of one agent at one step (itself included): the smallest
    ``ball`` capacity :func:`np_reach_ball` accepts for these lengths (BIG: no edge)."""
    n = D0.shape[-1]
    flat = D0.reshape(-1, n, n)
    ball = np_ball(flat, cap)
    if ball is None:
        D = np_capped_closure(flat, cap, zero_diag=True)
        return int((D <= cap * (1.0 + 1e-9)).sum(-1).max())
    return int(np.diff(ball.start).max())



def np_widest_witness(r: np.ndarray, adjacency: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(W, its witness) of any graph, (M, N, N): the max-min Floyd-Warshall closure of
    ``spatial.widest_paths`` with, per pair, the node whose value W is.  N^3 work per step: the
    host fallback of the witness escape for directed graphs (undirected ones take the chain)."""
    n = r.shape[-1]
    head = np.broadcast_shapes(r.shape[:-1], adjacency.shape[:-2])
    M = int(np.prod(head, dtype=np.int64))
    rf = np.broadcast_to(r, (*head, n)).reshape(M, n)
    af = np.broadcast_to(adjacency, (*head, n, n)).reshape(M, n, n)
    ri, rj = rf[:, :, None], rf[:, None, :]
    idx = np.arange(n)
    W = np.where(af, np.minimum(ri, rj), -BIG)
    Wn = np.where(ri <= rj, idx[None, :, None], idx[None, None, :]) + np.zeros((M, 1, 1), dtype=np.intp)
    W[:, idx, idx] = rf
    Wn[:, idx, idx] = idx
    for p in range(n):
        a, b = W[:, :, p][:, :, None], W[:, p, :][:, None, :]
        cand = np.minimum(a, b)
        cn = np.where(a <= b, Wn[:, :, p][:, :, None], Wn[:, p, :][:, None, :])
        up = cand > W
        W, Wn = np.where(up, cand, W), np.where(up, cn, Wn)
    return W.reshape(*head, n, n), Wn.reshape(*head, n, n)
