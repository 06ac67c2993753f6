"""One closed loop for every controller: a :class:`Policy` picks the controls, the dynamics move the team.

    run = simulate(scenario, policy, initial, disturbance=None, backend="numpy")

At each step k the policy sees an :class:`Observation` (the team's positions and the controlled
agents' state at k) and returns raw controls u[k] (B, nc, 2); the bounds make them admissible,
:meth:`strelc.agents.dynamics.Dynamics.step` moves the state, a disturbance (if any) is added
to the state, and the agents that are not controlled stay where they started.  The
open-loop plan, the receding horizon, the learned LSTM (NumPy and torch) and DAgger's
tracking law are policies of this one loop.  The connection graph at step k is a function of
the positions at k only, so the trace is made after the loop (:attr:`Run.trace`).

A fast form of the loop for one kind of policy (the LSTM folded into a NumPy stepper) is
registered with :func:`register_fast_form`; ``simulate`` uses it where it applies, and the
tests run every fast form against this loop bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import numpy as np

from strelc.backends import get_backend
from strelc.diagnostics import StrelError

if TYPE_CHECKING:
    from strelc.agents.rollout import Rollout
    from strelc.agents.scenario import Scenario

Array = Any


class Observation(NamedTuple):
    """What a policy sees at step k: ``positions`` (B, N, 2) of the whole team and ``state`` (B, nc, S)
    of the controlled agents (positions first, then what the model carries: velocity, heading)."""

    positions: Array
    state: Array


class Policy(Protocol):
    """A controller in the closed loop.  ``reset`` starts ``batch`` runs from their initial observation;
    ``act(observation, k)`` returns the raw controls (B, nc, 2) of step k (the bounds apply after)."""

    def reset(self, batch: int, initial: Observation) -> None: ...

    def act(self, observation: Observation, k: int) -> Array: ...


@dataclass
class Run:
    """A simulated run: ``positions`` (B, H+1, N, 2), ``states`` (B, H+1, nc, S) and the admissible
    ``controls`` (B, H, nc, 2) applied, as arrays of the backend it ran on; ``trace`` is its
    :class:`strelc.agents.rollout.Rollout` (made on first use)."""

    scenario: Scenario
    positions: Array
    states: Array
    controls: Array
    backend: str = "numpy"
    _trace: Any = field(default=None, repr=False)

    @property
    def trace(self) -> Rollout:
        if self._trace is None:
            from strelc.agents.rollout import trace_of

            self._trace = trace_of(self.scenario, self.positions, self.backend, controls=self.controls)
        return self._trace  # type: ignore[no-any-return]


FastForm = Callable[["Scenario", Any, np.ndarray, "np.ndarray | None"], "tuple[np.ndarray, np.ndarray, np.ndarray]"]
_FAST: list[tuple[type, Callable[[Scenario, Any], bool], FastForm]] = []


def register_fast_form(policy_type: type, applies: Callable[[Scenario, Any], bool], form: FastForm) -> None:
    """A faster loop for policies of ``policy_type`` on NumPy where ``applies(scenario, policy)``:
    ``form(scenario, policy, initial (B, N, 2), disturbance) -> (positions, states, controls)``, the
    same values as :func:`simulate`'s loop (the tests compare them bit for bit)."""
    _FAST.append((policy_type, applies, form))


def fast_form(scenario: Scenario, policy: Any) -> FastForm | None:
    """The registered fast form for ``policy`` on ``scenario``, or None."""
    return next((f for t, ok, f in _FAST if isinstance(policy, t) and ok(scenario, policy)), None)


def simulate(scenario: Scenario, policy: Policy, initial: Array, disturbance: Array | None = None,
             backend: Any = "numpy", fast: bool = True) -> Run:
    """Run ``policy`` in closed loop from the team positions ``initial`` (B, N, 2) or (N, 2) (see the
    module doc).  ``disturbance`` (B, H, nc, 2) is added to the controlled agents' positions after
    each step, (B, H, nc, S) to their whole state.  ``fast=False`` skips the registered fast forms."""
    B = get_backend(backend)
    name = B.name if hasattr(B, "name") else str(backend)
    q0 = _initial(scenario, B, initial)
    batch = int(B.shape(q0)[0])
    dyn = scenario.dynamics
    H, S, nc = scenario.horizon, dyn.state_size, scenario.n_controlled
    push = _disturbance(B, disturbance, (batch, H, nc), S, q0)
    form = fast_form(scenario, policy) if fast and name == "numpy" else None
    if form is not None:
        positions, states, controls = form(scenario, policy, q0, None if push is None else np.asarray(push))
        return Run(scenario, positions, states, controls, name)
    s = scenario.initial_state(B, q0)
    place = _Placement(B, q0, scenario.controlled)
    q = q0
    policy.reset(batch, Observation(q, s))
    qs, ss, us = [q], [s], []
    for k in range(H):
        u = dyn.admissible(B, policy.act(Observation(q, s), k))
        if tuple(B.shape(u)) != (batch, nc, 2):
            raise StrelError(f"{type(policy).__name__}.act returned controls of shape {tuple(B.shape(u))} at step "
                             f"{k}; the scenario needs ({batch}, {nc}, 2) (a policy for another scenario?)")
        s = dyn.step(B, s, u)
        if push is not None:
            s = s + push[:, k]
        q = place(dyn.positions(s))
        qs.append(q)
        ss.append(s)
        us.append(u)
    return Run(scenario, B.stack(qs, axis=1), B.stack(ss, axis=1), B.stack(us, axis=1), name)


