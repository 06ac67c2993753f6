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
    from strelc.interop import import_mls
    from strelc.interop.mls_parse import parse_script
    from strelc.syntax.printer import format_program
    from strelc.traces import atomic_write

    name, text = ("<stdin>", sys.stdin.read()) if args.file == "-" else (args.file, read_text(args.file))
    program = import_mls(text, name)
    check(program, name, text)  # what strelc rejects is reported at its place in the .mls file
    domain = parse_script(text, name).domain
    semantics = "robust" if domain == "minmax" else "boolean"
    out = (f"# imported from {name} by strelc import (MoonLight domain {domain}: monitor with "
           f"--semantics {semantics})\n" + format_program(program))
    if args.output:
        atomic_write(args.output, lambda f: f.write(out), mode="w")
    else:
        sys.stdout.write(out)
    return 0
