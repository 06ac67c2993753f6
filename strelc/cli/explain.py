"""``strelc monitor SPEC TRACE --explain [--at t] [--agent l]``: why a value is what it is.

Not a subcommand of its own (it is an option of ``monitor``); kept apart so the table code
stays short.
"""

from __future__ import annotations

import argparse
import json
from typing import Any


def chosen(program: Any, args: argparse.Namespace) -> list[Any]:
    """The specs to explain: ``--spec NAME`` (a spec or a let), else every spec of the file."""
    from strelc.cli._semantics import chosen_specs

    lets = {let.name: let for let in program.lets}
    if args.spec_name in lets:
        return [lets[args.spec_name]]
    return chosen_specs(program, args)


def explain_specs(program: Any, trace: Any, args: argparse.Namespace) -> int:
    """Print one explanation (text, or JSON with ``--json``) per monitored spec."""
    from strelc.cli._terms import check_terms
    from strelc.diagnostics import TraceError
    from strelc.explain import explain_spec, render, report_json
    from strelc.explain.witness import labels_of
    from strelc.lower.config import Params
    from strelc.lower.lower import lower_spec
    from strelc.lower.monitor import exact_robust_note, requirements
    from strelc.traces import trace_error, validate

    note = exact_robust_note(Params(semantics=args.semantics, beta=args.beta))
    agent = None if args.agent is None else args.agent - 1
    for n, spec in enumerate(chosen(program, args)):
        try:
            validate(trace, program.decls, requirements(lower_spec(spec, program.decls), program.decls))
        except TraceError as e:
            raise trace_error(args.trace, e.message) from None
        check_terms(program, spec, trace)
        n_agents = trace.adjacency.shape[-1]
        report = explain_spec(spec, trace, args.at, agent, source=program.source,
                              labels=labels_of({a: trace.attributes[a] for a in program.decls.attributes
                                                if a in trace.attributes}, n_agents), note=note)
        if args.plot:
            plot_route(report, trace, args.plot)
        if args.json:
            print(json.dumps(report_json(report)))
            continue
        if n:
            print()
        print(render(report))
    return 0


def plot_route(report: Any, trace: Any, path: str) -> None:
    """The team at the step of the explanation's deciding route, with that route drawn on it
    (positions are the signals x and y)."""
    import numpy as np

    from strelc.agents.plot import draw_route, plot_snapshots, save_figure
    from strelc.diagnostics import StrelError
    from strelc.explain.tree import agent_name, deciding_route, fmt_value, source_text

    if not {"x", "y"} <= set(trace.signals):
        raise StrelError(f"--plot draws the team at its positions: the trace needs signals x and y "
                         f"(it has {', '.join(sorted(trace.signals)) or 'none'})")
    node = deciding_route(report.tree)
    if node is None:
        raise StrelError(f"--plot: the explanation of spec '{report.spec}' has no route to draw (no spatial "
                         "operator decides its value)")
    pos = np.stack([np.asarray(trace.signals["x"], float), np.asarray(trace.signals["y"], float)], axis=-1)
    fig = plot_snapshots(pos, [lab.split(",")[0] for lab in report.labels] or ["agent"] * pos.shape[1],
                         np.asarray(trace.adjacency, bool), steps=[node.t])
    ax = fig.axes[0]
    draw_route(ax, pos[node.t], node.route)  # type: ignore[arg-type]
    ax.set_title(f"{source_text(node.formula, report.source, 40)} = {fmt_value(node.value)}\n"
                 f"at k = {node.t}, agent {agent_name(node.agent, report.labels)}", fontsize=8)
    save_figure(fig, path)
