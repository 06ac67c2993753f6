"""Receding-horizon control: re-solve the synthesis problem at every step from the state reached.

At step k the positions q[0..k] are facts (what the team did, disturbances included) and the
decision is the rest of the plan u[k..H-1]; the objective is still the spec's robustness at
time 0 of the whole trajectory, past and planned, so the horizon shrinks as the spec's windows
pass.  Step 0 solves the full problem (PSO+SQP by default); every later step warm-starts SQP
from the tail of the previous plan.  One jax compilation serves every step: the past is a
padded (H+1, N, 2) array and k a traced index.  Single-integrator dynamics only (their state is
the position; other models also carry velocities or headings that a position history does not
give back).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from strelc.synth.hybrid import PSOSQP
from strelc.synth.problem import Problem, SynthError
from strelc.synth.result import team_values
from strelc.synth.sqp import SQP

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario


@dataclass
class TailObjective:
    """J over the plan's tail u[k..H-1] given the positions so far (jax, compiled once per scenario)."""

    scenario: Scenario
    _vg: Any = field(default=None, repr=False)
    _float64: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        import jax
        import jax.numpy as jnp

        from strelc.agents.dynamics import team_positions
        from strelc.agents.rollout import trace_of

        s = self.scenario
        if s.dynamics.model != "single_integrator":
            raise SynthError(f"receding-horizon control needs single_integrator dynamics, not {s.dynamics.model}")
        monitor = s.monitor("jax")
        B = monitor._B
        H = s.horizon

        def value(u: Any, past: Any, k: Any) -> Any:
            steps = jnp.arange(H + 1)
            ahead = team_positions(B, s.dynamics, past[k], jnp.roll(u, -k, axis=0), s.controlled)
            positions = jnp.where((steps <= k)[:, None, None], past, ahead[jnp.clip(steps - k, 0, H)])
            tr = trace_of(s, positions, B)
            team = monitor.robustness(tr.signals, s.attribute_arrays, tr.adjacency, tr.edges).team
            return team[0] - s.cost(u * (steps[:H] >= k)[:, None, None], backend=B)

        from strelc.backends.jax_cache import jit_cached
        from strelc.cache import digest

        self._vg = jit_cached(jax.value_and_grad(value), digest("mpc-tail", s))
        self._float64 = B.float64

    def loss_and_grad(self, tail: np.ndarray, past: np.ndarray, k: int) -> tuple[float, np.ndarray]:
        H, nc = self.scenario.horizon, self.scenario.n_controlled
        u = np.zeros((H, nc, 2))
        u[k:] = tail.reshape(H - k, nc, 2)
        with self._float64():  # float64 whatever the user's jax setting
            v, g = self._vg(u, past, k)
            return -float(v), -np.asarray(g)[k:].ravel()


@dataclass
class _Tail:
    """The optimiser protocol (what SQP.refine reads of it), for the tail problem at step k."""

    objective: TailObjective
    past: np.ndarray
    k: int
    lower: np.ndarray
    upper: np.ndarray
    evaluations: int = 0

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lower, self.upper

    def f_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        self.evaluations += 1
        return self.objective.loss_and_grad(x, self.past, self.k)


@dataclass
class MPCRun:
    """A closed-loop run: the realised positions and controls, their exact verdict, and timings."""

    positions: np.ndarray  # (H+1, N, 2), disturbances included
    controls: np.ndarray  # (H, n_controlled, 2) applied
    exact_robustness: float
    satisfied: bool
    first_seconds: float  # the step-0 solve
    step_seconds: list[float]  # each re-plan after it
    open_loop_controls: np.ndarray | None = None  # the step-0 plan
    open_loop_positions: np.ndarray | None = None  # the step-0 plan applied blindly, same disturbances
    open_loop_satisfied: bool | None = None
    robustness: float = float("nan")  # the smooth team value of the realised trajectory
    open_loop_robustness: float | None = None  # smooth and exact values of the blind run
    open_loop_exact_robustness: float | None = None


