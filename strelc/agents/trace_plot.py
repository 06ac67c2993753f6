"""Figures of a recorded trace under a spec: snapshots with each agent's verdict, its robustness over
time, or an animation (``strelc plot TRACE.npz --spec SPEC``).

Positions are two of the trace's signals (``x`` and ``y`` unless told otherwise); the graph is the
trace's adjacency; an agent is filled green where the spec's value at t = 0 is positive, red
elsewhere, and its shape shows its role.  Goal discs come from the spec (:mod:`strelc.agents.goals`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from strelc.agents.goals import goal_discs, keepout_discs
from strelc.agents.plot import Team, animate_snapshots, plot_robustness, plot_snapshots, role_labels, team_of
from strelc.diagnostics import StrelError
from strelc.traces import Trace


def trace_team(trace: Trace, monitor: Any, xy: tuple[str, str] = ("x", "y")) -> tuple[Team, Any]:
    """The :class:`Team` of an unbatched trace (positions from the signals ``xy``, verdict from
    ``monitor``) and the monitor's result on it."""
    for name in xy:
        if name not in trace.signals:
            have = ", ".join(sorted(trace.signals)) or "none"
            raise StrelError(f"the trace has no signal/{name} to draw positions from (signals: {have}); "
                             "name two with --xy A,B")
    x, y = (np.asarray(trace.signals[n], dtype=np.float64) for n in xy)
    if x.ndim != 2 or np.ndim(trace.adjacency) != 3:
        raise StrelError(f"plots need one trace, got batch dimensions {x.shape[:-2] or np.shape(trace.adjacency)[:-3]}")
    result = monitor(trace)
    verdict = np.asarray(result.values)[0] > 0
    labels = role_labels(trace.attributes, x.shape[-1])
    goals = goal_discs(monitor.spec.formula, xy=xy)
    team = team_of(np.stack([x, y], -1), labels, np.asarray(trace.adjacency, dtype=bool), goals=tuple(goals),
                   keepouts=tuple(keepout_discs(monitor.spec.formula, xy=xy)), verdict=verdict)
    return team, result


def trace_figures(trace: Trace, monitor: Any, steps: Sequence[int] | None = None, robustness: bool = False,
                  xy: tuple[str, str] = ("x", "y")) -> Any:
    """Snapshots of the trace (or, with ``robustness``, each agent's value of the spec over time)."""
    team, result = trace_team(trace, monitor, xy)
    name = monitor.spec.shown  # a parametric spec with its values: phi(LB=0, UB=2)
    if robustness:
        return plot_robustness(np.asarray(result.values, dtype=np.float64), team.labels,
                               np.asarray(result.team, dtype=np.float64),
                               title=f"{name} on the trace ({monitor.params.semantics})")
    held = int(np.sum(team.verdict))  # type: ignore[arg-type]
    title = f"{name}: satisfied by {held} of {len(team.labels)} agents at k = 0"
    return plot_snapshots(team.positions, team.labels, team.connection, steps=steps, goals=team.goals,
                          keepouts=team.keepouts, verdict=team.verdict, title=title)


def trace_animation(trace: Trace, monitor: Any, xy: tuple[str, str] = ("x", "y")) -> Any:
    """The trace as an animation, one frame per step, agents coloured by their verdict at t = 0."""
    team, _ = trace_team(trace, monitor, xy)
    return animate_snapshots(team, f"{monitor.spec.shown}: {int(np.sum(team.verdict))} of {len(team.labels)} "  # type: ignore[arg-type]
                                   "agents satisfy it at k = 0")

