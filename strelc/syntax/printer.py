"""The canonical text of an AST, with the fewest parentheses the grammar's precedence allows.

One exception, for readability: a comparison that is the operand of ``!`` or of a temporal or
spatial operator keeps its parentheses (``G[0, 13] (x > 0.15)``, ``!(y < 2)``).

``parse(format_program(p)) == p`` for every program whose numbers are non-negative literals
(a folded negative :class:`ast.Num` prints as ``-2``, which re-parses as ``Neg(Num(2))``).
:func:`format_source` also keeps the comments and blank-line groups of a source text, for
``strelc fmt``.
"""

from __future__ import annotations

import math
import re

from strelc.syntax import ast

__all__ = ["PRECEDENCE", "format_formula", "format_number", "format_program", "format_source", "format_term"]

# Binding strength, loosest first (mirrors the ladder in grammar/strel.lark).
IFF, IMPLIES, OR, AND, BINARY, PREFIX, COMPARE, SUM, PRODUCT, NEG, POWER, ATOM = range(1, 13)

#: (level, operators, associativity) for docs and tests, loosest first.
PRECEDENCE: tuple[tuple[int, str, str], ...] = (
    (IFF, "<->  iff", "left"),
    (IMPLIES, "->  implies", "right"),
    (OR, "|  or", "left"),
    (AND, "&  and", "left"),
    (BINARY, "U[a,b]  S[a,b]  reach[..]  surround[..]", "left"),
    (PREFIX, "!  F G O H [a,b]  escape somewhere everywhere [..]", "prefix"),
    (COMPARE, "<  <=  >  >=  ==  !=", "none"),
    (SUM, "+  -", "left"),
    (PRODUCT, "*  /", "left"),
    (NEG, "unary -", "prefix"),
    (POWER, "^", "right"),
)

_BOOL = {ast.Iff: ("<->", IFF), ast.Implies: ("->", IMPLIES), ast.Or: ("|", OR), ast.And: ("&", AND)}


def format_number(value: float) -> str:
    """Shortest text that reads back as ``value`` (``2`` for 2.0, ``0.15``, ``1e-05``)."""
    if math.isfinite(value) and value == int(value) and abs(value) < 1e16:
        return str(int(value))
    return repr(value)


def _wrap(text_prec: tuple[str, int], need: int) -> str:
    text, prec = text_prec
    return f"({text})" if prec < need else text


def _term(t: ast.Term) -> tuple[str, int]:
    match t:
        case ast.Num(value=v):
            return format_number(v), (ATOM if v >= 0 else NEG)
        case ast.Name(name=n):
            return n, ATOM
        case ast.Call(func=f, args=args):
            return f"{f}({', '.join(format_term(a) for a in args)})", ATOM
        case ast.Neg(operand=a):
            inner = _wrap(_term(a), NEG)
            return ("- " if inner.startswith("-") else "-") + inner, NEG
        case ast.BinOp(op="^", left=a, right=b):
            return f"{_wrap(_term(a), ATOM)}^{_wrap(_term(b), NEG)}", POWER
        case ast.BinOp(op=op, left=a, right=b):
            level = SUM if op in "+-" else PRODUCT
            return f"{_wrap(_term(a), level)} {op} {_wrap(_term(b), level + 1)}", level
    raise TypeError(f"not a term: {t!r}")


def format_term(t: ast.Term) -> str:
    """Canonical text of an arithmetic term."""
    return _term(t)[0]


def _step(v: ast.Step) -> str:
    if isinstance(v, str):
        return v
    return "inf" if math.isinf(v) else format_number(v)


def _interval(iv: ast.Interval) -> str:
    """``[a, b]``; the empty string for [0, inf], which the canonical text writes untimed (``F phi``)."""
    if iv.lo == 0 and _step(iv.hi) == "inf":
        return ""
    return f"[{_step(iv.lo)}, {_step(iv.hi)}]"


def _bound(b: ast.DistBound) -> str:
    if b.op == "in":
        lo = format_term(b.lo) if b.lo is not None else "0"
        return f"[{b.function} in [{lo}, {format_term(b.hi)}]]"
    return f"[{b.function} {b.op} {format_term(b.hi)}]"


def _operand(g: ast.Formula, need: int) -> str:
    """An operand of ``!`` or a temporal / spatial operator: comparisons keep their parentheses.

    ``G[0, 13] (x > 0.15)`` and ``!(y < 2)`` read as the papers write them; the grammar would
    accept them bare, so this is the one place the printer adds parentheses it does not need.
    """
    text, prec = _formula(g)
    return f"({text})" if prec < need or prec == COMPARE else text


