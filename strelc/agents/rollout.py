"""Rollouts: controls -> positions -> graphs and signals -> a trace the monitors read.

Everything is written once against a backend ``B`` and batched over the leading
dimensions of the controls (PSO particles, training samples).  Gradients flow from the
robustness back to the controls through the signals and the ``dist`` edge attribute; the
graph topology is piecewise constant in the positions and carries no gradient.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from strelc.agents.dynamics import pick_controlled, place_controlled
from strelc.agents.graphs import Rule, distances, edge_attributes
from strelc.agents.motion import MOTION_SIGNALS
from strelc.agents.motion import signals as motion_signals
from strelc.agents.signals import POSITION_SIGNALS, SignalSpec
from strelc.backends import get_backend
from strelc.diagnostics import StrelError
from strelc.traces import Trace

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario

Array = Any


@dataclass(frozen=True, repr=False)  # Trace's repr: shapes, not arrays
class Rollout(Trace):
    """A :class:`Trace` (signals, attributes, adjacency, edges) plus the positions that made it.

    ``positions`` is (*batch, T, N, 2) with T = H + 1; ``controls`` are the admissible
    (bounded) controls (*batch, H, n_controlled, 2) the agents applied; ``states`` the controlled
    agents' states (*batch, T, n_controlled, S).
    """

    positions: Any = None
    controls: Any = None
    states: Any = None  # (*batch, T, nc, S): the controlled agents' states (positions, then velocity or heading)

    def as_trace(self) -> Trace:
        """The plain :class:`Trace` (for code that checks the exact type)."""
        return Trace(self.signals, self.attributes, self.adjacency, self.edges)


def heading_controls(scenario: Scenario, targets: np.ndarray, steps: int, limit: float = 0.2,
                     initial: np.ndarray | None = None) -> np.ndarray:
    """Controls (H, n_controlled, 2) that steer the controlled agents in straight lines to ``targets``,
    arriving after ``steps`` steps and then holding; each component clipped to |u| <= ``limit``.

    A hand-made baseline, e.g. for plots, tests and the results tables; not optimised.  ``initial``
    (N, 2) overrides the scenario's initial positions.  These are single-integrator steps
    (q += u); for another model, the lines are a path (H+1, nc, 2) that the model's tracking law
    (:func:`strelc.agents.simulate.track`: e.g. the double integrator's two-step return, the
    unicycle's turn-then-drive) follows, and its controls (admissible) are returned.
    """
    q0 = np.asarray(scenario.initial if initial is None else initial, dtype=np.float64)
    q = q0[list(scenario.controlled)].copy()
    u = np.zeros((scenario.horizon, len(q), 2))
    path = [q]
    for k in range(scenario.horizon):
        u[k] = np.clip((targets - q) / max(steps - k, 1), -limit, limit)
        q = q + u[k]
        path.append(q)
    if scenario.dynamics.model == "single_integrator":
        return u
    from strelc.agents.simulate import Tracking, simulate

    S = scenario.dynamics.state_size
    plan = np.concatenate([np.stack(path), np.zeros((len(path), len(q), S - 2))], axis=-1)[None]
    return np.asarray(simulate(scenario, Tracking(scenario, plan, np.zeros_like(u)[None]), q0[None]).controls[0])


def rollout(scenario: Scenario, controls: Array, backend: Any = "numpy", initial: Array | None = None) -> Rollout:
    """Roll the scenario's team out under ``controls`` (*batch, H, n_controlled, 2).

    ``initial`` overrides the scenario's initial positions: (N, 2), or (*batch, N, 2) for one
    initial state per sample.  NumPy inputs are converted to the backend's arrays; backend
    arrays are used as given, so a torch tensor with ``requires_grad`` keeps its graph.
    """
    B = get_backend(backend)
    if isinstance(controls, list | tuple | np.ndarray):
        controls = B.asarray(np.asarray(controls, dtype=np.float64))
    shape = tuple(B.shape(controls))
    nc = scenario.n_controlled
    if len(shape) < 3 or shape[-1] != 2 or shape[-2] != nc or shape[-3] < 1:
        raise StrelError(f"controls must have shape (*batch, H, {nc}, 2) with H >= 1, got {shape}")
    q0 = scenario.initial if initial is None else initial
    if isinstance(q0, list | tuple | np.ndarray):
        q0n = np.asarray(q0, dtype=np.float64)
        if q0n.ndim < 2 or q0n.shape[-2:] != (scenario.n_agents, 2):
            raise StrelError(f"initial positions must have shape (*batch, {scenario.n_agents}, 2), "
                             f"got {q0n.shape}")
        q0 = B.asarray(q0n, like=controls)
    dyn, ctrl = scenario.dynamics, scenario.controlled
    rest = None if scenario.initial_rest is None else B.asarray(scenario.initial_rest, like=controls)
    states = dyn.states(B, dyn.initial_state(B, pick_controlled(B, q0, ctrl), rest), controls)  # (*batch, T, nc, S)
    positions = place_controlled(B, q0, dyn.positions(states), ctrl)
    return trace_of(scenario, positions, B, controls=dyn.admissible(B, controls), states=states)


def trace_of(scenario: Scenario, positions: Array, backend: Any = "numpy", controls: Array | None = None,
             states: Array | None = None) -> Rollout:
    """The trace of given team positions (*batch, T, N, 2) under the scenario's graph and signals; ``states``
    (*batch, T, nc, S), the controlled agents' states, give the motion signals (vx, vy, speed, heading)."""
    B = get_backend(backend)
    wanted = tuple(n for n in scenario.signals.builtin if n in MOTION_SIGNALS)
    motion = None
    if wanted:
        if states is None:
            raise StrelError(f"the signals {', '.join(wanted)} need the agents' states, not only their positions")
        zeros = B.full_like(positions[..., 0, :, :1], 0.0)  # (*batch, N, 1): the others do not move
        own = motion_signals(B, scenario.dynamics.model, states, wanted)
        motion = {k: place_controlled(B, zeros, B.expand_dims(v, -1), scenario.controlled)[..., 0]
                  for k, v in own.items()}
    return trace_from_positions(positions, scenario.graph, scenario.attribute_arrays, scenario.signals,
                                scenario.trace_edges, B, controls=controls, motion=motion, states=states)


def trace_from_positions(positions: Array, graph: Rule, attributes: Mapping[str, Any] | None = None,
                         signals: SignalSpec | Sequence[str] = POSITION_SIGNALS, edges: Sequence[str] = ("dist",),
                         backend: Any = "numpy", points: Mapping[str, tuple[float, float]] | None = None,
                         controls: Array | None = None, motion: Mapping[str, Array] | None = None,
                         states: Array | None = None) -> Rollout:
    """A monitorable trace of recorded positions (*batch, T, N, 2) and a graph rule, without a scenario.

    >>> tr = trace_from_positions(pos, Proximity(0.5), {"role": roles}, signals=("x", "y", "nearest"))

    ``graph``: a rule of :mod:`strelc.agents.graphs` (``Proximity(r)``, ``Voronoi()``,
    ``Delaunay()``, combined with ``&``); ``signals``: built-in names (``x``, ``y``,
    ``nearest``) or a :class:`SignalSpec`, and ``points`` adds distance-to-point signals by
    name; ``edges``: edge attributes (``dist``, ``hops``, and ``margin``: each pair's signed link margin,
    :meth:`strelc.agents.graphs.Rule.margin`); ``attributes``: one label per agent.
    Differentiable in the positions on torch and jax, as a rollout is.
    """
    B = get_backend(backend)
    if isinstance(positions, list | tuple | np.ndarray):
        positions = B.asarray(np.asarray(positions, dtype=np.float64))
    shape = tuple(B.shape(positions))
    if len(shape) < 3 or shape[-1] != 2:
        raise StrelError(f"positions must have shape (*batch, T, N, 2), got {shape}")
    n = shape[-2]
    labels = {k: np.asarray(v, dtype=str) for k, v in (attributes or {}).items()}
    for k, v in labels.items():
        if v.shape != (n,):
            raise StrelError(f"attribute '{k}' has {v.size} labels for {n} agents (one label per agent)")
    spec = signals if isinstance(signals, SignalSpec) else SignalSpec(tuple(signals), dict(points or {}))
    if isinstance(signals, SignalSpec) and points:
        spec = SignalSpec(spec.builtin, {**spec.points, **points}, spec.nearest_beta)
    dist = distances(B, positions)
    return Rollout(signals=spec.compute(B, positions, dist, motion), attributes=labels,
                   adjacency=graph.adjacency(B, positions),
                   edges=edge_attributes(B, positions, tuple(edges), dist=dist, graph=graph),
                   positions=positions, controls=controls, states=states)
