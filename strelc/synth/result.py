"""What an optimiser hands back: the controls, their trajectory and an independent re-check.

``robustness`` is the objective's own (smooth) team robustness at time 0; ``exact_robustness``
is the same semantics with exact max/min (beta unset) and ``satisfied`` the boolean verdict,
both recomputed on NumPy from the rolled-out trace, so they do not depend on the optimiser's
backend or on the smoothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from strelc.synth.optimize import OptimizeResult, Progress

if TYPE_CHECKING:
    from strelc.agents.rollout import Rollout
    from strelc.synth.problem import Problem

EPS_MIN = 0.001  # the paper's eps_min: a run is kept (smooth success) when rho~_c >= eps_min
CONSTRAINT_TOL = 1e-6  # a constraint holds on a trace when violated by at most this (a distance)
__all__ = ["EPS_MIN", "Progress", "Result", "evaluate", "lift", "team_values", "verdict"]


@dataclass
class Result:
    """One synthesis run.  ``history`` is the best objective J per iteration."""

    method: str
    seed: int | None
    controls: np.ndarray  # (H, n_controlled, 2), admissible (bounded)
    trace: Rollout  # NumPy rollout of the controls (positions included)
    robustness: float  # smooth (the objective's) team robustness at t = 0
    exact_robustness: float  # same semantics, exact max/min
    satisfied: bool  # boolean semantics at t = 0
    cost: float  # gamma * sum ||u||^2
    objective: float  # robustness - cost
    seconds: float  # optimisation time, compilation excluded
    compile_seconds: float
    iterations: int
    evaluations: int
    history: list[float] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)
    constraints_satisfied: bool = True  # the scenario's [constraints] hold on the trace (within CONSTRAINT_TOL)
    constraint_violation: float = 0.0  # their largest violation on the trace (a distance)

    @property
    def smooth_success(self) -> bool:
        """The paper's success: rho~_c >= eps_min."""
        return self.robustness >= EPS_MIN

    def summary(self) -> dict[str, Any]:
        """The JSON-ready numbers (``strelc synth`` writes them to summary.json; an infinite exact
        robustness, an empty set under the definition's semantics, as the string "-Infinity")."""
        from strelc.jsonio import json_ready

        out = {"method": self.method, "seed": self.seed, "robustness": self.robustness,
                "exact_robustness": self.exact_robustness, "satisfied": self.satisfied,
                "smooth_success": self.smooth_success, "cost": self.cost, "objective": self.objective,
                "seconds": self.seconds, "compile_seconds": self.compile_seconds, "iterations": self.iterations,
                "evaluations": self.evaluations, "history": self.history,
                "constraints_satisfied": self.constraints_satisfied, "constraint_violation": self.constraint_violation,
                **{k: v for k, v in self.info.items() if isinstance(v, int | float | str | bool)}}
        return {k: json_ready(v) if isinstance(v, float | list) else v for k, v in out.items()}


def team_values(scenario: Any, trace: Any) -> tuple[float, float, bool]:
    """(smooth, exact, boolean) team values at t = 0 of a trace under the scenario's semantics, on NumPy."""
    smooth = float(scenario.monitor("numpy")(trace).team[0])
    exact = float(scenario.monitor("numpy", beta=None)(trace).team[0])
    return smooth, exact, verdict(scenario, trace)


def verdict(scenario: Any, trace: Any) -> bool:
    """The boolean semantics of the scenario's spec at t = 0 on a trace (the team's), on NumPy."""
    return bool(scenario.monitor("numpy", semantics="boolean", beta=None)(trace).team[0])


def lift(problem: Problem, r: OptimizeResult) -> Result:
    """The synthesis Result of an optimiser's end ``r`` on ``problem`` (the clock stops here)."""
    seconds, cpu = problem.elapsed, problem.cpu_elapsed
    return evaluate(problem, np.asarray(r.x, dtype=np.float64), r.method, [-h for h in r.history], r.nit, seconds,
                    r.info | {"cpu_seconds": cpu})


def evaluate(problem: Problem, x: np.ndarray, method: str, history: list[float], iterations: int, seconds: float,
             info: dict[str, Any]) -> Result:
    """Build the Result of decision ``x`` (see the module doc)."""
    s = problem.scenario
    u = s.dynamics.admissible(_np(), problem.controls(x))
    trace = s.rollout(u, backend="numpy", initial=problem.initial)
    smooth, exact, verdict = team_values(s, trace)
    cost = float(s.cost(u, states=trace.states, applied=True))  # u is admissible already
    worst = s.limits.violation(s.dynamics.model, trace.states) if s.limits else 0.0
    return Result(method=method, seed=problem.seed, controls=np.asarray(u), trace=trace, robustness=smooth,
                  exact_robustness=exact, satisfied=verdict, cost=cost, objective=smooth - cost, seconds=seconds,
                  compile_seconds=problem.objective.compile_seconds, iterations=iterations,
                  evaluations=problem.evaluations, history=[float(h) for h in history], info=info,
                  constraints_satisfied=worst <= CONSTRAINT_TOL, constraint_violation=worst)


def _np() -> Any:
    from strelc.backends import get_backend

    return get_backend("numpy")
