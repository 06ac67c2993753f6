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

from typing import Any

import numpy as np

from strelc.lower.smooth import BIG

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


def np_widest(r: np.ndarray, adjacency: np.ndarray) -> np.ndarray:
    """W[..., l, l'] = max over walks l -> l' of the min of r along it (ends included); -BIG if none.

    ``adjacency`` must be symmetric (see :func:`np_symmetric`); ``r`` is (..., N), broadcast
    against the adjacency's batch shape.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import minimum_spanning_tree

    n = r.shape[-1]
    head = np.broadcast_shapes(r.shape[:-1], adjacency.shape[:-2])
    M = int(np.prod(head, dtype=np.int64))
    rf = np.broadcast_to(r, (*head, n)).reshape(M, n)
    af = np.broadcast_to(adjacency, (*head, n, n)).reshape(M, n, n)
    W = np.full((M, n, n), -BIG)
    W.reshape(M, n * n)[:, :: n + 1] = rf
    t, i, j = np.nonzero(np.triu(af, 1))
    if len(t) == 0:
        return W.reshape(*head, n, n)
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
    srt = np.lexsort((-val, tt))  # by step, then value decreasing
    tt, u, v, val = tt[srt], u[srt], v[srt], val[srt]
    cnt = np.bincount(tt, minlength=M)
    kth = np.arange(len(tt)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    # Kruskal on the forest edges, keeping each component as a linked list of its nodes: appending
    # B's list to A's with the merge value on the junction orders the nodes so that W between the
    # nodes at positions i < j is the min of the junction values between them (a Cartesian tree).
    lab = np.broadcast_to(np.arange(n), (M, n)).copy()
    headc, tailc = lab.copy(), lab.copy()
    nxt = np.full((M, n), -1)
    hj = np.full((M, n), -BIG)
    for k in range(int(cnt.max())):
        sel = kth == k
        ts, vk = tt[sel], val[sel]
        la, lb = lab[ts, u[sel]], lab[ts, v[sel]]
        ta = tailc[ts, la]
        nxt[ts, ta] = headc[ts, lb]
        hj[ts, ta] = vk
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
    ar = np.arange(M)
    pos[rt[first], 0] = headc[rt[first], rc[first]]
    for k in range(1, n):
        pos[:, k] = nxt[ar, pos[:, k - 1]]
    hseq = hj[ar[:, None], pos]  # junction after position k
    hs = np.concatenate([np.full((M, 1), BIG), hseq[:, :-1]], 1)  # hs[t, j] = junction before position j
    tri = np.arange(n)[None, :] > np.arange(n)[:, None]
    Ws = np.minimum.accumulate(np.where(tri, hs[:, None, :], BIG), axis=-1)  # i < j: min of hs[i+1..j]
    Ws = np.ascontiguousarray(np.minimum(Ws, np.swapaxes(Ws, -1, -2)))
    Ws.reshape(M, n * n)[:, :: n + 1] = rf[ar[:, None], pos]
    inv = np.empty_like(pos)
    inv[ar[:, None], pos] = np.arange(n)
    idx = (ar[:, None, None] * n + inv[:, :, None]) * n + inv[:, None, :]
    W = Ws.reshape(-1)[idx]
    return W.reshape(*head, n, n)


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
