"""Per-agent signals derived from positions, available to specs by name.

Every signal is (*batch, T, N) and differentiable in the positions:

* ``x``, ``y``: the coordinates (linear);
* a *distance to a point* under any name (e.g. ``goal_dist`` to (0, 0)):
  ||q - c||, evaluated with a safe square root (value 0 and gradient 0 exactly at c);
* ``nearest``: distance to the nearest other agent, min_{j != i} ||q_i - q_j||.  With
  ``nearest_beta=None`` it is the exact min (differentiable almost everywhere; the gradient
  goes to the closest pair, like any max/min in the robustness); with a temperature beta
  it is the soft-min -1/beta log sum_j exp(-beta d_ij), a lower bound within ln(N-1)/beta.
  It needs at least two agents;
* ``vx``, ``vy``, ``speed``, ``heading``: the motion the model's state carries
  (:mod:`strelc.agents.motion`: velocity and speed for the double integrator, heading for it
  and the unicycle), zero for the agents that are not controlled.  They come from the states of
  a rollout, not from positions alone.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from strelc.agents.graphs import distances, eye_like
from strelc.agents.motion import MOTION_SIGNALS
from strelc.diagnostics import StrelError

Array = Any
BUILTIN_SIGNALS: tuple[str, ...] = ("x", "y", "nearest", *MOTION_SIGNALS)
POSITION_SIGNALS: tuple[str, ...] = ("x", "y", "nearest")  # what positions alone give (the default set before)


@dataclass(frozen=True)
class SignalSpec:
    """Which signals a rollout computes: built-in names plus named distances to points."""

    builtin: tuple[str, ...] = POSITION_SIGNALS
    points: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    nearest_beta: float | None = None

    def __post_init__(self) -> None:
        for name in self.builtin:
            if name not in BUILTIN_SIGNALS:
                raise StrelError(f"unknown signal '{name}' (built-in signals: {', '.join(BUILTIN_SIGNALS)}; "
                                 "distances to points are declared under points)")
        for name in self.points:
            if name in BUILTIN_SIGNALS:
                raise StrelError(f"the point distance '{name}' clashes with a built-in signal")
        if self.nearest_beta is not None and not self.nearest_beta > 0:
            raise StrelError(f"nearest_beta must be positive, got {self.nearest_beta!r}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.builtin) + tuple(self.points)

    def compute(self, B: Any, positions: Array, dist: Array | None = None,
                motion: Mapping[str, Array] | None = None) -> dict[str, Array]:
        """The signals of ``positions`` (*batch, T, N, 2); ``dist`` reuses pairwise distances; ``motion``
        holds the motion signals (*batch, T, N) when the spec reads any."""
        out: dict[str, Array] = {}
        for name in self.builtin:
            if name in MOTION_SIGNALS:
                if motion is None or name not in motion:
                    raise StrelError(f"the signal '{name}' needs the agents' states (a rollout), not only positions")
                out[name] = motion[name]
            elif name == "x":
                out[name] = positions[..., 0]
            elif name == "y":
                out[name] = positions[..., 1]
            else:
                out[name] = nearest(B, positions, self.nearest_beta, dist)
        for name, point in self.points.items():
            out[name] = distance_to(B, positions, point)
        return out


def distance_to(B: Any, positions: Array, point: Sequence[float]) -> Array:
    """||q - point|| per agent (*batch, T, N), safe at zero."""
    c = B.asarray(np.asarray(point, dtype=np.float64), like=positions)
    diff = positions - c
    d2 = B.sum(diff * diff, axis=-1)
    pos = d2 > 0
    return B.where(pos, B.sqrt(B.where(pos, d2, B.full_like(d2, 1.0))), B.full_like(d2, 0.0))


def nearest(B: Any, positions: Array, beta: float | None = None, dist: Array | None = None) -> Array:
    """Distance to the nearest other agent (*batch, T, N); soft-min with temperature ``beta``."""
    n = B.shape(positions)[-2]
    if n < 2:
        raise StrelError("the signal 'nearest' needs at least two agents")
    d = distances(B, positions) if dist is None else dist
    self_loop = B.broadcast_to(eye_like(B, n, d), B.shape(d))
    if beta is None:
        return B.min(B.where(self_loop, B.full_like(d, float("inf")), d), axis=-1)
    z = B.where(self_loop, B.full_like(d, -float("inf")), -beta * d)
    return -B.logsumexp(z, axis=-1) / beta

