"""The NumPy/SciPy fast paths of the spatial kernels (strelc/lower/spatial_sparse.py) equal the generic path.

Random geometric graphs of 20-30 agents with coincident agents (zero-length edges), values
drawn from a few levels (ties everywhere) and lengths on a grid (route lengths that hit a
bound exactly); the generic path is what a backend gets that does not declare ``host_arrays``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from strelc.backends import get_backend
from strelc.lower import kernels as K
from strelc.lower import spatial as S
from strelc.lower.config import Params
from strelc.lower.smooth import BIG
from strelc.lower.spatial_sparse import np_shortest, np_widest

B = get_backend("numpy")
INF = math.inf
REACH_BOUNDS = [K.Bound(0, 0.2), K.Bound(0, 0.25, hi_open=True), K.Bound(0, 0.2, lo_open=True), K.Bound(0, 0.0)]
ESCAPE_BOUNDS = [K.Bound(0.2, INF, lo_open=True), K.Bound(0.25, INF), K.Bound(0.1, 0.3), K.Bound(0, INF),
                 K.Bound(0, INF, lo_open=True), K.Bound(0.0, 0.15, hi_open=True)]
SEMANTICS = [Params(semantics="robust"), Params(semantics="robust", beta=8.0), Params(semantics="counting"),
             Params(semantics="boolean")]


def geometric(seed: int, n: int, steps: int = 3, directed: bool = False):
    """Agents on a 0.05 grid (so some coincide), edge when closer than 0.17; signals on 5 levels."""
    rng = np.random.default_rng(seed)
    pos = rng.integers(0, 8, size=(steps, n, 2)) * 0.05
    dist = np.linalg.norm(pos[:, :, None] - pos[:, None, :], axis=-1)
    adj = (dist < 0.17) & ~np.eye(n, dtype=bool)
    if directed:
        adj &= rng.random(adj.shape) < 0.7
    w = np.where(adj, dist, 0.0)
    sig = rng.integers(-2, 3, size=(2, steps, n)) * 0.5
    return sig[0], sig[1], adj, w


class GenericNumpy(type(B)):  # type: ignore[misc]
    """NumPy arrays, without declaring them host arrays: the forms any concrete backend takes."""

    host_arrays = False


def generic(monkeypatch: pytest.MonkeyPatch, fn, _B, *args):
    return fn(GenericNumpy(), *args)


def same(a: np.ndarray, b: np.ndarray) -> None:
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_reach_fast_equals_generic(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    r1, r2, adj, w = geometric(seed, 20 + 2 * seed, directed=seed % 3 == 2)
    for bound in REACH_BOUNDS:
        for p in SEMANTICS:
            for rho1 in (r1, None):
                got = K.reach(B, rho1, r2, adj, w, bound, p)
                want = generic(monkeypatch, K.reach, B, rho1, r2, adj, w, bound, p)
                same(got, want)


@pytest.mark.parametrize("seed", range(6))
def test_escape_fast_equals_generic(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    r1, _, adj, w = geometric(seed, 20 + 2 * seed, directed=seed % 3 == 2)
    for bound in ESCAPE_BOUNDS:
        for p in SEMANTICS:
            for weights in (w, None):
                got = K.escape(B, r1, adj, weights, bound, p)
                want = generic(monkeypatch, K.escape, B, r1, adj, weights, bound, p)
                same(got, want)


def test_batched_and_broadcast(monkeypatch: pytest.MonkeyPatch) -> None:
    """A batch dimension on the signals with one shared graph sequence."""
    r1, r2, adj, w = geometric(11, 24)
    r1b = np.stack([r1, -r1, r2])
    r2b = np.stack([r2, r1, -r2])
    for p in SEMANTICS[:3]:
        same(K.reach(B, r1b, r2b, adj, w, REACH_BOUNDS[0], p),
             generic(monkeypatch, K.reach, B, r1b, r2b, adj, w, REACH_BOUNDS[0], p))
        same(K.escape(B, r1b, adj, w, ESCAPE_BOUNDS[0], p),
             generic(monkeypatch, K.escape, B, r1b, adj, w, ESCAPE_BOUNDS[0], p))


@pytest.mark.parametrize("seed", range(4))
def test_widest_and_shortest_match_closures(seed: int) -> None:
    """The spanning-forest W equals the max-min closure exactly; SciPy's d_S is the generic closure bit for bit."""
    r, _, adj, w = geometric(seed, 25)
    n = r.shape[-1]
    eye = np.eye(n, dtype=bool)
    W0 = np.where(adj, np.minimum(r[..., :, None], r[..., None, :]), -BIG)
    W0 = np.where(eye, r[..., :, None], W0)
    assert np.array_equal(np_widest(r, adj), S.widest_paths(B, W0))
    D0 = np.where(adj, w, BIG)
    assert np.array_equal(np_shortest(D0), S.shortest_paths(B, D0))


def test_zero_length_routes_with_open_lower_bound(monkeypatch: pytest.MonkeyPatch) -> None:
    """Three coincident agents 0 - 1 - 2 (zero-length edges) and a far one: d_S(0, 2) = 0 is not > 0."""
    n = 10
    adj = np.zeros((1, n, n), dtype=bool)
    w = np.zeros((1, n, n))
    for a, b, d in ((0, 1, 0.0), (1, 2, 0.0), (2, 3, 0.5)):
        adj[0, a, b] = adj[0, b, a] = True
        w[0, a, b] = w[0, b, a] = d
    rho = np.array([[3.0, 2.0, 5.0, -1.0, 0, 0, 0, 0, 0, 0]])
    bound = K.Bound(0, INF, lo_open=True)
    p = Params(semantics="robust")
    got = K.escape(B, rho, adj, w, bound, p)
    assert got[0, 0] == -1.0  # only agent 3 is at a positive distance from 0
    same(got, generic(monkeypatch, K.escape, B, rho, adj, w, bound, p))