@dataclass
class RecedingHorizon:
    """Closed-loop control by re-planning (see the module doc); ``noise`` is the standard deviation of
    a Gaussian disturbance added to every controlled agent's position at every step."""

    first: Any = field(default_factory=PSOSQP)
    replan: SQP = field(default_factory=lambda: SQP(iterations=30))

    def run(self, scenario: Scenario, initial: np.ndarray | None = None, seed: int | None = None,
            noise: float = 0.0, open_loop: bool = True) -> MPCRun:
        from strelc.synth import solve

        problem = Problem.from_scenario(scenario, seed=seed, initial=initial)
        tail = scenario.cached(TailObjective, lambda: TailObjective(scenario))  # compiled once per scenario
        plan = solve(problem, self.first, seed=seed)
        first_seconds = plan.seconds
        H, nc = scenario.horizon, scenario.n_controlled
        lo, hi = problem.bounds
        lo3, hi3 = problem.controls(lo), problem.controls(hi)
        push = disturbance(seed, noise, H, nc)
        u_plan = np.asarray(plan.controls, dtype=np.float64).copy()
        past = np.repeat(problem.initial[None], H + 1, axis=0)
        applied = np.zeros((H, nc, 2))
        step_seconds: list[float] = []
        for k in range(H):
            if k > 0:
                t0 = time.perf_counter()
                sub = _Tail(tail, past, k, lo3[k:].ravel(), hi3[k:].ravel())
                x, _, _, _ = self.replan.refine(sub, u_plan[k:].ravel())  # type: ignore[arg-type]
                u_plan[k:] = x.reshape(H - k, nc, 2)
                step_seconds.append(time.perf_counter() - t0)
            applied[k] = np.clip(u_plan[k], lo3[k], hi3[k])
            _advance(scenario, past, k, applied[k], push[k])
        smooth, exact, verdict = _values(scenario, past)
        out = MPCRun(past, applied, exact, verdict, first_seconds, step_seconds, robustness=smooth)
        if open_loop:
            blind = apply_open_loop(scenario, problem.initial, np.asarray(plan.controls), push)
            out.open_loop_controls = np.asarray(plan.controls)
            out.open_loop_positions = blind
            out.open_loop_robustness, out.open_loop_exact_robustness, out.open_loop_satisfied = _values(scenario, blind)
        return out

    def config(self) -> dict[str, Any]:
        """The two optimisers' parameters (what a dataset manifest records)."""
        import dataclasses

        return {"first": {"method": getattr(self.first, "name", type(self.first).__name__),
                          **(dataclasses.asdict(self.first) if dataclasses.is_dataclass(self.first)
                             and not isinstance(self.first, type) else {})},
                "replan": {"method": self.replan.name, **dataclasses.asdict(self.replan)}}


def disturbance(seed: int | None, noise: float, horizon: int, n_controlled: int) -> np.ndarray:
    """The position disturbance (H, n_controlled, 2) of the start ``seed``: N(0, noise^2) per component and
    step, drawn from its own stream (:func:`strelc.seeds.disturbance_rng`) so that every controller run
    from that start meets the same one."""
    from strelc.seeds import disturbance_rng

    return noise * disturbance_rng(seed).standard_normal((horizon, n_controlled, 2))


def apply_open_loop(scenario: Scenario, initial: np.ndarray, controls: np.ndarray, push: np.ndarray) -> np.ndarray:
    """Positions (H+1, N, 2) of a fixed plan ``controls`` (H, nc, 2) run blind under the disturbance ``push``."""
    positions = np.repeat(np.asarray(initial, dtype=np.float64)[None], scenario.horizon + 1, axis=0)
    for k in range(scenario.horizon):
        _advance(scenario, positions, k, controls[k], push[k])
    return positions


def _values(scenario: Scenario, positions: np.ndarray) -> tuple[float, float, bool]:
    """Smooth and exact team robustness and the verdict of a realised trajectory."""
    from strelc.agents.rollout import trace_of

    return team_values(scenario, trace_of(scenario, positions))


def _advance(scenario: Scenario, positions: np.ndarray, k: int, u: np.ndarray, disturbance: np.ndarray) -> None:
    """positions[k+1] from positions[k]: the controlled agents take u (single integrator) plus the disturbance."""
    ctrl = list(scenario.controlled)
    positions[k + 1] = positions[k]
    positions[k + 1, ctrl] = positions[k, ctrl] + scenario.dynamics.dt * u + disturbance
