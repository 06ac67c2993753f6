"""``strelc compile SPEC --backend NAME -o monitor.py``: a standalone robustness module."""

from __future__ import annotations

import argparse
import sys

from strelc.cli._semantics import add_semantics_arguments, chosen_specs, semantics_kwargs

HELP = "compile a spec to a standalone Python module (numpy, torch or jax) with a robustness() function"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", metavar="SPEC", help="a .strel file ('-' reads standard input)")
    p.add_argument("--backend", default="numpy", metavar="NAME",
                   help="numpy (default), torch, jax or a registered backend (docs/backends.md)")
    add_semantics_arguments(p)
    p.add_argument("--max-agents", type=_positive, default=None, metavar="N",
                   help="teams of at most N agents: leave out the forms only larger teams take "
                        "(a smaller module; default: any team size)")
    p.add_argument("-o", "--output", metavar="FILE.py", default="-", help="output file (default: standard output)")


def _positive(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a positive number of agents, got {text!r}")
    return n


def run(args: argparse.Namespace) -> int:
    from strelc.checker import load
    from strelc.codegen import generate_module, spec_document
    from strelc.lower.config import Params
    from strelc.lower.lower import lower_spec
    from strelc.traces import atomic_write

    args.semantics = args.semantics or "robust"
    program = load(args.spec)
    spec = chosen_specs(program, args, every=False)[0]
    if args.spec_name is None and len(program.specs) > 1:  # one module holds one spec: say which
        names = ", ".join(s.name for s in program.specs)
        print(f"note: {program.source.name} has specs {names}; compiling '{spec.name}' (choose with --spec)",
              file=sys.stderr)
    params = Params(**semantics_kwargs(args))
    # the backend's class is copied from its module (an unknown name or an uninstalled library: one line)
    text = generate_module(lower_spec(spec, program.decls, program.lets), params, args.backend, spec.name,
                           spec_document(program, spec.name), args.max_agents)
    if args.output == "-":
        sys.stdout.write(text)
    else:
        atomic_write(args.output, lambda f: f.write(text), mode="w")
        print(f"wrote {args.output} ({args.backend}, {args.semantics}, spec {spec.name})", file=sys.stderr)
    return 0
