"""An optional safety filter after any controller: keep the controlled agents apart (beyond the paper).

    policy = Filtered(scenario, LSTMPolicy(scenario, ctl), SeparationFilter(0.15))
    run = simulate(scenario, policy, q0)

A learned policy's failures are often a brush with a fixed agent on the way; a filter between
the policy and the robots (a shield, a one-step projection in the spirit of a control-barrier-
function filter) changes the proposed controls as little as it can so that, for the
position-controlled single integrator q[k+1] = q[k] + dt u[k], every controlled agent's next
position keeps at least r = separation + slack from every other agent's next position (the
fixed agents stay where they are; the other controlled agents go where their controls, as
filtered so far, take them).

One sweep is a Jacobi step over the violated pairs, all at once: a pair with a fixed agent moves
the control to the nearest control in the box whose next position clears that agent (the
radial projection onto |p_i - p_j| = r, or, where that leaves the box, the nearest point of
the circle on the box's edges); two controlled agents each take half the radial correction;
then the box.  ``sweeps`` sweeps are made, and where none gets every pair apart the proposal
scaled back to its first contact (t u, the largest t in [0, 1] before any pair's straight
path meets r) is one more candidate.  Per team the controls kept are the first of (proposal,
sweep 1, ..., brake) with the largest worst margin min(min |p_i - p_j| - r, 0): a team already
apart is left exactly as proposed, the filter never makes the worst pair worse, and a team
apart now always has a clear candidate (the brake).  Every step is array arithmetic on the
backend's primitives, so it runs on NumPy and torch (differentiable almost everywhere; the
tests hold torch to NumPy), and on jax, under jit too, where it skips no team.
docs/learning.md, "The separation filter".
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from strelc.diagnostics import StrelError

if TYPE_CHECKING:
    from strelc.agents.dynamics import Bounds
    from strelc.agents.scenario import Scenario
    from strelc.agents.simulate import Observation, Policy

Array = Any
TOLERANCE = 1e-12  # a pair this close to r counts as apart (the projection lands on r up to rounding)
EPS = 1e-30  # under square roots and divisions: keeps every branch's derivative finite (torch.where)


@dataclass(frozen=True)
class SeparationFilter:
    """The filter's settings: keep ``separation`` + ``slack`` between a controlled agent and every
    other agent at the next step, with ``sweeps`` projection sweeps."""

    separation: float
    slack: float = 1e-3
    sweeps: int = 3

    def __post_init__(self) -> None:
        if not (isinstance(self.separation, int | float) and math.isfinite(self.separation) and self.separation > 0):
            raise StrelError(f"the separation filter's separation must be a positive number, got {self.separation!r}")
        if not (isinstance(self.slack, int | float) and math.isfinite(self.slack) and self.slack >= 0):
            raise StrelError(f"the separation filter's slack must be a number >= 0, got {self.slack!r}")
        if not (isinstance(self.sweeps, int) and self.sweeps >= 1):
            raise StrelError(f"the separation filter's sweeps must be an integer >= 1, got {self.sweeps!r}")

    @property
    def radius(self) -> float:
        """The distance kept: separation + slack."""
        return float(self.separation) + float(self.slack)

    def to_dict(self) -> dict[str, Any]:
        """What summaries record, so a filtered number is never read as the bare controller's."""
        return {"kind": "separation", "separation": float(self.separation), "slack": float(self.slack),
                "sweeps": self.sweeps}

    def bind(self, scenario: Scenario) -> Projection:
        """The filter for ``scenario``'s team (a one-line error for dynamics it cannot filter)."""
        return Projection(self, scenario)


