"""``strelc export --mls SPEC``: a strelc spec file as a MoonLight script (stdout, or ``-o``)."""

from __future__ import annotations

import argparse
import sys

HELP = "convert a strelc spec file to another tool's format (--mls: a MoonLight script)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", metavar="SPEC", help="a .strel file ('-' reads standard input)")
    p.add_argument("--mls", action="store_true", required=True, help="write a MoonLight 0.3.1 script")
    p.add_argument("--domain", choices=("minmax", "boolean"), default="minmax",
                   help="the script's MoonLight domain (minmax: robustness, boolean: verdicts)")
    p.add_argument("-o", "--output", metavar="OUT.mls", default=None, help="write here (default: standard output)")


def run(args: argparse.Namespace) -> int:
    from strelc.checker import load
    from strelc.interop import export_mls
    from strelc.traces import atomic_write

    text = export_mls(load(args.spec), args.domain)
    if args.output:
        atomic_write(args.output, lambda f: f.write(text), mode="w")
    else:
        sys.stdout.write(text)
    return 0
