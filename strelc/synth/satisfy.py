"""Satisfaction before cost: a last stage for an end that the exact semantics rejects.

The objective J = rho~ - cost trades robustness for control effort, and on a large team the smooth
robustness barely rewards the last few violated terms: the smooth team minimum over hundreds of
terms near zero (the counting semantics of connectivity, about 1e-11 per endDevice on a 46-agent
ring) gives each violated term a weight of about one over their number, and the smooth maximum of
an eventually over m samples sits up to ln(m) / beta above the exact one.  J's optimum then ends
just outside the goal, where the cost's gradient balances the robustness's.  When the end's boolean
verdict is false, :class:`Satisfy` runs L-BFGS-B once more from it, on

    J_s(u) = rho~_{beta_s}(x(u), phi, 0) - alpha * cost(u)

(alpha = ``cost``, 0 by default: the robustness alone, the cost pulling nothing back; beta_s =
``beta``, by default the scenario's own, so that nothing is compiled again), and keeps that end when
its verdict is true (and it keeps the problem's constraints): a satisfying end before a cheaper one.
The cost can be scaled only where it is the exact quadratic ||L x + c||^2 of the decision
(``Problem.quadratic``); otherwise J_s keeps the whole cost.  A problem that gives no verdict
(no ``satisfied(x)``, e.g. a :class:`~strelc.synth.optimize.FunctionProblem`): the inner end stands.
PSO+SQP's repair (:mod:`strelc.synth.repair`) answers the same trade with SQP and a margin
constraint; this stage is the first-order one, for decision vectors too large for dense SQP.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from strelc.synth.lbfgs import LBFGS
from strelc.synth.optimize import TOL, Callback, OptimizeResult, result_at, violation


@dataclass(eq=False)
class CostScaled:
    """The optimiser protocol on ``base`` with its quadratic cost ||L x + c||^2 scaled by ``alpha``:
    loss_s = loss - (1 - alpha) ||L x + c||^2 (loss = cost - robustness), so J_s = rho~ - alpha cost."""

    base: Any
    alpha: float

    def __getattr__(self, name: str) -> Any:
        """dim, shape, bounds, search_box, constraints, penalty, evaluations...: the base's."""
        if name in ("base", "alpha"):  # not set yet (copy, unpickling): no recursion through self.base
            raise AttributeError(name)
        return getattr(self.base, name)

    @property
    def quadratic(self) -> tuple[np.ndarray, np.ndarray] | None:
        q = getattr(self.base, "quadratic", None)
        return None if q is None else (np.sqrt(self.alpha) * q[0], np.sqrt(self.alpha) * q[1])

    def _dropped(self, X: np.ndarray) -> np.ndarray:
        """(1 - alpha) ||L x + c||^2 per row: what leaves the loss."""
        q = getattr(self.base, "quadratic", None)
        if q is None:
            return np.zeros(len(X))
        r = X @ q[0].T + q[1]
        return (1.0 - self.alpha) * np.sum(r * r, axis=1)  # type: ignore[no-any-return]

    def cost(self, X: np.ndarray) -> np.ndarray:
        """The cost part of each row's loss: alpha ||L x + c||^2 (the base's own where it has no quadratic)."""
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        q = self.quadratic
        if q is None:
            return np.asarray(self.base.cost(X)) if hasattr(self.base, "cost") else np.zeros(len(X))
        r = X @ q[0].T + q[1]
        return np.sum(r * r, axis=1)  # type: ignore[no-any-return]

    def f(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        return np.asarray(self.base.f(X)) - self._dropped(X)

    def f_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        f, g = self.base.f_and_grad(x)
        q = getattr(self.base, "quadratic", None)
        if q is None:
            return float(f), np.asarray(g)
        r = q[0] @ x + q[1]
        return float(f) - (1.0 - self.alpha) * float(r @ r), np.asarray(g) - 2.0 * (1.0 - self.alpha) * (q[0].T @ r)


@dataclass
class Satisfy:
    """Run ``inner`` (None: start at ``x0``); if its end is not satisfied, L-BFGS-B on J_s from it (see the
    module doc).

    ``cost``: alpha, the cost's weight in J_s relative to J's; ``beta``: the smooth semantics' beta of
    J_s (None: the scenario's; another value compiles a second objective, in ``prepare``);
    ``lbfgs``: the stage's optimiser (its relative-decrease test ``ftol`` far below scipy's default: the
    violated terms' pull is small); ``every``: the verdict is checked every so many of its iterations,
    and the stage stops at the first satisfying (and feasible) one."""

    cost: float = 0.0
    beta: float | None = None
    lbfgs: LBFGS = field(default_factory=lambda: LBFGS(iterations=100, ftol=1e-12, name="satisfy"))
    every: int = 5
    inner: Any = None
    name: str = ""

    def __post_init__(self) -> None:
        if not 0.0 <= self.cost <= 1.0:
            raise ValueError(f"Satisfy's cost weight must be in [0, 1], got {self.cost}")
        if self.beta is not None and not self.beta > 0:
            raise ValueError(f"Satisfy's beta must be a positive number or None, got {self.beta}")
        if self.every < 1:
            raise ValueError(f"Satisfy's every must be at least 1, got {self.every}")
        self.name = self.name or ("satisfy" if self.inner is None else f"{self.inner.name}+satisfy")

    @property
    def stages(self) -> tuple[Any, ...]:
        """The inner optimiser (``solve`` prepares each stage, this one last)."""
        return () if self.inner is None else (self.inner,)

    def prepare(self, problem: Any) -> None:
        """Compile J_s's gradient where ``beta`` asks for a second objective."""
        q = self._sharper(problem)
        if q is not problem:
            q.objective.value_and_grad(q.scenario.zero_controls(), q.initial)

    def _sharper(self, problem: Any) -> Any:
        """The problem at ``beta`` (the same scenario, initial state and seed), or ``problem`` itself."""
        s = getattr(problem, "scenario", None)
        if self.beta is None or s is None or s.params.beta == self.beta:
            return problem
        from strelc.synth.problem import Problem, objective_for

        beta = self.beta
        sharp = s.cached(("satisfy-beta", beta), lambda: dataclasses.replace(
            s, params=dataclasses.replace(s.params, beta=beta), _monitors={}, ball=s.ball_capacity))
        return Problem(sharp, problem.initial, objective_for(sharp, problem.objective.backend), problem.seed)

    def minimize(self, problem: Any, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> OptimizeResult:
        if self.inner is not None:
            r = self.inner.minimize(problem, seed=seed, callback=callback, x0=x0)
        else:
            x = np.zeros(problem.dim) if x0 is None else np.asarray(x0, dtype=np.float64)
            r = result_at(problem, self.name, x, problem.f_and_grad(x)[0], [], 0)
        check = getattr(problem, "satisfied", None)
        if check is None:
            return r
        if check(r.x):
            return dataclasses.replace(r, info=r.info | {"satisfy": "not needed"})
        q = self._sharper(problem)
        calls = {"n": 0}

        def done(x: np.ndarray) -> bool:  # the verdict every ``every`` iterations: stop at a satisfying iterate
            calls["n"] += 1
            return calls["n"] % self.every == 0 and check(x) and violation(problem, x)[0] <= TOL

        lbfgs = dataclasses.replace(self.lbfgs, until=done)
        stage = lbfgs.minimize(CostScaled(q, self.cost), seed=seed, callback=_after(callback, r.nit), x0=r.x)
        if q is not problem:
            problem.evaluations += q.evaluations
            problem.gradients += q.gradients
        info = r.info | {"satisfy_iterations": stage.nit}
        if not check(stage.x) or stage.violation > max(TOL, r.violation):
            return dataclasses.replace(r, info=info | {"satisfy": "failed"})
        fun, _ = problem.f_and_grad(stage.x)
        return result_at(problem, r.method, stage.x, fun, r.history, r.nit + stage.nit, **info, satisfy="kept")


def _after(callback: Callback | None, done: int) -> Callback | None:
    if callback is None:
        return None
    from strelc.synth.optimize import Progress

    return lambda p: callback(Progress(p.method, done + p.iteration, p.best, p.evaluations))
