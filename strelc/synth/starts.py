"""Where a local method (SQP, SCP, L-BFGS) starts: zero controls, straight lines towards the spec's goal,
or a draw from the search box (``strelc synth --start zero|heading|random``).

``heading`` steers every controlled agent in a straight line towards the centre of the first goal
region the spec states under an eventually (:func:`strelc.agents.goals.goal_point`), arriving at the
horizon: the velocity that covers the distance in H steps, held (the single integrator's control;
the double integrator's first acceleration reaches it from the initial velocity, later ones are 0).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from strelc.synth.errors import SynthError
from strelc.synth.optimize import box_of

if TYPE_CHECKING:
    from strelc.synth.problem import Problem

STARTS: tuple[str, ...] = ("zero", "heading", "random")


def start_point(problem: Problem, kind: str, seed: int | None = None) -> np.ndarray:
    """The decision vector (dim,) a local method starts from (see the module doc)."""
    lo, hi = problem.bounds
    if kind == "zero":
        return np.clip(np.zeros(problem.dim), lo, hi)
    if kind == "random":
        blo, bhi = box_of(problem)
        return np.random.default_rng(seed).uniform(blo, bhi)
    if kind != "heading":
        raise SynthError(f"unknown start '{kind}' (expected one of: {', '.join(STARTS)})")
    from strelc.agents.goals import goal_point

    s = problem.scenario
    goal = goal_point(s.monitor().spec.formula, points=dict(s.signals.points))
    if goal is None:
        raise SynthError(f"--start heading: spec '{s.monitor().spec.name}' states no goal region under an eventually "
                         "(a box on x and y, or a disc)")
    H, dt = s.horizon, s.dynamics.dt
    q0 = problem.initial[list(s.controlled)]
    v = (np.asarray(goal) - q0) / (H * dt)  # (nc, 2)
    u = np.zeros(problem.shape)
    if s.dynamics.model == "single_integrator":
        u[:] = v
    elif s.dynamics.model == "double_integrator":
        v0 = np.zeros_like(q0) if s.velocities is None else np.asarray(s.velocities)
        u[0] = (v - v0) / dt
    else:
        raise SynthError(f"--start heading: straight lines are written for the single and double integrator, "
                         f"not for {s.dynamics.model}")
    return np.clip(problem.vector(u), lo, hi)
