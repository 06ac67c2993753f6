"""The type checker: names, labels, types, intervals, bounds, ``let`` cycles and horizons.

:func:`check` collects every diagnostic of a file and raises one :class:`StrelCheckError`
carrying all of them; on success it returns a :class:`CheckedProgram` whose spec formulas
are normalised (see :mod:`strelc.syntax.ast`): ``let`` inlined, constants folded into
:class:`ast.Num`, every :class:`ast.AttrTest` with its attribute, every bound a Num.
"""

from __future__ import annotations

import math
from pathlib import Path

from strelc.checker.horizon import horizons
from strelc.checker.model import CheckedProgram, CheckedSpec, Declarations
from strelc.checker.resolve import Resolver
from strelc.diagnostics import Diagnostic, StrelCheckError, StrelError, render_all
from strelc.source import Source
from strelc.syntax import ast

__all__ = ["CheckedProgram", "CheckedSpec", "Declarations", "check", "horizons", "load"]


def check(program_or_text: ast.Program | str, name: str = "<string>", text: str | None = None) -> CheckedProgram:
    """Check a Program (or STREL text, parsed first); raises StrelSyntaxError / StrelCheckError."""
    if isinstance(program_or_text, str):
        from strelc.syntax.parser import parse

        text = program_or_text
        program = parse(text, name)
    else:
        program = program_or_text
    source = Source(name, text or "")
    r = Resolver(source, program)
    specs = []
    for decl in program.decls:
        if isinstance(decl, ast.SpecDecl):
            body = r.spec_body(decl)
            if body is not None:
                fut, past = (math.nan, math.nan) if decl.params else horizons(body)
                specs.append(CheckedSpec(decl.name, body, fut, past, decl.span, decl.params))
    if r.diags:
        diags = sorted(r.diags, key=lambda d: (d.line, d.column))
        raise StrelCheckError(render_all(diags), diags)
    decls = Declarations(tuple(r.signals), dict(r.attributes), tuple(r.edges), dict(r.constants))
    lets = [CheckedSpec(name, body, *horizons(body), r.lets[name.split("(")[0]].span) for name, body in r.let_uses()]
    return CheckedProgram(source, program, decls, tuple(specs), tuple(lets))


def load(path: str | Path) -> CheckedProgram:
    """Read, parse and check a ``.strel`` file (``-`` reads standard input)."""
    if str(path) == "-":
        import sys

        return check(sys.stdin.read(), "<stdin>")
    return check(read_text(path), str(path))


def read_text(path: str | Path) -> str:
    """The UTF-8 text of a spec file; a StrelError naming the file when it cannot be read."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        reason = e.strerror if isinstance(e, OSError) and e.strerror else str(e)
        d = Diagnostic(f"cannot read the file: {reason}", source=Source(str(path), ""))
        raise StrelError(d.render(), [d]) from None
