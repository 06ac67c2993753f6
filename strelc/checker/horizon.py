"""How many future and past steps a formula reads: hrz(phi) of the paper, past operators included.

Future horizon: atoms 0; boolean and spatial operators take the max of their operands;
``F/G[a,b] phi``: b + hrz(phi); ``phi U[a,b] psi``: b + max(hrz(phi), hrz(psi));
past operators ``O/H[a,b] phi``: max(0, hrz(phi) - a) (they look back at least a steps, so
future needs shrink by a).  The past horizon is the mirror image: past operators add b,
future operators subtract a (never below 0).  ``phi S[a,b] psi`` reads phi at t itself, so its
horizon is max(hrz(phi), hrz(psi) - a, 0); likewise the past horizon of ``phi U[a,b] psi`` is
max(past(phi), past(psi) - a, 0).  Both are upper bounds on the steps read (exact for
future-only formulas), which tests/test_check.py checks against brute-force enumeration.

An interval to ``inf`` (``F phi``, ``G[2, inf] phi``, ``phi U psi``) makes the future horizon
math.inf: the value at t reads to the end of whatever trace it is given.  That is a fine
monitor, but a plan of H steps cannot be sized for it; :func:`unbounded_future` finds the
operator to blame for the error synthesis reports.
"""

from __future__ import annotations

import math

from strelc.syntax import ast

_FUTURE = {"F", "G", "U"}

#: (future, past) steps: whole numbers, or math.inf for an interval that runs to ``inf``.
Steps = tuple[float, float]


def horizons(f: ast.Formula) -> Steps:
    """``(future, past)`` steps of a checked formula (no :class:`ast.Ref` left)."""
    match f:
        case ast.BoolConst() | ast.AttrTest() | ast.Compare():
            return 0, 0
        case ast.Not(operand=g) | ast.Escape(operand=g) | ast.Spatial(operand=g):
            return horizons(g)
        case ast.And(left=a, right=b) | ast.Or(left=a, right=b) | ast.Implies(left=a, right=b) | ast.Iff(
            left=a, right=b
        ) | ast.Reach(left=a, right=b) | ast.Surround(left=a, right=b):
            return _max(horizons(a), horizons(b))
        case ast.Temporal(op=op, interval=iv, operand=g):
            return _shift(op, iv, horizons(g))
        case ast.TemporalBinary(op=op, interval=iv, left=a, right=b):
            # the left operand is read between t and the witness of the right one: shifts 0..b
            # for U (0..-b for S), so it never needs less than its own horizon
            left, right = horizons(a), horizons(b)
            both = _shift(op, iv, _max(left, right))
            return (both[0], max(both[1], left[1])) if op == "U" else (max(both[0], left[0]), both[1])
        case ast.Ref(name=name):
            raise ValueError(f"horizon of an unchecked formula (let '{name}' not inlined)")
    raise TypeError(f"not a formula: {f!r}")


def unbounded_future(f: ast.Formula) -> ast.Temporal | ast.TemporalBinary | None:
    """The first (pre-order) ``F``, ``G`` or ``U`` of a checked formula whose interval runs to inf."""
    if isinstance(f, ast.Temporal | ast.TemporalBinary) and f.op in _FUTURE and _end(f.interval.hi) == math.inf:
        return f
    for name in getattr(f, "__dataclass_fields__", {}):
        child = getattr(f, name)
        if isinstance(child, ast.Formula):  # type: ignore[misc, arg-type]
            found = unbounded_future(child)
            if found is not None:
                return found
    return None


def _max(a: Steps, b: Steps) -> Steps:
    return max(a[0], b[0]), max(a[1], b[1])


def _end(v: ast.Step) -> float:
    """A checked interval end (names are resolved by then; ``inf`` is math.inf)."""
    if isinstance(v, str):
        raise ValueError(f"horizon of an unchecked interval (end '{v}' not resolved)")
    return v


def _shift(op: str, iv: ast.Interval, hp: Steps) -> Steps:
    fut, past = hp
    lo, hi = _end(iv.lo), _end(iv.hi)
    if op in _FUTURE:
        return hi + fut, max(0, past - lo)
    return max(0, fut - lo), hi + past