class Projection:
    """A :class:`SeparationFilter` bound to one scenario: ``projection(B, positions, u)`` filters the
    admissible controls ``u`` (batch, nc, 2) proposed at team positions (batch, N, 2).  On NumPy it
    counts the team steps it sees and those it changes (``team_steps``, ``changed``)."""

    def __init__(self, settings: SeparationFilter, scenario: Scenario) -> None:
        dyn = scenario.dynamics
        if dyn.model != "single_integrator" or dyn.spec.admissible is not None:
            raise StrelError(f"the separation filter needs position control (single_integrator: q[k+1] = q[k] + dt "
                             f"u[k]); scenario '{scenario.name}' has {dyn.model} dynamics")
        if dyn.bounds is not None and dyn.bounds.mode != "clip":
            raise StrelError(f"the separation filter needs clipped control bounds; scenario '{scenario.name}' has "
                             f"bound_mode = '{dyn.bounds.mode}'")
        self.settings, self.scenario = settings, scenario
        ctrl = list(scenario.controlled)
        self.ctrl, self.dt, self.bounds, self.r = ctrl, float(dyn.dt), dyn.bounds, settings.radius
        self._np = _constants(scenario.n_agents, tuple(ctrl), dyn.bounds)
        self._consts: dict[Any, dict[str, Array]] = {}
        self.team_steps = 0
        self.changed = 0

    def _c(self, B: Any, like: Array) -> dict[str, Array]:
        key = (id(B), like.dtype, getattr(like, "device", None))
        if key not in self._consts:
            c = {k: B.asarray(v, like=like) for k, v in self._np.items()}
            self._consts[key] = c
        return self._consts[key]

    def _pairs(self, B: Any, c: dict[str, Array], q: Array, pc: Array) -> tuple[Array, Array]:
        """Differences (batch, nc, N, 2) and distances (batch, nc, N) from each controlled agent's next
        position ``pc`` to every agent's next position (the fixed ones at ``q``)."""
        team = q * c["free"] + B.matmul(c["place"], pc)
        diff = pc[:, :, None, :] - team[:, None, :, :]
        return diff, B.sqrt(diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1] + EPS)

    def _worst(self, B: Any, c: dict[str, Array], d: Array) -> Array:
        """min(min over pairs of d - r, 0) per team (batch,): 0 where every pair is apart."""
        m = B.min(B.reshape(d + c["self"], (B.shape(d)[0], -1)), axis=-1) - self.r
        return B.minimum(m + TOLERANCE, 0.0)

    def _apart(self, B: Any, c: dict[str, Array], d: Array) -> bool:
        """Every pair of every team apart (one reduction; False where the values cannot be read)."""
        return B.concrete(d) and float(B.to_numpy(B.min(B.reshape(d + c["self"], (-1,)), axis=0))) + TOLERANCE >= self.r

    def _sweep(self, B: Any, c: dict[str, Array], q: Array, qc: Array, u: Array, diff: Array, d: Array) -> Array:
        """One Jacobi sweep from the controls ``u`` whose pairs are ``diff``, ``d``: each violated pair with
        a fixed agent moves the control to the nearest one in the box that clears that agent
        (:meth:`_clear`); two controlled agents each take half the radial correction; then the box."""
        violated = self.r - d > 0
        target = self._clear(B, c, u[:, :, None, :], (q[:, None, :, :] - qc[:, :, None, :]) / self.dt)
        fixed = B.where(violated, c["fixed"], 0.0)[..., None] * (target - u[:, :, None, :])
        pair = (B.maximum(self.r - d, 0.0) * c["pair"] / d)[..., None] * diff / self.dt
        u = u + B.sum(fixed + pair, axis=-2)
        return u if self.bounds is None else self.bounds.apply(B, u)

    def _clear(self, B: Any, c: dict[str, Array], w: Array, e: Array) -> Array:
        """The control nearest ``w`` (..., 2) in the box and at least r / dt from ``e`` (..., 2) (one fixed
        agent in control units): the radial projection, or where that leaves the box the nearest of
        the circle's crossings with the box's edges, the feet of ``w`` on the edges and the corners
        that clear it (the first of equally near ones); ``w`` where none does."""
        rho = self.r / self.dt
        w = w + 0.0 * e  # both to the pairs' shape
        g = w - e
        n = B.sqrt(g[..., 0] * g[..., 0] + g[..., 1] * g[..., 1] + EPS)
        radial = e + g * (rho / n)[..., None]
        if self.bounds is None:
            return radial
        (lo0, lo1), (hi0, hi1) = self.bounds.lo, self.bounds.hi
        sides = []  # on each axis: the two edges, each with the circle's two crossings and w's foot
        for a, lo, hi in ((0, lo1, hi1), (1, lo0, hi0)):
            edges, across, foot = c["edges"][a], e[..., 1 - a: 2 - a], w[..., 1 - a: 2 - a]
            h = B.sqrt(B.maximum(rho * rho - (edges - e[..., a: a + 1]) ** 2, 0.0) + EPS)  # (..., 2)
            other = B.concat([across + h, across - h, B.maximum(B.minimum(foot, hi), lo) + 0.0 * h], axis=-1)
            on = c["edges3"][a] + 0.0 * other
            sides.append(B.stack([on, other] if a == 0 else [other, on], axis=-1))  # (..., 6, 2)
        cands = B.concat([radial[..., None, :], *sides, c["corners"] + 0.0 * radial[..., None, :]], axis=-2)
        off = cands - e[..., None, :]
        ok = off[..., 0] * off[..., 0] + off[..., 1] * off[..., 1] >= rho * rho * (1 - 1e-12)
        for k, lo, hi in ((0, lo0, hi0), (1, lo1, hi1)):
            ok = B.logical_and(ok, B.logical_and(cands[..., k] >= lo - 1e-12, cands[..., k] <= hi + 1e-12))
        step = cands - w[..., None, :]
        dd = B.where(ok, step[..., 0] * step[..., 0] + step[..., 1] * step[..., 1], np.inf)
        pick = B.argmax(-dd, axis=-1)  # the first of the nearest
        best = B.take_along_axis(cands, pick[..., None, None], axis=-2)[..., 0, :]
        return B.where((B.min(dd, axis=-1) < np.inf)[..., None], best, w)

    def _brake(self, B: Any, c: dict[str, Array], q: Array, qc: Array, u: Array) -> Array:
        """t u with the largest t in [0, 1] (one per team) that no pair's straight path meets before:
        the first root of |a + t b| = r, a the pair's difference now and b its change under u."""
        a = qc[:, :, None, :] - q[:, None, :, :]
        b = self.dt * (u[:, :, None, :] - B.matmul(c["place"], u)[:, None, :, :])
        aa = a[..., 0] * a[..., 0] + a[..., 1] * a[..., 1] - self.r * self.r
        ab = a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]
        bb = b[..., 0] * b[..., 0] + b[..., 1] * b[..., 1]
        disc = ab * ab - bb * aa
        first = (-ab - B.sqrt(B.maximum(disc, 0.0) + EPS)) / (bb + EPS)
        meets = B.logical_and(disc > 0, B.logical_and(first >= 0, first < 1))
        t = B.where(aa < 0, 0.0, B.where(meets, first, 1.0)) + c["self"]  # a pair apart now stays apart up to t
        t = B.minimum(B.min(B.reshape(t, (B.shape(t)[0], -1)), axis=-1), 1.0)
        return u * t[:, None, None]

    def __call__(self, B: Any, positions: Array, u: Array) -> Array:
        c = self._c(B, u)
        qc = positions[:, self.ctrl]
        diff, d = self._pairs(B, c, positions, qc + self.dt * u)
        numpy = isinstance(u, np.ndarray)
        if numpy:
            self.team_steps += len(u)
        if self._apart(B, c, d):
            return u
        worst = self._worst(B, c, d)
        if not B.concrete(worst):
            return self._resolve(positions, qc, u, diff, d, worst, B=B, c=c)
        rows = np.flatnonzero(B.to_numpy(worst) < 0)  # only the teams in conflict are worked on
        if len(rows) == len(u):
            out = self._resolve(positions, qc, u, diff, d, worst, B=B, c=c)
        else:
            part = self._resolve(*(B.take(x, rows, 0) for x in (positions, qc, u, diff, d, worst)), B=B, c=c)
            out = B.set_at(u, (rows,), part)
        if numpy:
            self.changed += int(np.sum(np.any(out[rows] != u[rows], axis=(-2, -1))))
        return out

    def _resolve(self, positions: Array, qc: Array, u: Array, diff: Array, d: Array, worst: Array, *, B: Any,
                 c: dict[str, Array]) -> Array:
        """The kept candidate per team: sweeps from the proposal ``u`` (whose pairs are ``diff``, ``d``
        and worst margin ``worst``), then, where none got every pair apart, the brake."""
        best_u, best_v, cur = u, worst, u
        for _ in range(self.settings.sweeps):
            cur = self._sweep(B, c, positions, qc, cur, diff, d)
            diff, d = self._pairs(B, c, positions, qc + self.dt * cur)
            v = self._worst(B, c, d)
            better = v > best_v  # strictly: the earliest of equally good candidates (the proposal first)
            best_u = B.where(better[:, None, None], cur, best_u)
            best_v = B.where(better, v, best_v)
            if self._apart(B, c, d):
                return best_u
        cur = self._brake(B, c, positions, qc, u)  # no sweep got every pair apart: stop at first contact
        v = self._worst(B, c, self._pairs(B, c, positions, qc + self.dt * cur)[1])
        return B.where((v > best_v)[:, None, None], cur, best_u)


