"""Kernels against hand-worked values and a brute-force walk enumerator (the canonical definitions)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from strelc.backends.numpy import NumpyBackend
from strelc.diagnostics import UnsupportedError
from strelc.lower import kernels as K
from strelc.lower.config import Params
from strelc.lower.kernels import Bound

B = NumpyBackend()
ROBUST = Params(empty="finite")  # these kernel tests pin the finite E; the definition's -inf: tests/test_empty_sets.py
INF = math.inf


def path_graph(n: int, weights: list[float] | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """An undirected path 0 - 1 - ... - n-1 at one time step: (1, n, n) adjacency and weights."""
    A = np.zeros((1, n, n), bool)
    W = np.zeros((1, n, n))
    for i in range(n - 1):
        A[0, i, i + 1] = A[0, i + 1, i] = True
        if weights is not None:
            W[0, i, i + 1] = W[0, i + 1, i] = weights[i]
    return A, (W if weights is not None else None)


# ----------------------------------------------------------------------------------------------
# brute force: enumerate walks from l (the canonical definitions, route by route)


def walks(A: np.ndarray, l: int, max_edges: int):
    """Every walk from l with at most ``max_edges`` edges, as a node tuple."""
    frontier = [(l,)]
    for _ in range(max_edges + 1):
        nxt = []
        for w in frontier:
            yield w
            nxt.extend((*w, j) for j in np.flatnonzero(A[w[-1]]))
        frontier = nxt


def lengths(w: tuple[int, ...], W: np.ndarray | None) -> list[float]:
    out = [0.0]
    for a, b in itertools.pairwise(w):
        out.append(out[-1] + (1.0 if W is None else W[a, b]))
    return out


def dist_brute(A: np.ndarray, W: np.ndarray | None) -> np.ndarray:
    n = len(A)
    D = np.full((n, n), np.inf)
    for l in range(n):
        for w in walks(A, l, n - 1):
            D[l, w[-1]] = min(D[l, w[-1]], lengths(w, W)[-1])
    return D


def in_bound(d: float, b: Bound) -> bool:
    lo_ok = d > b.lo if b.lo_open else d >= b.lo
    hi_ok = d < b.hi if b.hi_open else d <= b.hi
    return lo_ok and hi_ok


def reach_pairs_brute(r1, r2, A, W, b: Bound, max_edges: int) -> np.ndarray:
    """pair[l, l'] = best value of an admissible route l -> l' (nan when none)."""
    n = len(A)
    pair = np.full((n, n), np.nan)
    for l in range(n):
        for w in walks(A, l, max_edges):
            d = lengths(w, W)
            i = len(w) - 1
            if in_bound(d[i], b):
                v = min([r2[w[i]]] + [r1[j] for j in w[:i]])
                pair[l, w[i]] = np.fmax(pair[l, w[i]], v)
    return pair


def escape_pairs_brute(r, A, W, b: Bound) -> np.ndarray:
    n = len(A)
    D = dist_brute(A, W)
    pair = np.full((n, n), np.nan)
    for l in range(n):
        for w in walks(A, l, n):
            if in_bound(D[l, w[-1]], b):
                pair[l, w[-1]] = np.fmax(pair[l, w[-1]], min(r[j] for j in w))
    return pair


def aggregate(pair, D, b: Bound, scale: float, sigma, params: Params, empty: float) -> np.ndarray:
    """Robust value from the pair values; counting adds sigma_routes and sigma_dist as documented."""
    n = len(pair)
    out = np.empty(n)
    for l in range(n):
        ok = ~np.isnan(pair[l])
        val = np.nanmax(pair[l]) if ok.any() else empty
        if params.semantics == "counting":
            others = [j for j in range(n) if j != l and ok[j]]
            rp = sum(pair[l, j] > 0 for j in others)
            rm = sum(pair[l, j] <= 0 for j in others)
            sr = max(1 / (1 + math.exp(params.k_R * rm)), 1 / (1 + math.exp(-params.k_R * (rp - rm))))
            val = sr * val
            if scale > 0:
                if ok.any():
                    best = int(np.argmax(np.where(ok, pair[l], -np.inf)))
                    dn = D[l, best] / scale
                else:
                    dn = 2.0
                val = min(val, sigma(dn))
        out[l] = val
    return out


def sig_le(x: float, k: float = 2.0) -> float:
    return -math.tanh(k * (x - 1))


def sig_gt(x: float, k: float = 2.0) -> float:
    return math.tanh(k * (x - 1))


def hop_scale(b: Bound, escape: bool) -> float:
    """d of d_norm on hops: half a hop outside the last admitted hop count (by trying every count)."""
    end = b.lo if escape else b.hi
    if math.isinf(end) or end <= 0:
        return 0.0 if math.isinf(end) else float(end)
    passes = b.admits_lower if escape else (lambda k: k < b.hi if b.hi_open else k <= b.hi)
    ks = [k for k in range(int(end) + 3) if passes(k)]
    return min(ks) - 0.5 if escape else max(ks) + 0.5


def reach_brute(r1, r2, A, W, b, params=ROBUST, max_edges=None):
    n = len(A)
    r1v = np.full(n, np.inf) if r1 is None else r1
    pair = reach_pairs_brute(r1v, r2, A, W, b, max_edges or n + 2)
    D = dist_brute(A, W)
    empty = min(-params.rho_max, r2.min(), r2.min() if r1 is None else r1.min())
    scale = (b.hi if not math.isinf(b.hi) else 0.0) if W is not None else hop_scale(b, False)
    return aggregate(pair, D, b, scale, sig_le, params, empty)


def escape_brute(r, A, W, b, params=ROBUST):
    pair = escape_pairs_brute(r, A, W, b)
    D = dist_brute(A, W)
    scale = b.lo if W is not None else hop_scale(b, True)
    return aggregate(pair, D, b, scale, sig_gt, params, min(-params.rho_max, r.min()))


# ----------------------------------------------------------------------------------------------
# hand-worked examples


def test_reach_path_hops_by_hand():
    # path 0-1-2-3, rho1 = [1,2,3,4], rho2 = [-1,-1,-1,5]; only node 3 satisfies phi2.
    A, _ = path_graph(4)
    r1 = np.array([[1.0, 2, 3, 4]])
    r2 = np.array([[-1.0, -1, -1, 5]])
    # [0,3] hops: from 0 the route 0,1,2,3 has min(5, 1, 2, 3) = 1; from 1: min(5, 2, 3) = 2; from 2: 3;
    # from 3: the empty route gives rho2(3) = 5.
    got = K.reach(B, r1, r2, A, None, Bound(0, 3), ROBUST)
    np.testing.assert_allclose(got, [[1, 2, 3, 5]])
    # [0,2] hops: node 3 is 3 hops from 0, so 0 only sees value -1 (itself or 1, 2).
    got = K.reach(B, r1, r2, A, None, Bound(0, 2), ROBUST)
    np.testing.assert_allclose(got, [[-1, 2, 3, 5]])
    # [2,2] hops (walks): from 3 the walk 3,2,3 has min(5, 4, 3) = 3; from 1 the walk 1,2,3 gives 2;
    # from 0 nothing reaches 3 in exactly 2 hops, the best is 0,1,2 or 0,1,0 -> -1.
    got = K.reach(B, r1, r2, A, None, Bound(2, 2), ROBUST)
    np.testing.assert_allclose(got, [[-1, 2, -1, 3]])


def test_reach_path_weights_by_hand():
    # path 0 -0.5- 1 -0.5- 2 -2.0- 3 with rho2 = [-1, -1, 4, 5], rho1 = [3, 1, 2, 2].
    A, W = path_graph(4, [0.5, 0.5, 2.0])
    r1 = np.array([[3.0, 1, 2, 2]])
    r2 = np.array([[-1.0, -1, 4, 5]])
    # bound [0, 1]: 0 reaches 2 (length 1) through 1: min(4, 3, 1) = 1; 1 reaches 2: min(4, 1) = 1;
    # 2 itself: 4; 3 is 2.0 from 2 -> only itself: 5.
    got = K.reach(B, r1, r2, A, W, Bound(0, 1), ROBUST)
    np.testing.assert_allclose(got, [[1, 1, 4, 5]])
    # open bound [0, 1): 0 no longer reaches 2: best is 0 itself or 1 -> -1.
    got = K.reach(B, r1, r2, A, W, Bound(0, 1, hi_open=True), ROBUST)
    np.testing.assert_allclose(got, [[-1, 1, 4, 5]])


def test_escape_star_by_hand():
    # star: centre 0 joined to 1, 2, 3; rho = [2, -1, 3, 1].  escape[d > 1] (hops): from a leaf the
    # other leaves are 2 hops away: from 1: max(min(-1,2,3), min(-1,2,1)) = -1; from 2: min(3, 2, 1) = 1
    # (to 3) or min(3, 2, -1) (to 1) -> 1; from 3: min(1, 2, 3) = 1; from the centre nothing is > 1 away.
    A = np.zeros((1, 4, 4), bool)
    for j in (1, 2, 3):
        A[0, 0, j] = A[0, j, 0] = True
    rho = np.array([[2.0, -1, 3, 1]])
    got = K.escape(B, rho, A, None, Bound(1, INF, lo_open=True), ROBUST)
    empty = min(-1.0, rho.min())  # no admissible endpoint: -1 (= -rho_max, = min rho here)
    np.testing.assert_allclose(got, [[empty, -1, 1, 1]])


def test_somewhere_and_empty_convention():
    A, W = path_graph(3, [1.0, 1.0])
    r2 = np.array([[0.5, -2.0, 3.0]])
    # somewhere[0, 1]: max of rho2 within distance 1: 0 -> max(0.5, -2) = 0.5; 1 -> 3; 2 -> 3.
    np.testing.assert_allclose(K.reach(B, None, r2, A, W, Bound(0, 1), ROBUST), [[0.5, 3, 3]])
    # a lower hop bound nobody can meet without walks of 5 edges... walks always exist on a path, so use
    # an isolated node: no route at all -> the finite empty value min(-rho_max, min rho) = -2.
    A0 = np.zeros((1, 3, 3), bool)
    got = K.reach(B, None, r2, A0, None, Bound(1, 2), ROBUST)
    np.testing.assert_allclose(got, [[-2.0, -2.0, -2.0]])
    assert np.isfinite(got).all()


def test_weights_with_lower_bound_unsupported():
    A, W = path_graph(3, [1.0, 1.0])
    with pytest.raises(UnsupportedError, match="lower distance bound"):
        K.reach(B, None, np.zeros((1, 3)), A, W, Bound(0.5, 2), ROBUST)


def test_counting_by_hand():
    # path 0-1-2-3 (hops), reach[0,3]: from 0, targets 1, 2 violate (-1) and 3 satisfies (1):
    # R+ = 1, R- = 2 -> sigma_routes = max(sigmoid(-2), sigmoid(-1)) = 0.26894; the route's value is
    # min(1, 2, 3, 5) = 1; l* = 3 at 3 hops, on the bound: hops normalise at 3 + 1/2, d_norm = 6/7,
    # sigma_dist = tanh(2/7) = 0.2783 -> rho_c = min(0.26894 * 1, 0.2783) = 0.26894 (the paper's d = 3: 0).
    A, _ = path_graph(4)
    r1 = np.array([[1.0, 2, 3, 4]])
    r2 = np.array([[-1.0, -1, -1, 5]])
    got = K.reach(B, r1, r2, A, None, Bound(0, 3), Params(semantics="counting"))
    s = max(1 / (1 + math.exp(2)), 1 / (1 + math.exp(1)))
    assert got[0, 0] == pytest.approx(min(s, math.tanh(2 / 7)))
    # from 2: targets 0, 1 (-1 each) and 3 (3): R+ = 1, R- = 2 -> 0.26894 * 3; l* = 3 at 1 hop,
    # d_norm = 2/7, sigma = tanh(2 (1 - 2/7)) = tanh(10/7) = 0.8913 -> min(0.8068, 0.8913) = 0.8068.
    assert got[0, 2] == pytest.approx(min(3 * s, math.tanh(10 / 7)))
    # hops < 4 and hops <= 3.9 admit the same hop counts and score the same
    for other in (Bound(0, 4, hi_open=True), Bound(0, 3.9)):
        np.testing.assert_allclose(K.reach(B, r1, r2, A, None, other, Params(semantics="counting")), got, atol=1e-15)


def test_team():
    v = np.array([[1.0, -0.5, 2.0]])
    assert K.team(B, v, ROBUST)[0] == -0.5
    # counting: Ag+ = 2, Ag- = 1 -> max(sigmoid(1), sigmoid(1)) = 0.7311 times -0.5
    s = 1 / (1 + math.exp(-1))
    assert K.team(B, v, Params(semantics="counting"))[0] == pytest.approx(-0.5 * s)


# ----------------------------------------------------------------------------------------------
# temporal


def temporal_brute(x, lo, hi, past, reduce):
    T = len(x)
    f = max if reduce == "max" else min
    out = []
    for t in range(T):
        ks = range(lo, min(hi, max(lo, T - 1)) + 1)
        idx = [min(max(t - k if past else t + k, 0), T - 1) for k in ks]
        out.append(f(x[i] for i in idx))
    return np.array(out)


def until_brute(x1, x2, lo, hi, past):
    T = len(x1)
    clip = lambda i: min(max(i, 0), T - 1)  # noqa: E731
    out = []
    for t in range(T):
        best = -np.inf
        for k in range(lo, min(hi, max(lo, T - 1)) + 1):
            at = [clip(t - j) if past else clip(t + j) for j in range(k + 1)]
            best = max(best, min([x2[at[k]]] + [x1[i] for i in at[:k]]))
        out.append(best)
    return np.array(out)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 9), st.integers(0, 4), st.integers(0, 5), st.booleans(), st.integers(0, 10**6))
def test_temporal_and_until_brute(T, lo, width, past, seed):
    rng = np.random.default_rng(seed)
    x1, x2 = rng.normal(size=(2, T, 2))
    hi = lo + width
    for reduce in ("max", "min"):
        got = K.temporal(B, x1, lo, hi, past=past, reduce=reduce, beta=None)
        for n in range(2):
            np.testing.assert_allclose(got[:, n], temporal_brute(x1[:, n], lo, hi, past, reduce))
    got = K.until(B, x1, x2, lo, hi, past=past, beta=None)
    for n in range(2):
        np.testing.assert_allclose(got[:, n], until_brute(x1[:, n], x2[:, n], lo, hi, past))


def test_temporal_unbounded_and_batch():
    x = np.random.default_rng(1).normal(size=(3, 6, 2))
    got = K.temporal(B, x, 1, INF, past=False, reduce="max", beta=None)
    for b in range(3):
        for t in range(6):
            np.testing.assert_allclose(got[b, t], x[b, min(t + 1, 5):].max(axis=0))


def test_smooth_error_bound():
    rng = np.random.default_rng(0)
    for beta in (1.0, 10.0, 100.0):
        x = rng.normal(size=(50, 7))
        err = x.max(-1) - K.smax(B, x, -1, beta)
        assert (err <= 1e-12).all() and (-err <= math.log(7) / beta + 1e-12).all()
        err = K.smin(B, x, -1, beta) - x.min(-1)
        assert (err <= 1e-12).all() and (-err <= math.log(7) / beta + 1e-12).all()
    x = np.zeros((1, 7))  # the worst case: all equal, error exactly ln(n)/beta
    assert K.smax(B, x, -1, 2.0)[0] == pytest.approx(math.log(7) / 2)


def test_smooth_spatial_converges():
    rng = np.random.default_rng(3)
    A = rng.random((2, 5, 5)) < 0.5
    A = A | A.transpose(0, 2, 1)
    r1, r2 = rng.normal(size=(2, 2, 5))
    exact = K.reach(B, r1, r2, A, None, Bound(0, 2), ROBUST)
    for beta in (10.0, 100.0, 1000.0):
        smooth = K.reach(B, r1, r2, A, None, Bound(0, 2), Params(beta=beta))
        # outer smax over <= N+1 targets and one smin of two values: ln(6)/beta + ln(2)/beta
        assert np.abs(smooth - exact).max() <= (math.log(6) + math.log(2)) / beta + 1e-12
    exact = K.escape(B, r1, A, None, Bound(1, INF), ROBUST)
    smooth = K.escape(B, r1, A, None, Bound(1, INF), Params(beta=100.0))
    assert np.abs(smooth - exact).max() <= math.log(5) / 100.0 + 1e-12


# ----------------------------------------------------------------------------------------------
# random graphs against brute force

BOUNDS_HOPS = [Bound(0, 1), Bound(0, 2), Bound(0, INF), Bound(1, 2), Bound(2, 3), Bound(1, INF),
               Bound(0, 2, lo_open=True), Bound(1, 3, hi_open=True), Bound(0, 0)]
BOUNDS_W = [Bound(0, 0.5), Bound(0, 1.2), Bound(0, INF), Bound(0, 1.0, hi_open=True), Bound(0, 0.9, lo_open=True)]
ESC_BOUNDS = [Bound(1, INF, lo_open=True), Bound(0, 1), Bound(1, 2), Bound(2, INF), Bound(0.5, 1.5)]


def random_graph(rng, n, p, weighted):
    A = rng.random((n, n)) < p
    np.fill_diagonal(A, False)
    if rng.random() < 0.5:
        A = A | A.T
    # multiples of 1/8 add up exactly in floating point, so ties with the bounds 0.5 and 1.0 are
    # decided the same way here and in the brute force's exact fractions
    W = rng.integers(1, 9, size=(n, n)) / 8.0 if weighted else None
    return A, W


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 5), st.floats(0.2, 0.7), st.booleans(), st.integers(0, 10**6),
       st.sampled_from(["robust", "counting"]), st.booleans())
def test_reach_matches_brute_force(n, p, weighted, seed, semantics, somewhere):
    rng = np.random.default_rng(seed)
    A, W = random_graph(rng, n, p, weighted)
    r1 = np.round(rng.normal(size=n), 1)  # rounding creates ties on purpose
    r2 = np.round(rng.normal(size=n), 1)
    params = Params(semantics=semantics, empty="finite")
    for b in BOUNDS_W if weighted else BOUNDS_HOPS:
        if not weighted and math.isinf(b.hi) and b.lo > 0 and n > 4:
            continue  # brute force needs long walks there
        # longest walk the optimum can need: hi hops; n + 1 edges (a path or one cycle) with weights;
        # 2 n for an unbounded hop range
        longest = n + 1 if weighted else (2 * n if math.isinf(b.hi) else int(b.hi))
        want = reach_brute(None if somewhere else r1, r2, A, W, b, params, max_edges=longest)
        got = K.reach(B, None if somewhere else r1[None], r2[None], A[None], None if W is None else W[None],
                      b, params)[0]
        np.testing.assert_allclose(got, want, atol=1e-12, err_msg=str(b))


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 5), st.floats(0.2, 0.7), st.booleans(), st.integers(0, 10**6),
       st.sampled_from(["robust", "counting"]))
def test_escape_matches_brute_force(n, p, weighted, seed, semantics):
    rng = np.random.default_rng(seed)
    A, W = random_graph(rng, n, p, weighted)
    r = np.round(rng.normal(size=n), 1)
    params = Params(semantics=semantics, empty="finite")
    for b in ESC_BOUNDS:
        want = escape_brute(r, A, W, b, params)
        got = K.escape(B, r[None], A[None], None if W is None else W[None], b, params)[0]
        np.testing.assert_allclose(got, want, atol=1e-12, err_msg=str(b))


def test_batch_and_time_broadcast():
    rng = np.random.default_rng(5)
    A = rng.random((3, 4, 5, 5)) < 0.4
    W = rng.uniform(0.1, 1, size=(3, 4, 5, 5))
    r1, r2 = rng.normal(size=(2, 3, 4, 5))
    got = K.reach(B, r1, r2, A, W, Bound(0, 1.0), ROBUST)
    esc = K.escape(B, r1, A, W, Bound(0.5, INF), ROBUST)
    for b in range(3):
        for t in range(4):
            np.testing.assert_allclose(got[b, t], reach_brute(r1[b, t], r2[b, t], A[b, t], W[b, t], Bound(0, 1.0)))
            np.testing.assert_allclose(esc[b, t], escape_brute(r1[b, t], A[b, t], W[b, t], Bound(0.5, INF)))


# ----------------------------------------------------------------------------------------------
# other backends give the numpy values; jit and gradients


def _case(seed: int = 0):
    rng = np.random.default_rng(seed)
    A = rng.random((2, 3, 6, 6)) < 0.4
    A = A | np.swapaxes(A, -1, -2)
    W = rng.uniform(0.1, 1.0, size=A.shape)
    r1, r2 = rng.normal(size=(2, 2, 3, 6))
    return r1, r2, A, W


CASES = [
    ("reach_w", lambda B, r1, r2, A, W, p: K.reach(B, r1, r2, A, W, Bound(0, 1.0), p)),
    ("reach_hops_lo", lambda B, r1, r2, A, W, p: K.reach(B, r1, r2, A, None, Bound(1, 3), p)),
    ("reach_hops_inf", lambda B, r1, r2, A, W, p: K.reach(B, r1, r2, A, None, Bound(2, INF), p)),
    ("somewhere", lambda B, r1, r2, A, W, p: K.reach(B, None, r2, A, W, Bound(0, 0.8), p)),
    ("escape", lambda B, r1, r2, A, W, p: K.escape(B, r1, A, W, Bound(0.5, INF), p)),
    ("until", lambda B, r1, r2, A, W, p: K.until(B, r1, r2, 1, 2, past=False, beta=p.beta)),
    ("since", lambda B, r1, r2, A, W, p: K.until(B, r1, r2, 0, INF, past=True, beta=p.beta)),
    ("F", lambda B, r1, r2, A, W, p: K.temporal(B, r1, 0, 2, past=False, reduce="max", beta=p.beta)),
    ("H", lambda B, r1, r2, A, W, p: K.temporal(B, r1, 1, 3, past=True, reduce="min", beta=p.beta)),
    ("team", lambda B, r1, r2, A, W, p: K.team(B, r1, p)),
]
PARAMS = [ROBUST, Params(beta=5.0), Params(semantics="counting"), Params(semantics="counting", beta=5.0)]


@pytest.mark.parametrize("backend", ["torch", "jax"])
def test_backends_match_numpy(backend):
    from strelc.backends import get_backend
    pytest.importorskip(backend)
    X = get_backend(backend)
    conv = _converter(backend)
    r1, r2, A, W = _case()
    for name, f in CASES:
        for p in PARAMS:
            want = f(B, r1, r2, A, W, p)
            got = X.to_numpy(f(X, conv(r1), conv(r2), conv(A), conv(W), p))
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9, err_msg=f"{name} {p}")


def _converter(backend):
    if backend == "torch":
        import torch
        return lambda a: torch.as_tensor(a)
    import jax.numpy as jnp
    return lambda a: jnp.asarray(a)


def test_jax_jit_and_grad_finite():
    pytest.importorskip("jax")
    import jax
    import jax.numpy as jnp

    from strelc.backends import get_backend
    X = get_backend("jax")
    r1, r2, A, W = _case(1)
    for p in PARAMS:
        def f(r1, r2, W, p=p):
            v = K.reach(X, r1, r2, A, W, Bound(0, 1.0), p) + K.escape(X, r1, A, W, Bound(0.5, INF), p)
            return K.team(X, v, p).sum()
        want = K.team(B, K.reach(B, r1, r2, A, W, Bound(0, 1.0), p) + K.escape(B, r1, A, W, Bound(0.5, INF), p),
                      p).sum()
        got = jax.jit(f)(jnp.asarray(r1), jnp.asarray(r2), jnp.asarray(W))
        assert float(got) == pytest.approx(float(want), abs=1e-9)
        grads = jax.jit(jax.grad(f, argnums=(0, 1, 2)))(jnp.asarray(r1), jnp.asarray(r2), jnp.asarray(W))
        assert all(np.isfinite(np.asarray(g)).all() for g in grads)


def test_torch_grad_finite_and_matches_finite_differences():
    torch = pytest.importorskip("torch")
    from strelc.backends import get_backend
    X = get_backend("torch")
    r1, r2, A, W = _case(2)
    At = torch.as_tensor(A)
    for p in PARAMS:
        t1 = torch.tensor(r1, requires_grad=True)
        t2 = torch.tensor(r2, requires_grad=True)
        tw = torch.tensor(W, requires_grad=True)
        v = K.reach(X, t1, t2, At, tw, Bound(0, 1.0), p) + K.escape(X, t1, At, tw, Bound(0.5, INF), p)
        K.team(X, v, p).sum().backward()
        for g in (t1.grad, t2.grad, tw.grad):
            assert torch.isfinite(g).all()
    # smooth robust: gradient wrt rho2 agrees with central finite differences
    p = Params(beta=5.0)
    t2 = torch.tensor(r2, requires_grad=True)
    K.reach(X, torch.tensor(r1), t2, At, torch.tensor(W), Bound(0, 1.0), p).sum().backward()
    h = 1e-6
    e = np.zeros_like(r2)
    e[0, 1, 2] = h
    fd = (K.reach(B, r1, r2 + e, A, W, Bound(0, 1.0), p).sum() - K.reach(B, r1, r2 - e, A, W, Bound(0, 1.0), p).sum())
    assert t2.grad[0, 1, 2].item() == pytest.approx(fd / (2 * h), rel=1e-5, abs=1e-7)


def test_empty_sets_no_nan_gradient():
    torch = pytest.importorskip("torch")
    from strelc.backends import get_backend
    X = get_backend("torch")
    A = torch.zeros((1, 3, 3), dtype=torch.bool)  # no edges at all
    r = torch.tensor([[0.3, -0.2, 1.0]], dtype=torch.float64, requires_grad=True)
    for p in PARAMS:
        v = K.reach(X, r, r, A, None, Bound(1, 2), p).sum() + K.escape(X, r, A, None, Bound(1, INF), p).sum()
        assert torch.isfinite(v)
        (g,) = torch.autograd.grad(v, r)
        assert torch.isfinite(g).all()


def test_sparse_block_sweep_and_sorted_escape_match_dense():
    """The fast paths (sparse-block sweep, boolean sorted escape) agree with the dense DP on 20 agents."""
    from strelc.lower import spatial as S
    rng = np.random.default_rng(7)
    pos = rng.random((3, 20, 2))
    dist = np.linalg.norm(pos[:, :, None] - pos[:, None, :], axis=-1)
    A = (dist < 0.35) & ~np.eye(20, dtype=bool)
    r1, r2 = np.round(rng.normal(size=(2, 3, 20)), 1)
    for p in (ROBUST, Params(semantics="counting"), Params(beta=3.0)):
        for b in (Bound(0, 0.4), Bound(0, 0.5, lo_open=True)):
            fast = K.reach(B, r1, r2, A, dist, b, p)  # NumPy, 20 agents: the capped sparse blocks
            for form in ("blocks", "dense"):
                np.testing.assert_allclose(fast, K.reach(B, r1, r2, A, dist, b, p, force_form=form), atol=1e-12)
    for b in (Bound(0.3, INF, lo_open=True), Bound(0.2, 0.6)):
        fast = K.escape(B, r1, A, dist, b, ROBUST)
        D = S.shortest_paths(B, np.where(A, dist, S.BIG))
        W0 = np.where(A, np.minimum(r1[..., :, None], r1[..., None, :]), -S.BIG)
        W0 = np.where(np.eye(20, dtype=bool), r1[..., :, None], W0)
        W = S.widest_paths(B, W0)
        mask = b.admits(D)
        dense = np.where(mask.any(-1), np.where(mask, W, -np.inf).max(-1), np.minimum(-1.0, r1.min(-1, keepdims=True)))
        np.testing.assert_allclose(fast, dense, atol=1e-12)


@pytest.mark.parametrize("beta", [None, 0.7, 10.0, 300.0])
def test_fused_smooth_max_of_smooth_mins_equals_the_composition(beta: float | None) -> None:
    """masked_smax_smin2 == smooth max over the mask of smin2(a, b), with +BIG meaning "b exactly"."""
    from strelc.lower.smooth import BIG, masked_smax, masked_smax_smin2, smin2

    rng = np.random.default_rng(0)
    a = rng.normal(size=(4, 6, 6))
    a[0, 0, 0] = BIG  # an empty route: the pair's value is b
    a[1, 2, :] = -BIG  # no admissible route (masked)
    a[2, 3, 3] = a[2, 3, 4] = 0.25  # ties with b below
    b = rng.normal(size=(4, 1, 6))
    b[2, 0, 3] = 0.25
    mask = a > -BIG / 2
    mask[3, 1, :] = False  # a whole row without targets: the empty value
    empty = np.full((4, 6), -7.0)
    inner = np.where(a > BIG / 2, np.broadcast_to(b, a.shape), smin2(B, np.where(a > BIG / 2, 0.0, a), b, beta))
    want = masked_smax(B, inner, mask, -1, beta, empty)
    got = masked_smax_smin2(B, a, b, mask, beta, empty)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)
    assert got[3, 1] == -7.0


@pytest.mark.parametrize("backend", ["numpy", "torch", "jax"])
@pytest.mark.parametrize("n", [1, 2, 7, 16, 17])
def test_descending_order_is_the_stable_argsort(backend: str, n: int) -> None:
    """The pivot order of the dynamic sweep: pairwise ranks up to 16 agents, a sort above; both
    must give NumPy's stable descending argsort, ties (by index) included."""
    if backend != "numpy":
        pytest.importorskip(backend)
    from strelc.backends import get_backend
    from strelc.lower.reach_dense import descending_order

    B = get_backend(backend)
    rng = np.random.default_rng(n)
    r = np.round(rng.normal(size=(n, 40)) * 2) / 2  # many ties
    r[:, 0] = 1.0  # all equal
    got = np.asarray(B.to_numpy(descending_order(B, B.asarray(r))))
    np.testing.assert_array_equal(got, np.argsort(-r, axis=0, kind="stable"))
