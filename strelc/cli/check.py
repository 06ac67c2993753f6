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
    parser.add_argument("files", nargs="+", metavar="FILE", help="a .strel file ('-' reads standard input)")


def describe(spec: CheckedSpec) -> str:
    """``phi: horizon 13`` (plus ``, past horizon 4`` when the spec reads the past); an
    interval to ``inf`` makes a horizon ``unbounded`` (it reads to the end of the trace)."""
    if spec.unbound:
        return f"{spec.shown}: parametric (horizon once {', '.join(spec.params)} are given)"
    text = f"{spec.name}: horizon {_steps(spec.horizon)}"
    return f"{text}, past horizon {_steps(spec.past_horizon)}" if spec.past_horizon else text


def _steps(n: float) -> str:
    from strelc.syntax.printer import format_number

    return "unbounded" if math.isinf(n) else format_number(n)


def run(args: argparse.Namespace) -> int:
    from strelc.checker import load
    from strelc.diagnostics import StrelError

    status = 0
    for path in args.files:
        try:
            checked = load(path)
        except StrelError as e:
            print(e.render(), file=sys.stderr)
            status = 1
            continue
        prefix = f"{checked.source.name}: " if len(args.files) > 1 else ""
        if not checked.specs:
            print(f"{prefix}no spec declared")
        for spec in checked.specs:
            print(prefix + describe(spec))
    return status
