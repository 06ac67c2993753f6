"""strelc program -> MoonLight script (``strelc export --mls SPEC``).

Every compound sub-expression is written in parentheses, so MoonLight's precedence (which
differs from strelc's: :mod:`strelc.interop.mls_parse`) cannot change its meaning.  The
program is exported as written (lets and constants keep their names); it is checked first.
What MoonLight cannot say is an error at its line and column in the .strel file.
"""

from __future__ import annotations

import math

from strelc.checker.model import CheckedProgram
from strelc.diagnostics import StrelError, UnsupportedError, error_from
from strelc.interop.mls_import import HOP
from strelc.interop.mls_parse import KEYWORDS
from strelc.source import Span
from strelc.syntax import ast

_TEMPORAL = {"F": "eventually", "G": "globally", "O": "once", "H": "historically"}


def export_mls(program: CheckedProgram, domain: str = "minmax") -> str:
    """MoonLight script text of a checked program (its parsed declarations, names kept)."""
    return _Exporter(program).script(domain)


def number(v: float) -> str:
    """A literal MoonLight's lexer reads back as ``v`` (it has no '+' exponents, no leading sign)."""
    if v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    text = repr(v)
    if "e" in text:
        mant, exp = text.split("e")
        if exp.startswith("+"):
            return f"{v:.1f}"
        return f"{mant if '.' in mant else mant + '.0'}e{exp}"
    return text


