"""Connection graphs per time step from positions, and their edge attributes.

Positions are (*batch, T, N, 2); adjacencies are (*batch, T, N, N) bool, symmetric, without
self loops.  The topology is piecewise constant in the positions, so it is computed without
gradient (``stop_gradient``); gradients flow through the edge attribute ``dist`` only.

Voronoi adjacency ("the cells of i and j share an edge of positive length") is computed in
one of two ways:

* ``bisector`` — exact, batched, backend-native (works under ``jax.jit`` and torch without
  leaving the device): cells i and j share an edge iff some segment of the perpendicular
  bisector of p_i p_j is closer to p_i than to every other p_k.  Along the bisector
  c(s) = m + s n each other agent k gives one linear inequality a_k s <= b_k; the edge
  exists iff the feasible interval of s has positive length.  Cost O(N^3) per step.
* ``scipy`` — ``scipy.spatial.Voronoi`` ridges on NumPy copies (``jax.pure_callback`` under
  jit; ``detach`` for torch), dropping zero-length ridges; a Python loop over steps, so it
  pays off only for large teams.  ``auto`` picks ``bisector`` up to 24 agents.

Delaunay edges come from ``scipy.spatial.Delaunay``; for points in general position they
equal Voronoi adjacency, but for co-circular points (a square) Delaunay adds one diagonal
and Voronoi adjacency does not.  Collinear or too few points fall back to the bisector rule.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from strelc.diagnostics import StrelError

Array = Any
VoronoiMethod = Literal["auto", "bisector", "scipy"]
AUTO_BISECTOR_MAX_AGENTS = 24
EDGE_ATTRIBUTES: tuple[str, ...] = ("dist", "hops")


class Rule:
    """A connection rule; ``a & b`` is the conjunction (both must hold)."""

    def __and__(self, other: Rule) -> AllOf:
        left = self.rules if isinstance(self, AllOf) else (self,)
        right = other.rules if isinstance(other, AllOf) else (other,)
        return AllOf(left + right)

    def adjacency(self, B: Any, positions: Array) -> Array:
        raise NotImplementedError


@dataclass(frozen=True)
class Proximity(Rule):
    """Connected when the Euclidean distance is at most ``radius``."""

    radius: float

    def __post_init__(self) -> None:
        if not self.radius > 0:
            raise StrelError(f"proximity radius must be positive, got {self.radius!r}")

    def adjacency(self, B: Any, positions: Array) -> Array:
        d = distances(B, B.stop_gradient(positions))
        return _no_self(B, d <= self.radius)


@dataclass(frozen=True)
class Voronoi(Rule):
    """Connected when the Voronoi cells share an edge of positive length."""

    method: VoronoiMethod = "auto"

    def adjacency(self, B: Any, positions: Array) -> Array:
        p = B.stop_gradient(positions)
        n = B.shape(p)[-2]
        method = self.method
        if method == "auto":
            method = "bisector" if n <= AUTO_BISECTOR_MAX_AGENTS else "scipy"
        if method == "bisector":
            return voronoi_bisector(B, p)
        if method == "scipy":
            return host_bool(B, _voronoi_numpy, p)
        raise StrelError(f"unknown Voronoi method '{method}' (expected auto, bisector or scipy)")


@dataclass(frozen=True)
class Delaunay(Rule):
    """Connected when i and j share a Delaunay triangle (scipy.spatial.Delaunay)."""

    def adjacency(self, B: Any, positions: Array) -> Array:
        return host_bool(B, _delaunay_numpy, B.stop_gradient(positions))


@dataclass(frozen=True)
class NoEdges(Rule):
    """Nobody is connected (a scenario without [graph]: one agent, or a spec without spatial operators)."""

    def adjacency(self, B: Any, positions: Array) -> Array:
        d = distances(B, B.stop_gradient(positions))
        return d < 0.0


@dataclass(frozen=True)
class AllOf(Rule):
    """Connected when every rule says so (the paper: ``Proximity(2) & Voronoi()``)."""

    rules: tuple[Rule, ...]

    def adjacency(self, B: Any, positions: Array) -> Array:
        if not self.rules:
            raise StrelError("a conjunction of connection rules needs at least one rule")
        out = self.rules[0].adjacency(B, positions)
        for r in self.rules[1:]:
            out = B.logical_and(out, r.adjacency(B, positions))
        return out


# ----------------------------------------------------------------------------- geometry

def distances(B: Any, positions: Array) -> Array:
    """Pairwise Euclidean distances (*batch, T, N, N), differentiable and safe at zero.

    sqrt is evaluated only where the squared distance is positive (the double-``where``
    trick), so coincident agents (and the diagonal) give 0 with a zero gradient, not NaN.
    """
    diff = B.expand_dims(positions, -2) - B.expand_dims(positions, -3)
    d2 = B.sum(diff * diff, axis=-1)
    pos = d2 > 0
    return B.where(pos, B.sqrt(B.where(pos, d2, B.full_like(d2, 1.0))), B.full_like(d2, 0.0))


def eye_like(B: Any, n: int, like: Array) -> Array:
    """``B.eye(n)`` on the device of ``like`` (torch tensors may live on a GPU)."""
    eye = B.eye(n)
    if B.name == "torch" and hasattr(like, "device"):
        eye = eye.to(like.device)
    return eye


def _no_self(B: Any, adj: Array) -> Array:
    n = B.shape(adj)[-1]
    return B.logical_and(adj, B.logical_not(eye_like(B, n, adj)))


def voronoi_bisector(B: Any, p: Array) -> Array:
    """Exact Voronoi adjacency (*batch, T, N, N) by the bisector test (see module doc).

    The arithmetic runs with the flattened batch x time axis last, (i, j, k, M): the N^3
    per-step terms are small (N = 7 in the case study), and putting the long axis last lets
    XLA and NumPy vectorise along it (8x faster for 64 particles x 14 steps on jax).
    """
    shape = B.shape(p)
    n = shape[-2]
    m = 1
    for s in shape[:-2]:
        m *= s
    pt = B.transpose(B.reshape(p, (m, n, 2)), (1, 2, 0))  # (N, 2, M)
    x, y = pt[:, 0], pt[:, 1]  # (N, M)
    xi, yi = x[:, None, None], y[:, None, None]  # (i, 1, 1, M)
    xj, yj = x[None, :, None], y[None, :, None]  # (1, j, 1, M)
    xk, yk = x[None, None], y[None, None]  # (1, 1, k, M)
    dx, dy = xj - xi, yj - yi
    dkx, dky = xk - xi, yk - yi
    a = 2.0 * (-dy * dkx + dx * dky)  # (i, j, k, M): the bisector direction n = (-dy, dx)
    b = (xk * xk + yk * yk) - (xi * xi + yi * yi) - 2.0 * ((xi + xj) * 0.5 * dkx + (yi + yj) * 0.5 * dky)
    scale = B.max(B.maximum(B.abs(x), B.abs(y)), axis=0) + 1.0  # (M,) per step
    eps = 1e-9 * scale * scale
    eye = eye_like(B, n, p)
    other = B.logical_not(B.logical_or(eye[:, None, :], eye[None]))[..., None]  # k != i, k != j
    other = B.broadcast_to(other, B.shape(a))
    inf = B.full_like(a, float("inf"))
    one = B.full_like(a, 1.0)
    up = B.logical_and(other, a > eps)
    down = B.logical_and(other, a < -eps)
    flat = B.logical_and(other, B.logical_not(B.logical_or(up, down)))
    ratio = b / B.where(B.logical_or(up, down), a, one)
    hi = B.min(B.where(up, ratio, inf), axis=2)  # (i, j, M)
    lo = B.max(B.where(down, ratio, -inf), axis=2)
    blocked = B.any(B.logical_and(flat, b <= eps), axis=2)
    dnorm = B.sqrt(dx * dx + dy * dy)[:, :, 0]  # |p_j - p_i|, (i, j, M)
    apart = dnorm > 0
    tol = 1e-9 * scale  # a length
    long_enough = (hi - lo) > tol / B.where(apart, dnorm, B.full_like(dnorm, 1.0))  # segment length (hi-lo)|d| > tol
    adj = B.logical_and(B.logical_or(long_enough, B.logical_not(apart)), B.logical_not(blocked))
    adj = B.logical_and(adj, B.swapaxes(adj, 0, 1))
    adj = B.reshape(B.transpose(adj, (2, 0, 1)), (*shape[:-2], n, n))
    return _no_self(B, adj)


def _steps(fn: Callable[[np.ndarray], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
    """Lift a per-step (N, 2) -> (N, N) function to (..., N, 2) -> (..., N, N)."""

    def lifted(p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=np.float64)
        flat = p.reshape(-1, p.shape[-2], 2)
        out = np.zeros((flat.shape[0], p.shape[-2], p.shape[-2]), dtype=bool)
        for s in range(flat.shape[0]):
            out[s] = fn(flat[s])
        return out.reshape((*p.shape[:-1], p.shape[-2]))

    return lifted


def _bisector_np(p: np.ndarray) -> np.ndarray:
    from strelc.backends.numpy import NumpyBackend

    return np.asarray(voronoi_bisector(NumpyBackend(), p))


@_steps
def _voronoi_numpy(p: np.ndarray) -> np.ndarray:
    from scipy.spatial import QhullError
    from scipy.spatial import Voronoi as _Vor

    n = p.shape[0]
    try:
        vor = _Vor(p)
    except (QhullError, ValueError):
        return _bisector_np(p)
    adj = np.zeros((n, n), dtype=bool)
    scale = 1e-9 * (np.abs(p).max() + 1.0)
    for (i, j), verts in zip(vor.ridge_points, vor.ridge_vertices, strict=True):
        if -1 not in verts and np.linalg.norm(vor.vertices[verts[0]] - vor.vertices[verts[1]]) <= scale:
            continue  # a zero-length ridge: the cells only touch at a point
        adj[i, j] = adj[j, i] = True
    return adj


@_steps
def _delaunay_numpy(p: np.ndarray) -> np.ndarray:
    from scipy.spatial import Delaunay as _Del
    from scipy.spatial import QhullError

    n = p.shape[0]
    try:
        tri = _Del(p)
    except (QhullError, ValueError):
        return _bisector_np(p)
    adj = np.zeros((n, n), dtype=bool)
    s = tri.simplices
    for a, b in ((0, 1), (1, 2), (0, 2)):
        adj[s[:, a], s[:, b]] = True
        adj[s[:, b], s[:, a]] = True
    return adj


def host_bool(B: Any, fn: Callable[[np.ndarray], np.ndarray], p: Array) -> Array:
    """Run the NumPy function ``fn`` (..., N, 2) -> bool (..., N, N) on a ``B`` array, without gradient."""
    shape = tuple(B.shape(p))
    out_shape = (*shape[:-1], shape[-2])
    if B.name == "jax":
        import jax
        import jax.numpy as jnp

        return jax.pure_callback(lambda x: fn(np.asarray(x)), jax.ShapeDtypeStruct(out_shape, jnp.bool_), p,
                                 vmap_method="sequential")
    out = B.asbool(fn(np.asarray(B.to_numpy(B.stop_gradient(p)))))
    if B.name == "torch" and hasattr(p, "device"):
        out = out.to(p.device)
    return out


# ----------------------------------------------------------------------------- edge attributes

def edge_attributes(B: Any, positions: Array, names: Sequence[str], dist: Array | None = None) -> dict[str, Array]:
    """The edge attributes called ``names`` (``dist``: Euclidean distance; ``hops``: 1 per edge)."""
    out: dict[str, Array] = {}
    for name in names:
        if name not in EDGE_ATTRIBUTES:
            raise StrelError(f"unknown edge attribute '{name}' (expected one of: {', '.join(EDGE_ATTRIBUTES)})")
        if dist is None:
            dist = distances(B, positions)
        out[name] = dist if name == "dist" else B.full_like(dist, 1.0)
    return out
