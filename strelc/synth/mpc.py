"""Receding-horizon control: re-solve the synthesis problem at every step from the state reached.

At step k the positions q[0..k] are facts (what the team did, disturbances included) and the
decision is the rest of the plan u[k..H-1]; the objective is still the spec's robustness at
time 0 of the whole trajectory, past and planned, so the horizon shrinks as the spec's windows
pass.  Step 0 solves the full problem (PSO+SQP by default); every later step warm-starts SQP
from the tail of the previous plan.  One jax compilation serves every step: the past is a
padded (H+1, N, 2) array, k a traced index, and the plan ahead starts from the controlled
agents' state at k (positions, and the velocity or heading the model carries), so every
dynamics model re-plans.  The loop is :func:`strelc.agents.simulate.simulate` of
:class:`RecedingHorizonPolicy`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from strelc.synth.hybrid import PSOSQP
from strelc.synth.optimize import Constraint
from strelc.synth.problem import PENALTY, Decisions, Problem, SynthError
from strelc.synth.result import team_values
from strelc.synth.sqp import SQP
from strelc.synth.states import StateMap
from strelc.synth.states import constraints as state_constraints

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario
    from strelc.agents.separation import SeparationFilter


@dataclass
class TailObjective:
    """J over the plan's tail u[k..H-1], given the positions, the controlled agents' states and the controls
    so far (jax, compiled once per scenario): the spec's robustness of the whole trajectory minus the
    ``[cost]``: the control term of u[k..H-1] (what is still to spend) and the state terms (velocity,
    position, terminal) of the whole trajectory's states, the past ones a constant.  At k = 0 it is the
    synthesis problem's J."""

    scenario: Scenario
    _vg: Any = field(default=None, repr=False)
    _float64: Any = field(default=None, repr=False)
    ball: int | None = field(default=None, init=False)  # the ball capacity compiled (grows on an overflow)
    regrown: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        self.ball = self.scenario.ball_capacity
        self._build()

    def _build(self) -> None:
        import jax
        import jax.numpy as jnp

        from strelc.agents.dynamics import place_controlled
        from strelc.agents.rollout import trace_of

        s = self.scenario
        monitor = s.monitor("jax", ball=self.ball)
        B = monitor._B
        H = s.horizon

        def value(u: Any, past: Any, states: Any, k: Any) -> Any:
            steps = jnp.arange(H + 1)
            ahead = s.dynamics.states(B, states[k], jnp.roll(u, -k, axis=0))
            full = jnp.where((steps <= k)[:, None, None], states, ahead[jnp.clip(steps - k, 0, H)])
            moved = place_controlled(B, past[k], s.dynamics.positions(full), s.controlled)
            positions = jnp.where((steps <= k)[:, None, None], past, moved)
            tr = trace_of(s, positions, B)
            team = monitor.robustness(tr.signals, s.attribute_arrays, tr.adjacency, tr.edges, at=0).team
            return team[0] - s.cost(u * (steps[:H] >= k)[:, None, None], backend=B, states=full)

        from strelc.backends.jax_cache import jit_cached
        from strelc.cache import digest

        self._vg = jit_cached(jax.value_and_grad(value), digest("mpc-tail", s, self.ball))
        self._float64 = B.float64

    def loss_and_grad(self, tail: np.ndarray, past: np.ndarray, k: int,
                      states: np.ndarray) -> tuple[float, np.ndarray]:
        """-J and its gradient in the tail; ``past`` (H+1, N, 2) the team's positions and ``states``
        (H+1, nc, S) the controlled agents' states up to k (padding after)."""
        H, nc = self.scenario.horizon, self.scenario.n_controlled
        u = np.zeros((H, nc, 2))
        u[k:] = tail.reshape(H - k, nc, 2)
        from strelc.agents.ball import regrowing

        def run() -> tuple[float, np.ndarray]:
            with self._float64():  # float64 whatever the user's jax setting
                v, g = self._vg(u, past, states, k)
                return -float(v), -np.asarray(g)[k:].ravel()

        return regrowing(self, run)  # type: ignore[no-any-return]


class TailStates(StateMap):
    """The tail decision u[k..H-1] -> the controlled agents' states k..H, from the state reached at k."""

    def start(self, B: Any) -> Any:
        tail: _Tail = self.problem  # type: ignore[assignment]
        return B.asarray(tail.states[tail.k])


