"""Control synthesis: the paper's Problem 1 for any scenario and spec, and the optimisers.

>>> from strelc.agents import load_scenario
>>> from strelc.synth import Problem, solve
>>> s = load_scenario("examples/manet/scenario.toml")
>>> r = solve(Problem.from_scenario(s, seed=3), "pso+sqp", seed=3)
>>> r.satisfied, r.robustness, r.seconds

Methods: ``pso``, ``sqp``, ``pso+sqp`` (the paper's), ``scp`` (cvxpy), and any object with a
``name`` and ``minimize(problem, seed=, callback=, x0=)`` (the :class:`Optimizer` protocol).
See docs/synthesis.md.
"""

from __future__ import annotations

import time
from typing import Any

from strelc.synth.hybrid import PSOSQP
from strelc.synth.optimizer import Callback, Optimizer
from strelc.synth.problem import Objective, Problem, SynthError
from strelc.synth.pso import PSO
from strelc.synth.result import EPS_MIN, Progress, Result
from strelc.synth.scp import SCP
from strelc.synth.sqp import SQP

METHODS: dict[str, type] = {"pso": PSO, "sqp": SQP, "pso+sqp": PSOSQP, "scp": SCP}

__all__ = ["EPS_MIN", "METHODS", "PSO", "PSOSQP", "SCP", "SQP", "Callback", "Objective", "Optimizer", "Problem",
           "Progress", "Result", "SynthError", "get_method", "solve"]


def get_method(method: str | Optimizer, **options: Any) -> Optimizer:
    """An optimiser from a name in METHODS (with its options) or an Optimizer object."""
    if not isinstance(method, str):
        if not isinstance(method, Optimizer):
            raise SynthError(f"{type(method).__name__} is not an optimiser (it needs a name and minimize())")
        return method
    if method not in METHODS:
        raise SynthError(f"unknown method '{method}' (expected one of: {', '.join(METHODS)})")
    return METHODS[method](**options)  # type: ignore[no-any-return]


def solve(problem: Problem, method: str | Optimizer = "pso+sqp", seed: int | None = None,
          callback: Callback | None = None, x0: Any = None, **options: Any) -> Result:
    """Compile the objective (and the method's own set-up, e.g. SCP's QP) apart from the timed run,
    start the clock, run ``method``; the Result."""
    opt = get_method(method, **options)
    pso = opt if isinstance(opt, PSO) else getattr(opt, "pso", None)
    problem.compile(batch=pso.particles if isinstance(pso, PSO) else 64)
    if hasattr(opt, "prepare"):
        t0 = time.perf_counter()
        opt.prepare(problem)
        problem.objective.compile_seconds += time.perf_counter() - t0
    problem.begin()
    return opt.minimize(problem, seed=seed, callback=callback, x0=x0)
