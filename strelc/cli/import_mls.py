"""``strelc import FILE.mls``: a MoonLight script as a strelc spec file (stdout, or ``-o``)."""

from __future__ import annotations

import argparse
import sys

HELP = "convert a MoonLight script (.mls) to a strelc spec file"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE.mls", help="a MoonLight script ('-' reads standard input)")
    p.add_argument("-o", "--output", metavar="OUT.strel", default=None, help="write here (default: standard output)")


def run(args: argparse.Namespace) -> int:
    from strelc.checker import check, read_text
    from strelc.interop.mls_import import convert_mls
    from strelc.syntax.printer import format_program
    from strelc.traces import atomic_write

    name, text = ("<stdin>", sys.stdin.read()) if args.file == "-" else (args.file, read_text(args.file))
    imported = convert_mls(text, name)
    check(imported.program, name, text)  # what strelc rejects is reported at its place in the .mls file
    domain = imported.domain
    semantics = "robust" if domain == "minmax" else "boolean"
    notes = [f"# note ({n.line}:{n.column} of the script): {n.message}\n" for n in imported.notes]
    out = (f"# imported from {name} by strelc import (MoonLight domain {domain}: monitor with "
           f"--semantics {semantics})\n" + "".join(notes) + format_program(imported.program))
    for n in imported.notes:
        print(n.render().splitlines()[0], file=sys.stderr)
    if args.output:
        atomic_write(args.output, lambda f: f.write(out), mode="w")
    else:
        sys.stdout.write(out)
    return 0
