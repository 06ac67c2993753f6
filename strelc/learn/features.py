"""What the network sees and what it predicts (docs/learning.md, "Inputs and outputs").

Input at step k (the paper's u[k] = g(x[0..k]); the LSTM's state carries x[0..k-1]):

    z[k] = ( (q[k] - mean) / std  flattened over the N agents and (x, y),   k / H,
             (d[k] - d_mean) / d_std,                                  (2N + 1 + nc (N - 1)
             (e[k] - e_mean) / e_std )                                  + nc F,)

with ``mean`` and ``std`` (per agent and coordinate, std floored at 1e-3 for the agents that
never move) taken from the training states.  ``d[k]`` (``distances=True``, the default of
``strelc train``) are the distances from each controlled agent to every other agent, each
normalised by its own training mean and std: the spec's collision and connection terms are
functions of these distances, which the positions give only through a sharp function a small
network learns slowly.  ``e[k]`` is what the dynamics model carries beyond the positions
(:meth:`strelc.agents.dynamics.Model.observe`: the double integrator's velocities, the
unicycle's cos and sin of the heading; F = 0 for the single integrator, whose inputs are the
first three parts only), flattened over the controlled agents.  Agent types are fixed by the
scenario, so they are not inputs.  :meth:`Normalizer.inputs` is the one encoder: training,
fine-tuning (torch) and evaluation read it, and the closed loop's folded first layer
(:class:`strelc.learn.closed_loop.Folded`) is derived from it and tested against it.
Output at step k: the controls of the controlled agents divided by the
control scale (the half-width of the control box), flattened (2 n_controlled,).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

STD_FLOOR = 1e-3


def distance_pairs(n_agents: int, controlled: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(src, dst), each (nc (N - 1),): controlled agent c against every other agent j, c-major."""
    pairs = [(c, j) for c in controlled for j in range(n_agents) if j != c]
    return np.array([c for c, _ in pairs], dtype=np.int64), np.array([j for _, j in pairs], dtype=np.int64)


def pair_distances(q: Any, pairs: tuple[np.ndarray, np.ndarray], out: np.ndarray | None = None) -> Any:
    """Distances (..., nc (N - 1)) of the ``pairs`` (:func:`distance_pairs`) for positions (..., N, 2),
    a NumPy array (into ``out`` if given) or a torch tensor (differentiable: the square root is of
    the squared distance plus 1e-12).  Two gathers, one difference, one hypot: this runs at every
    closed-loop step."""
    src, dst = pairs
    diff = q[..., src, :] - q[..., dst, :]
    if isinstance(diff, np.ndarray):
        return np.hypot(diff[..., 0], diff[..., 1], out=out)
    return ((diff**2).sum(-1) + 1e-12) ** 0.5


