"""Particle swarm optimisation, vectorised: the whole swarm is one batched monitor call.

Global-best PSO (Kennedy & Eberhart 1995) with inertia (Shi & Eberhart 1998):

    v <- w v + c1 r1 (p_best - x) + c2 r2 (g_best - x),   |v_i| <= v_max_i,   x <- clip(x + v, box)

with r1, r2 ~ U(0, 1) per component.  Defaults: 64 particles (the paper; 32 below
``SMALL_DIM`` = 32 decision variables, where the batched evaluation of the swarm is most of
a solve and half the swarm keeps its successes), w = 0.72,
c1 = c2 = 1.49 (Clerc's constriction values), v_max = 0.25 x the box width, at most 30
iterations, stopping early after ``patience`` = 5 iterations without an improvement of
``tol`` = 0.001
once the best particle's robustness (the objective plus its cost, where the problem has a
``cost``) is positive (a swarm on a plateau of violation keeps exploring).
Seeded with NumPy's PCG64: the same seed gives the same swarm.

Written here rather than taken from pyswarms / evosax / nevergrad: the loop is 30 lines, the
expensive part (the batched objective) is ours either way, and those libraries would add a
dependency (pyswarms is unmaintained; evosax pulls in a jax-only stack; nevergrad asks one
point at a time unless driven through its batch ask/tell API, with its own seeding) without
making a 64-particle swarm on a 52-dimensional box any faster.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from strelc.synth.optimize import Callback, OptimizeResult, box_of, finite, penalised, report, result_at

SMALL_DIM = 32  # below this many decision variables the default swarm has 32 particles, not 64


@dataclass
class PSO:
    """Global-best PSO; ``minimize`` returns the best particle (see the module doc for defaults).

    It draws and clamps inside ``problem.search_box``; constraints enter as the exact penalty
    ``problem.penalty`` x their violation (so a feasible particle beats an infeasible one unless the
    latter's loss is lower by more than that)."""

    particles: int | None = None  # None: 64, or 32 below SMALL_DIM decision variables (size())
    iterations: int = 30
    inertia: float = 0.72
    cognitive: float = 1.49
    social: float = 1.49
    velocity_clamp: float = 0.25
    patience: int = 5
    tol: float = 1e-3
    init: str = "headings"
    name: str = "pso"

    def size(self, dim: int) -> int:
        """The swarm's size on ``dim`` decision variables: ``particles`` when set, else 64 (32 below SMALL_DIM)."""
        if self.particles is not None:
            return self.particles
        return 64 if dim >= SMALL_DIM else 32

    def initial_swarm(self, problem: Any, rng: np.random.Generator) -> np.ndarray:
        """Particles (P, dim).  ``uniform``: every component uniform in the box (a random walk of
        the agents, which stays near the start: displacement ~ sqrt(H) x step).  ``headings``
        (default): half the swarm holds one control per agent over the horizon (straight lines
        in random directions and speeds, which reach the whole reachable set), jittered by 10% of
        the box; the other half uniform.  A problem with ``straight_lines(w)`` maps such a held
        motion w (k, H, nc, c) to its own controls (a double integrator's accelerations that hold
        the velocity w)."""
        lo, hi = box_of(problem)
        n = self.size(problem.dim)
        x = rng.uniform(lo, hi, size=(n, problem.dim))
        if self.init == "uniform":
            return x
        H, nc, c = getattr(problem, "shape", (1, 1, problem.dim))
        k = n // 2
        lo3, hi3 = lo.reshape(H, nc, c)[0], hi.reshape(H, nc, c)[0]  # (nc, c)
        held = rng.uniform(lo3, hi3, size=(k, 1, nc, c)) + 0.1 * (hi3 - lo3) * rng.uniform(-1, 1, size=(k, H, nc, c))
        lines = getattr(problem, "straight_lines", None)  # a model's own controls for a held motion
        if lines is not None:
            held = lines(np.broadcast_to(held, (k, H, nc, c)))
        x[:k] = np.clip(held.reshape(k, problem.dim), lo, hi)
        return x

    def swarm(self, problem: Any, seed: int | None = None, callback: Callback | None = None,
              x0: np.ndarray | None = None, method: str | None = None) -> tuple[np.ndarray, float, list[float], int]:
        """Run the swarm; (best x, best penalised loss, best J per iteration, iterations run)."""
        name = method or self.name
        rng = np.random.default_rng(seed)
        lo, hi = box_of(problem)
        vmax = self.velocity_clamp * (hi - lo)
        x = self.initial_swarm(problem, rng)
        if x0 is not None:
            x[0] = np.clip(x0, lo, hi)
        v = rng.uniform(-vmax, vmax, size=x.shape)
        f = finite(penalised(problem, x), name, 0, "objective value")
        pbest, pf = x.copy(), f.copy()
        g = int(np.argmin(pf))
        history = [-float(pf[g])]
        report(callback, name, 0, pf[g], problem)
        stale, it = 0, 0
        for it in range(1, self.iterations + 1):
            r1 = rng.random(x.shape)
            r2 = rng.random(x.shape)
            v = self.inertia * v + self.cognitive * r1 * (pbest - x) + self.social * r2 * (pbest[g] - x)
            v = np.clip(v, -vmax, vmax)
            x = np.clip(x + v, lo, hi)
            f = finite(penalised(problem, x), name, it, "objective value")
            better = f < pf
            pbest[better], pf[better] = x[better], f[better]
            g_new = int(np.argmin(pf))
            stale = stale + 1 if pf[g_new] > -history[-1] - self.tol else 0
            g = g_new
            history.append(-float(pf[g]))
            report(callback, name, it, pf[g], problem)
            if stale >= self.patience and self._robust(problem, pbest[g], pf[g]) > 0:  # on a plateau of
                break  # violation, keep exploring
        return pbest[g].copy(), float(pf[g]), history, it

    @staticmethod
    def _robust(problem: Any, x: np.ndarray, loss: float) -> float:
        """The robustness of the best particle, -loss + its cost where the problem splits one off
        (``cost(X)``; J = robustness - cost), else -loss: a large cost keeps J below 0 on satisfying points."""
        cost = getattr(problem, "cost", None)
        return -float(loss) + (0.0 if cost is None else float(cost(x[None])[0]))

    def minimize(self, problem: Any, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> OptimizeResult:
        x, f, history, it = self.swarm(problem, seed, callback, x0)
        fun = f if not getattr(problem, "constraints", ()) else float(problem.f(x[None])[0])
        return result_at(problem, self.name, x, fun, [-h for h in history], it)
