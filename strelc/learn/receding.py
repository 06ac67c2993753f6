"""The receding-horizon controller as a dataset job (method ``mpc``): one closed-loop run per start."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from strelc.learn.jobs import Record, failed, kind_settings, register
from strelc.synth.mpc import RecedingHorizon

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario
    from strelc.agents.separation import SeparationFilter


@register
@dataclass(frozen=True)
class Receding:
    """One closed-loop receding-horizon run from seed ``seed``'s initial state, under the disturbance
    ``strelc.synth.mpc.disturbance(seed, noise, ...)``; the step-0 plan run blind under the same
    disturbance is kept beside it (``open_loop_*``).  ``shield``: every applied control passes this
    separation filter (the record's ``filter_changed``: the steps it changed; the blind plan is not
    filtered)."""

    kind: ClassVar[str] = "mpc"
    noise: float = 0.0
    backend: str = "jax"
    controller: RecedingHorizon = field(default_factory=RecedingHorizon, compare=False)
    shield: SeparationFilter | None = None

    @property
    def name(self) -> str:
        return "mpc"

    def run(self, scenario: Scenario, seed: int) -> Record:
        from strelc.synth import EPS_MIN

        t0 = time.perf_counter()
        run = self.controller.run(scenario, seed=seed, noise=self.noise, shield=self.shield)
        seconds = time.perf_counter() - t0
        smooth, exact, verdict = run.robustness, run.exact_robustness, run.satisfied
        blind = run.open_loop_robustness, run.open_loop_exact_robustness, run.open_loop_satisfied
        assert run.open_loop_positions is not None and blind[0] is not None and blind[1] is not None
        if not np.isfinite(smooth) or np.isnan(exact):
            return failed(seed, "non-finite robustness", seconds)
        cost = float(scenario.cost(run.controls, states=run.states))
        return {"seed": seed, "status": "ok", "error": "", "method": self.name,
                "initial": np.asarray(run.positions[0], dtype=np.float64),
                "positions": np.asarray(run.positions, dtype=np.float64),
                "controls": np.asarray(run.controls, dtype=np.float64),
                "robustness": float(smooth), "exact_robustness": float(exact), "satisfied": bool(verdict),
                "kept": bool(smooth >= EPS_MIN), "cost": cost, "seconds": seconds,
                "compile_seconds": 0.0, "first_seconds": float(run.first_seconds),
                "replan_seconds": float(np.mean(run.step_seconds)) if run.step_seconds else 0.0,
                "open_loop_robustness": float(blind[0]), "open_loop_exact_robustness": float(blind[1]),
                "open_loop_satisfied": bool(blind[2]),
                "open_loop_positions": np.asarray(run.open_loop_positions, dtype=np.float64),
                **({} if run.filter_changed is None else {"filter_changed": run.filter_changed})}

    def config(self) -> Any:
        return self.controller.config()

    def settings(self) -> dict[str, Any]:
        filtered = {} if self.shield is None else {"filter": self.shield.to_dict()}  # unfiltered: as before
        return kind_settings(self, {"noise": float(self.noise), **filtered})