class _Exporter:
    def __init__(self, checked: CheckedProgram) -> None:
        self.checked = checked
        self.decls = checked.decls
        self.labels = {lab: a for a, labs in checked.decls.attributes.items() for lab in labs}
        self._uses_hops = False

    def error(self, span: Span, message: str) -> StrelError:
        return error_from(self.checked.source, span, message, UnsupportedError)

    def name(self, n: str, span: Span) -> str:
        if n in KEYWORDS or n == HOP:
            raise self.error(span, f"'{n}' is a MoonLight keyword (or its hop edge); rename it to export")
        return n

    def script(self, domain: str) -> str:
        prog = self.checked.program
        out = [f"/* exported by strelc from {self.checked.source.name} */"]
        for d in prog.decls:
            if isinstance(d, ast.ConstDecl):
                out.append(f"const {self.name(d.name, d.span)} = {self.term(d.value)};")
        sigs = [f"real {self.name(n, d.span)};" for d in prog.decls if isinstance(d, ast.SignalDecl) for n in d.names]
        for d in prog.decls:  # MoonLight 0.3.1 cannot name a type's elements in a formula: +-1 signals instead
            if isinstance(d, ast.AttributeDecl):
                out.append(f"/* strelc attribute {d.name}: {', '.join(d.labels)} */")
                sigs += [f"real {self.name(f'{d.name}_{lab}', d.span)};" for lab in d.labels]
        if not sigs:
            raise StrelError(f"{self.checked.source.name}: error: a MoonLight script needs a signal; this program "
                             "declares none")
        out.append("signal { " + " ".join(sigs) + " }")
        body = [(d, self.formula(d.body)) for d in prog.decls if isinstance(d, ast.LetDecl | ast.SpecDecl)]
        edges = [f"real {self.name(n, d.span)};" for d in prog.decls if isinstance(d, ast.EdgeDecl) for n in d.names]
        if self._uses_hops:
            edges.insert(0, f"int {HOP};")
        if edges:
            out.append("space { edges { " + " ".join(edges) + " } }")
        out.append(f"domain {domain};")
        for d, text in body:
            params = f"({', '.join(f'real {self.name(p, d.span)}' for p in d.params)})" if d.params else ""
            out.append(f"formula {self.name(d.name, d.span)}{params} = {text};")
        return "\n".join(out) + "\n"

    # -- formulas -----------------------------------------------------------------------
    def formula(self, f: ast.Formula) -> str:
        if isinstance(f, ast.BoolConst):
            return "true" if f.value else "false"
        if isinstance(f, ast.AttrTest) and f.attribute is None and f.label not in self.labels:
            return f.label  # an earlier spec used by name: a MoonLight formula reference
        if isinstance(f, ast.AttrTest):
            attr = f.attribute or self.labels[f.label]
            return f"({attr}_{f.label} > 0)"
        if isinstance(f, ast.Ref):
            if f.args:  # a parametric MoonLight formula, used with its arguments
                return f"{f.name}({', '.join(self.term(a) for a in f.args)})"
            return f.name
        if isinstance(f, ast.Compare):
            if f.op == "!=":
                return f"(!({self.term(f.left)} == {self.term(f.right)}))"
            return f"({self.term(f.left)} {f.op} {self.term(f.right)})"
        if isinstance(f, ast.Not):
            return f"(!{self.formula(f.operand)})"
        if isinstance(f, (ast.And, ast.Or, ast.Implies)):
            op = {ast.And: "&", ast.Or: "|", ast.Implies: "->"}[type(f)]
            return f"({self.formula(f.left)} {op} {self.formula(f.right)})"
        if isinstance(f, ast.Iff):
            a, b = self.formula(f.left), self.formula(f.right)
            return f"(({a} -> {b}) & ({b} -> {a}))"
        if isinstance(f, ast.Temporal):
            return f"({_TEMPORAL[f.op]}{self.interval(f.interval)} {self.formula(f.operand)})"
        if isinstance(f, ast.TemporalBinary):
            word = "until" if f.op == "U" else "since"
            return f"({self.formula(f.left)} {word}{self.interval(f.interval)} {self.formula(f.right)})"
        if isinstance(f, ast.Reach):
            return f"({self.formula(f.left)} reach {self.bound(f.bound, 'reach')} {self.formula(f.right)})"
        if isinstance(f, ast.Escape):
            return f"(escape {self.bound(f.bound, 'escape')} {self.formula(f.operand)})"
        if isinstance(f, ast.Spatial):
            return f"({f.op} {self.bound(f.bound, f.op)} {self.formula(f.operand)})"
        if isinstance(f, ast.Surround):
            raise self.error(f.span, "MoonLight 0.3.1 has no 'surround'; write it out with reach and escape")
        raise TypeError(f"not a formula: {f!r}")

    def interval(self, iv: ast.Interval) -> str:
        lo, hi = iv.lo, iv.hi
        unbounded = hi == "inf" or (isinstance(hi, float) and math.isinf(hi))
        if unbounded and lo == 0:
            return ""  # MoonLight's untimed operator
        return f" [{self.step(lo)}, {'inf' if unbounded else self.step(hi)}]"

    def step(self, v: ast.Step) -> str:
        """An interval end as MoonLight reads it: a number, a constant's or a parameter's name."""
        return v if isinstance(v, str) else number(float(v))

    def bound(self, b: ast.DistBound, op: str) -> str:
        if b.function == "hops":
            self._uses_hops = True
        fn = HOP if b.function == "hops" else b.function
        hi, lo = self.end(b.hi), (self.end(b.lo) if b.lo is not None else "0")
        if b.op in ("<", ">"):
            d = b.hi.value if isinstance(b.hi, ast.Num) else None
            if b.function != "hops" or d is None:
                raise self.error(b.span, f"MoonLight's distance intervals are closed: '{b.function} {b.op} d' "
                                 "has no MoonLight form on real weights (use <= or >=)")
            k = math.ceil(d) - 1 if b.op == "<" else math.floor(d) + 1  # whole hop counts
            return f"({fn})[0, {k}]" if b.op == "<" else f"({fn})[{k}, inf]"
        if b.op == "<=":
            return f"({fn})[0, {hi}]"
        if b.op == ">=":
            return f"({fn})[{hi}, inf]"
        return f"({fn})[{lo}, {hi}]"

    def end(self, t: ast.Term) -> str:
        if isinstance(t, ast.Name):
            return t.name
        return self.term(t)

    # -- terms --------------------------------------------------------------------------
    def term(self, t: ast.Term) -> str:
        if isinstance(t, ast.Num):
            return number(t.value) if t.value >= 0 else f"(-{number(-t.value)})"
        if isinstance(t, ast.Name):
            return t.name
        if isinstance(t, ast.Neg):
            return f"(-{self.term(t.operand)})"
        if isinstance(t, ast.BinOp):
            if t.op == "^":
                k = t.right.value if isinstance(t.right, ast.Num) else None
                if k is None or not k.is_integer() or not 1 <= k <= 8:
                    raise self.error(t.span, "MoonLight 0.3.1 cannot load pow() (its type checker recurses "
                                     "forever on binary functions): only powers 1..8 export, as products")
                base = self.term(t.left)
                return "(" + " * ".join([base] * int(k)) + ")"
            return f"({self.term(t.left)} {t.op} {self.term(t.right)})"
        if isinstance(t, ast.Call):
            if t.func in ("abs", "sqrt"):
                return f"{t.func}({self.term(t.args[0])})"
            raise self.error(t.span, f"MoonLight 0.3.1 cannot load {t.func}() (its type checker recurses forever "
                             "on binary functions)")
        raise TypeError(f"not a term: {t!r}")
