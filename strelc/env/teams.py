"""The batched core of the environments: B teams of one scenario, stepped together in NumPy.

No RL library is imported here; :mod:`strelc.env.gym` and :mod:`strelc.env.parallel` wrap
this core in Gymnasium's and PettingZoo's interfaces.  One episode is one closed loop of the
scenario's horizon H: reset draws the starts from the scenario's sampler, step k applies the
controls u[k] (after the dynamics' bounds), and after H steps the spec's monitor scores the
trajectory.  The observation is the LSTM controller's input (docs/learning.md, "Inputs and
outputs"): the team's positions, the clock k / H and the distances from each controlled agent
to every other, normalised by a trained model's statistics when one is given.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from strelc.diagnostics import StrelError

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario
    from strelc.agents.separation import Projection, SeparationFilter
    from strelc.learn.features import Normalizer

REWARDS: tuple[str, ...] = ("sparse", "dense")


class EnvError(StrelError):
    """A bad argument to an environment: wrong action shape, unknown reward mode, foreign model, a filter
    the dynamics cannot take."""


@dataclass(frozen=True)
class Outcome:
    """What one step returns for the B teams: observation (B, F) float32, reward (B,), and, after
    the last step, the trajectory's scores (each (B,)); ``done`` is True after step H - 1; behind a
    separation filter, ``correction`` (B, nc): how far it moved each controlled agent's control."""

    obs: np.ndarray
    reward: np.ndarray
    done: bool
    scores: dict[str, np.ndarray] | None = None
    correction: np.ndarray | None = None


def load(scenario: Scenario | str | os.PathLike[str]) -> Scenario:
    """A scenario object, or the scenario file it names."""
    from strelc.agents.scenario import Scenario, load_scenario

    return scenario if isinstance(scenario, Scenario) else load_scenario(Path(scenario))


def encoder(scenario: Scenario, model: Any = None) -> Normalizer:
    """The observation encoder: a model's input normalisation (``model``: a MODEL.pt path or a
    loaded controller, checked against ``scenario``), or else the same features unnormalised
    (mean 0 and std 1 for every position and distance)."""
    from strelc.learn.features import Normalizer, control_scale, distance_pairs

    n_features = scenario.dynamics.spec.n_features * len(scenario.controlled)  # the state's (0: single integrator)
    if model is None:
        n = scenario.n_agents
        d = len(distance_pairs(n, scenario.controlled)[0])
        e = {"e_mean": np.zeros(n_features), "e_std": np.ones(n_features)} if n_features else {}
        return Normalizer(np.zeros((n, 2)), np.ones((n, 2)), control_scale(scenario), scenario.horizon,
                          tuple(scenario.controlled), np.zeros(d), np.ones(d), **e)
    from strelc.learn.closed_loop import check_fits
    from strelc.learn.controller import load_controller

    ctl = model if hasattr(model, "normalizer") else load_controller(model)
    try:
        check_fits(scenario, ctl, str(model) if isinstance(model, str | os.PathLike) else "the model")
    except StrelError as e:
        raise EnvError(e.message) from None
    if ctl.normalizer.n_features != n_features:
        raise EnvError(f"the model reads {ctl.normalizer.n_features} state features, the scenario's "
                       f"{scenario.dynamics.model} dynamics give {n_features}")
    return ctl.normalizer


