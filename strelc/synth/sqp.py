"""Sequential quadratic programming: scipy's SLSQP with the exact gradient and the control box.

The gradient comes from the compiled monitor through the rollout (jax or torch autodiff), so
SLSQP never falls back to finite differences.  Defaults: at most 100 iterations, ftol 1e-9
(the objective is of the order of 0.01 in the case study, so scipy's default 1e-6 stops early);
the start is zero controls unless ``x0`` is given (``start="random"`` draws it from the box).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import Bounds, minimize

from strelc.synth.optimizer import Callback, finite, report
from strelc.threads import blas_threads

if TYPE_CHECKING:
    from strelc.synth.problem import Problem
    from strelc.synth.result import Result


@dataclass
class SQP:
    """SLSQP on the loss -J with its exact gradient (see the module doc)."""

    iterations: int = 100
    ftol: float = 1e-9
    start: str = "zeros"
    name: str = "sqp"

    def refine(self, problem: Problem, x0: np.ndarray, callback: Callback | None = None, method: str | None = None,
               first_iteration: int = 0) -> tuple[np.ndarray, float, list[float], int]:
        """SLSQP from ``x0``; (best x, its loss, best J per iteration, iterations)."""
        name = method or self.name
        lo, hi = problem.bounds
        best = {"x": np.clip(x0, lo, hi), "f": np.inf}
        history: list[float] = []
        count = {"it": first_iteration}

        def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
            f, g = problem.loss_and_grad(x)
            finite(np.array([f]), name, count["it"], "objective value")
            finite(g, name, count["it"], "gradient")
            if f < best["f"]:
                best["x"], best["f"] = x.copy(), f
            return f, g

        def step(_: np.ndarray) -> None:
            count["it"] += 1
            history.append(-float(best["f"]))
            report(callback, name, count["it"], best["f"], problem)

        with blas_threads(1, "blas"):  # SLSQP's small LAPACK calls: threads only spin (20x slower)
            minimize(fun, best["x"], jac=True, method="SLSQP", bounds=Bounds(lo, hi), callback=step,
                     options={"maxiter": self.iterations, "ftol": self.ftol})
        if not history:
            history.append(-float(best["f"]))
        return np.clip(best["x"], lo, hi), float(best["f"]), history, count["it"] - first_iteration

    def minimize(self, problem: Problem, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> Result:
        if x0 is None:
            lo, hi = problem.bounds
            x0 = (np.random.default_rng(seed).uniform(lo, hi) if self.start == "random"
                  else np.clip(np.zeros(problem.dim), lo, hi))
        x, _, history, it = self.refine(problem, x0, callback)
        return problem.result(x, self.name, history=history, iterations=it)
