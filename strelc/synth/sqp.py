"""Sequential quadratic programming: scipy's SLSQP with the exact gradient, the bounds and the constraints.

The gradient comes from the compiled monitor through the rollout (jax or torch autodiff), so
SLSQP never falls back to finite differences; each :class:`Constraint` goes to SLSQP as smooth
inequalities with their Jacobians (a norm bound as its square).  Defaults: at most 100
iterations, ftol 1e-9 (the objective is of the order of 0.01 in the case study, so scipy's
default 1e-6 stops early); the start is zero controls (clipped into the bounds) unless ``x0``
is given (``start="random"`` draws it from the search box).  The best point seen (by the
exact-penalty merit: the loss, when the constraints hold) is returned, as SLSQP on a non-smooth
landscape can end worse than it was.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import Bounds, minimize

from strelc.synth.optimize import Callback, OptimizeResult, box_of, finite, report, result_at, violation
from strelc.threads import blas_threads


@dataclass
class SQP:
    """SLSQP on the loss with its exact gradient (see the module doc)."""

    iterations: int = 100
    ftol: float = 1e-9
    start: str = "zeros"
    name: str = "sqp"

    def refine(self, problem: Any, x0: np.ndarray, callback: Callback | None = None, method: str | None = None,
               first_iteration: int = 0) -> tuple[np.ndarray, float, list[float], int]:
        """SLSQP from ``x0``; (best x, its loss, best J per iteration, iterations)."""
        name = method or self.name
        lo, hi = problem.bounds
        cons = getattr(problem, "constraints", ())
        mu = float(getattr(problem, "penalty", 0.0))
        best = {"x": np.clip(x0, lo, hi), "f": np.inf, "m": np.inf}
        history: list[float] = []
        count = {"it": first_iteration}

        def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
            f, g = problem.f_and_grad(x)
            finite(np.array([f]), name, count["it"], "objective value")
            finite(g, name, count["it"], "gradient")
            merit = f + mu * float(violation(problem, x)[0]) if cons else f
            if merit < best["m"]:
                best["x"], best["f"], best["m"] = x.copy(), f, merit
            return f, g

        def step(_: np.ndarray) -> None:
            count["it"] += 1
            history.append(-float(best["f"]))
            report(callback, name, count["it"], best["f"], problem)

        constraints = [{"type": "ineq", "fun": lambda x, c=c: c.smooth(x)[0], "jac": lambda x, c=c: c.smooth(x)[1]}
                       for c in cons]
        with blas_threads(1, "blas"):  # SLSQP's small LAPACK calls: threads only spin (20x slower)
            minimize(fun, best["x"], jac=True, method="SLSQP", bounds=Bounds(lo, hi), callback=step,
                     constraints=constraints, options={"maxiter": self.iterations, "ftol": self.ftol})
        if not history:
            history.append(-float(best["f"]))
        return np.clip(best["x"], lo, hi), float(best["f"]), history, count["it"] - first_iteration

    def minimize(self, problem: Any, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> OptimizeResult:
        lo, hi = problem.bounds
        if x0 is None:
            blo, bhi = box_of(problem)
            x0 = (np.random.default_rng(seed).uniform(blo, bhi) if self.start == "random"
                  else np.clip(np.zeros(problem.dim), lo, hi))
        x, f, history, it = self.refine(problem, x0, callback)
        return result_at(problem, self.name, x, f, [-h for h in history], it)
