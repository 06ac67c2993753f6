"""Sequential convex programming with cvxpy: a trust-region method on convex subproblems.

At the iterate x_k (controls), the smooth robustness is linearised, rho(x_k + d) ~ rho(x_k)
+ g_k . d, and the control cost is kept exact, so each step solves the QP

    maximise  g_k . d - gamma ||x_k + d||^2
    s.t.      lower <= x_k + d <= upper,   |d_i| <= r_k      (trust region, inf-norm)

(cvxpy, parametrised once per problem size so re-solves skip canonicalisation).  The step is
accepted when the actual gain J(x_k + d) - J(x_k) is at least ``accept`` x the predicted gain;
the radius doubles after a good prediction (ratio > 0.75) at the region's edge and halves after
a poor one (ratio < 0.25).  With tanh-squashed bounds the cost is not a quadratic of x, so the
whole objective J is linearised instead.  ``constraints(u)`` adds the user's own convex
constraints on the controls variable u (H, n_controlled * 2; agent l's two components in
columns 2l, 2l+1), e.g. agent 0's speed limit ``[cp.norm(u[:, 0:2], axis=1) <= 0.2]``, which a
box cannot express and PSO/SQP cannot take.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from strelc.synth.optimizer import Callback, finite, report
from strelc.synth.problem import SynthError

if TYPE_CHECKING:
    from strelc.synth.problem import Problem
    from strelc.synth.result import Result


_SUBPROBLEMS: dict[tuple[Any, ...], Any] = {}  # parametrised QPs, built once per size, cost weight and constraints


@dataclass
class SCP:
    """Trust-region SCP on cvxpy QPs (see the module doc for the step and the radius rule)."""

    iterations: int = 60
    radius: float = 0.25  # initial trust radius, a fraction of the box width
    min_radius: float = 1e-5
    accept: float = 0.1
    solver: str | None = None  # None: OSQP for the plain QP, cvxpy's choice (Clarabel) with user constraints
    start: str = "zeros"
    constraints: Callable[[Any], list[Any]] | None = None
    name: str = "scp"

    def _subproblem(self, problem: Problem) -> Any:
        try:
            import cvxpy as cp
        except ImportError as e:
            raise SynthError("the scp method needs cvxpy (pip install 'strelc[cvxpy]')") from e
        H, nc, _ = problem.shape
        key = (H, nc, problem.dim, problem.quadratic_cost, self.constraints)
        if key not in _SUBPROBLEMS:
            lo, hi = problem.bounds
            d = cp.Variable(problem.dim)
            g, xk, r = cp.Parameter(problem.dim), cp.Parameter(problem.dim), cp.Parameter(nonneg=True)
            gamma = problem.quadratic_cost
            gain = g @ d - (gamma * cp.sum_squares(xk + d) if gamma > 0 else 0)
            cons = [xk + d >= lo, xk + d <= hi, d <= r, d >= -r]
            if self.constraints is not None:
                cons += self.constraints(cp.reshape(xk + d, (H, nc * 2), order="C"))
            _SUBPROBLEMS[key] = (cp.Problem(cp.Maximize(gain), cons), d, g, xk, r)
        return _SUBPROBLEMS[key]

    @property
    def _solver(self) -> str | None:
        return self.solver or ("OSQP" if self.constraints is None else None)

    def prepare(self, problem: Problem) -> None:
        """Build and canonicalise the parametrised QP now (``solve`` counts it as compile time)."""
        qp, _, g, xk, r = self._subproblem(problem)
        lo, hi = problem.bounds
        g.value, xk.value, r.value = np.zeros(problem.dim), np.clip(np.zeros(problem.dim), lo, hi), 0.0
        qp.solve(solver=self._solver)

    def minimize(self, problem: Problem, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> Result:
        lo, hi = problem.bounds
        gamma = problem.quadratic_cost
        qp, d, g, xk, r = self._subproblem(problem)
        if x0 is None:
            x0 = (np.random.default_rng(seed).uniform(lo, hi) if self.start == "random" else np.zeros(problem.dim))
        x = np.clip(np.asarray(x0, dtype=np.float64), lo, hi)
        f, grad = problem.loss_and_grad(x)
        radius = self.radius * float(np.max(hi - lo))
        history = [-f]
        it = 0
        for it in range(1, self.iterations + 1):
            finite(np.append(grad, f), self.name, it, "objective value or gradient")
            g.value = -grad + 2.0 * gamma * x  # the gradient of the robustness alone
            xk.value, r.value = x, radius
            qp.solve(solver=self._solver, warm_start=True)
            if d.value is None:
                raise SynthError(f"{self.name}: the convex subproblem failed at iteration {it} ({qp.status})")
            step = np.asarray(d.value)
            xn = np.clip(x + step, lo, hi)
            predicted = float(g.value @ (xn - x) - gamma * (xn @ xn - x @ x))
            if predicted <= 1e-12:
                break
            fn, gn = problem.loss_and_grad(xn)
            ratio = (f - fn) / predicted
            if ratio >= self.accept:
                x, f, grad = xn, fn, gn
                if ratio > 0.75 and np.max(np.abs(step)) >= 0.99 * radius:
                    radius *= 2.0
            if ratio < 0.25:
                radius *= 0.5
            history.append(-f)
            report(callback, self.name, it, f, problem)
            if radius < self.min_radius:
                break
        return problem.result(x, self.name, history=history, iterations=it)
