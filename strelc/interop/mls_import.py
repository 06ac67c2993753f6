"""MoonLight script -> strelc program (``strelc import FILE.mls``).

What maps to what (docs/moonlight.md): ``real``/``int`` signals -> ``signal``; the signals
``role_a, role_b`` of a ``/* strelc attribute role: a, b */`` comment (+1 where the agent has
the label, -1 elsewhere, tested as ``role_a > 0``), the integer-coded signal ``role`` of a
``/* strelc attribute role: a = 1, b = 2 */`` comment (tested as ``role == 1``), or a signal of an
enumerated ``type``, -> an ``attribute`` (constant over time in strelc); edge variables ->
``edge``, except ``hop``, which becomes the built-in ``hops`` (MoonLight's examples give it 1 on
every edge; a spatial operator without a distance counts 1 per edge too); a formula referenced
by another -> ``let``, every other -> ``spec``, with its parameters.  MoonLight's precedence is
decided by :mod:`strelc.interop.mls_parse`; the strelc printer then parenthesises for strelc's,
so meaning is kept.  A name that is a strelc keyword is renamed (``surround`` -> ``surround_``)
with a note.  Anything without a strelc form is an error at its line and column in the .mls file.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from strelc.diagnostics import Diagnostic, StrelError, UnsupportedError, error_from
from strelc.interop.mls_parse import Interval, Node, Script, VarDecl, parse_script
from strelc.source import Span
from strelc.syntax import ast
from strelc.syntax.parser import FUNCTIONS, KEYWORDS

#: The MoonLight edge variable read as strelc's built-in hop count.
HOP = "hop"
_TEMPORAL = {"eventually": "F", "globally": "G", "once": "O", "historically": "H"}
_REL = {"<": "<", "<=": "<=", "=<": "<=", "==": "==", ">=": ">=", "=>": ">=", ">": ">"}
_ARITH = {"+": "+", "-": "-", "*": "*", "/": "/"}
#: Names a strelc file cannot declare: its keywords, functions and built-ins (renamed on import).
_STREL_WORDS = KEYWORDS | frozenset(FUNCTIONS) | {"hops", "inf"}
#: MoonLight's distance where a spatial operator names none: 1 per edge (strelc's hops).
DEFAULT_DISTANCE = "hops"


@dataclass(frozen=True)
class Imported:
    """A converted script: the strelc program and the notes on what the conversion chose (a renamed
    name, a default distance, time units), each at its place in the .mls file."""

    program: ast.Program
    notes: tuple[Diagnostic, ...] = ()
    domain: str = "minmax"
    renamed: Mapping[str, str] = field(default_factory=dict)  # a MoonLight name -> its strelc name


def import_mls(text: str, name: str = "<string>") -> ast.Program:
    """The strelc program of a MoonLight script (raises StrelError at the .mls position)."""
    return convert_mls(text, name).program


def convert_mls(text: str, name: str = "<string>") -> Imported:
    """The strelc program of a MoonLight script and the conversion's notes."""
    script = parse_script(text, name)
    imp = _Importer(script)
    program = imp.program()
    return Imported(program, tuple(imp.notes), script.domain, dict(imp.renamed))


