"""A dynamics model of the user's own, for the tests: a glider whose velocity decays by half each step.

    v[k+1] = 0.5 v[k] + u[k],   q[k+1] = q[k] + dt v[k+1]        state (x, y, vx, vy)

Importing this module registers it as ``glider``; a scenario names it ``user_dynamics:glider``
(worker processes import the module when they load the scenario).
"""

from __future__ import annotations

from typing import Any

from strelc.agents.dynamics import Bounds, Model, register_dynamics


def glider_step(B: Any, state: Any, u: Any, dt: float) -> Any:
    v = 0.5 * state[..., 2:] + u
    return B.concat([state[..., :2] + dt * v, v], axis=-1)


GLIDER = register_dynamics(Model("glider", 4, glider_step, bounds=Bounds.symmetric(0.15),
                                 doc="v' = v / 2 + u, q' = q + dt v'"), replace=True)
