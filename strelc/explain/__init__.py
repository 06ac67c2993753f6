"""Why a spec has its value at (t, agent): the deciding sub-formula, step, agent and route, recursively.

``explain(monitor, trace, t, agent)`` returns a :class:`Report` whose ``tree`` is an
:class:`Explanation` per deciding sub-formula; ``render(report)`` is the short text
``strelc monitor --explain`` prints.  Values are the exact robust semantics (beta unset);
``explain_spec(spec, trace, ...)`` does the same for a checked spec and a NumPy trace.
"""

from __future__ import annotations

from typing import Any

from strelc.explain.tree import Explanation, Report, render, report_json
from strelc.explain.witness import explain_spec, labels_of
from strelc.source import Source
from strelc.traces import Trace

__all__ = ["Explanation", "Report", "explain", "explain_spec", "render", "report_json"]


def explain(monitor: Any, trace: Trace, t: int = 0, agent: int | None = None, source: Source | None = None) -> Report:
    """Why ``monitor``'s spec (a compiled :class:`strelc.lower.monitor.Monitor`, any backend) has its
    value at (t, agent) on ``trace`` (0-based; None: the team's deciding agent).  Always the exact
    robust value: under other semantics the report says so.  The trace must be unbatched."""
    from strelc.lower.monitor import exact_robust_note

    B = monitor._B
    host = Trace({k: B.to_numpy(v) for k, v in trace.signals.items()}, trace.attributes,
                 B.to_numpy(trace.adjacency), {k: B.to_numpy(v) for k, v in trace.edges.items()})
    n = host.adjacency.shape[-1]
    return explain_spec(monitor.spec, host, t, agent, source=source, labels=labels_of(trace.attributes, n),
                        note=exact_robust_note(monitor.params))
