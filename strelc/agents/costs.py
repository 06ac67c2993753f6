"""A scenario's cost terms and hard constraints on the controlled agents' trajectory.

The cost (``[cost]``), every term optional and summed over k = 0..H-1 unless terminal:

    control  * sum_k |u_k|^2             (the paper's gamma)
    velocity * sum_k |v_k|^2             (models whose state has a velocity)
    position.weight * sum_k |q_k - position.target|^2
    terminal.weight * |q_H - terminal.target|^2

over every controlled agent.  The constraints (``[constraints]``) hold at every step k = 0..H
for every controlled agent: ``position`` a box [[xmin, xmax], [ymin, ymax]] on q_k, ``speed``
a bound on |v_k|.  Both are written against a backend and read the controlled agents' states
(*batch, T, nc, S) of :meth:`strelc.agents.dynamics.Dynamics.states`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from strelc.agents.motion import velocity

Array = Any


@dataclass(frozen=True)
class Target:
    """``weight`` x the squared distance to ``target``."""

    weight: float
    target: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class Cost:
    """The cost terms (see the module doc); ``control`` is the paper's gamma."""

    control: float = 0.0
    velocity: float = 0.0
    position: Target | None = None
    terminal: Target | None = None

    @property
    def needs_states(self) -> bool:
        return bool(self.velocity) or self.position is not None or self.terminal is not None

    def __call__(self, B: Any, model: str, u: Array, states: Array | None) -> Array:
        """The cost (*batch,) of admissible controls u (*batch, H, nc, 2) and states (*batch, H+1, nc, S)."""
        total = self._running(B, model, u, states, _sq)
        if self.terminal is not None and self.terminal.weight:
            total = total + self._terminal(B, u, states)
        return total

    def steps(self, B: Any, model: str, u: Array, states: Array | None, final: bool = True) -> Array:
        """The cost of each step (*batch, K): controls u (*batch, K, nc, 2) of K consecutive steps and the
        states (*batch, K+1, nc, S) from the first; step k's control, velocity and position terms, plus the
        terminal term in the last step's when ``final`` (it is the horizon's).  Over the horizon they add up
        to the cost; what a per-step reward subtracts."""
        per = self._running(B, model, u, states, _sq_steps)
        if final and self.terminal is not None and self.terminal.weight:
            K = B.shape(u)[-3]
            last = B.asarray((np.arange(K) == K - 1).astype(np.float64), like=per)
            per = per + self._terminal(B, u, states)[..., None] * last
        return per

    def _running(self, B: Any, model: str, u: Array, states: Array | None, sq: Any) -> Array:
        """The control, velocity and position terms, reduced over the steps by ``sq`` (or kept per step)."""
        total = self.control * sq(B, u)
        if not self.needs_states:
            return total
        if states is None:
            raise ValueError("this cost reads the states (velocity, position or terminal terms)")
        H = B.shape(u)[-3]
        if self.velocity:
            total = total + self.velocity * sq(B, velocity(model, states)[..., :H, :, :])
        if self.position is not None and self.position.weight:
            total = total + self.position.weight * sq(B, states[..., :H, :, :2] - _point(B, self.position, states))
        return total

    def _terminal(self, B: Any, u: Array, states: Array | None) -> Array:
        """The terminal term (*batch,) on the states after the controls' last step."""
        assert self.terminal is not None
        if states is None:
            raise ValueError("this cost reads the states (velocity, position or terminal terms)")
        H = B.shape(u)[-3]
        return self.terminal.weight * _sq(B, states[..., H:, :, :2] - _point(B, self.terminal, states))


@dataclass(frozen=True)
class Limits:
    """Hard constraints on every controlled agent at every step (see the module doc)."""

    position: tuple[tuple[float, float], tuple[float, float]] | None = None
    speed: float | None = None

    def __bool__(self) -> bool:
        return self.position is not None or self.speed is not None

    def violation(self, model: str, states: np.ndarray) -> float:
        """The largest violation (a distance; 0 when everything holds) on NumPy states (*batch, T, nc, S)."""
        worst = 0.0
        if self.position is not None:
            q = np.asarray(states)[..., :2]
            lo, hi = np.array([b[0] for b in self.position]), np.array([b[1] for b in self.position])
            worst = max(worst, float(np.max(np.maximum(lo - q, 0.0) + np.maximum(q - hi, 0.0), initial=0.0)))
        if self.speed is not None:
            s = np.linalg.norm(velocity(model, np.asarray(states)), axis=-1)
            worst = max(worst, float(np.max(s - self.speed, initial=0.0)))
        return worst


def _sq(B: Any, x: Array) -> Array:
    """sum of squares over (H, n, 2), keeping the batch."""
    return B.sum(_sq_steps(B, x), axis=-1)


def _sq_steps(B: Any, x: Array) -> Array:
    """sum of squares over (n, 2), keeping the batch and the steps (*batch, H)."""
    return B.sum(B.sum(x * x, axis=-1), axis=-1)


def _point(B: Any, t: Target, like: Array) -> Array:
    return B.asarray(np.asarray(t.target, dtype=np.float64), like=like)
