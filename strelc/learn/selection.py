"""A controller of several networks that picks one per start by simulating each (docs/learning.md, "Selection").

Networks trained for the same scenario fail on different starts: of 6096 further held-out starts
of the hard layout, three DAgger rounds of one run fail on 213, 253 and 261 each, but all three on
only 98 (docs/results.md, "97% within the hour").  The
dynamics and the spec are known, so at the start of a run the controller can tell which of its
networks would succeed:

    reset:  for each member j, simulate its closed loop from the start (behind the filter, nominal
            dynamics: no disturbance) and score the exact robustness rho_j of that run;
            chosen = argmax_j rho_j (the first member on ties)
    act:    the chosen member's control

Without a disturbance the run is the chosen member's simulated run, bit for bit, so its robustness
is max_j rho_j; with one, the choice is made once, from the nominal predictions, and the chosen
network then reacts to what it meets.  The cost is K simulated runs at the start (one batched
closed loop per member) and K networks per step after (each member steps every team, so that a
nominal run reproduces its prediction bit for bit).  The members are the model's own network
and its ``alternatives`` (:class:`strelc.learn.controller.Controller`); ``[dagger] select = K``
makes ``strelc train`` keep the K best rounds this way.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Callable

    from strelc.agents.simulate import Observation, Policy
    from strelc.learn.controller import Controller


def members(ctl: Controller) -> tuple[Controller, ...]:
    """The networks a controller chooses among: its own, then its alternatives' (each with none)."""
    return (replace(ctl, alternatives=()), *ctl.alternatives)


class Selection:
    """A :class:`strelc.agents.simulate.Policy` that runs, for each team, the member whose simulated run
    from the team's start has the highest exact robustness (see the module doc).  ``policies``: the
    members' policies (their raw controls; the loop's filter comes after this policy); ``predict``:
    initial positions (B, N, 2) -> the exact robustness (K, B) of each member's simulated run
    (:func:`strelc.learn.closed_loop.predicted_robustness`).  ``chosen`` (B,) and ``predicted`` (B,)
    say what the last ``reset`` picked and expects."""

    def __init__(self, policies: list[Policy], predict: Callable[[np.ndarray], np.ndarray]) -> None:
        self.policies, self.predict = policies, predict
        self.chosen = np.zeros(0, dtype=np.int64)
        self.predicted = np.zeros(0)

    def reset(self, batch: int, initial: Observation) -> None:
        rho = self.predict(np.asarray(initial.positions))
        self.chosen = np.argmax(rho, axis=0)
        self.predicted = rho[self.chosen, np.arange(batch)]
        for p in self.policies:
            p.reset(batch, initial)

    def act(self, observation: Observation, k: int) -> np.ndarray:
        # every member steps the whole batch, as in its prediction: a row's products then do not depend
        # on which teams chose which member, so a nominal run is its prediction bit for bit
        u = np.stack([np.asarray(p.act(observation, k)) for p in self.policies])
        return u[self.chosen, np.arange(u.shape[1])]
