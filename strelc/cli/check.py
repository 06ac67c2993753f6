"""``strelc check FILE...``: parse and type-check, print each spec's horizon."""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from strelc.checker.model import CheckedSpec

HELP = "check STREL files and print the horizon of each spec"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE",
                        help="a .strel file ('-' reads standard input), or a scenario .toml: the scenario and its "
                             "spec checked together")
    parser.add_argument("--param", dest="params", action="append", default=[], metavar="NAME=VALUE",
                        help="bind the parametric specs that have this parameter (repeat it): their horizon is "
                             "printed for these values")


def describe(spec: CheckedSpec) -> str:
    """``phi: horizon 13`` (plus ``, past horizon 4`` when the spec reads the past); an
    interval to ``inf`` makes a horizon ``unbounded`` (it reads to the end of the trace)."""
    if spec.unbound:
        return f"{spec.shown}: parametric (horizon once {', '.join(spec.params)} are given)"
    text = f"{spec.shown}: horizon {_steps(spec.horizon)}"
    return f"{text}, past horizon {_steps(spec.past_horizon)}" if spec.past_horizon else text


def _steps(n: float) -> str:
    from strelc.syntax.printer import format_number

    return "unbounded" if math.isinf(n) else format_number(n)


def run(args: argparse.Namespace) -> int:
    from strelc.checker import load
    from strelc.checker.params import parse_assignments
    from strelc.diagnostics import StrelError

    values = parse_assignments(args.params)
    status = 0
    for path in args.files:
        if str(path).endswith(".toml"):
            status = max(status, _check_scenario(path, len(args.files) > 1))
            continue
        try:
            checked = load(path)
        except StrelError as e:
            print(e.render(), file=sys.stderr)
            status = 1
            continue
        prefix = f"{checked.source.name}: " if len(args.files) > 1 else ""
        if not checked.specs:
            print(f"{prefix}no spec declared")
        unknown = [k for k in values if not any(k in s.params for s in checked.specs)]
        if unknown:
            print(f"{checked.source.name}: error: --param {unknown[0]}: no spec of the file has a parameter "
                  f"'{unknown[0]}'", file=sys.stderr)
            status = 1
            continue
        try:
            specs = [checked.spec(s.name, {k: v for k, v in values.items() if k in s.params})
                     if values and any(k in s.params for k in values) else s for s in checked.specs]
        except StrelError as e:
            print(e.render(), file=sys.stderr)
            status = 1
            continue
        for spec in specs:
            print(prefix + describe(spec))
    return status


def _check_scenario(path: str, prefixed: bool) -> int:
    """A scenario and its spec together: what load_scenario checks (keys, labels, what the spec reads)
    and what synth needs (a spec, controlled agents, a horizon covering the spec's)."""
    from strelc.agents.scenario import load_scenario
    from strelc.diagnostics import StrelError
    from strelc.synth.problem import check_scenario

    try:
        scenario = load_scenario(path)
        check_scenario(scenario)
        spec = scenario.monitor("numpy").spec
    except StrelError as e:
        print(e.render(), file=sys.stderr)
        return 1
    p = scenario.params
    semantics = p.semantics + ("" if p.beta is None else f", beta {p.beta:g}")
    prefix = f"{path}: " if prefixed else ""
    print(f"{prefix}scenario {scenario.name}: {scenario.n_agents} agents ({scenario.n_controlled} controlled), "
          f"horizon {scenario.horizon}, {semantics}; {describe(spec)}")
    return 0
