"""The type checker: names, labels, types, intervals, bounds, ``let`` cycles and horizons.

:func:`check` collects every diagnostic of a file and raises one :class:`StrelCheckError`
carrying all of them; on success it returns a :class:`CheckedProgram` whose spec formulas
are normalised (see :mod:`strelc.syntax.ast`): ``let`` inlined, constants folded into
:class:`ast.Num`, every :class:`ast.AttrTest` with its attribute, every bound a Num.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from strelc.checker.horizon import horizons
from strelc.checker.model import CheckedProgram, CheckedSpec, Declarations
from strelc.checker.resolve import Resolver
from strelc.diagnostics import Diagnostic, StrelCheckError, StrelError, StrelSyntaxError, render_all
from strelc.source import Source
from strelc.syntax import ast

__all__ = ["CheckedProgram", "CheckedSpec", "Declarations", "check", "horizons", "load"]


def check(program_or_text: ast.Program | str, name: str = "<string>", text: str | None = None) -> CheckedProgram:
    """Check a Program (or STREL text, parsed first); raises StrelSyntaxError / StrelCheckError."""
    if isinstance(program_or_text, str):
        from strelc.syntax.parser import parse

        text = program_or_text
        try:
            program = parse(text, name)
        except StrelSyntaxError as e:
            raise _with_later_errors(e, Source(name, text)) from None
    else:
        program = program_or_text
    source = Source(name, text or "")
    r, specs = _resolve(source, program)
    if r.diags:
        diags = sorted(r.diags, key=lambda d: (d.line, d.column))
        raise StrelCheckError(render_all(diags), diags)
    decls = Declarations(tuple(r.signals), dict(r.attributes), tuple(r.edges), dict(r.constants))
    lets = [CheckedSpec(name, body, *horizons(body), r.lets[name.split("(")[0]].span) for name, body in r.let_uses()]
    return CheckedProgram(source, program, decls, tuple(specs), tuple(lets))


def _resolve(source: Source, program: ast.Program) -> tuple[Resolver, list[CheckedSpec]]:
    """Every declaration resolved (diagnostics collected on the Resolver) and the specs checked."""
    r = Resolver(source, program)
    specs = []
    for decl in program.decls:
        if isinstance(decl, ast.SpecDecl):
            body = r.spec_body(decl)
            if body is not None:
                fut, past = (math.nan, math.nan) if decl.params else horizons(body)
                specs.append(CheckedSpec(decl.name, body, fut, past, decl.span, decl.params))
    return r, specs


def _with_later_errors(e: StrelSyntaxError, source: Source) -> StrelSyntaxError:
    """The syntax errors and the check errors of the declarations the parser could still read (those
    about a name that only a skipped declaration mentions are left out: they follow from the skip)."""
    if e.recovered is None:
        return e
    program, skipped = e.recovered
    words = {w for text in skipped for w in _declared_in(text)}
    r, _ = _resolve(source, program)
    later = [d for d in r.diags if not ((m := re.search(r"'([A-Za-z_][A-Za-z0-9_]*)'", d.message))
                                        and m.group(1) in words)]
    diags = sorted([*e.diagnostics, *later], key=lambda d: (d.line, d.column))
    return StrelSyntaxError(render_all(diags), diags)


def _declared_in(text: str) -> set[str]:
    """The names a (skipped, unparsable) declaration would have declared: every word of a signal,
    edge or attribute declaration (its labels too), the name of a let, const or spec."""
    code = re.sub(r"#[^\n]*", " ", text)
    words = re.findall(r"[A-Za-z_][A-Za-z0-9_]*", code)
    if not words:
        return set()
    if words[0] in ("signal", "edge", "attribute"):
        return set(words[1:])
    return {words[1]} if words[0] in ("let", "const", "spec") and len(words) > 1 else set()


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
