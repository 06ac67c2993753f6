"""The semantics options shared by the subcommands that evaluate or compile a spec."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from strelc.lower.config import SEMANTICS

if TYPE_CHECKING:
    from strelc.checker.model import CheckedProgram, CheckedSpec

_FLOAT_PARAMS: tuple[tuple[str, str, str], ...] = (
    ("rho-max", "rho_max", "robustness of attribute atoms, iota(p) = +-rho_max (default 1)"),
    ("k-d", "k_d", "slope of sigma_dist (counting; default 2)"),
    ("k-R", "k_R", "slope of sigma_routes (counting; default 1)"),
    ("k-ag", "k_ag", "slope of sigma_ag (counting; default 1)"),
)


def add_semantics_arguments(p: argparse.ArgumentParser,
                            spec_help: str = "which spec of the file (default: the last one)") -> None:
    """--spec, --semantics, --beta and the parameters of docs/semantics.md."""
    p.add_argument("--spec", dest="spec_name", metavar="NAME", default=None, help=spec_help)
    add_param_argument(p)
    p.add_argument("--semantics", choices=SEMANTICS, default=None, help="default: robust (or the scenario's)")
    p.add_argument("--beta", type=float, default=None, help="smooth max/min temperature (default: exact)")
    for flag, _, help_ in _FLOAT_PARAMS:
        p.add_argument(f"--{flag}", type=float, default=None, help=help_)
    p.add_argument("--route-count", choices=("targets", "simple"), default=None,
                   help="what R+/R- count in the counting semantics (default: targets)")


def add_param_argument(p: argparse.ArgumentParser) -> None:
    """--param NAME=VALUE, repeated: the values of a parametric spec's parameters (:func:`chosen_specs`)."""
    p.add_argument("--param", dest="params", action="append", default=[], metavar="NAME=VALUE",
                   help="the value of a parameter of a parametric spec ('spec phi(LB, UB) = ...'); repeat it for "
                        "each parameter")


def chosen_specs(program: CheckedProgram, args: argparse.Namespace, every: bool = True) -> list[CheckedSpec]:
    """The specs ``--spec`` names (``every``: each spec of the file without it, else the last), bound
    to the ``--param`` values: each parametric spec takes the parameters it has."""
    from strelc.checker.params import parse_assignments
    from strelc.diagnostics import StrelError

    values = parse_assignments(getattr(args, "params", None) or [])
    if args.spec_name or not program.specs or not every:
        return [program.spec(args.spec_name, values)]
    specs = list(program.specs)
    for k in values:
        if not any(k in s.params for s in specs):
            with_params = [s.shown for s in specs if s.params]
            theirs = f"the parametric specs: {', '.join(with_params)}" if with_params else "no spec has parameters"
            raise StrelError(f"{program.source.name}: error: --param {k}: no spec of the file has a parameter "
                             f"'{k}' ({theirs})")
    return [program.spec(s.name, {k: v for k, v in values.items() if k in s.params}) for s in specs]


def semantics_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments for strelc.compile / Params: only the options the user gave."""
    kw: dict[str, Any] = {"semantics": args.semantics or "robust", "beta": args.beta}
    for _, name, _ in _FLOAT_PARAMS:
        if getattr(args, name) is not None:
            kw[name] = getattr(args, name)
    if args.route_count is not None:
        kw["route_count"] = args.route_count
    return kw


def scenario_defaults(args: argparse.Namespace, scenario: Any) -> None:
    """The options not given on the command line from the scenario (its semantics, beta and
    parameters; ``--exact``: beta unset, synth's exact value); its spec unless ``--spec``."""
    p = scenario.params
    if args.semantics is None:
        args.semantics = p.semantics
        if args.beta is None and not getattr(args, "exact", False):
            args.beta = p.beta
    for _, name, _ in _FLOAT_PARAMS:
        if getattr(args, name) is None:
            setattr(args, name, getattr(p, name))
    if args.route_count is None:
        args.route_count = p.route_count