class Teams:
    """B teams of ``scenario`` stepped together (the vectorised form every environment uses).

    ``reward``: ``"sparse"`` gives, at the last step, the smooth team robustness rho~ of the whole
    trajectory at t = 0 (the synthesis objective's robustness); ``"dense"`` gives at step k the
    change Phi[k+1] - Phi[k] of the online monitor's value at t = 0 of the trajectory so far, as if
    it ended there (the last sample held, docs/online.md), with Phi[0] that of the start alone, so
    the rewards of an episode add up to rho~ - Phi[0] (Phi[0] depends on the start only).  Both
    subtract each step's share of the scenario's ``[cost]`` (:meth:`strelc.agents.costs.Cost.steps`:
    its control, velocity and position terms, and the terminal term at the last step), so a sparse
    episode's return is the synthesis objective rho~ - cost.

    ``shield``: a :class:`strelc.agents.separation.SeparationFilter` between the actions and the
    dynamics (a shield, beyond the paper): each step's admissible controls of all B teams pass it in
    one call, as :class:`strelc.agents.separation.Filtered` passes a policy's; the rewards and costs
    are those of the filtered controls, which ``controls`` holds.
    """

    def __init__(self, scenario: Scenario | str | os.PathLike[str], n: int = 1, reward: str = "sparse",
                 model: Any = None, shield: SeparationFilter | None = None) -> None:
        if reward not in REWARDS:
            raise EnvError(f"unknown reward mode {reward!r} (expected one of: {', '.join(REWARDS)})")
        if int(n) < 1:
            raise EnvError(f"the number of teams must be at least 1, got {n}")
        self.scenario = load(scenario)
        if self.scenario.sampler is None:
            raise EnvError(f"{self.scenario._where()}: an environment draws its starts from the scenario's "
                           "[initial.random] sampler, and this scenario has none")
        if not self.scenario.controlled:
            raise EnvError(f"{self.scenario._where()}: the scenario controls no agent")
        self.n, self.reward_mode = int(n), reward
        self.shield, self.projection = shield, projection(self.scenario, shield)
        self.encoder = encoder(self.scenario, model)
        s = self.scenario
        self.ctrl = list(s.controlled)
        self.nc, self.H, self.N = len(self.ctrl), s.horizon, s.n_agents
        self.n_obs = self.encoder.n_inputs
        self.k = 0
        self.positions = np.zeros((self.n, self.H + 1, self.N, 2))
        self.controls = np.zeros((self.n, self.H, self.nc, 2))
        self.corrections = np.zeros((self.n, self.H, self.nc))  # |filtered - admissible| per control (0 unfiltered)
        self.seeds = np.zeros(self.n, dtype=np.int64)
        self._phi = np.zeros(self.n)
        self.states = np.zeros((self.n, self.H + 1, self.nc, self.scenario.dynamics.state_size))
        self._state = np.zeros((self.n, self.nc, self.scenario.dynamics.state_size))

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-component control bounds (2,) each; +-inf without bounds."""
        b = self.scenario.dynamics.bounds
        if b is None:
            return np.full(2, -np.inf), np.full(2, np.inf)
        return np.asarray(b.lo, dtype=np.float64), np.asarray(b.hi, dtype=np.float64)

    def reset(self, seeds: np.ndarray) -> np.ndarray:
        """Team j starts from ``scenario.sample_initial(1, seed=seeds[j])[0]`` (a dataset's job seeds[j],
        ``strelc evaluate``'s team seeds[j] - S); returns the observations (B, F)."""
        seeds = np.asarray(seeds, dtype=np.int64).reshape(-1)
        if seeds.shape != (self.n,):
            raise EnvError(f"{len(seeds)} seeds for {self.n} teams")
        from strelc.learn.closed_loop import initial_states

        self.seeds = seeds
        self.positions[:] = initial_states(self.scenario, seeds)[:, None]
        self._state = self.scenario.initial_state(_numpy(), self.positions[:, 0])
        self.states[:, 0] = self._state
        self.controls[:] = 0.0
        self.corrections[:] = 0.0
        self.k = 0
        if self.reward_mode == "dense":
            self._phi = self.value(self.positions[:, :1])
        return self.observe()

    def observe(self) -> np.ndarray:
        """The LSTM's input z[k] of every team, (B, F) float32 (with the dynamics' state features, such as
        the unicycle's heading, where the model has them)."""
        features = self.scenario.dynamics.spec.observe(_numpy(), self._state)  # None for the single integrator
        return np.asarray(self.encoder.inputs(self.positions[:, self.k], self.k, features), dtype=np.float32)

    def check_action(self, u: Any, batched: bool = True) -> np.ndarray:
        """``u`` as a float64 array (B, nc, 2) (or (nc, 2) when not ``batched``, for one team), or a
        one-line error naming the shape it should have."""
        a = np.asarray(u, dtype=np.float64)
        want = (self.n, self.nc, 2) if batched else (self.nc, 2)
        if a.shape != want:
            labels = ", ".join(str(c + 1) for c in self.ctrl)
            raise EnvError(f"action has shape {a.shape}, expected {want}: the controls (x, y) of the controlled "
                           f"agents {labels}" + (" for each team" if batched else ""))
        if not np.all(np.isfinite(a)):
            raise EnvError("action has non-finite entries (NaN or inf)")
        return a if batched else a[None]

    def step(self, u: Any, batched: bool = True) -> Outcome:
        """Apply controls (B, nc, 2) (``batched``) or one team's (nc, 2) at step k, clipped or squashed by
        the dynamics' bounds as in every strelc loop (then filtered, behind a shield); after the horizon's
        last step the episode is over and must be reset."""
        if self.k >= self.H:
            raise EnvError(f"the episode ended after {self.H} steps; call reset() first")
        a = self.scenario.dynamics.admissible(_numpy(), self.check_action(u, batched))
        k = self.k
        if self.projection is not None:
            safe = np.asarray(self.projection(_numpy(), self.positions[:, k], a))
            self.corrections[:, k] = np.linalg.norm(safe - a, axis=-1)
            a = safe
        self.controls[:, k] = a
        self.positions[:, k + 1] = self._advance(k)
        self.k = k + 1
        done = self.k == self.H
        cost = self.step_cost(k, done)
        scores = None
        if self.reward_mode == "dense":
            phi = self.value(self.positions[:, : k + 2])
            reward, self._phi = phi - self._phi, phi
        else:
            reward = np.zeros(self.n)
        if done:
            from strelc.learn.closed_loop import score

            scores = score(self.scenario, self.positions)
            if self.reward_mode == "sparse":
                reward = scores["robustness"].copy()
        return Outcome(self.observe(), reward - cost, done, scores,
                       None if self.projection is None else self.corrections[:, k].copy())

    def step_cost(self, k: int, final: bool) -> np.ndarray:
        """Step k's share (B,) of the scenario's ``[cost]``, from its controls and the states at k and k + 1."""
        s = self.scenario
        return np.asarray(s.costs.steps(_numpy(), s.dynamics.model, self.controls[:, k : k + 1],
                                        self.states[:, k : k + 2], final=final))[:, 0]

    def _advance(self, k: int) -> np.ndarray:
        """Team positions (B, N, 2) at k + 1: one step of the dynamics from the controlled agents' state."""
        dyn = self.scenario.dynamics
        self._state = dyn.step(_numpy(), self._state, self.controls[:, k])
        self.states[:, k + 1] = self._state
        q = self.positions[:, k].copy()
        q[:, self.ctrl] = dyn.positions(self._state)
        return q

    def value(self, positions: np.ndarray) -> np.ndarray:
        """The smooth team robustness at t = 0 of the trajectories (B, T, N, 2) as they stand (T <= H + 1:
        what the online monitor reports for step 0 when the trace ends after T samples)."""
        from strelc.agents.rollout import trace_of

        return np.asarray(self.scenario.monitor("numpy")(trace_of(self.scenario, positions)).team[..., 0],
                          dtype=np.float64)


def projection(scenario: Scenario, shield: SeparationFilter | None) -> Projection | None:
    """``shield`` bound to ``scenario`` (None without one), or a one-line error: not a filter, or dynamics
    it cannot filter."""
    if shield is None:
        return None
    from strelc.agents.separation import SeparationFilter

    if not isinstance(shield, SeparationFilter):
        raise EnvError(f"shield must be a strelc.agents.separation.SeparationFilter, got {type(shield).__name__} "
                       f"{shield!r}")
    try:
        return shield.bind(scenario)
    except StrelError as e:
        raise EnvError(e.message) from None


def _numpy() -> Any:
    from strelc.backends import get_backend

    return get_backend("numpy")
