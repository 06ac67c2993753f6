"""The optimiser protocol: anything with ``name`` and ``minimize(problem, seed, callback) -> Result``.

Built-in methods (PSO, SQP, PSO+SQP, SCP) implement it; so can a user's class::

    class RandomSearch:
        name = "random"

        def minimize(self, problem, seed=None, callback=None, x0=None):
            rng = np.random.default_rng(seed)
            lo, hi = problem.bounds
            X = rng.uniform(lo, hi, size=(512, problem.dim))
            f = problem.loss(X)                      # one batched monitor call
            return problem.result(X[f.argmin()], self.name, history=[-f.min()], iterations=1)
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from strelc.synth.problem import non_finite

if TYPE_CHECKING:
    from strelc.synth.problem import Problem
    from strelc.synth.result import Progress, Result

Callback = Callable[["Progress"], object]


@runtime_checkable
class Optimizer(Protocol):
    """Minimises ``problem.loss`` (= -J) inside ``problem.bounds``; returns ``problem.result(x, ...)``."""

    name: str

    def minimize(self, problem: Problem, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> Result: ...


def report(callback: Callback | None, method: str, iteration: int, best_loss: float, problem: Problem) -> None:
    """Tell the callback (progress bars) how far a run is; J = -loss."""
    if callback is not None:
        from strelc.synth.result import Progress

        callback(Progress(method, iteration, -float(best_loss), problem.evaluations))


def finite(values: np.ndarray, method: str, iteration: int, what: str) -> np.ndarray:
    """``values`` if all finite; otherwise a SynthError naming method, iteration and what."""
    if not np.all(np.isfinite(values)):
        raise non_finite(method, iteration, what)
    return values