@dataclass(frozen=True)
class Normalizer:
    """Input and output scaling: ``mean``, ``std`` (N, 2); ``u_scale`` (2,); ``horizon`` H; with
    ``controlled`` set, the distance features and their ``d_mean``, ``d_std`` (nc (N - 1),); with
    ``e_mean``, ``e_std`` (nc F,), the state features of the dynamics model."""

    mean: np.ndarray
    std: np.ndarray
    u_scale: np.ndarray
    horizon: int
    controlled: tuple[int, ...] | None = None
    d_mean: np.ndarray | None = None
    d_std: np.ndarray | None = None
    e_mean: np.ndarray | None = None
    e_std: np.ndarray | None = None

    @classmethod
    def fit(cls, positions: np.ndarray, u_scale: np.ndarray, horizon: int,
            controlled: tuple[int, ...] | None = None, features: np.ndarray | None = None) -> Normalizer:
        """From training positions (M, T, N, 2) (steps 0..H-1, the ones the network sees); with
        ``controlled``, the distance features too; with ``features`` (M, T, nc, F), the state's."""
        q = np.asarray(positions, dtype=np.float64)[:, :horizon]
        flat = q.reshape(-1, *q.shape[-2:])
        extra: dict[str, Any] = {}
        if controlled is not None:
            controlled = tuple(int(c) for c in controlled)
            d = pair_distances(flat, distance_pairs(flat.shape[-2], controlled))
            extra = {"controlled": controlled, "d_mean": d.mean(axis=0), "d_std": np.maximum(d.std(axis=0), STD_FLOOR)}
        if features is not None:
            e = np.asarray(features, dtype=np.float64)[:, :horizon]
            e = e.reshape(-1, e.shape[-2] * e.shape[-1])
            extra |= {"e_mean": e.mean(axis=0), "e_std": np.maximum(e.std(axis=0), STD_FLOOR)}
        return cls(flat.mean(axis=0), np.maximum(flat.std(axis=0), STD_FLOOR),
                   np.asarray(u_scale, dtype=np.float64), int(horizon), **extra)

    @property
    def n_agents(self) -> int:
        return int(self.mean.shape[0])

    @property
    def n_distances(self) -> int:
        return 0 if self.controlled is None else len(self.controlled) * (self.n_agents - 1)

    @property
    def pairs(self) -> tuple[np.ndarray, np.ndarray]:
        assert self.controlled is not None
        return distance_pairs(self.n_agents, self.controlled)

    @property
    def n_features(self) -> int:
        """How many state features (nc F) the network reads beyond positions, clock and distances."""
        return 0 if self.e_mean is None else int(self.e_mean.size)

    @property
    def n_inputs(self) -> int:
        return int(self.mean.size) + 1 + self.n_distances + self.n_features

    def inputs(self, q: Any, k: int | np.ndarray, features: Any = None) -> Any:
        """z for positions (..., N, 2) at step(s) k (broadcast against the leading dims) -> (..., n_inputs);
        ``features`` (..., nc, F): the state's (:meth:`strelc.agents.dynamics.Model.observe`).  NumPy
        arrays or torch tensors (differentiable), the same arithmetic on both."""
        from strelc.backends import get_backend

        B = get_backend("numpy" if isinstance(q, np.ndarray | list | tuple) else "torch")
        q = B.asarray(q, like=q) if isinstance(q, np.ndarray | list | tuple) else q
        lead = tuple(B.shape(q))[:-2]
        z = B.reshape((q - B.asarray(self.mean, like=q)) / B.asarray(self.std, like=q), (*lead, 2 * self.n_agents))
        t = np.array(np.broadcast_to(np.asarray(k, dtype=np.float64) / self.horizon, lead))[..., None]
        parts = [z, B.asarray(t, like=q)]
        if self.controlled is not None:
            d_mean, d_std = B.asarray(self.d_mean, like=q), B.asarray(self.d_std, like=q)
            parts.append((pair_distances(q, self.pairs) - d_mean) / d_std)
        if self.e_mean is not None:
            if features is None:
                raise ValueError("this network reads the dynamics' state features; pass them")
            e = B.reshape(features, (*lead, self.n_features))
            parts.append((e - B.asarray(self.e_mean, like=q)) / B.asarray(self.e_std, like=q))
        return B.concat(parts, axis=-1)

    def sequence(self, positions: np.ndarray, features: np.ndarray | None = None) -> np.ndarray:
        """Inputs for whole trajectories (..., T, N, 2) -> (..., H, n_inputs), steps 0..H-1; ``features``
        (..., T, nc, F) where the network reads the state's."""
        q = np.asarray(positions)[..., : self.horizon, :, :]
        e = None if features is None or self.e_mean is None else np.asarray(features)[..., : self.horizon, :, :]
        return np.asarray(self.inputs(q, np.arange(self.horizon), e))

    def targets(self, controls: np.ndarray) -> np.ndarray:
        """Scaled targets (..., H, nc, 2) -> (..., H, 2 nc)."""
        u = np.asarray(controls, dtype=np.float64) / self.u_scale
        return u.reshape(*u.shape[:-2], 2 * u.shape[-2])

    def controls(self, y: np.ndarray, n_controlled: int) -> np.ndarray:
        """Network outputs (..., 2 nc) -> controls (..., nc, 2)."""
        return np.asarray(y).reshape(*np.shape(y)[:-1], n_controlled, 2) * self.u_scale

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"mean": self.mean.tolist(), "std": self.std.tolist(), "u_scale": self.u_scale.tolist(),
                               "horizon": self.horizon}
        if self.controlled is not None and self.d_mean is not None and self.d_std is not None:
            out |= {"controlled": list(self.controlled), "d_mean": self.d_mean.tolist(), "d_std": self.d_std.tolist()}
        if self.e_mean is not None and self.e_std is not None:
            out |= {"e_mean": self.e_mean.tolist(), "e_std": self.e_std.tolist()}
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Normalizer:
        extra: dict[str, Any] = {}
        if d.get("controlled") is not None:  # models of the first format have no distance features
            extra = {"controlled": tuple(int(c) for c in d["controlled"]),
                     "d_mean": np.asarray(d["d_mean"], dtype=np.float64),
                     "d_std": np.asarray(d["d_std"], dtype=np.float64)}
        if d.get("e_mean") is not None:  # a model of a scenario whose dynamics carry more than positions
            extra |= {"e_mean": np.asarray(d["e_mean"], dtype=np.float64),
                      "e_std": np.asarray(d["e_std"], dtype=np.float64)}
        return cls(np.asarray(d["mean"], dtype=np.float64), np.asarray(d["std"], dtype=np.float64),
                   np.asarray(d["u_scale"], dtype=np.float64), int(d["horizon"]), **extra)


def control_scale(scenario: Any) -> np.ndarray:
    """Half-width of the control box per component (1 without bounds)."""
    b = scenario.dynamics.bounds
    if b is None:
        return np.ones(2)
    return (np.asarray(b.hi, dtype=np.float64) - np.asarray(b.lo, dtype=np.float64)) / 2


def state_features(scenario: Any, positions: np.ndarray, controls: np.ndarray) -> np.ndarray | None:
    """The state features (M, T, nc, F) of stored runs (positions (M, T, N, 2), admissible controls
    (M, H, nc, 2)), the states re-integrated from their starts; None for the single integrator."""
    from strelc.backends import get_backend

    dyn = scenario.dynamics
    if dyn.state_size == 2 and dyn.spec.features is None:
        return None
    B = get_backend("numpy")
    positions = np.asarray(positions, dtype=np.float64)
    s0 = scenario.initial_state(B, positions[:, 0])
    states = dyn.states(B, s0, np.asarray(controls, dtype=np.float64), applied=True)
    e = dyn.spec.observe(B, states)
    return None if e is None else np.asarray(e)
