"""Gymnasium's interfaces on :class:`strelc.env.teams.Teams`: one team (``TeamEnv``) and many teams
stepped in one call (``TeamVectorEnv``)."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from strelc.env.teams import Teams

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario
    from strelc.agents.separation import SeparationFilter

SEED_RANGE = 2**31  # a start seed drawn when reset() was never given one


def action_box(teams: Teams, shape: tuple[int, ...]) -> spaces.Box:
    """The control box of ``shape`` (..., 2): the dynamics' bounds per component (unbounded without)."""
    lo, hi = teams.bounds
    return spaces.Box(np.broadcast_to(lo, shape).astype(np.float32), np.broadcast_to(hi, shape).astype(np.float32),
                      dtype=np.float32)


def observation_box(teams: Teams, shape: tuple[int, ...]) -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, shape=shape, dtype=np.float32)


def filter_info(correction: np.ndarray | None) -> dict[str, np.ndarray]:
    """Behind a separation filter, ``filter_correction``: per team (B,), the norm of the change the filter
    made to its controls this step (0 where it left them as proposed); nothing without one."""
    return {} if correction is None else {"filter_correction": np.linalg.norm(correction, axis=-1)}


class Seeds:
    """The start seeds: ``reset(seed=s)`` starts from seed s, each later reset from the next ones."""

    def __init__(self) -> None:
        self.next: int | None = None

    def take(self, seed: int | None, count: int, rng: np.random.Generator) -> np.ndarray:
        if seed is not None:
            self.next = int(seed)
        elif self.next is None:
            self.next = int(rng.integers(0, SEED_RANGE))
        out = np.arange(self.next, self.next + count, dtype=np.int64)
        self.next += count
        return out


class TeamEnv(gym.Env[np.ndarray, np.ndarray]):
    """The whole team of a scenario as one Gymnasium agent (``strelc.env.make``).

    Action: the controlled agents' controls, shape (nc, 2), inside the dynamics' bounds (actions
    outside are clipped, or squashed with ``bound_mode = "tanh"``, as in every strelc loop).
    Observation: the LSTM controller's input z[k] (float32).  An episode is the horizon's H steps;
    it terminates after the last, whose ``info`` has the trajectory's ``robustness`` (smooth),
    ``exact_robustness`` and ``satisfied``.  ``reset(seed=s)`` starts from the scenario's sampler
    with seed s, as the dataset's job s and ``strelc evaluate --seed s``'s first team do; each
    later ``reset()`` from the next seed.  With ``shield`` (a ``SeparationFilter``) every step's
    bounded action passes the filter before the dynamics, and ``info["filter_correction"]`` is the
    norm of the change it made.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (an instance attribute in gymnasium)

    def __init__(self, scenario: Scenario | str | os.PathLike[str], reward: str = "sparse", model: Any = None,
                 shield: SeparationFilter | None = None) -> None:
        self.teams = Teams(scenario, 1, reward, model, shield)
        t = self.teams
        self.action_space = action_box(t, (t.nc, 2))
        self.observation_space = observation_box(t, (t.n_obs,))
        self._seeds = Seeds()

    @property
    def scenario(self) -> Scenario:
        return self.teams.scenario

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        seeds = self._seeds.take(seed, 1, self.np_random)
        obs = self.teams.reset(seeds)
        return obs[0], {"seed": int(seeds[0]), "step": 0}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        out = self.teams.step(action, batched=False)
        info: dict[str, Any] = {"step": self.teams.k}
        if out.scores is not None:
            info |= {k: v[0].item() for k, v in out.scores.items()}
        info |= {k: v[0].item() for k, v in filter_info(out.correction).items()}
        return out.obs[0], float(out.reward[0]), out.done, False, info


class TeamVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """``num_envs`` teams stepped in one NumPy call (``strelc.env.make_vector``).

    Every episode has the horizon's length, so all teams end on the same step; they are then reset
    at once (Gymnasium's same-step autoreset: that step's ``infos`` has ``final_obs`` and the
    trajectory scores ``robustness``, ``exact_robustness``, ``satisfied``, each (num_envs,)).
    ``reset(seed=s)`` gives team j the start seed s + j, as ``strelc evaluate --seed s -n num_envs``
    does; each autoreset draws the next num_envs seeds.  With ``shield`` all teams' actions pass the
    separation filter in one call each step, and ``infos["filter_correction"]`` (num_envs,) says how far
    it moved each team's controls.
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}  # noqa: RUF012 (an instance attribute in gymnasium)

    def __init__(self, scenario: Scenario | str | os.PathLike[str], num_envs: int, reward: str = "sparse",
                 model: Any = None, shield: SeparationFilter | None = None) -> None:
        self.teams = Teams(scenario, num_envs, reward, model, shield)
        t = self.teams
        self.num_envs = t.n
        self.single_action_space = action_box(t, (t.nc, 2))
        self.single_observation_space = observation_box(t, (t.n_obs,))
        self.action_space = action_box(t, (t.n, t.nc, 2))
        self.observation_space = observation_box(t, (t.n, t.n_obs))
        self._seeds = Seeds()

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        first = seed[0] if isinstance(seed, list | tuple) else seed
        super().reset(seed=first)
        seeds = self._seeds.take(first, self.num_envs, self.np_random)
        return self.teams.reset(seeds), {"seed": seeds}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        out = self.teams.step(actions)
        done = np.full(self.num_envs, out.done)
        infos: dict[str, Any] = filter_info(out.correction)
        obs = out.obs
        if out.scores is not None:
            final = np.empty(self.num_envs, dtype=object)
            final[:] = list(out.obs)
            infos |= {"final_obs": final, "_final_obs": done.copy(), **out.scores}
            obs = self.teams.reset(self._seeds.take(None, self.num_envs, self.np_random))
            infos["seed"] = self.teams.seeds.copy()
        return obs, out.reward, done, np.zeros(self.num_envs, dtype=bool), infos
