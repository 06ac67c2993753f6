"""PSO+SQP, the paper's two-stage method: stage I PSO explores, stage II SQP refines its best particle."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from strelc.synth.optimizer import Callback
from strelc.synth.pso import PSO
from strelc.synth.sqp import SQP

if TYPE_CHECKING:
    from strelc.synth.problem import Problem
    from strelc.synth.result import Result


@dataclass
class PSOSQP:
    """Stage I: ``pso.swarm``; stage II: ``sqp.refine`` from the swarm's best (kept if SQP does worse)."""

    pso: PSO = field(default_factory=PSO)
    sqp: SQP = field(default_factory=SQP)
    name: str = "pso+sqp"

    def minimize(self, problem: Problem, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> Result:
        xp, fp, hist, it1 = self.pso.swarm(problem, seed, callback, x0, method=self.name)
        xs, fs, hist2, it2 = self.sqp.refine(problem, xp, callback, method=self.name, first_iteration=it1)
        x = xs if fs <= fp else xp
        return problem.result(x, self.name, history=hist + [max(h, hist[-1]) for h in hist2], iterations=it1 + it2,
                              pso_iterations=it1, sqp_iterations=it2, pso_objective=-fp)
