"""Controls through a few knots per agent: a low-dimensional view of any problem whose decision
vector is controls (H, n, c), for population methods on long horizons and large teams.

The controls are piecewise linear in time between K knots at the steps t_j = j (H - 1) / (K - 1)
(one knot: a control held over the horizon, a straight line for the single integrator):

    u[k] = sum_j W[k, j] z[j],   W[k, j] = max(0, 1 - |k - t_j| / (t_{j+1} - t_j))   (the hat basis)

Each row of W is a convex combination of at most two knots, so knots inside the control box give
controls inside it: the view's bounds are the problem's own, and PSO on the knots never leaves
the box.  PSO in 64 dimensions explores where PSO in 600 stalls (a swarm of 64 points spans at most
63 of them); a gradient method on the full controls then refines the swarm's best
(``Chain(OnKnots(PSO()), LBFGS())``, the ``pso-knots+lbfgs`` method).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from strelc.synth.optimize import Callback, Constraint, OptimizeResult, box_of, result_at


def hat_basis(horizon: int, knots: int) -> np.ndarray:
    """W (H, K): the piecewise-linear interpolation weights of K knots spread over H steps (see the module doc)."""
    if not 1 <= knots <= horizon:
        raise ValueError(f"knots must be in 1..{horizon} (the horizon), got {knots}")
    if knots == 1:
        return np.ones((horizon, 1))
    t = np.linspace(0.0, horizon - 1.0, knots)
    k = np.arange(horizon, dtype=np.float64)[:, None]
    return np.maximum(0.0, 1.0 - np.abs(k - t[None]) / (t[1] - t[0]))


@dataclass(eq=False)
class KnotProblem:
    """The optimiser protocol of :mod:`strelc.synth.optimize` on the knots z (K, n, c) of ``base``, a problem
    whose decision vector is controls ``base.shape`` = (H, n, c); ``controls(z)`` maps to its decision vector."""

    base: Any
    knots: int
    W: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        H = self.base.shape[0]
        self.W = hat_basis(H, min(self.knots, H))

    @property
    def shape(self) -> tuple[int, int, int]:
        _, n, c = self.base.shape
        return (self.W.shape[1], n, c)

    @property
    def dim(self) -> int:
        return int(np.prod(self.shape))

    def expand(self, Z: np.ndarray) -> np.ndarray:
        """Knot vector(s) (..., dim) -> the base's decision vector(s) (..., H n c)."""
        Z = np.asarray(Z, dtype=np.float64)
        K, n, c = self.shape
        U = np.einsum("hk,...km->...hm", self.W, Z.reshape(*Z.shape[:-1], K, n * c))
        return U.reshape(*Z.shape[:-1], self.base.dim)

    def pull(self, g: np.ndarray) -> np.ndarray:
        """A gradient (..., H n c) with respect to the base's decision -> with respect to the knots (W^T g)."""
        g = np.asarray(g, dtype=np.float64)
        H, n, c = self.base.shape
        out = np.einsum("hk,...hm->...km", self.W, g.reshape(*g.shape[:-1], H, n * c))
        return out.reshape(*g.shape[:-1], self.dim)

    def project(self, x: np.ndarray) -> np.ndarray:
        """The knots whose controls are nearest ``x`` (least squares), clipped into the bounds."""
        H, n, c = self.base.shape
        z, *_ = np.linalg.lstsq(self.W, np.asarray(x, dtype=np.float64).reshape(H, n * c), rcond=None)
        lo, hi = self.bounds
        return np.clip(z.reshape(self.dim), lo, hi)

    def _per_knot(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A box on the base's decision -> the box on the knots that keeps every step inside it."""
        H, n, c = self.base.shape
        K = self.shape[0]
        lo2, hi2 = np.asarray(lo).reshape(H, n * c).max(axis=0), np.asarray(hi).reshape(H, n * c).min(axis=0)
        return np.tile(lo2, K), np.tile(hi2, K)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self._per_knot(*self.base.bounds)

    @property
    def search_box(self) -> tuple[np.ndarray, np.ndarray]:
        return self._per_knot(*box_of(self.base))

    @property
    def penalty(self) -> float:
        return float(getattr(self.base, "penalty", 0.0))

    @property
    def evaluations(self) -> int:
        return int(getattr(self.base, "evaluations", 0))

    @property
    def constraints(self) -> tuple[Constraint, ...]:
        return tuple(self._constraint(c) for c in getattr(self.base, "constraints", ()))

    def _constraint(self, c: Constraint) -> Constraint:
        def jacobian(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            g, J = c.jacobian(self.expand(z))
            return g, self.pull(J)

        return Constraint(c.name, c.shape, lambda Z: c.values(self.expand(Z)), jacobian, c.lower, c.upper, c.kind,
                          c.affine)

    def f(self, Z: np.ndarray) -> np.ndarray:
        return np.asarray(self.base.f(self.expand(np.atleast_2d(Z))))

    def f_and_grad(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        f, g = self.base.f_and_grad(self.expand(z))
        return float(f), self.pull(g)


@dataclass
class OnKnots:
    """Run ``inner`` on the knots of the problem (:class:`KnotProblem`); its end mapped back to the
    problem's decision vector (a start ``x0`` is projected onto the knots)."""

    inner: Any
    knots: int = 4
    name: str = ""

    def __post_init__(self) -> None:
        self.name = self.name or f"{self.inner.name}-knots"

    def minimize(self, problem: Any, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> OptimizeResult:
        view = KnotProblem(problem, self.knots)
        r = self.inner.minimize(view, seed=seed, callback=callback, x0=None if x0 is None else view.project(x0))
        return result_at(problem, self.name, view.expand(r.x), r.fun, r.history, r.nit, **r.info)
