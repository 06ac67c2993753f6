"""The multi-agent layer: dynamics, connection graphs, derived signals, scenarios, rollouts, plots.

``load_scenario("examples/manet/scenario.toml").rollout(controls, backend="torch")`` gives a
trace (with positions) that any compiled monitor reads; see docs/agents.md.
"""

from __future__ import annotations

from strelc.agents.dynamics import Bounds, Dynamics, Model, get_model, known_models, register_dynamics, team_positions
from strelc.agents.graphs import AllOf, Delaunay, Proximity, Rule, Voronoi, distances, edge_attributes
from strelc.agents.rollout import Rollout, heading_controls, rollout, trace_from_positions, trace_of
from strelc.agents.scenario import Sampler, Scenario, load_scenario, scenario_from_dict
from strelc.agents.signals import SignalSpec, distance_to, nearest

__all__ = [
    "AllOf",
    "Bounds",
    "Delaunay",
    "Dynamics",
    "Model",
    "Proximity",
    "Rollout",
    "Rule",
    "Sampler",
    "Scenario",
    "SignalSpec",
    "Voronoi",
    "distance_to",
    "distances",
    "edge_attributes",
    "get_model",
    "heading_controls",
    "known_models",
    "load_scenario",
    "nearest",
    "register_dynamics",
    "rollout",
    "scenario_from_dict",
    "team_positions",
    "trace_from_positions",
    "trace_of",
]
