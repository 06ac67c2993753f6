"""``method="auto"`` (the default of ``strelc synth``): the method by the size of the decision vector.

Up to ``AUTO_MAX_DIM`` decision variables, the paper's PSO+SQP (the case study has 52: its results
do not move).  Above it, a 64-particle swarm in hundreds of dimensions stalls and SLSQP's dense QP
grows with the cube of the decision vector, so ``pso-knots+lbfgs`` runs instead: PSO (32 particles,
at most 15 iterations: a batched evaluation of a large team costs a large part of a second) over 4
knots per agent (:mod:`strelc.synth.knots`), then L-BFGS-B on the full controls from the swarm's best,
then, if that end's verdict is false, L-BFGS-B on the robustness without the cost until it holds
(:mod:`strelc.synth.satisfy`: on large teams J's optimum ends a few agents just short of the goal).
The threshold and the stages' sizes were set by ``benchmarks/synth_scale.py`` (docs/results.md).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from strelc.synth.knots import OnKnots
from strelc.synth.lbfgs import LBFGS
from strelc.synth.optimize import Callback, Chain, OptimizeResult
from strelc.synth.pso import PSO
from strelc.synth.satisfy import Satisfy

AUTO_MAX_DIM = 128  # pso+sqp up to this many decision variables, pso-knots+lbfgs above


@dataclass
class PSOKnotsLBFGS:
    """Stage I: ``pso`` on ``knots`` knots per agent and component; stage II: ``lbfgs`` on the full controls
    from the swarm's best (the better end is kept): ``Chain(OnKnots(PSO(), 4), LBFGS())`` with its stages
    set by name; stage III (``satisfy``, :class:`strelc.synth.satisfy.Satisfy`; None: none): where that end's
    verdict is false, L-BFGS-B on the robustness with the cost scaled down, kept if it satisfies."""

    pso: PSO = field(default_factory=lambda: PSO(particles=32, iterations=15))
    knots: int = 4
    lbfgs: LBFGS = field(default_factory=LBFGS)
    satisfy: Satisfy | None = field(default_factory=Satisfy)
    name: str = "pso-knots+lbfgs"

    @property
    def stages(self) -> tuple[Any, ...]:
        chain = Chain(OnKnots(self.pso, self.knots, name="pso-knots"), self.lbfgs, name=self.name)
        return (chain,) if self.satisfy is None else (dataclasses.replace(self.satisfy, inner=chain, name=self.name),)

    def minimize(self, problem: Any, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> OptimizeResult:
        return self.stages[0].minimize(problem, seed, callback, x0)  # type: ignore[no-any-return]


def choose(dim: int) -> tuple[str, str]:
    """The method ``auto`` picks for ``dim`` decision variables, and why (one phrase)."""
    if dim <= AUTO_MAX_DIM:
        return "pso+sqp", f"{dim} decision variables <= {AUTO_MAX_DIM}"
    return "pso-knots+lbfgs", f"{dim} decision variables > {AUTO_MAX_DIM}"
