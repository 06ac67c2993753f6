"""A first-order method for large decision vectors: scipy's L-BFGS-B with the exact gradient.

SLSQP solves a dense QP in all dim variables at every step (cubic in dim); L-BFGS-B keeps ``memory``
gradient pairs and costs O(memory x dim) per step, so it is the method for long horizons or
many agents.  It takes the bounds (infinite entries allowed) but no constraints, so the
problem's constraints h(x) <= 0 enter through an augmented Lagrangian,

    f(x) + sum_i (w / 2) (max(0, h_i(x) + lambda_i / w)^2 - (lambda_i / w)^2),

minimised again from the last point after each multiplier update lambda_i <- max(0, lambda_i +
w h_i) (at most ``rounds`` times, the weight w x 10 when the violation did not halve), which
reaches the constrained optimum with a bounded weight where a plain quadratic penalty would
stop short of it by lambda / w.  A run stops at ``iterations``, when the loss's relative decrease
falls to ``ftol`` or the projected gradient to ``gtol`` (scipy's tests), or at the first iterate
where ``until(x)`` holds (e.g. the exact verdict; :mod:`strelc.synth.satisfy`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import Bounds, minimize

from strelc.synth.optimize import TOL, Callback, Constraint, OptimizeResult, finite, report, result_at, violation


@dataclass
class LBFGS:
    """L-BFGS-B on the loss (the constraints through an augmented Lagrangian); see the module doc."""

    iterations: int = 200
    memory: int = 10
    gtol: float = 1e-9
    ftol: float = 2.220446049250313e-09  # scipy's default
    until: Callable[[np.ndarray], bool] | None = None
    weight: float = 10.0
    rounds: int = 12
    name: str = "lbfgs"

    def minimize(self, problem: Any, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> OptimizeResult:
        lo, hi = problem.bounds
        x = np.clip(np.zeros(problem.dim) if x0 is None else np.asarray(x0, dtype=np.float64), lo, hi)
        cons = tuple(getattr(problem, "constraints", ()))
        history: list[float] = []
        it = 0
        w = self.weight
        lam = [np.zeros(len(signed(c, x)[0])) for c in cons]
        last = {"f": np.inf}
        before = np.inf
        stopped = False
        for _ in range(self.rounds if cons else 1):
            def fun(z: np.ndarray, w: float = w, lam: list[np.ndarray] = lam) -> tuple[float, np.ndarray]:
                f, g = problem.f_and_grad(z)
                finite(np.append(g, f), self.name, it, "objective value or gradient")
                last["f"] = f
                for c, m in zip(cons, lam, strict=True):
                    h, dh = signed(c, z)
                    t = np.maximum(0.0, h + m / w)
                    f += 0.5 * w * float(np.sum(t * t - (m / w) ** 2))
                    g = g + w * t @ dh
                return f, g

            def step(z: np.ndarray) -> None:
                nonlocal it, stopped
                it += 1
                f = float(last["f"])  # the loss at the point the line search accepted
                history.append(min(f, history[-1]) if history else f)
                report(callback, self.name, it, history[-1], problem)
                if self.until is not None and self.until(z):
                    stopped = True
                    raise StopIteration

            res = minimize(fun, x, jac=True, method="L-BFGS-B", bounds=Bounds(lo, hi), callback=step,
                           options={"maxiter": self.iterations, "maxcor": self.memory, "gtol": self.gtol,
                                    "ftol": self.ftol})
            x = np.asarray(res.x, dtype=np.float64)
            v = float(violation(problem, x)[0]) if cons else 0.0
            if v <= 0.1 * TOL or stopped:
                break
            lam = [np.maximum(0.0, m + w * signed(c, x)[0]) for c, m in zip(cons, lam, strict=True)]
            w = w if v <= 0.5 * before else 10.0 * w
            before = v
        f, _ = problem.f_and_grad(x)
        return result_at(problem, self.name, x, f, history or [f], it)


def signed(c: Constraint, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Constraint c as h(x) <= 0 over its finite sides, (h (q,), its Jacobian (q, dim)): g - upper and
    lower - g of a box, ||g_i|| - upper_i of a norm bound."""
    g, J = c.jacobian(x)
    if c.kind == "norm":
        n = np.linalg.norm(g, axis=-1)
        unit = g / np.where(n > 0, n, 1.0)[:, None]
        return n - c.upper, np.einsum("mk,mkd->md", unit, J)
    lo, hi = np.broadcast_to(c.lower, g.shape), np.broadcast_to(c.upper, g.shape)
    a, b = np.isfinite(lo), np.isfinite(hi)
    return np.concatenate([(lo - g)[a], (g - hi)[b]]), np.concatenate([-J[a], J[b]]).reshape(-1, J.shape[-1])