@functools.lru_cache(maxsize=64)
def _constants(n: int, ctrl: tuple[int, ...], bounds: Bounds | None) -> dict[str, np.ndarray]:
    """The arrays a team's filter reads (made once per team shape and box)."""
    nc = len(ctrl)
    place = np.zeros((n, nc))
    place[list(ctrl), np.arange(nc)] = 1.0
    weight = np.ones((nc, n))  # the share of a pair's correction agent i takes
    weight[:, list(ctrl)] = 0.5
    weight[np.arange(nc), list(ctrl)] = 0.0
    free = np.ones((n, 1))
    free[list(ctrl)] = 0.0
    out = {"place": place, "fixed": np.where(weight == 1.0, 1.0, 0.0), "pair": np.where(weight == 0.5, 0.5, 0.0),
           "free": free, "self": np.where(weight > 0, 0.0, np.inf)}  # +inf on a controlled agent's own column
    if bounds is not None:
        (lo0, lo1), (hi0, hi1) = bounds.lo, bounds.hi
        out |= {"edges": np.array([[lo0, hi0], [lo1, hi1]]), "edges3": np.array([[lo0, hi0] * 3, [lo1, hi1] * 3]),
                "corners": np.array([[x, y] for x in (lo0, hi0) for y in (lo1, hi1)])}
    return out


class Filtered:
    """A :class:`strelc.agents.simulate.Policy` whose controls pass the separation filter: ``policy``'s
    raw controls, made admissible by the bounds, then filtered (idempotent under the loop's clip)."""

    def __init__(self, scenario: Scenario, policy: Policy, settings: SeparationFilter) -> None:
        self.scenario, self.policy, self.settings = scenario, policy, settings
        self.projection = settings.bind(scenario)

    def reset(self, batch: int, initial: Observation) -> None:
        self.policy.reset(batch, initial)

    def act(self, observation: Observation, k: int) -> Array:
        from strelc.backends import backend_of, get_backend

        u = self.policy.act(observation, k)
        B = get_backend(backend_of(u))
        if isinstance(u, list | tuple):
            u = B.asarray(np.asarray(u, dtype=np.float64))
        return self.projection(B, observation.positions, self.scenario.dynamics.admissible(B, u))