@dataclass
class _Tail(Decisions):
    """The optimiser protocol (what SQP.refine reads of it) for the tail problem at step k: the tail
    objective, and the scenario's ``[constraints]`` on the states from k on (those of the synthesis
    problem, :func:`strelc.synth.states.constraints`, on :class:`TailStates`)."""

    objective: TailObjective
    past: np.ndarray
    k: int
    lower: np.ndarray
    upper: np.ndarray
    states: np.ndarray
    evaluations: int = 0

    @property
    def scenario(self) -> Scenario:
        return self.objective.scenario

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.scenario.horizon - self.k, self.scenario.n_controlled, 2)

    @property
    def dim(self) -> int:
        return int(np.prod(self.shape))

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lower, self.upper

    @property
    def penalty(self) -> float:
        return PENALTY

    @cached_property
    def constraints(self) -> tuple[Constraint, ...]:
        return state_constraints(self, TailStates(self))  # type: ignore[arg-type]

    def f_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        self.evaluations += 1
        return self.objective.loss_and_grad(x, self.past, self.k, self.states)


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
    states: np.ndarray | None = None  # (H+1, n_controlled, S): the controlled agents' realised states
    filter_changed: int | None = None  # behind a separation filter: the steps whose control it changed


@dataclass
class RecedingHorizon:
    """Closed-loop control by re-planning (see the module doc); ``noise`` is the standard deviation of
    a Gaussian disturbance added to every controlled agent's position at every step.  The compiled
    tail objective is kept on the scenario (``Scenario.cached``)."""

    first: Any = field(default_factory=PSOSQP)
    replan: SQP = field(default_factory=lambda: SQP(iterations=30))

    def tail(self, scenario: Scenario) -> TailObjective:
        """The compiled tail objective of ``scenario`` (kept on the scenario: compiled once per scenario)."""
        return scenario.cached(TailObjective, lambda: TailObjective(scenario))  # type: ignore[no-any-return]

    def policy(self, scenario: Scenario, seeds: list[int | None]) -> RecedingHorizonPolicy:
        """The :class:`RecedingHorizonPolicy` of one team per seed (the seed of its optimisers)."""
        return RecedingHorizonPolicy(self, scenario, seeds)

    def run(self, scenario: Scenario, initial: np.ndarray | None = None, seed: int | None = None,
            noise: float = 0.0, open_loop: bool = True, shield: SeparationFilter | None = None) -> MPCRun:
        """One closed-loop run; ``shield``: each step's control (the plan's, in the box) then passes the
        separation filter (:class:`strelc.agents.separation.Filtered`) and the next re-plan starts from
        where the filtered step went.  The step-0 plan run blind (``open_loop``) is never filtered."""
        from strelc.agents.simulate import OpenLoop, simulate

        q0 = Problem.from_scenario(scenario, seed=seed, initial=initial).initial
        H, nc = scenario.horizon, scenario.n_controlled
        push = disturbance(seed, noise, H, nc)
        policy = self.policy(scenario, [seed])
        loop: Any = policy
        if shield is not None:
            from strelc.agents.separation import Filtered

            loop = Filtered(scenario, policy, shield)  # a filter for other dynamics fails here, before any solve
        run = simulate(scenario, loop, q0[None], push[None])
        past, applied = np.asarray(run.positions[0]), np.asarray(run.controls[0])
        smooth, exact, verdict = _values(scenario, past)
        team = policy.teams[0]
        out = MPCRun(past, applied, exact, verdict, team.first_seconds, team.step_seconds, robustness=smooth,
                     states=np.asarray(run.states[0]),
                     filter_changed=None if shield is None else int(loop.projection.changed))
        if open_loop:
            plan = team.first_plan
            blind = np.asarray(simulate(scenario, OpenLoop(plan[None]), q0[None], push[None]).positions[0])
            out.open_loop_controls = plan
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


