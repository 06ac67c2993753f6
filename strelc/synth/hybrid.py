"""PSO+SQP, the paper's two-stage method: stage I PSO explores, stage II SQP refines its best particle.

``Chain(PSO(), SQP())`` and, where the cost bought an unsatisfying end, the repair of
:mod:`strelc.synth.repair` (``repair=None`` turns it off); a class of its own so that its stages
can be set by name (``PSOSQP(pso=PSO(particles=128))``) and a dataset manifest records them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from strelc.synth.optimize import Callback, Chain, OptimizeResult
from strelc.synth.pso import PSO
from strelc.synth.repair import REPAIR_MARGIN, repaired
from strelc.synth.scp import SCP
from strelc.synth.sqp import SQP


@dataclass
class PSOSQP:
    """Stage I: ``pso``; stage II: ``sqp`` from the swarm's best (the better end is kept); then, if that end
    misses the spec by no more than its cost, ``sqp`` with rho~ >= ``repair`` from it (None: never)."""

    pso: PSO = field(default_factory=PSO)
    sqp: SQP = field(default_factory=SQP)
    repair: float | None = REPAIR_MARGIN
    name: str = "pso+sqp"

    def minimize(self, problem: Any, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> OptimizeResult:
        end = Chain(self.pso, self.sqp, name=self.name).minimize(problem, seed, callback, x0)
        return repaired(problem, end, self.sqp, self.repair, callback, self.name)


@dataclass
class PSOSCP:
    """PSO, then SCP from the swarm's best: ``Chain(PSO(), SCP())`` with its stages set by name."""

    pso: PSO = field(default_factory=PSO)
    scp: SCP = field(default_factory=SCP)
    name: str = "pso+scp"

    def prepare(self, problem: Any) -> None:
        self.scp.prepare(problem)

    def minimize(self, problem: Any, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> OptimizeResult:
        return Chain(self.pso, self.scp, name=self.name).minimize(problem, seed, callback, x0)
