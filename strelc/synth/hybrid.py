"""PSO+SQP, the paper's two-stage method: stage I PSO explores, stage II SQP refines its best particle.

The same as ``Chain(PSO(), SQP())``, kept as a class of its own so that its two stages can be set
by name (``PSOSQP(pso=PSO(particles=128))``) and a dataset manifest records them as before.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from strelc.synth.optimize import Callback, Chain, OptimizeResult
from strelc.synth.pso import PSO
from strelc.synth.scp import SCP
from strelc.synth.sqp import SQP


@dataclass
class PSOSQP:
    """Stage I: ``pso``; stage II: ``sqp`` from the swarm's best (the better end is kept)."""

    pso: PSO = field(default_factory=PSO)
    sqp: SQP = field(default_factory=SQP)
    name: str = "pso+sqp"

    def minimize(self, problem: Any, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> OptimizeResult:
        return Chain(self.pso, self.sqp, name=self.name).minimize(problem, seed, callback, x0)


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
