"""``strelc monitor SPEC TRACE --explain [--at t] [--agent l]``: why a value is what it is.

Not a subcommand of its own (it is an option of ``monitor``); kept apart so the table code
stays short.
"""

from __future__ import annotations

import argparse
import json
from typing import Any


def explain_specs(program: Any, specs: list[Any], trace: Any, args: argparse.Namespace) -> int:
    """Print one explanation (text, or JSON with ``--json``) per monitored spec."""
    from strelc.cli.monitor import _check_terms
    from strelc.diagnostics import TraceError
    from strelc.explain import explain, render, report_json
    from strelc.explain.witness import labels_of
    from strelc.lower.config import Params
    from strelc.lower.lower import lower_spec
    from strelc.lower.monitor import _requirements, exact_robust_note
    from strelc.traces import trace_error, validate

    note = exact_robust_note(Params(semantics=args.semantics, beta=args.beta))
    agent = None if args.agent is None else args.agent - 1
    for n, spec in enumerate(specs):
        try:
            validate(trace, program.decls, _requirements(lower_spec(spec, program.decls), program.decls))
        except TraceError as e:
            raise trace_error(args.trace, e.message) from None
        _check_terms(program, spec, trace)
        n_agents = trace.adjacency.shape[-1]
        report = explain(spec, trace, args.at, agent, source=program.source,
                         labels=labels_of({a: trace.attributes[a] for a in program.decls.attributes
                                           if a in trace.attributes}, n_agents), note=note)
        if args.json:
            print(json.dumps(report_json(report)))
            continue
        if n:
            print()
        print(render(report))
    return 0