def _initial(scenario: Scenario, B: Any, initial: Array) -> Array:
    if isinstance(initial, list | tuple | np.ndarray):
        initial = np.asarray(initial, dtype=np.float64)
        if initial.ndim == 2:
            initial = initial[None]
        if initial.ndim != 3 or initial.shape[1:] != (scenario.n_agents, 2):
            raise StrelError(f"initial positions must have shape (B, {scenario.n_agents}, 2) for scenario "
                             f"'{scenario.name}', got {initial.shape}")
        return B.asarray(initial)
    shape = tuple(B.shape(initial))
    if len(shape) == 2:
        initial = initial[None]
        shape = (1, *shape)
    if len(shape) != 3 or shape[1:] != (scenario.n_agents, 2):
        raise StrelError(f"initial positions must have shape (B, {scenario.n_agents}, 2) for scenario "
                         f"'{scenario.name}', got {shape}")
    return initial


def _disturbance(B: Any, d: Array | None, lead: tuple[int, int, int], S: int, like: Array) -> Array | None:
    """The disturbance as (B, H, nc, S): one on the positions gets zeros for the rest of the state."""
    if d is None:
        return None
    shape = tuple(np.shape(d)) if isinstance(d, np.ndarray | list) else tuple(B.shape(d))
    if shape not in ((*lead, 2), (*lead, S)):
        raise StrelError(f"a disturbance must have shape {(*lead, 2)} (on the positions) or {(*lead, S)} (on the "
                         f"state), got {shape}")
    d = B.asarray(np.asarray(d, dtype=np.float64), like=like) if isinstance(d, np.ndarray | list) else d
    if shape[-1] == S:
        return d
    return B.concat([d, B.concat([0.0 * d[..., :1]] * (S - 2), axis=-1)], axis=-1)


class _Placement:
    """Team positions (B, N, 2) from the controlled agents' (B, nc, 2): the others keep ``q0``'s.  A
    one-hot product and a masked sum (exact, differentiable, no scatter)."""

    def __init__(self, B: Any, q0: Array, controlled: tuple[int, ...]) -> None:
        n = B.shape(q0)[-2]
        ctrl = list(controlled)
        self.B = B
        self.S = B.asarray(np.asarray([[1.0 if i == c else 0.0 for c in ctrl] for i in range(n)]), like=q0)
        free = B.asarray(np.asarray([[0.0 if i in ctrl else 1.0] for i in range(n)]), like=q0)
        self.fixed = q0 * free

    def __call__(self, moving: Array) -> Array:
        B = self.B
        return B.sum(B.expand_dims(moving, -3) * B.expand_dims(self.S, -1), axis=-2) + self.fixed


# ----------------------------------------------------------------------------- two plain policies
@dataclass
class OpenLoop:
    """A fixed plan (B, H, nc, 2) or (H, nc, 2) for every team, run blind: u[k] = plan[k]."""

    plan: Array

    def reset(self, batch: int, initial: Observation) -> None:
        shape = tuple(np.shape(self.plan))
        if len(shape) == 3:
            self.plan = np.asarray(self.plan)[None].repeat(batch, axis=0)
        elif shape[0] != batch:
            raise StrelError(f"an open-loop plan of {shape[0]} teams for {batch} initial states")

    def act(self, observation: Observation, k: int) -> Array:
        return self.plan[:, k]


@dataclass
class Tracking:
    """A tracking law back onto plans: u[k] = ``track`` of the model (the step that brings the team back
    onto ``plan_states`` (B, H+1, nc, S), e.g. (q*[k+1] - q[k]) / dt for the single integrator),
    admissible, plus N(0, ``noise``^2) per component drawn from ``rng`` when given (DART's
    noisy runs).  ``targets`` keeps the noise-free admissible targets (B, H, nc, 2), the labels."""

    scenario: Scenario
    plan_states: np.ndarray
    plan_controls: np.ndarray
    noise: float = 0.0
    rng: np.random.Generator | None = None
    targets: list[np.ndarray] = field(default_factory=list)

    def reset(self, batch: int, initial: Observation) -> None:
        self.targets = []

    def act(self, observation: Observation, k: int) -> np.ndarray:
        u = track(self.scenario, np.asarray(observation.state), self.plan_states, self.plan_controls, k)
        self.targets.append(u)
        if self.rng is not None:
            u = u + self.rng.normal(0.0, self.noise, u.shape)
        return u


def track(scenario: Scenario, state: np.ndarray, plan_states: np.ndarray, plan_controls: np.ndarray,
          k: int) -> np.ndarray:
    """The admissible step (B, nc, 2) from ``state`` (B, nc, S) back onto the plans at step k: the model's
    own ``track`` law (:class:`strelc.agents.dynamics.Model`), the plan's control where it has none."""
    dyn = scenario.dynamics
    B = get_backend("numpy")
    law = dyn.spec.track
    u = plan_controls[:, k] if law is None else law(state, plan_states, plan_controls, k, dyn.dt)
    return np.asarray(dyn.admissible(B, u))
