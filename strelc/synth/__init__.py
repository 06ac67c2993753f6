"""Control synthesis: the paper's Problem 1 for any scenario and spec, and the optimisers.

>>> from strelc.agents import load_scenario
>>> from strelc.synth import Problem, solve
>>> s = load_scenario("examples/manet/scenario.toml")
>>> r = solve(Problem.from_scenario(s, seed=3), "pso+sqp", seed=3)
>>> r.satisfied, r.robustness, r.seconds

Methods: ``pso``, ``sqp``, ``pso+sqp`` (the paper's), ``scp`` (cvxpy), ``pso+scp``, ``lbfgs``
(first order, for large decision vectors), ``pso-knots+lbfgs`` (PSO over a few knots per agent,
then L-BFGS, then L-BFGS on the robustness alone where that end is not satisfied (``Satisfy``):
large teams, long horizons), ``auto`` (one of pso+sqp and pso-knots+lbfgs by the
size of the decision vector, :mod:`strelc.synth.auto`), any composition ``Chain(PSO(), SCP())``, and any
object with a ``name`` and ``minimize(problem, seed=, callback=, x0=)`` returning an
:class:`OptimizeResult` (the :class:`Optimizer` protocol of :mod:`strelc.synth.optimize`, which
knows nothing of scenarios: a :class:`Problem` is one problem that follows it).
See docs/synthesis.md.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from strelc.synth.auto import PSOKnotsLBFGS, choose
from strelc.synth.errors import SynthError
from strelc.synth.hybrid import PSOSCP, PSOSQP
from strelc.synth.knots import KnotProblem, OnKnots
from strelc.synth.lbfgs import LBFGS
from strelc.synth.optimize import (
    Callback,
    Chain,
    Constraint,
    FunctionProblem,
    Minimizable,
    Optimizer,
    OptimizeResult,
    Progress,
)
from strelc.synth.problem import Objective, Problem
from strelc.synth.pso import PSO
from strelc.synth.result import EPS_MIN, Result, lift
from strelc.synth.satisfy import Satisfy
from strelc.synth.scp import SCP
from strelc.synth.sqp import SQP

METHODS: dict[str, Callable[..., Any]] = {"pso": PSO, "sqp": SQP, "pso+sqp": PSOSQP, "scp": SCP, "pso+scp": PSOSCP,
                                          "lbfgs": LBFGS, "pso-knots+lbfgs": PSOKnotsLBFGS}
AUTO = "auto"  # a method name: one of METHODS by the problem's size (strelc.synth.auto.choose)

__all__ = ["AUTO", "EPS_MIN", "LBFGS", "METHODS", "PSO", "PSOSCP", "PSOSQP", "SCP", "SQP", "Callback", "Chain",
           "Constraint", "FunctionProblem", "KnotProblem", "Minimizable", "Objective", "OnKnots", "OptimizeResult",
           "Optimizer", "PSOKnotsLBFGS", "Problem", "Progress", "Result", "Satisfy", "SynthError", "choose",
           "get_method", "solve"]


def get_method(method: str | Optimizer, **options: Any) -> Optimizer:
    """An optimiser from a name in METHODS (with its options) or an Optimizer object."""
    if not isinstance(method, str):
        if not isinstance(method, Optimizer):
            raise SynthError(f"{type(method).__name__} is not an optimiser (it needs a name and minimize())")
        return method
    if method not in METHODS:
        raise SynthError(f"unknown method '{method}' (expected one of: {', '.join(METHODS)})")
    return METHODS[method](**options)  # type: ignore[no-any-return]


def _batch(opt: Any, dim: int) -> int:
    """The batch size the optimiser evaluates (a PSO stage's swarm on ``dim`` variables), for compiling that
    form first."""
    if isinstance(opt, PSO):
        return opt.size(dim)
    for inner in (*getattr(opt, "stages", ()), getattr(opt, "pso", None)):
        if inner is not None and (b := _batch(inner, dim)) != 64:
            return b
    return 64


def _prepare(opt: Any, problem: Problem) -> None:
    for inner in getattr(opt, "stages", ()):
        _prepare(inner, problem)
    if hasattr(opt, "prepare"):
        opt.prepare(problem)


def solve(problem: Problem, method: str | Optimizer = "pso+sqp", seed: int | None = None,
          callback: Callback | None = None, x0: Any = None, **options: Any) -> Result:
    """Compile the objective (and the method's own set-up, e.g. SCP's subproblem) apart from the timed
    run, start the clock, run ``method``; its end lifted to a synthesis :class:`Result`.  ``"auto"`` picks
    the method by ``problem.dim`` and says so in the result's ``info["auto"]`` (summary.json's ``auto``);
    ``info["spatial"]`` names the spatial forms the objective compiled (``dense`` or ``ball K``)."""
    why = None
    if method == AUTO:
        method, why = choose(problem.dim)
    opt = get_method(method, **options)
    problem.compile(batch=_batch(opt, problem.dim))
    t0 = time.perf_counter()
    _prepare(opt, problem)
    problem.objective.compile_seconds += time.perf_counter() - t0
    problem.begin()
    end = opt.minimize(problem, seed=seed, callback=callback, x0=x0)
    result = end if isinstance(end, Result) else lift(problem, end)  # an optimiser may lift its own end
    if why is not None:
        result.info["auto"] = why
    result.info["spatial"] = problem.objective.form  # the form at the end (a ball overflow grows it)
    if problem.objective.regrown:
        result.info["ball_regrown"] = problem.objective.regrown
    return result