@dataclass
class _Team:
    """One team's re-planning: its plan, the positions and states it reached, its search box and timings."""

    plan: np.ndarray  # (H, nc, 2), re-planned from each step on
    first_plan: np.ndarray  # the step-0 plan
    past: np.ndarray  # (H+1, N, 2): the positions reached so far (the rest padding)
    states: np.ndarray  # (H+1, nc, S): the controlled agents' states reached so far (the rest padding)
    lower: np.ndarray  # (H, nc, 2)
    upper: np.ndarray
    first_seconds: float
    step_seconds: list[float] = field(default_factory=list)


class RecedingHorizonPolicy:
    """The receding horizon as a :class:`strelc.agents.simulate.Policy`: ``reset`` solves each team's full
    problem from its start (PSO+SQP, seeded by its seed), ``act`` at step k > 0 re-plans the tail by
    SQP from the state reached and returns the plan's control at k."""

    def __init__(self, controller: RecedingHorizon, scenario: Scenario, seeds: list[int | None]) -> None:
        self.controller, self.scenario, self.seeds = controller, scenario, list(seeds)
        self.teams: list[_Team] = []

    def reset(self, batch: int, initial: Any) -> None:
        from strelc.synth import solve

        if batch != len(self.seeds):
            raise SynthError(f"a receding-horizon policy for {len(self.seeds)} teams run on {batch} starts")
        s, H = self.scenario, self.scenario.horizon
        self.tail = self.controller.tail(s)
        self.teams = []
        for q0, seed in zip(np.asarray(initial.positions, dtype=np.float64), self.seeds, strict=True):
            problem = Problem.from_scenario(s, seed=seed, initial=q0)
            plan = solve(problem, self.controller.first, seed=seed)
            lo, hi = problem.bounds
            u = np.asarray(plan.controls, dtype=np.float64)
            s0 = np.asarray(initial.state, dtype=np.float64)[len(self.teams)]
            self.teams.append(_Team(u.copy(), u, np.repeat(problem.initial[None], H + 1, axis=0),
                                    np.repeat(s0[None], H + 1, axis=0), problem.controls(lo), problem.controls(hi),
                                    plan.seconds))

    def act(self, observation: Any, k: int) -> np.ndarray:
        H, nc = self.scenario.horizon, self.scenario.n_controlled
        out = []
        for team, q, state in zip(self.teams, np.asarray(observation.positions), np.asarray(observation.state),
                                  strict=True):
            team.past[k], team.states[k] = q, state
            if k > 0:
                t0 = time.perf_counter()
                sub = _Tail(self.tail, team.past, k, team.lower[k:].ravel(), team.upper[k:].ravel(), team.states)
                x, _, _, _ = self.controller.replan.refine(sub, team.plan[k:].ravel())  # type: ignore[arg-type]
                team.plan[k:] = x.reshape(H - k, nc, 2)
                team.step_seconds.append(time.perf_counter() - t0)
            team.plan[k] = np.clip(team.plan[k], team.lower[k], team.upper[k])  # what step k applies (raw)
            out.append(team.plan[k].copy())
        return np.stack(out)


def disturbance(seed: int | None, noise: float, horizon: int, n_controlled: int) -> np.ndarray:
    """The position disturbance (H, n_controlled, 2) of the start ``seed``: N(0, noise^2) per component and
    step, drawn from its own stream (:func:`strelc.seeds.disturbance_rng`) so that every controller run
    from that start meets the same one."""
    from strelc.seeds import disturbance_rng

    return noise * disturbance_rng(seed).standard_normal((horizon, n_controlled, 2))


def apply_open_loop(scenario: Scenario, initial: np.ndarray, controls: np.ndarray, push: np.ndarray) -> np.ndarray:
    """Positions (H+1, N, 2) of a fixed plan ``controls`` (H, nc, 2) run blind under the disturbance ``push``
    (:class:`strelc.agents.simulate.OpenLoop`)."""
    from strelc.agents.simulate import OpenLoop, simulate

    plan = np.asarray(controls, dtype=np.float64)[None]
    run = simulate(scenario, OpenLoop(plan), np.asarray(initial)[None], np.asarray(push)[None])
    return np.asarray(run.positions[0])


def _values(scenario: Scenario, positions: np.ndarray) -> tuple[float, float, bool]:
    """Smooth and exact team robustness and the verdict of a realised trajectory."""
    from strelc.agents.rollout import trace_of

    return team_values(scenario, trace_of(scenario, positions))