def _formula(f: ast.Formula) -> tuple[str, int]:
    match f:
        case ast.BoolConst(value=v):
            return ("true" if v else "false"), ATOM
        case ast.AttrTest(attribute=None, label=lab):
            return lab, ATOM
        case ast.AttrTest(attribute=attr, label=lab):
            return f"{attr} == {lab}", COMPARE
        case ast.Ref(name=n, args=()):
            return n, ATOM
        case ast.Ref(name=n, args=args):
            return f"{n}({', '.join(format_term(a) for a in args)})", ATOM
        case ast.Compare(op=op, left=a, right=b):
            return f"{format_term(a)} {op} {format_term(b)}", COMPARE
        case ast.Not(operand=ast.AttrTest(attribute=str() as attr, label=lab)):
            return f"{attr} != {lab}", COMPARE
        case ast.Not(operand=g):
            return f"!{_operand(g, PREFIX)}", PREFIX
        case ast.Iff() | ast.Implies() | ast.Or() | ast.And():
            sym, level = _BOOL[type(f)]
            right_assoc = isinstance(f, ast.Implies)
            left = _wrap(_formula(f.left), level + 1 if right_assoc else level)
            right = _wrap(_formula(f.right), level if right_assoc else level + 1)
            return f"{left} {sym} {right}", level
        case ast.Temporal(op=op, interval=iv, operand=g):
            return f"{op}{_interval(iv)} {_operand(g, PREFIX)}", PREFIX
        case ast.TemporalBinary(op=op, interval=iv, left=a, right=b):
            return f"{_operand(a, BINARY)} {op}{_interval(iv)} {_operand(b, PREFIX)}", BINARY
        case ast.Reach(bound=bd, left=a, right=b) | ast.Surround(bound=bd, left=a, right=b):
            word = "reach" if isinstance(f, ast.Reach) else "surround"
            return f"{_operand(a, BINARY)} {word}{_bound(bd)} {_operand(b, PREFIX)}", BINARY
        case ast.Escape(bound=bd, operand=g):
            return f"escape{_bound(bd)} {_operand(g, PREFIX)}", PREFIX
        case ast.Spatial(op=op, bound=bd, operand=g):
            return f"{op}{_bound(bd)} {_operand(g, PREFIX)}", PREFIX
    raise TypeError(f"not a formula: {f!r}")


def format_formula(f: ast.Formula) -> str:
    """Canonical text of a formula, symbols only (``&``, ``F[0, 5]``), minimal parentheses."""
    return _formula(f)[0]


def format_decl(d: ast.Decl) -> str:
    """One declaration, with its ``;``."""
    match d:
        case ast.SignalDecl(names=names):
            return f"signal {', '.join(names)};"
        case ast.EdgeDecl(names=names):
            return f"edge {', '.join(names)};"
        case ast.AttributeDecl(name=name, labels=labels):
            return f"attribute {name}: {{{', '.join(labels)}}};"
        case ast.ConstDecl(name=name, value=v):
            return f"const {name} = {format_term(v)};"
        case ast.LetDecl(name=name, body=b, params=()):
            return f"let {name} = {format_formula(b)};"
        case ast.LetDecl(name=name, body=b, params=params):
            return f"let {name}({', '.join(params)}) = {format_formula(b)};"
        case ast.SpecDecl(name=name, body=b, params=()):
            return f"spec {name} = {format_formula(b)};"
        case ast.SpecDecl(name=name, body=b, params=params):
            return f"spec {name}({', '.join(params)}) = {format_formula(b)};"
    raise TypeError(f"not a declaration: {d!r}")


def format_program(program: ast.Program) -> str:
    """The canonical text of a program: one declaration per line, ending in a newline."""
    return "".join(format_decl(d) + "\n" for d in program.decls)


_COMMENT = re.compile(r"#[^\n]*")


def format_source(text: str, program: ast.Program) -> str:
    """Canonical text of ``program`` (parsed from ``text``) keeping its comments and paragraphs.

    A comment on the line where a declaration ends stays at the end of that line; every other
    comment goes, on its own line, before the next declaration (or at the end of the file).
    One blank line separates groups that the source separated by blank lines.
    """
    comments = [(m.start(), m.group(0).rstrip()) for m in _COMMENT.finditer(text)]
    items: list[tuple[int, int, str]] = []  # (start, end, text) in source order
    ci = 0
    for d in program.decls:
        start, end = d.span.start, d.span.end
        while ci < len(comments) and comments[ci][0] < end:  # before or inside the declaration
            pos, c = comments[ci]
            items.append((min(pos, start), pos + len(c), c))
            ci += 1
        line, line_end = format_decl(d), text.find("\n", end)
        line_end = len(text) if line_end < 0 else line_end
        if ci < len(comments) and comments[ci][0] < line_end:
            pos, c = comments[ci]
            line, end = f"{line}  {c}", pos + len(c)
            ci += 1
        items.append((start, end, line))
    items.extend((pos, pos + len(c), c) for pos, c in comments[ci:])
    out: list[str] = []
    prev_end = 0
    for start, end, line in items:
        gap = _COMMENT.sub("", text[prev_end:start]) if start > prev_end else ""
        if out and re.search(r"\n[ \t]*\n", gap):
            out.append("")
        out.append(line)
        prev_end = max(prev_end, end)
    return "\n".join(out) + "\n" if out else ""
