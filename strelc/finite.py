"""Where a spec's arithmetic has no finite value on a trace, and at which sample.

A term such as ``x / y`` or ``x ^ 0.5`` is finite for most inputs; on a trace where ``y`` is
0 (or ``x`` negative) the monitor's values turn into inf or NaN without saying why.  This
module evaluates every sub-term of a checked spec on a NumPy trace, with the same
arithmetic as the monitor (:func:`strelc.lower.evaluate.arith`), and names the innermost
term that goes non-finite, its position in the spec and the first (t, agent) where it does.
``sqrt`` is the monitor's safe square root (0 below 0), so a negative argument is not an
error; :func:`negative_sqrt` finds one that is clearly not rounding, for a warning.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from strelc.diagnostics import Diagnostic, TraceError
from strelc.source import Source, Span
from strelc.syntax import ast
from strelc.syntax.printer import format_term

#: A ``sqrt`` argument below this is reported (smaller ones are rounding of a squared distance).
SQRT_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Finding:
    """One term at one sample: the term, its value there, and the sample (*batch, t, agent)."""

    term: ast.Term
    index: tuple[int, ...]
    value: float
    why: str

    def where(self) -> str:
        """``t=3, agent 2`` (agents numbered from 1, as in ``strelc monitor``'s table)."""
        *batch, t, agent = self.index
        head = f"batch {tuple(batch)}, " if batch else ""
        return f"{head}t={t}, agent {agent + 1}"


def terms(f: ast.Formula) -> Iterator[ast.Term]:
    """The terms compared in a checked formula (each side of every comparison)."""
    if isinstance(f, ast.Compare):
        yield f.left
        yield f.right
        return
    for name in getattr(f, "__dataclass_fields__", {}):
        child = getattr(f, name)
        if isinstance(child, ast.Formula):  # type: ignore[misc, arg-type]
            yield from terms(child)


def _values(t: ast.Term, signals: Mapping[str, Any], found: list[Finding], sqrt_args: list[Finding]) -> Any:
    """The value of ``t`` (float or array (*batch, T, N)); records the first non-finite sub-term."""
    from strelc.backends.numpy import NumpyBackend
    from strelc.lower.evaluate import arith

    if isinstance(t, ast.Num):
        return float(t.value)
    if isinstance(t, ast.Name):
        return np.asarray(signals[t.name], dtype=np.float64)
    if isinstance(t, ast.Neg):
        args, op = [_values(t.operand, signals, found, sqrt_args)], "neg"
    elif isinstance(t, ast.BinOp):
        args, op = [_values(t.left, signals, found, sqrt_args), _values(t.right, signals, found, sqrt_args)], t.op
    else:
        args, op = [_values(a, signals, found, sqrt_args) for a in t.args], t.func  # type: ignore[union-attr]
    like = next((a for a in args if not isinstance(a, float)), None)
    zero = np.zeros(()) if like is None else np.zeros_like(like)
    if op == "sqrt":
        _first(t, args[0], lambda a: a < -SQRT_TOLERANCE, "a negative argument of sqrt (taken as 0)", sqrt_args)
    with np.errstate(all="ignore"):
        out = arith(NumpyBackend(), op, args, zero)  # type: ignore[arg-type]
    if not found and all(np.all(np.isfinite(a)) for a in args):
        why = _WHY.get(op, "overflow or no real value")
        _first(t, out, lambda v: ~np.isfinite(v), why, found)
    return out


#: Why a term with finite operands is not finite, by its operation.
_WHY = {"/": "division by zero", "log": "the logarithm of a number <= 0", "exp": "overflow",
        "^": "no real value (a negative base to a fractional power) or overflow"}


def _first(t: ast.Term, value: Any, bad: Any, why: str, into: list[Finding]) -> None:
    arr = np.asarray(value, dtype=np.float64)
    mask = np.asarray(bad(arr))
    if arr.ndim >= 2 and np.any(mask):
        idx = tuple(int(i) for i in np.argwhere(mask)[0])
        into.append(Finding(t, idx, float(arr[idx]), why))


def check_terms(formula: ast.Formula, signals: Mapping[str, Any]) -> tuple[Finding | None, Finding | None]:
    """(the first non-finite term, the first clearly negative ``sqrt`` argument), each or None.

    ``signals``: NumPy arrays (*batch, T, N) with every signal the formula reads.
    """
    found: list[Finding] = []
    sqrt_args: list[Finding] = []
    for t in terms(formula):
        _values(t, signals, found, sqrt_args)
    return (found[0] if found else None), (sqrt_args[0] if sqrt_args else None)


def _text(source: Source, t: ast.Term) -> str:
    """The term as the user wrote it (before constants were folded), else as printed."""
    s = t.span
    written = source.text[s.start:s.end] if s.line and s.end > s.start else ""
    return written or format_term(t)


def _span(t: ast.Term) -> Span | None:
    return t.span if t.span.line else None


def non_finite_error(source: Source, f: Finding) -> TraceError:
    """The error ``strelc monitor`` raises, at the term's position in the spec."""
    msg = f"term '{_text(source, f.term)}' is {f.value:g} at {f.where()} ({f.why}); the monitor would return inf or NaN"
    d = Diagnostic(msg, _span(f.term), source=source)
    return TraceError(d.render(), [d])


def sqrt_warning(source: Source, f: Finding) -> str:
    """A rendered warning for a clearly negative ``sqrt`` argument."""
    msg = f"'{_text(source, f.term)}' has argument {f.value:g} at {f.where()}; sqrt is taken as 0 below 0"
    return Diagnostic(msg, _span(f.term), severity="warning", source=source).render()


__all__ = ["Finding", "check_terms", "non_finite_error", "sqrt_warning", "terms"]
