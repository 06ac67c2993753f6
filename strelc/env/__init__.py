"""Reinforcement-learning environments of a scenario (docs/rl.md).

>>> env = strelc.env.make("examples/manet/hard.toml")              # gymnasium.Env, the whole team
>>> envs = strelc.env.make_vector("examples/manet/hard.toml", 64)  # 64 teams stepped in one call
>>> par = strelc.env.make_parallel("examples/manet/hard.toml")     # PettingZoo ParallelEnv, one agent each
>>> from strelc.agents.separation import SeparationFilter
>>> safe = strelc.env.make("examples/manet/hard.toml", shield=SeparationFilter(0.15))  # behind the filter

Needs gymnasium and pettingzoo (``pip install 'strelc[rl]'``); ``import strelc`` does not load them.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

from strelc.env.teams import REWARDS, EnvError, Teams

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario
    from strelc.agents.separation import SeparationFilter
    from strelc.env.gym import TeamEnv, TeamVectorEnv
    from strelc.env.parallel import TeamParallelEnv

__all__ = ["REWARDS", "EnvError", "Teams", "make", "make_parallel", "make_vector"]



def _need(module: str) -> None:
    try:
        __import__(module)
    except ImportError as e:
        raise EnvError(f"strelc.env needs {module}: pip install 'strelc[rl]'") from e


def make(scenario: Scenario | str | os.PathLike[str], reward: str = "sparse", model: Any = None,
         shield: SeparationFilter | None = None) -> TeamEnv:
    """A ``gymnasium.Env`` for the whole team of ``scenario`` (a Scenario or a scenario file).

    ``reward``: ``"sparse"`` (the robustness at the horizon) or ``"dense"`` (the change in the
    online monitor's value at each step), each less the step's share of the scenario's ``[cost]``;
    ``model``: a MODEL.pt (or loaded controller) whose input normalisation the observations use (it
    must be trained for this scenario); ``shield``: a :class:`strelc.agents.separation.SeparationFilter`
    that every step's bounded action passes before the dynamics (docs/rl.md, "Behind the separation
    filter"; single integrator with a clipped box only)."""
    _need("gymnasium")
    from strelc.env.gym import TeamEnv

    return TeamEnv(scenario, reward, model, shield)


def make_vector(scenario: Scenario | str | os.PathLike[str], num_envs: int, reward: str = "sparse",
                model: Any = None, shield: SeparationFilter | None = None) -> TeamVectorEnv:
    """A ``gymnasium.vector.VectorEnv`` of ``num_envs`` teams stepped together in NumPy (behind ``shield``,
    all teams filtered in one call)."""
    _need("gymnasium")
    from strelc.env.gym import TeamVectorEnv

    return TeamVectorEnv(scenario, num_envs, reward, model, shield)


def make_parallel(scenario: Scenario | str | os.PathLike[str], reward: str = "sparse",
                  model: Any = None, shield: SeparationFilter | None = None) -> TeamParallelEnv:
    """A PettingZoo ``ParallelEnv`` with one agent per controlled agent of ``scenario`` (the joint action
    behind ``shield``)."""
    _need("pettingzoo")
    from strelc.env.parallel import TeamParallelEnv

    return TeamParallelEnv(scenario, reward, model, shield)
