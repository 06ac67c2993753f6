"""``strelc monitor SPEC TRACE.npz``: robustness (or verdict) per agent at one time step, and the team value.

Every spec of the file is monitored, one table each (``--spec NAME`` picks one); the trace
must carry what the monitored specs read, and may carry more.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from strelc.cli._semantics import add_semantics_arguments, chosen_specs, semantics_kwargs
from strelc.cli._terms import check_terms

HELP = "evaluate the specs of a file on a recorded trace (.npz) and print per-agent and team values"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", metavar="SPEC", nargs="?", help="a .strel file ('-' reads standard input); not with "
                                                           "--scenario")
    p.add_argument("trace", metavar="TRACE", nargs="?", help="a trace .npz (keys signal/<name>, attribute/<name>, "
                                                             "adjacency, edge/<name>; see docs/traces.md)")
    p.add_argument("--scenario", metavar="S.toml", default=None,
                   help="take the spec, its parameters, the semantics and its parameters from this scenario (the "
                        "values synth reports as smooth; options given here override them): "
                        "strelc monitor --scenario S.toml TRACE")
    p.add_argument("--exact", action="store_true", help="with --scenario: beta unset (synth's exact value)")
    add_semantics_arguments(p, spec_help="monitor only this spec (default: every spec of the file, in order); "
                                         "with --explain also a let")
    p.add_argument("--at", type=int, default=0, metavar="T", help="time step to report (default 0)")
    p.add_argument("--backend", default="numpy", metavar="NAME",
                   help="numpy (default), torch, jax or a registered backend (docs/backends.md)")
    p.add_argument("--lets", action="store_true",
                   help="also report the value of every let the spec uses (one column each)")
    p.add_argument("--empty", choices=("definition", "finite"), default=None,
                   help="value of a spatial max over no admissible route: the definition's -inf (default under "
                        "exact boolean/robust) or the finite E (default under smooth and counting)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object per spec (one per line; infinities as the strings \"Infinity\", "
                        "\"-Infinity\")")
    p.add_argument("--explain", action="store_true",
                   help="say why the value at --at (and --agent) is what it is: the deciding sub-formula, step, "
                        "agent and route, as a tree with source positions (exact robust values)")
    p.add_argument("--agent", type=int, default=None, metavar="L",
                   help="with --explain: the agent to explain (1-based, as in the table; default: the agent that "
                        "decides the team value)")
    p.add_argument("--plot", metavar="OUT.png", default=None,
                   help="with --explain: draw the team at the step of the deciding route, with the route "
                        "(positions from the signals x and y)")
    p.add_argument("--out", metavar="FILE.npz", default=None,
                   help="also write the full arrays: values (*batch, T, N) and team (*batch, T); with several "
                        "specs, <spec>/values and <spec>/team")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from strelc.checker.params import bound_lets
    from strelc.diagnostics import StrelError
    from strelc.traces import atomic_write, load_npz

    program = _program(args)
    if args.explain:
        from strelc.cli.explain import explain_specs

        return explain_specs(program, load_npz(args.trace, check_all=False), args)
    specs = chosen_specs(program, args)
    trace = load_npz(args.trace, check_all=False)  # each spec's reads are validated in _evaluate
    arrays: dict[str, Any] = {}
    for n, spec in enumerate(specs):
        values, team = _evaluate(program, spec, trace, args)
        lets = {let.name: _evaluate(program, let, trace, args)
                for let in program.lets_of(spec.name, bound_lets(program, spec))} if args.lets else {}
        T = np.shape(trace.adjacency)[-3]  # the values may stop at --at (only t <= at computed)
        if not 0 <= args.at < T:
            raise StrelError(f"--at {args.at} is outside the trace (time steps 0..{T - 1})")
        if trace.time is None and spec.horizon and not math.isinf(spec.horizon) and args.at + spec.horizon > T - 1:
            print(f"warning: spec '{spec.name}' looks {spec.horizon} steps ahead; from t={args.at} it reads past "
                  f"the last step {T - 1} (the last sample is held)", file=sys.stderr)
        prefix = "" if len(specs) == 1 else f"{spec.name}/"
        arrays |= {f"{prefix}values": values, f"{prefix}team": team}
        for name, (v, tm) in lets.items():
            arrays |= {f"{prefix}let/{name}/values": v, f"{prefix}let/{name}/team": tm}
        at = {name: (v[..., args.at, :], tm[..., args.at]) for name, (v, tm) in [(spec.name, (values, team)),
                                                                               *lets.items()]}
        if args.json:
            row = {"spec": spec.name, "semantics": args.semantics, "beta": args.beta, "t": args.at,
                   "values": _py(at[spec.name][0]), "team": _py(at[spec.name][1])}
            if args.lets:
                row["lets"] = {name: {"values": _py(at[name][0]), "team": _py(at[name][1])} for name in lets}
            print(json.dumps(row))
            continue
        if n:
            print()
        _table(spec.name, args, at, _labels(program, trace, values.shape[-1]))
    if args.out:
        atomic_write(args.out, lambda f: np.savez(f, **arrays))
    return 0


def _program(args: argparse.Namespace) -> Any:
    """The checked spec file: SPEC, or the scenario's (then the options it sets, and its spec)."""
    from strelc.checker import load
    from strelc.diagnostics import StrelError

    if args.scenario is None:
        if args.spec is None or args.trace is None:
            raise StrelError("strelc monitor: give SPEC and TRACE, or --scenario S.toml TRACE")
        if args.exact:
            raise StrelError("strelc monitor: --exact applies to --scenario (without it beta is unset unless given)")
        args.semantics = args.semantics or "robust"
        return load(args.spec)
    from strelc.agents.scenario import load_scenario
    from strelc.cli._semantics import scenario_defaults

    if args.trace is not None and args.spec is not None:
        raise StrelError("strelc monitor: with --scenario give only TRACE (the spec is the scenario's)")
    args.trace = args.trace or args.spec
    if args.trace is None:
        raise StrelError("strelc monitor: --scenario S.toml needs a TRACE")
    scenario = load_scenario(args.scenario)
    if scenario.spec_file is None:
        raise StrelError(f"{args.scenario}: error: the scenario names no [spec] file")
    scenario_defaults(args, scenario)
    args.spec = str(scenario.spec_file)
    if args.spec_name is None:
        args.spec_name = scenario.spec_name or load(args.spec).specs[-1].name
        given = {item.partition("=")[0].strip() for item in args.params}
        args.params = [*(f"{k}={v!r}" for k, v in scenario.spec_params.items() if k not in given), *args.params]
    return load(args.spec)


