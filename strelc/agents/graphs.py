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

Link margins (``Rule.margin``, read by the counting reach under ``k_link``; docs/semantics.md, "Link
margins") are differentiable, signed, and > 0 exactly where the rule connects: proximity r - d_ij,
Voronoi the length (hi - lo) |p_j - p_i| of the bisector segment the bisector test computes (negative
when the feasible interval is empty: how far the cells are from touching), a conjunction the min.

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
from strelc.lower.config import LINK_EDGE

Array = Any
VoronoiMethod = Literal["auto", "bisector", "scipy"]
AUTO_BISECTOR_MAX_AGENTS = 24
EDGE_ATTRIBUTES: tuple[str, ...] = ("dist", "hops")
#: The largest positive margin (an unbounded shared Voronoi ridge): finite, so that no gradient meets
#: inf * 0.  Only negative margins ever carry a gradient into the counting reach (its link term is
#: clipped at 0), so the cap changes no value there.
MARGIN_CAP = 1e6


class Rule:
    """A connection rule; ``a & b`` is the conjunction (both must hold)."""

    def __and__(self, other: Rule) -> AllOf:
        left = self.rules if isinstance(self, AllOf) else (self,)
        right = other.rules if isinstance(other, AllOf) else (other,)
        return AllOf(left + right)

    def adjacency(self, B: Any, positions: Array) -> Array:
        raise NotImplementedError

    def margin(self, B: Any, positions: Array) -> Array:
        """Signed link margin (*batch, T, N, N), differentiable in the positions, > 0 exactly where
        :meth:`adjacency` connects (the diagonal is 0)."""
        raise StrelError(f"the {type(self).__name__.lower()} rule has no link margin (k_link reads the margins "
                         "of proximity and voronoi rules)")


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

    def margin(self, B: Any, positions: Array) -> Array:
        """r - d_ij (d_ij <= r connects; a tie d = r is an edge of margin 0, measure zero)."""
        d = distances(B, positions)
        return _zero_self(B, self.radius - d)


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

    def margin(self, B: Any, positions: Array) -> Array:
        """The signed length of the shared bisector segment (bisector test, any ``method``)."""
        return voronoi_bisector(B, positions, margin=True)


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

    def margin(self, B: Any, positions: Array) -> Array:
        """The min of the rules' margins: > 0 exactly where every rule connects."""
        if not self.rules:
            raise StrelError("a conjunction of connection rules needs at least one rule")
        out = self.rules[0].margin(B, positions)
        for r in self.rules[1:]:
            out = B.minimum(out, r.margin(B, positions))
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


def _zero_self(B: Any, m: Array) -> Array:
    n = B.shape(m)[-1]
    return B.where(eye_like(B, n, m), m * 0.0, m)


def voronoi_bisector(B: Any, p: Array, margin: bool = False) -> Array:
    """Exact Voronoi adjacency (*batch, T, N, N) by the bisector test (see module doc); ``margin``:
    the signed segment length min(hi - lo, cap) |p_j - p_i| instead (<= 0 where a third agent on the
    line between them blocks the pair; MARGIN_CAP for coincident agents).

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
    up = B.logical_and(other, a > eps)
    down = B.logical_and(other, a < -eps)
    steep = B.logical_or(up, down)
    flat = B.logical_and(other, B.logical_not(steep))
    # Selections by adding 0 or inf, not B.where: a where on these unpredictable masks costs a CPU
    # (NumPy, torch) about 8x an add, and this is the largest array of a rollout; x + 0.0 is x.
    ratio = b / (a + B.asarray(B.logical_not(steep), like=a))  # b / a where steep, finite elsewhere
    hi = B.min(ratio + _zero_or_inf(B, up, a), axis=2)  # (i, j, M)
    lo = B.max(ratio - _zero_or_inf(B, down, a), axis=2)
    blocked = B.any(B.logical_and(flat, b <= eps), axis=2)
    d2 = (dx * dx + dy * dy)[:, :, 0]
    apart = d2 > 0
    dnorm = B.where(apart, B.sqrt(B.where(apart, d2, B.full_like(d2, 1.0))), d2 * 0.0)  # |p_j - p_i|, safe at 0
    tol = 1e-9 * scale  # a length
    if margin:
        seg = B.minimum(hi - lo, B.full_like(hi, MARGIN_CAP)) * dnorm
        seg = B.where(apart, B.where(blocked, B.minimum(seg, seg * 0.0), seg), B.full_like(seg, MARGIN_CAP))
        seg = B.minimum(seg, B.swapaxes(seg, 0, 1))
        return _zero_self(B, B.reshape(B.transpose(seg, (2, 0, 1)), (*shape[:-2], n, n)))
    long_enough = (hi - lo) > tol / B.where(apart, dnorm, B.full_like(dnorm, 1.0))  # segment length (hi-lo)|d| > tol
    adj = B.logical_and(B.logical_or(long_enough, B.logical_not(apart)), B.logical_not(blocked))
    adj = B.logical_and(adj, B.swapaxes(adj, 0, 1))
    adj = B.reshape(B.transpose(adj, (2, 0, 1)), (*shape[:-2], n, n))
    return _no_self(B, adj)


def _zero_or_inf(B: Any, mask: Array, like: Array) -> Array:
    """0.0 where ``mask`` holds, +inf elsewhere (1 / 1 - 1 and 1 / 0 - 1: no branch per element)."""
    with np.errstate(divide="ignore"):
        return 1.0 / B.asarray(mask, like=like) - 1.0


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

def edge_attributes(B: Any, positions: Array, names: Sequence[str], dist: Array | None = None,
                    graph: Rule | None = None) -> dict[str, Array]:
    """The edge attributes called ``names`` (``dist``: Euclidean distance; ``hops``: 1 per edge;
    ``margin``: ``graph``'s signed link margins), on every pair of agents."""
    out: dict[str, Array] = {}
    for name in names:
        if name == LINK_EDGE:
            if graph is None:
                raise StrelError(f"the edge attribute '{LINK_EDGE}' needs the connection rule (graph=...)")
            out[name] = graph.margin(B, positions)
            continue
        if name not in EDGE_ATTRIBUTES:
            raise StrelError(f"unknown edge attribute '{name}' (expected one of: {', '.join(EDGE_ATTRIBUTES)})")
        if dist is None:
            dist = distances(B, positions)
        out[name] = dist if name == "dist" else B.full_like(dist, 1.0)
    return out
