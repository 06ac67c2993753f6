"""Binding a parametric spec (``spec phi(LB, UB) = G[LB, UB] (x >= y);``) to its parameters' values.

A spec's parameter is checked like a constant, once its value is known: the body is resolved again
with the values in scope, so an interval end, a distance bound or a threshold gets the number, and
every mistake the values make (an empty interval, a negative bound) is reported at its place in
the file, naming the spec and the values.  A threshold parameter may instead stay an array
argument of the compiled monitor (``arrays``): it remains an :class:`ast.Name` term in the formula
and the monitor takes its values per call, batched (strelc.lower.monitor).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence

from strelc.checker.horizon import horizons
from strelc.checker.model import CheckedProgram, CheckedSpec
from strelc.checker.resolve import Resolver, Value
from strelc.diagnostics import Diagnostic, StrelCheckError, StrelError, render_all
from strelc.syntax import ast
from strelc.syntax.printer import format_number


def bind(program: CheckedProgram, spec: CheckedSpec, params: Mapping[str, object],
         arrays: Sequence[str] = ()) -> CheckedSpec:
    """``spec`` with every parameter given: a number in ``params`` or named in ``arrays``."""
    where = f"{program.source.name}: error: spec '{spec.name}'"
    theirs = f"its parameters: {', '.join(spec.params)}" if spec.params else "it has no parameters"
    for name in [*params, *arrays]:
        if name not in spec.params:
            raise StrelError(f"{where} has no parameter '{name}' ({theirs})")
    for name in arrays:
        if name in params:
            raise StrelError(f"{where}: parameter '{name}' is given twice (a value and an array argument)")
        if list(arrays).count(name) > 1:
            raise StrelError(f"{where}: parameter '{name}' is named twice as an array argument")
    values: dict[str, float] = {}
    for name, v in params.items():
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            raise StrelError(f"{where}: parameter '{name}' must be a finite real number, got {v!r}")
        values[name] = float(v)
    missing = [p for p in spec.params if p not in values and p not in arrays]
    if missing:
        p = missing[0]
        raise StrelError(f"{where}: parameter '{p}' has no value (give it: params={{'{p}': ...}}, "
                         f"--param {p}=..., or {p} = ... under [spec.params] of a scenario)")
    r, body = _resolved(program, spec.name, values, arrays)
    bound = CheckedSpec(spec.name, ast.BoolConst(True), math.nan, math.nan, spec.span, spec.params,
                        tuple((p, values[p]) for p in spec.params if p in values),
                        tuple(p for p in spec.params if p in arrays))
    if r.diags or body is None:
        shown = bound.shown
        diags = [Diagnostic(f"in spec '{shown}': {d.message}", d.span, source=program.source) for d in r.diags]
        diags.sort(key=lambda d: (d.line, d.column))
        raise StrelCheckError(render_all(diags), diags)
    fut, past = horizons(body)
    return CheckedSpec(spec.name, body, fut, past, spec.span, spec.params, bound.args, bound.arrays)


def _resolved(program: CheckedProgram, name: str, values: Mapping[str, float],
              arrays: Sequence[str]) -> tuple[Resolver, ast.Formula | None]:
    """The spec's body resolved again with its values in scope (and the resolver, which holds the
    let uses those values reach)."""
    r = Resolver(program.source, program.program)
    decl = next(d for d in program.program.decls if isinstance(d, ast.SpecDecl) and d.name == name)
    for d in program.program.decls:  # the specs above it, which it may use by name
        if d is decl:
            break
        if isinstance(d, ast.SpecDecl):
            r.spec_body(d)
    r.diags.clear()
    given: tuple[Value, ...] = tuple(ast.Name(p) if p in arrays else _whole(values[p]) for p in decl.params)
    return r, r.spec_body(decl, given)


def bound_lets(program: CheckedProgram, spec: CheckedSpec) -> tuple[CheckedSpec, ...]:
    """The program's let uses and those a bound parametric spec's values reach (``above(0.5)`` for
    ``spec s(th) = ... above(th)`` with th = 0.5), in the order they were resolved."""
    if not spec.args:
        return program.lets
    r, _ = _resolved(program, spec.name, dict(spec.args), spec.arrays)
    known = {let.name for let in program.lets}
    extra = [CheckedSpec(name, body, *horizons(body), r.lets[name.split("(")[0]].span)
             for name, body in r.let_uses() if name not in known]
    return (*program.lets, *extra)


def _whole(v: float) -> float:
    """An int where the value is whole, as the checker keeps interval ends (steps)."""
    return int(v) if v == int(v) else v


def parse_assignments(items: Sequence[str]) -> dict[str, float]:
    """``--param NAME=VALUE`` options as a dict; a StrelError for a malformed or repeated one."""
    out: dict[str, float] = {}
    for item in items:
        name, eq, text = item.partition("=")
        name = name.strip()
        if not eq or not name.isidentifier():
            raise StrelError(f"error: --param {item!r}: expected NAME=VALUE (e.g. --param UB=2)")
        if name in out:
            raise StrelError(f"error: --param: parameter '{name}' is given twice "
                             f"({format_number(out[name])} and {text.strip()})")
        try:
            out[name] = float(text)
        except ValueError:
            raise StrelError(f"error: --param {name}={text}: the value must be a real number") from None
    return out
