"""Constant folding of arithmetic terms (the checker's only arithmetic)."""

from __future__ import annotations

import math

from strelc.source import Span
from strelc.syntax import ast


class FoldError(ValueError):
    """A constant sub-term has no finite real value (``1/0``, ``sqrt(-1)``); ``span`` says which."""

    def __init__(self, message: str, span: Span | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.span = span


def _fold_at(span: Span, op: str, args: list[float]) -> float:
    try:
        return fold(op, args)
    except FoldError as e:
        raise FoldError(e.message, span) from None


def fold(op: str, args: list[float]) -> float:
    """The value of ``op`` (an ArithOp, ``neg`` or a FuncName) applied to ``args``."""
    try:
        match op:
            case "+":
                v = args[0] + args[1]
            case "-":
                v = args[0] - args[1]
            case "*":
                v = args[0] * args[1]
            case "/":
                if args[1] == 0:
                    raise FoldError("division by zero")
                v = args[0] / args[1]
            case "^":
                v = math.pow(args[0], args[1])
            case "neg":
                v = -args[0]
            case "abs":
                v = abs(args[0])
            case "sqrt":
                if args[0] < 0:
                    raise FoldError(f"square root of a negative number ({args[0]:g})")
                v = math.sqrt(args[0])
            case "exp":
                v = math.exp(args[0])
            case "log":
                if args[0] <= 0:
                    raise FoldError(f"logarithm of a number <= 0 ({args[0]:g})")
                v = math.log(args[0])
            case "sin":
                v = math.sin(args[0])
            case "cos":
                v = math.cos(args[0])
            case "min":
                v = min(args)
            case "max":
                v = max(args)
            case _:  # pragma: no cover - the parser admits only the ops above
                raise FoldError(f"unknown operation '{op}'")
    except (OverflowError, ValueError) as e:
        if isinstance(e, FoldError):
            raise
        raise FoldError(f"'{op}' has no real value here ({e})") from None
    if not math.isfinite(v):
        raise FoldError(f"the value of this term is not finite ({v})")
    return float(v)


def fold_term(t: ast.Term) -> ast.Term:
    """Replace every sub-term whose operands are all :class:`ast.Num` by its value."""
    match t:
        case ast.Neg(operand=a):
            a = fold_term(a)
            if isinstance(a, ast.Num):
                return ast.Num(_fold_at(t.span, "neg", [a.value]), span=t.span)
            return ast.Neg(a, span=t.span)
        case ast.BinOp(op=op, left=a, right=b):
            a, b = fold_term(a), fold_term(b)
            if isinstance(a, ast.Num) and isinstance(b, ast.Num):
                return ast.Num(_fold_at(t.span, op, [a.value, b.value]), span=t.span)
            if op == "/" and isinstance(b, ast.Num) and b.value == 0:  # 'x / 0': inf or NaN at every sample
                raise FoldError("division by zero (the divisor is the constant 0)", t.span)
            return ast.BinOp(op, a, b, span=t.span)
        case ast.Call(func=func, args=args):
            new = tuple(fold_term(a) for a in args)
            if all(isinstance(a, ast.Num) for a in new):
                return ast.Num(_fold_at(t.span, func, [a.value for a in new]), span=t.span)  # type: ignore[union-attr]
            return ast.Call(func, new, span=t.span)
    return t
