"""PettingZoo's parallel interface on :class:`strelc.env.teams.Teams`: one agent per controlled agent."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from strelc.env.gym import Seeds, action_box, filter_info, observation_box
from strelc.env.teams import EnvError, Teams

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario
    from strelc.agents.separation import SeparationFilter


class TeamParallelEnv(ParallelEnv[str, np.ndarray, np.ndarray]):
    """Each controlled agent of a scenario as a PettingZoo agent (``strelc.env.make_parallel``).

    Agents are named ``agent_L`` by their 1-based label L in the scenario.  Each acts with its own
    control (2,) (bounds as in :class:`strelc.env.gym.TeamEnv`), sees the whole team's
    observation (the LSTM's input: the spec couples the agents, so each needs everyone's state)
    and gets the team's reward: the task is cooperative.  All agents end together after the
    horizon's H steps; seeding is :class:`TeamEnv`'s.  With ``shield`` the joint action passes the
    separation filter, and each agent's ``info`` has the team's ``filter_correction`` (as
    :class:`TeamEnv`'s) and ``filter_agent_correction``, how far it moved that agent's own control.
    """

    metadata: ClassVar[dict[str, Any]] = {"name": "strelc_team_v0", "render_modes": []}

    def __init__(self, scenario: Scenario | str | os.PathLike[str], reward: str = "sparse", model: Any = None,
                 shield: SeparationFilter | None = None) -> None:
        self.teams = Teams(scenario, 1, reward, model, shield)
        t = self.teams
        self.possible_agents = [f"agent_{c + 1}" for c in t.ctrl]
        self.agents: list[str] = []
        self._action = {a: action_box(t, (2,)) for a in self.possible_agents}
        self._obs = {a: observation_box(t, (t.n_obs,)) for a in self.possible_agents}
        self._seeds = Seeds()
        self._rng = np.random.default_rng()

    def observation_space(self, agent: str) -> spaces.Space[Any]:
        return self._obs[agent]

    def action_space(self, agent: str) -> spaces.Space[Any]:
        return self._action[agent]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        seeds = self._seeds.take(seed, 1, self._rng)
        obs = self.teams.reset(seeds)[0]
        self.agents = list(self.possible_agents)
        return {a: obs.copy() for a in self.agents}, {a: {"seed": int(seeds[0]), "step": 0} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, float], dict[str, bool],
                                                     dict[str, bool], dict[str, dict[str, Any]]]:
        if not self.agents:
            raise EnvError(f"the episode ended after {self.teams.H} steps; call reset() first")
        missing = [a for a in self.agents if a not in actions]
        extra = [a for a in actions if a not in self.agents]
        if missing or extra:
            raise EnvError(f"actions are needed for exactly the agents {', '.join(self.agents)}"
                           + (f"; missing {', '.join(missing)}" if missing else "")
                           + (f"; unknown {', '.join(map(str, extra))}" if extra else ""))
        for a in self.agents:
            if np.shape(actions[a]) != (2,):
                raise EnvError(f"action of {a} has shape {np.shape(actions[a])}, expected (2,): its control (x, y)")
        out = self.teams.step(np.stack([np.asarray(actions[a], dtype=np.float64) for a in self.agents]), batched=False)
        info: dict[str, Any] = {"step": self.teams.k}
        if out.scores is not None:
            info |= {k: v[0].item() for k, v in out.scores.items()}
        info |= {k: v[0].item() for k, v in filter_info(out.correction).items()}
        agents = self.agents
        obs = out.obs[0]
        own = {} if out.correction is None else {a: {"filter_agent_correction": float(out.correction[0, i])}
                                                 for i, a in enumerate(agents)}
        result = ({a: obs.copy() for a in agents}, dict.fromkeys(agents, float(out.reward[0])),
                  dict.fromkeys(agents, out.done), dict.fromkeys(agents, False),
                  {a: {**info, **own.get(a, {})} for a in agents})
        if out.done:
            self.agents = []
        return result