def _evaluate(program: Any, spec: Any, trace: Any, args: argparse.Namespace) -> tuple[Any, Any]:
    """Values (*batch, T, N) and team (*batch, T) of one spec (or let), as NumPy arrays, after checking
    that the trace has what it reads and that its terms are finite there."""
    import numpy as np

    from strelc.diagnostics import TraceError
    from strelc.lower.monitor import compile_monitor
    from strelc.traces import trace_error, validate

    is_spec = any(s.name == spec.name for s in program.specs)
    target = program if is_spec else spec  # a let is compiled from its checked body
    kw = semantics_kwargs(args)
    if args.empty is not None:
        kw["empty"] = args.empty
    if is_spec and spec.params:
        kw["params"] = dict(spec.args)
    monitor = compile_monitor(target, backend=args.backend, spec=spec.name, **kw)  # an unknown name: one line
    try:
        validate(trace, program.decls, monitor.requirements)
    except TraceError as e:
        raise trace_error(args.trace, e.message) from None
    check_terms(program, spec, trace)
    T = np.shape(trace.adjacency)[-3]
    at = args.at if args.out is None and 0 <= args.at < T else None  # a table at one t reads only what reaches it
    with monitor._B.float64():  # the command line prints float64 values on every backend
        result = monitor(_to_backend(trace, monitor), at=at)
        return np.asarray(monitor._B.to_numpy(result.values)), np.asarray(monitor._B.to_numpy(result.team))


def _table(name: str, args: argparse.Namespace, at: dict[str, tuple[Any, Any]], roles: list[str]) -> None:
    """One row per agent and a team row; one value column for the spec and one per let (``--lets``)."""
    import numpy as np

    print(f"spec {name} ({args.semantics}{'' if args.beta is None else f', beta={args.beta:g}'}) at t={args.at}")
    values = at[name][0]
    cols = list(at)
    widths = [max(len(c), 11) for c in cols]
    head = "value" if len(cols) == 1 else "  ".join(f"{c:>{w}}" for c, w in zip(cols, widths, strict=True))

    def row(cells: list[str]) -> str:
        if len(cells) == 1:
            return cells[0]
        return "  ".join(f"{c:>{w}}" for c, w in zip(cells, widths, strict=True))

    for idx in np.ndindex(values.shape[:-1]):
        if idx:
            print(f"batch {idx}:")
        print(f"  {'agent':>5}  {'labels':<24} {head}")
        for j in range(values.shape[-1]):
            print(f"  {j + 1:>5}  {roles[j]:<24} {row([_fmt(at[c][0][idx][j]) for c in cols])}")
        print(f"  {'team':>5}  {'':<24} {row([_fmt(at[c][1][idx]) for c in cols])}")


def _to_backend(trace: Any, monitor: Any) -> Any:
    from strelc.traces import Trace

    B = monitor._B
    return Trace({k: B.asarray(v) for k, v in trace.signals.items()}, trace.attributes, B.asbool(trace.adjacency),
                 {k: B.asarray(v) for k, v in trace.edges.items()}, trace.time)


def _labels(program: Any, trace: Any, n: int) -> list[str]:
    names = list(program.decls.attributes)
    return [",".join(str(trace.attributes[a][j]) for a in names if a in trace.attributes) for j in range(n)]


def _fmt(v: Any) -> str:
    import numpy as np

    if np.asarray(v).dtype == bool:
        return "true" if bool(v) else "false"
    return f"{float(v) + 0.0:.6g}"  # + 0.0: an exact zero without a sign


def _py(x: Any) -> Any:
    from strelc.jsonio import json_ready

    return json_ready(x)
