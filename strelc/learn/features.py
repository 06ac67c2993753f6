"""What the network sees and what it predicts (docs/learning.md, "Inputs and outputs").

Input at step k (the paper's u[k] = g(x[0..k]); the LSTM's state carries x[0..k-1]):

    z[k] = ( (q[k] - mean) / std  flattened over the N agents and (x, y),   k / H )   (2N + 1,)

with ``mean`` and ``std`` (per agent and coordinate, std floored at 1e-3 for the agents that
never move) taken from the training states.  Agent types are fixed by the scenario, so they
are not inputs.  Output at step k: the controls of the controlled agents divided by the
control scale (the half-width of the control box), flattened (2 n_controlled,).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

STD_FLOOR = 1e-3


@dataclass(frozen=True)
class Normalizer:
    """Input and output scaling: ``mean``, ``std`` (N, 2); ``u_scale`` (2,); ``horizon`` H."""

    mean: np.ndarray
    std: np.ndarray
    u_scale: np.ndarray
    horizon: int

    @classmethod
    def fit(cls, positions: np.ndarray, u_scale: np.ndarray, horizon: int) -> Normalizer:
        """From training positions (M, T, N, 2) (steps 0..H-1, the ones the network sees)."""
        q = np.asarray(positions, dtype=np.float64)[:, :horizon]
        flat = q.reshape(-1, *q.shape[-2:])
        return cls(flat.mean(axis=0), np.maximum(flat.std(axis=0), STD_FLOOR),
                   np.asarray(u_scale, dtype=np.float64), int(horizon))

    @property
    def n_inputs(self) -> int:
        return int(self.mean.size) + 1

    def inputs(self, q: np.ndarray, k: int | np.ndarray) -> np.ndarray:
        """z for positions (..., N, 2) at step(s) k (broadcast against the leading dims) -> (..., 2N + 1)."""
        q = np.asarray(q, dtype=np.float64)
        z = ((q - self.mean) / self.std).reshape(*q.shape[:-2], 2 * q.shape[-2])
        t = np.broadcast_to(np.asarray(k, dtype=np.float64) / self.horizon, z.shape[:-1])[..., None]
        return np.concatenate([z, t], axis=-1)

    def sequence(self, positions: np.ndarray) -> np.ndarray:
        """Inputs for whole trajectories (..., T, N, 2) -> (..., H, 2N + 1), steps 0..H-1."""
        q = np.asarray(positions)[..., : self.horizon, :, :]
        return self.inputs(q, np.arange(self.horizon))

    def targets(self, controls: np.ndarray) -> np.ndarray:
        """Scaled targets (..., H, nc, 2) -> (..., H, 2 nc)."""
        u = np.asarray(controls, dtype=np.float64) / self.u_scale
        return u.reshape(*u.shape[:-2], 2 * u.shape[-2])

    def controls(self, y: np.ndarray, n_controlled: int) -> np.ndarray:
        """Network outputs (..., 2 nc) -> controls (..., nc, 2)."""
        return np.asarray(y).reshape(*np.shape(y)[:-1], n_controlled, 2) * self.u_scale

    def to_dict(self) -> dict[str, Any]:
        return {"mean": self.mean.tolist(), "std": self.std.tolist(), "u_scale": self.u_scale.tolist(),
                "horizon": self.horizon}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Normalizer:
        return cls(np.asarray(d["mean"], dtype=np.float64), np.asarray(d["std"], dtype=np.float64),
                   np.asarray(d["u_scale"], dtype=np.float64), int(d["horizon"]))


def control_scale(scenario: Any) -> np.ndarray:
    """Half-width of the control box per component (1 without bounds)."""
    b = scenario.dynamics.bounds
    if b is None:
        return np.ones(2)
    return (np.asarray(b.hi, dtype=np.float64) - np.asarray(b.lo, dtype=np.float64)) / 2