class _Importer:
    def __init__(self, script: Script) -> None:
        self.s = script
        self.types = {n: elems for n, elems, _ in script.types}
        self.signals: dict[str, VarDecl] = {}
        self.attributes: dict[str, tuple[str, ...]] = {}
        #: signal role_a -> (role, a), for the attributes passed as +-1 signals
        self.label_signals = {f"{n}_{lab}": (n, lab) for n, (labels, _) in script.attributes.items()
                              for lab in labels}
        self.edges: dict[str, VarDecl] = {}
        #: signal role -> {code: label}, for the attributes passed as one integer-coded signal
        self.coded = {n: codes for n, codes in script.codes.items()}
        self.constants = {n for n, _, _ in script.constants}
        self.formulas = {f[0]: f[1] for f in script.formulas}  # name -> parameters
        self.referenced: set[str] = set()
        self.params: dict[str, str] = {}  # the parameters of the formula being converted: name -> type
        self.notes: list[Diagnostic] = []
        self.renamed: dict[str, str] = {}
        self._taken = {v.name for v in (*script.signals, *script.edges)} | self.constants | set(self.formulas) | {
            p.name for f in script.formulas for p in f[1]} | {lab for _, elems, _ in script.types for lab in elems}
        self._default_noted = False
        self._time_noted = False

    def error(self, span: Span, message: str, cls: type[StrelError] = UnsupportedError) -> StrelError:
        return error_from(self.s.source, span, message, cls)

    def note(self, span: Span, message: str) -> None:
        self.notes.append(Diagnostic(message, span, source=self.s.source, severity="note"))

    def name(self, n: str, span: Span) -> str:
        """``n``, or its new name where it is a strelc keyword (``surround`` -> ``surround_``, noted once)."""
        if n in self.renamed:
            return self.renamed[n]
        if n not in _STREL_WORDS:
            return n
        new = n + "_"
        while new in self._taken or new in _STREL_WORDS:
            new += "_"
        self._taken.add(new)
        self.renamed[n] = new
        self.note(span, f"'{n}' is a strelc keyword: renamed '{new}'")
        return new

    def use(self, n: str) -> str:
        """A name at a use: its new name if its declaration was renamed."""
        return self.renamed.get(n, n)

    # -- declarations -------------------------------------------------------------------
    def program(self) -> ast.Program:
        for v in self.s.signals:
            if v.type in ("int", "real") and v.name in self.label_signals:
                continue
            if v.name in self.coded:
                if v.type != "int":
                    raise self.error(v.span, f"attribute '{v.name}' is integer-coded by its strelc comment: declare "
                                     f"it 'int {v.name};'", StrelError)
                continue
            if v.type in ("int", "real"):
                self.signals[self.name(v.name, v.span)] = v
            elif v.type == "bool":
                raise self.error(v.span, f"boolean signal '{v.name}' has no strelc form (strelc signals are real); "
                                 f"declare it 'real {v.name};' and test '{v.name} > 0'")
            elif v.type in self.types:
                self.attributes[self.name(v.name, v.span)] = self.types[v.type]
            else:
                raise self.error(v.span, f"unknown type '{v.type}' (declare it with 'type {v.type} = a | b;')",
                                 StrelError)
        for v in self.s.edges:
            if v.type == "bool" or v.type in self.types:
                raise self.error(v.span, f"edge variable '{v.name}' must be int or real to be a distance in strelc")
            if v.name != HOP:
                self.edges[self.name(v.name, v.span)] = v
        declared = {v.name for v in self.s.signals}
        for n, (labels, span) in self.s.attributes.items():
            missing = [f"{n}_{lab}" for lab in labels if f"{n}_{lab}" not in declared]
            if missing:
                raise self.error(span, f"attribute '{n}' needs the signals {', '.join(missing)} (+1 where the agent "
                                 "has the label, -1 elsewhere)", StrelError)
            self.attributes[self.name(n, span)] = labels
        for n, codes in self.coded.items():
            if n not in declared:
                raise self.error(self.s.code_spans[n], f"attribute '{n}' needs the integer signal '{n}' (its "
                                 "label's code at each agent)", StrelError)
            self.attributes[self.name(n, self.s.code_spans[n])] = tuple(codes.values())
        decls: list[ast.Decl] = [ast.AttributeDecl(n, labels) for n, labels in self.attributes.items()]
        if self.signals:
            decls.append(ast.SignalDecl(tuple(self.signals), self.s.signals[0].span))
        if self.edges:
            decls.append(ast.EdgeDecl(tuple(self.edges), next(iter(self.edges.values())).span))
        for n, value, span in self.s.constants:
            decls.append(ast.ConstDecl(self.name(n, span), self.term(value), span))
        names = {n: self.name(n, span) for n, _, _, span, _ in self.s.formulas}
        bodies = []
        for n, params, body, span, _ in self.s.formulas:
            self.params = {p.name: p.type for p in params}
            for p in params:
                if p.type not in ("int", "real"):
                    raise self.error(p.span, f"parameter '{p.name}' of formula '{n}' must be int or real in strelc "
                                     "(a spec's parameters are numbers)")
            strel_params = tuple(self.name(p.name, p.span) for p in params)
            bodies.append((names[n], strel_params, self.formula(body), span, n))
            self.params = {}
        for n, params, body, span, original in bodies:  # type: ignore[assignment]
            if original in self.referenced:
                decls.append(ast.LetDecl(n, body, params, span=span))  # type: ignore[arg-type]
            else:
                decls.append(ast.SpecDecl(n, body, params, span=span))  # type: ignore[arg-type]
        return ast.Program(tuple(decls))

    # -- formulas -----------------------------------------------------------------------
    def formula(self, m: Node) -> ast.Formula:
        k, sp = m.kind, m.span
        if k == "group":
            return self.formula(m.args[0])
        if k in ("true", "false"):
            return ast.BoolConst(k == "true", sp)
        if k == "ref":
            if m.text in self.formulas:
                self.referenced.add(m.text)
                return self.call(m, ())
            what = "a signal" if self.use(m.text) in self.signals else "a constant" if m.text in self.constants \
                else "a parameter" if m.text in self.params else None
            if what:
                raise self.error(sp, f"'{m.text}' is {what}, not a formula; compare it, e.g. '{m.text} > 0'",
                                 StrelError)
            raise self.error(sp, f"unknown name '{m.text}'", StrelError)
        if k == "not":
            return ast.Not(self.formula(m.args[0]), sp)
        if k == "bin" and m.text in ("&", "|", "->"):
            cls = {"&": ast.And, "|": ast.Or, "->": ast.Implies}[m.text]
            return cls(self.formula(m.args[0]), self.formula(m.args[1]), sp)  # type: ignore[return-value]
        if k == "rel":
            return self.compare(m)
        if k in _TEMPORAL:
            iv, arg = m.args
            return ast.Temporal(_TEMPORAL[k], self.steps(iv, sp), self.formula(arg), sp)  # type: ignore[arg-type]
        if k in ("until", "since"):
            iv, left, right = m.args
            return ast.TemporalBinary("U" if k == "until" else "S", self.steps(iv, sp), self.formula(left),
                                      self.formula(right), sp)
        if k == "reach":
            dist, iv, left, right = m.args
            return ast.Reach(self.bound(dist, iv, "reach", sp), self.formula(left), self.formula(right), sp)
        if k == "escape":
            dist, iv, arg = m.args
            return ast.Escape(self.bound(dist, iv, "escape", sp), self.formula(arg), sp)
        if k in ("somewhere", "everywhere"):
            dist, iv, arg = m.args
            if iv is None:
                raise self.error(sp, f"'{k}' needs a distance interval here ('{k}(hop)[0, 2] ...'): MoonLight "
                                 "0.3.1 cannot monitor it without one")
            return ast.Spatial(k, self.bound(dist, iv, k, sp), self.formula(arg), sp)  # type: ignore[arg-type]
        if k == "next":
            raise self.error(sp, "MoonLight's spatial 'next' has no strelc form")
        if k == "call":
            if m.text not in self.formulas:
                raise self.error(sp, f"unknown formula '{m.text}'", StrelError)
            self.referenced.add(m.text)
            return self.call(m, tuple(self.term(a) for a in m.args))
        if k == "sign":
            raise self.error(sp, f"MoonLight reads '{m.text}' here as applied to everything on its right (its unary "
                             f"'{m.text}' binds loosest); add parentheses")
        raise self.error(sp, "expected a formula here, found a value (MoonLight's comparisons bind looser than "
                         "'|', '&', '->' and the temporal and spatial operators; add parentheses)", StrelError)

    def call(self, m: Node, args: tuple[ast.Term, ...]) -> ast.Formula:
        """A formula used by another (``P`` or ``Ppar(3)``): a use of the let it becomes."""
        params = self.formulas[m.text]
        if len(args) != len(params):
            raise self.error(m.span, f"formula '{m.text}' takes {len(params)} argument(s), got {len(args)}",
                             StrelError)
        return ast.Ref(self.use(m.text), args, span=m.span)

    def compare(self, m: Node) -> ast.Formula:
        left, right = (_strip(a) for a in m.args)
        for a, b in ((left, right), (right, left)):
            if a.kind == "ref" and a.text in self.coded:
                codes = self.coded[a.text]
                code = float(b.text) if b.kind in ("int", "real") else None
                if m.text != "==" or code not in codes:
                    known = ", ".join(f"{lab} = {c:g}" for c, lab in codes.items())
                    raise self.error(m.span, f"'{a.text}' is an integer-coded attribute ({known}): strelc tests it "
                                     f"only as '{a.text} == code' with one of its codes")
                return ast.AttrTest(self.use(a.text), codes[code], m.span)
        if left.kind == "ref" and left.text in self.label_signals:
            if m.text != ">" or right.kind != "int" or int(right.text) != 0:
                raise self.error(m.span, f"'{left.text}' passes an attribute label: strelc tests it only as "
                                 f"'{left.text} > 0'")
            attr, label = self.label_signals[left.text]
            return ast.AttrTest(self.use(attr), label, m.span)
        for a, b in ((left, right), (right, left)):
            if a.kind == "ref" and self.use(a.text) in self.attributes:
                labels = self.attributes[self.use(a.text)]
                if m.text == "==" and b.kind == "ref" and b.text in labels:
                    return ast.AttrTest(self.use(a.text), b.text, m.span)
                raise self.error(m.span, f"'{a.text}' is an attribute in strelc: it is tested only as "
                                 f"'{a.text} == label' with a label of {{{', '.join(labels)}}}")
        return ast.Compare(_REL[m.text], self.term(m.args[0]), self.term(m.args[1]), m.span)  # type: ignore[arg-type]

    # -- terms --------------------------------------------------------------------------
    def term(self, m: Node) -> ast.Term:
        k, sp = m.kind, m.span
        if k == "group":
            return self.term(m.args[0])
        if k in ("int", "real"):
            return ast.Num(float(m.text), sp)
        if k == "ref":
            if self.use(m.text) in self.signals or m.text in self.constants or m.text in self.params:
                return ast.Name(self.use(m.text), sp)
            if m.text in self.coded:
                raise self.error(sp, f"'{m.text}' is an integer-coded attribute in strelc; it is tested only as "
                                 f"'{m.text} == code'")
            if m.text in self.label_signals:
                raise self.error(sp, f"'{m.text}' passes an attribute label; strelc tests it only as '{m.text} > 0'")
            if self.use(m.text) in self.attributes:
                raise self.error(sp, f"'{m.text}' is an attribute in strelc; it is tested only as "
                                 f"'{m.text} == label'")
            raise self.error(sp, f"unknown name '{m.text}'" + (" (a formula, where a value is expected)"
                                                                 if m.text in self.formulas else ""), StrelError)
        if k == "sign":
            inner = self.term(m.args[0])
            return inner if m.text == "+" else ast.Neg(inner, sp)
        if k == "bin" and m.text in _ARITH:
            return ast.BinOp(_ARITH[m.text], self.term(m.args[0]), self.term(m.args[1]), sp)  # type: ignore[arg-type]
        if k == "bin" and m.text == "%":
            raise self.error(sp, "MoonLight's '%' has no strelc form")
        if k == "fn":
            args = tuple(self.term(a) for a in m.args)
            if m.text in ("abs", "sqrt", "min", "max"):
                return ast.Call(m.text, args, sp)  # type: ignore[arg-type]
            if m.text == "pow":
                return ast.BinOp("^", args[0], args[1], sp)
            if m.text == "hypot":
                sq = tuple(ast.BinOp("^", a, ast.Num(2.0, sp), sp) for a in args)
                return ast.Call("sqrt", (ast.BinOp("+", sq[0], sq[1], sp),), sp)
            raise self.error(sp, f"MoonLight's '{m.text}' has no strelc form (strelc has abs, sqrt, min, max, ^)")
        if k == "inf":
            raise self.error(sp, "'inf' is only an interval end in strelc", StrelError)
        if k == "bin" or k in ("not", "rel", "true", "false") or k in _TEMPORAL or k in ("until", "since", "reach"):
            trap = _formula_operator(m) or m
            raise self.error(trap.span, f"MoonLight reads '{_text(self.s, trap)}' here as a value: its formula "
                             "operators bind tighter than its comparisons and arithmetic; add parentheses", StrelError)
        raise self.error(sp, "expected a value here")

    # -- intervals ----------------------------------------------------------------------
    def steps(self, iv: Interval | None, span: Span) -> ast.Interval:
        if iv is None:
            return ast.Interval(0, "inf", span)
        return ast.Interval(self.step(iv.lo, False), self.step(iv.hi, True), iv.span)

    def step(self, m: Node, upper: bool) -> ast.Step:
        """A time bound: a whole number (steps, or time units), a real (time units, noted), a constant, a
        parameter (a real one noted: it needs time units unless its value is whole) or inf."""
        m = _strip(m)
        if m.kind == "inf" and upper:
            return "inf"
        if m.kind == "int" or (m.kind == "real" and float(m.text).is_integer()):
            return int(float(m.text))
        if m.kind == "real":
            self._time_note(m.span, f"time bound {m.text} is read in the trace's time units")
            return float(m.text)
        if m.kind == "ref" and m.text in self.constants:
            return self.use(m.text)
        if m.kind == "ref" and m.text in self.params:
            if self.params[m.text] == "real":
                self._time_note(m.span, f"time bound '{m.text}' is a real parameter: a value that is not whole "
                                "is read in the trace's time units")
            return self.use(m.text)
        raise self.error(m.span, "a time bound must be a number, a constant, a parameter or inf")

    def _time_note(self, span: Span, what: str) -> None:
        if not self._time_noted:
            self._time_noted = True
            self.note(span, f"{what}: monitor on a trace with sampling times ('time' or 'dt', docs/traces.md), as "
                      "MoonLight's signals are in continuous time")

    def end(self, m: Node) -> ast.Term:
        m = _strip(m)
        if m.kind == "inf":
            return ast.Name("inf", m.span)
        if m.kind in ("int", "real"):
            return ast.Num(float(m.text), m.span)
        if m.kind == "ref" and (m.text in self.constants or m.text in self.params):
            return ast.Name(self.use(m.text), m.span)
        raise self.error(m.span, "a distance bound must be a number, a constant, a parameter or inf")

    def bound(self, dist: Node | None, iv: Interval, op: str, span: Span) -> ast.DistBound:
        fn = DEFAULT_DISTANCE
        if dist is None and not self._default_noted:
            self._default_noted = True
            self.note(iv.span, f"'{op}' names no distance: MoonLight's default, 1 per edge, is strelc's 'hops'")
        if dist is not None:
            d = _strip(dist)
            if d.kind != "ref" or (self.use(d.text) not in self.edges and d.text != HOP):
                raise self.error(dist.span, "a distance must be an edge variable of the 'space' block (strelc "
                                 "distances are sums of one edge attribute)")
            fn = "hops" if d.text == HOP else self.use(d.text)
        lo, hi = self.end(iv.lo), self.end(iv.hi)
        if isinstance(lo, ast.Name) and lo.name == "inf":
            raise self.error(iv.lo.span, "the lower end of a distance interval cannot be inf", StrelError)
        unbounded = isinstance(hi, ast.Name) and hi.name == "inf"
        zero = isinstance(lo, ast.Num) and lo.value == 0
        if op == "escape" and unbounded:
            return ast.DistBound(fn, ">=", lo, None, iv.span)
        if op != "escape" and zero:
            return ast.DistBound(fn, "<=", hi, None, iv.span)
        return ast.DistBound(fn, "in", hi, lo, iv.span)


def _strip(m: Node) -> Node:
    while m.kind == "group":
        m = m.args[0]
    return m


def _formula_operator(m: Node) -> Node | None:
    """The first formula operator (| & -> temporal reach) inside ``m``, where MoonLight's precedence
    put it among values: the place to add parentheses."""
    if (m.kind == "bin" and m.text in ("&", "|", "->")) or m.kind in _TEMPORAL or m.kind in ("until", "since",
                                                                                             "reach"):
        return m
    for a in m.args:
        if isinstance(a, Node) and a.kind != "group":
            found = _formula_operator(a)
            if found is not None:
                return found
    return None


def _text(script: Script, m: Node) -> str:
    text = " ".join(script.source.text[m.span.start:m.span.end].split())
    return text if len(text) <= 40 else text[:39] + "…"
