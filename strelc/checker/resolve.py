"""Name resolution and normalisation of one program; every problem becomes a Diagnostic.

The resolver never raises on user error: it records a diagnostic, substitutes a harmless
node and carries on, so that one run reports all the mistakes of a file.
"""

from __future__ import annotations

import math
import re

from strelc.checker.terms import FoldError, fold_term
from strelc.diagnostics import Diagnostic
from strelc.source import Source, Span
from strelc.suggest import did_you_mean
from strelc.syntax import ast
from strelc.syntax.parser import FUNCTIONS
from strelc.syntax.printer import format_number

#: The value of a parameter: a number; None where it is not known (the own check of a let or a
#: parametric spec, which runs the body once with every parameter unknown); or a term over the
#: array parameters of the spec being bound (a threshold given as an array when monitoring).
Value = float | ast.Term | None
#: The values of a let's parameters at one use.
Values = tuple[Value, ...]

BUILTIN_DISTANCE = "hops"
#: The unbounded end of an interval or a distance range (``F[2, inf]``, ``hops in [5, inf]``).
INF = "inf"

#: Which comparison each spatial operator's distance bound may use.
BOUND_OPS: dict[str, tuple[str, ...]] = {
    "reach": ("<=", "<", "in"),
    "somewhere": ("<=", "<", "in"),
    "everywhere": ("<=", "<", "in"),
    "surround": ("<=", "<"),
    "escape": (">", ">=", "in"),
}

#: Operators evaluated as a best walk, where a lower length bound > 0 needs integer (hop) lengths.
WALK_OPS = ("reach", "somewhere", "everywhere")

_KIND_WORDS = {
    "signal": "a signal",
    "attribute": "an attribute",
    "edge": "an edge attribute",
    "const": "a constant",
    "let": "a let formula",
    "spec": "a spec",
    "label": "a label",
}


class Resolver:
    """Declarations of one program and the normalised bodies of its ``let`` and ``spec``."""

    def __init__(self, source: Source, program: ast.Program) -> None:
        self.source = source
        self.diags: list[Diagnostic] = []
        self.kinds: dict[str, tuple[str, Span]] = {}
        self.signals: list[str] = []
        self.attributes: dict[str, tuple[str, ...]] = {}
        self.label_owner: dict[str, list[str]] = {}
        self.edges: list[str] = []
        self.constants: dict[str, float] = {}
        self.lets: dict[str, ast.LetDecl] = {}
        self.spec_order: dict[str, ast.SpecDecl] = {}
        self._let_done: dict[tuple[str, Values], ast.Formula | None] = {}
        self._let_bad: set[str] = set()  # lets whose own check failed (their uses say nothing more)
        self._let_stack: list[str] = []
        self._scope: dict[str, Value] = {}  # the parameters of the let or spec body being resolved
        self._spec_done: dict[str, ast.Formula | None] = {}
        self._spec_now: str | None = None
        self._arrays: frozenset[str] = frozenset()  # the array parameters of the spec being bound
        self._declare(program)
        self._parameters()
        self._constants(program)
        for name, decl in self.lets.items():
            self._let(name, None, (None,) * len(decl.params))

    # ------------------------------------------------------------- diagnostics
    def error(self, span: Span | None, message: str) -> None:
        self.diags.append(Diagnostic(message, span if span and span.line else None, source=self.source))

    def _name_span(self, decl_span: Span, name: str, nth: int = 0) -> Span:
        """Where ``name`` is written inside a declaration (falls back to the declaration)."""
        text = self.source.text[decl_span.start : decl_span.end]
        if not text:
            return decl_span
        matches = [m for m in re.finditer(rf"(?<![A-Za-z0-9_]){re.escape(name)}(?![A-Za-z0-9_])", text)]
        # the first word is the declaration keyword, never a name
        matches = [m for m in matches if m.start() > 0]
        if len(matches) <= nth:
            return decl_span
        off = decl_span.start + matches[nth].start()
        line = self.source.text.count("\n", 0, off) + 1
        col = off - (self.source.text.rfind("\n", 0, off) + 1) + 1
        return Span(line, col, line, col + len(name), off, off + len(name))

    def _hint(self, name: str, *kinds: str) -> str:
        """A "did you mean" over the declared names of ``kinds`` ('label': the labels), or ''."""
        pool = [n for n, (k, _) in self.kinds.items() if k in kinds]
        if "const" in kinds:
            pool += list(self._scope)
        if "label" in kinds:
            pool += list(self.label_owner)
        return did_you_mean(name, pool)

    # ------------------------------------------------------------ declarations
    def _add(self, name: str, kind: str, span: Span) -> bool:
        if name == BUILTIN_DISTANCE:
            self.error(span, f"'{BUILTIN_DISTANCE}' is the built-in hop-count distance and cannot be redeclared")
            return False
        if name == INF:
            self.error(span, f"'{INF}' is the built-in unbounded end of intervals and ranges and cannot be declared")
            return False
        if name in self.kinds:
            old_kind, old_span = self.kinds[name]
            where = f" at line {old_span.line}" if old_span.line else ""
            self.error(span, f"'{name}' is already declared as {_KIND_WORDS[old_kind]}{where}")
            return False
        self.kinds[name] = (kind, span)
        return True

    def _declare(self, program: ast.Program) -> None:
        labels: list[tuple[str, str, Span]] = []
        for d in program.decls:
            match d:
                case ast.SignalDecl(names=names) | ast.EdgeDecl(names=names):
                    kind = "signal" if isinstance(d, ast.SignalDecl) else "edge"
                    for i, n in enumerate(names):
                        nth = names[:i].count(n)
                        if self._add(n, kind, self._name_span(d.span, n, nth)):
                            (self.signals if kind == "signal" else self.edges).append(n)
                case ast.AttributeDecl(name=name, labels=labs):
                    if self._add(name, "attribute", self._name_span(d.span, name)):
                        seen: list[str] = []
                        for lab in labs:
                            nth = seen.count(lab) + (1 if lab == name else 0)
                            span = self._name_span(d.span, lab, nth)
                            if lab in seen:
                                self.error(span, f"label '{lab}' is listed twice in attribute '{name}'")
                                continue
                            seen.append(lab)
                            labels.append((lab, name, span))
                        self.attributes[name] = tuple(seen)
                case ast.ConstDecl(name=name) | ast.LetDecl(name=name) | ast.SpecDecl(name=name):
                    kind = {ast.ConstDecl: "const", ast.LetDecl: "let", ast.SpecDecl: "spec"}[type(d)]
                    if self._add(name, kind, self._name_span(d.span, name)):
                        if isinstance(d, ast.LetDecl):
                            self.lets[name] = d
                        elif isinstance(d, ast.SpecDecl):
                            self.spec_order[name] = d
        for lab, attr, span in labels:
            if lab in self.kinds or lab == BUILTIN_DISTANCE:
                what = "the built-in distance" if lab == BUILTIN_DISTANCE else _KIND_WORDS[self.kinds[lab][0]]
                self.error(span, f"label '{lab}' of attribute '{attr}' clashes with {what} '{lab}'")
                continue
            self.label_owner.setdefault(lab, []).append(attr)

    def _parameters(self) -> None:
        """A let's parameter names: distinct, and none of them a declared or built-in name (a
        parameter would hide it inside the body)."""
        decls: list[tuple[str, ast.LetDecl | ast.SpecDecl]] = [*self.lets.items(), *self.spec_order.items()]
        for name, decl in decls:
            what_decl = "let" if isinstance(decl, ast.LetDecl) else "spec"
            if name in FUNCTIONS and what_decl == "let":  # 'abs(x)' in a term is the function
                self.error(self._name_span(decl.span, name), f"'{name}' is a built-in function and cannot name a let")
            for i, p in enumerate(decl.params):
                span = self._name_span(decl.span, p, decl.params[:i].count(p) + (1 if p == name else 0))
                if p in decl.params[:i]:
                    self.error(span, f"parameter '{p}' is listed twice in {what_decl} '{name}'")
                elif p in self.kinds or p in self.label_owner or p in (INF, BUILTIN_DISTANCE):
                    kind = self.kinds.get(p, ("label", None))[0] if p not in (INF, BUILTIN_DISTANCE) else ""
                    what = f"{_KIND_WORDS[kind]} '{p}'" if kind else f"the built-in '{p}'"
                    self.error(span, f"parameter '{p}' of {what_decl} '{name}' has the name of {what}; "
                               "give it another name")

    def _constants(self, program: ast.Program) -> None:
        for d in program.decls:
            if not isinstance(d, ast.ConstDecl):
                continue
            value = self.term(d.value, constant=f"the value of constant '{d.name}'")
            if isinstance(value, ast.Num) and self.kinds.get(d.name, ("", None))[0] == "const":
                self.constants.setdefault(d.name, value.value)

    # ------------------------------------------------------------------- terms
    def _not_a_number(self, span: Span, name: str) -> None:
        kind = self.kinds.get(name, ("", None))[0]
        if name in self.label_owner and not kind:
            owners = " / ".join(self.label_owner[name])
            self.error(span, f"'{name}' is a label of attribute '{owners}', not a number")
        elif kind == "edge" or name == BUILTIN_DISTANCE:
            self.error(span, f"'{name}' is a distance function; use it in a bound such as 'reach[{name} <= 1]'")
        elif kind:
            self.error(span, f"'{name}' is {_KIND_WORDS[kind]}, not a number")
        elif name == INF:
            self.error(span, f"'{INF}' is only an interval or distance-range end (e.g. 'F[2, inf]', "
                       "'hops in [1, inf]'), not a number in a term")
        else:
            hint = self._hint(name, "signal", "const") or self._hint(name, *_KIND_WORDS)
            self.error(span, f"unknown name '{name}'{hint}")

    def term(self, t: ast.Term, constant: str | None = None) -> ast.Term:
        """Resolve names (signals stay, constants become Num) and fold constant sub-terms.

        With ``constant`` set (a description such as "a distance bound"), signals are errors.
        """
        ok = True

        def walk(u: ast.Term) -> ast.Term:
            nonlocal ok
            match u:
                case ast.Name(name=n) if n in self._scope:
                    value = self._scope[n]
                    if value is None:  # the own check of a let or a parametric spec
                        return u
                    if not isinstance(value, float | int):  # an array parameter: stays a term
                        if constant and not constant.startswith("argument"):
                            ok = False
                            self.error(u.span, f"{constant} must be a number known when compiling, but "
                                       f"{self._array_what(n)} is an array argument of the monitor (only a "
                                       "threshold in a comparison may be)")
                            return ast.Num(0.0, span=u.span)
                        return value
                    return ast.Num(value, span=u.span)
                case ast.Name(name=n):
                    kind = self.kinds.get(n, ("", None))[0]
                    if kind == "const":
                        if n in self.constants:
                            return ast.Num(self.constants[n], span=u.span)
                        ok = False
                        if constant and constant.startswith("the value of constant"):
                            self.error(u.span, f"constant '{n}' is used before its value is known; "
                                       "a constant may use only constants declared above it")
                        return ast.Num(0.0, span=u.span)
                    if kind == "signal":
                        if constant:
                            ok = False
                            self.error(u.span, f"{constant} must be a constant, but '{n}' is a signal")
                        return u
                    ok = False
                    self._not_a_number(u.span, n)
                    return ast.Num(0.0, span=u.span)
                case ast.Neg(operand=a):
                    return ast.Neg(walk(a), span=u.span)
                case ast.BinOp(op=op, left=a, right=b):
                    return ast.BinOp(op, walk(a), walk(b), span=u.span)
                case ast.Call(func="pow", args=(a, b)):  # one power: pow(a, b) is a ^ b
                    return ast.BinOp("^", walk(a), walk(b), span=u.span)
                case ast.Call(func=f, args=args):
                    return ast.Call(f, tuple(walk(a) for a in args), span=u.span)
            return u

        resolved = walk(t)
        if not ok:
            return ast.Num(0.0, span=t.span) if constant else resolved
        try:
            return fold_term(resolved)
        except FoldError as e:
            self.error(e.span or t.span, e.message)
            return ast.Num(0.0, span=t.span)

    # ---------------------------------------------------------------- formulas
    def _let(self, name: str, use: Span | None, values: Values = ()) -> ast.Formula | None:
        """The normalised body of ``let name`` with its parameters at ``values`` (None after an
        error), detecting cycles.  A use with known values first runs the let's own check (every
        value unknown); the mistakes a use's values make are reported at the use."""
        key = (name, values)
        if key in self._let_done:
            return self._let_done[key]
        if name in self._let_stack:
            cycle = [*self._let_stack[self._let_stack.index(name) :], name]
            start = self.lets[cycle[0]]
            self.error(self._name_span(start.span, start.name),
                       f"let '{cycle[0]}' is defined in terms of itself ({' -> '.join(cycle)})")
            for n in cycle:
                self._let_done[(n, (None,) * len(self.lets[n].params))] = None
                self._let_bad.add(n)
            return None
        decl = self.lets[name]
        if any(v is not None for v in values):
            self._let(name, None, (None,) * len(values))
        self._let_stack.append(name)
        outer, self._scope = self._scope, dict(zip(decl.params, values, strict=True))
        n_before = len(self.diags)
        body = self.formula(decl.body)
        self._scope = outer
        self._let_stack.pop()
        if len(self.diags) > n_before and use is not None and any(v is not None for v in values):
            mine = self.diags[n_before:]
            del self.diags[n_before:]
            if name not in self._let_bad:
                call = self.source.text[use.start:use.end] or name
                for d in mine:
                    where = f" (line {d.line} of let '{name}')" if d.line else ""
                    self.error(use, f"in '{call}': {d.message}{where}")
        elif len(self.diags) > n_before and not any(v is not None for v in values):
            self._let_bad.add(name)
        if key not in self._let_done:  # a cycle through this let already marked it
            self._let_done[key] = body if len(self.diags) == n_before else None
        return self._let_done[key]

    def let_body(self, name: str) -> ast.Formula | None:
        """The normalised body of a let without parameters (None if it had an error)."""
        return self._let_done.get((name, ()))

    def let_uses(self) -> list[tuple[str, ast.Formula]]:
        """Each let without parameters, and each use of a parametric one with known values
        (``near(0.3)``), with its normalised body, in the order they were first resolved."""
        out = []
        for (name, values), body in self._let_done.items():
            if body is None or any(not isinstance(v, float | int) for v in values):
                continue
            shown = f"{name}({', '.join(format_number(v) for v in values if isinstance(v, float | int))})" \
                if values else name
            out.append((shown, body))
        return out

    def spec_body(self, decl: ast.SpecDecl, values: Values | None = None) -> ast.Formula | None:
        """The normalised body of a spec; earlier specs it uses by name are inlined.  A parametric spec
        takes ``values`` (None: its own check, every parameter unknown)."""
        self._spec_now = decl.name
        self._scope = dict(zip(decl.params, values or (None,) * len(decl.params), strict=True))
        self._arrays = frozenset(n for n, v in self._scope.items() if isinstance(v, ast.Name))
        n_before = len(self.diags)
        body = self.formula(decl.body)
        self._spec_now, self._scope, self._arrays = None, {}, frozenset()
        done = body if len(self.diags) == n_before else None
        if self.spec_order.get(decl.name) is decl:  # not a second spec of that name (an error already)
            self._spec_done[decl.name] = done
        return done

    def _spec_ref(self, name: str, span: Span) -> ast.Formula:
        """A spec used by name: allowed in a later spec only (so no cycle can form)."""
        target = self.spec_order[name]
        if target.params:
            self.error(span, f"spec '{name}' has parameters ({', '.join(target.params)}); another spec cannot use "
                       "it by name: make it a let with parameters and use it with values")
        elif self._let_stack:
            self.error(span, f"'{name}' is a spec; a let cannot use a spec (a later spec can); "
                       f"make the shared part a let")
        elif self._spec_now == name:
            self.error(span, f"spec '{name}' cannot use itself")
        elif self._spec_now is not None and name not in self._spec_done:
            cycle = any(isinstance(n, ast.AttrTest | ast.Ref) and self._spec_now in (getattr(n, "label", None),
                                                                                     getattr(n, "name", None))
                        for n in _nodes(target.body))
            extra = f", and '{name}' uses '{self._spec_now}': a cycle" if cycle else ""
            self.error(span, f"spec '{name}' is declared below this one (line {target.span.line}){extra}; "
                       "a spec may use only the specs declared above it")
        else:
            body = self._spec_done.get(name)
            if body is not None:
                return body
        return ast.BoolConst(True, span=span)

    def _bare(self, f: ast.AttrTest) -> ast.Formula:
        name, span = f.label, f.span
        kind = self.kinds.get(name, ("", None))[0]
        owners = self.label_owner.get(name, [])
        if kind == "let":
            return self._ref(ast.Ref(name, span=span))
        if kind == "spec" and name in self.spec_order:
            return self._spec_ref(name, span)
        if len(owners) == 1 and not kind:
            return ast.AttrTest(owners[0], name, span=span)
        if len(owners) > 1:
            self.error(span, f"label '{name}' belongs to several attributes ({', '.join(owners)}); "
                       f"write e.g. '{owners[0]} == {name}'")
        elif kind in ("signal", "const"):
            self.error(span, f"'{name}' is {_KIND_WORDS[kind]}, not a formula; compare it, e.g. '{name} > 0'")
        elif kind == "attribute":
            labels = self.attributes.get(name, ())
            example = labels[0] if labels else "label"
            self.error(span, f"'{name}' is an attribute, not a formula; test it, e.g. '{name} == {example}'")
        elif kind:
            self.error(span, f"'{name}' is {_KIND_WORDS[kind]}, not a formula")
        elif name == BUILTIN_DISTANCE:
            self.error(span, f"'{name}' is a distance function, not a formula")
        else:
            hint = self._hint(name, "label", "let") or self._hint(name, *_KIND_WORDS)
            self.error(span, f"unknown name '{name}'{hint}")
        return ast.BoolConst(True, span=span)

    def _ref(self, f: ast.Ref) -> ast.Formula:
        if self.kinds.get(f.name, ("", None))[0] != "let":
            return self._bare(ast.AttrTest(None, f.name, span=f.span))
        params = self.lets[f.name].params
        if len(f.args) != len(params):
            if not params:
                self.error(f.span, f"let '{f.name}' takes no arguments, got {len(f.args)}")
            else:
                want = f"{len(params)} argument{'s' if len(params) > 1 else ''} ({', '.join(params)})"
                self.error(f.span, f"let '{f.name}' takes {want}, got {len(f.args)}")
            return ast.BoolConst(True, span=f.span)
        n_before = len(self.diags)
        values = tuple(self._argument(f.name, i, a) for i, a in enumerate(f.args))
        body = self._let(f.name, f.span, values) if len(self.diags) == n_before else None
        return body if body is not None else ast.BoolConst(True, span=f.span)

    def _argument(self, let: str, i: int, t: ast.Term) -> Value:
        """The value of an argument (a constant term); None while it depends on an unknown parameter;
        the term itself when it reads only array parameters of the spec being bound."""
        v = self.term(t, constant=f"argument {i + 1} of '{let}'")
        if isinstance(v, ast.Num):
            return float(v.value)
        names = {n.name for n in _nodes(v) if isinstance(n, ast.Name)}
        return v if names and names <= self._arrays else None

    def _array_what(self, name: str) -> str:
        """How an error names an array parameter: the spec's own, or a let's bound to one."""
        if name in self._arrays and not self._let_stack:
            return f"parameter '{name}' of spec '{self._spec_now}'"
        return f"parameter '{name}' (bound to an array parameter of spec '{self._spec_now}')"

    def _test(self, f: ast.AttrTest) -> ast.Formula:
        attr = f.attribute
        assert attr is not None
        kind = self.kinds.get(attr, ("", None))[0]
        if kind in ("signal", "const"):  # 'x == y' between terms, not a label test
            left, right = ast.Name(attr, span=f.span), ast.Name(f.label, span=f.span)
            return self._equal(ast.Compare("==", left, right, span=f.span))
        if kind != "attribute":
            what = _KIND_WORDS[kind] if kind else "not declared"
            hint = self._hint(attr, "attribute")
            self.error(f.span, f"'{attr}' in '{attr} == {f.label}' is not an attribute ('{attr}' is {what}){hint}")
        elif f.label not in self.attributes.get(attr, ()):
            labels = self.attributes.get(attr, ())
            hint = did_you_mean(f.label, labels)
            self.error(f.span, f"'{f.label}' is not a label of attribute '{attr}'{hint} "
                       f"(its labels: {', '.join(labels)})")
        return f

    def _step(self, op: str, v: ast.Step, span: Span, upper: bool) -> int | float | None:
        """The value of an interval end: a number (whole: steps or time units; else time units only), a
        constant's or a parameter's value, or inf as the upper end."""
        if not isinstance(v, str):
            return v
        if v == INF:
            if upper:
                return math.inf
            self.error(span, f"the lower end of an interval of '{op}' cannot be inf")
            return None
        kind = self.kinds.get(v, ("", None))[0]
        if v in self._scope:
            value = self._scope[v]
            kind = "parameter"
            if value is None:
                return None  # the own check of a let or parametric spec: known at each use
            if not isinstance(value, float | int):
                self.error(span, f"interval ends of '{op}' must be numbers known when compiling, but "
                           f"{self._array_what(v)} is an array argument of the monitor (only a threshold in a "
                           "comparison may be)")
                return None
        elif kind != "const":
            what = f"'{v}' is {_KIND_WORDS[kind]}" if kind else f"unknown name '{v}'{self._hint(v, 'const')}"
            self.error(span, f"interval ends of '{op}' are numbers, constants or inf; {what}")
            return None
        else:
            value = self.constants.get(v)
        if value is None:
            return None  # the constant's own error is reported where it is declared
        return int(value) if value == int(value) else value  # not whole: time units (docs/semantics.md)

    def _equal(self, f: ast.Compare) -> ast.Formula:
        """``a == b`` as ``a >= b & a <= b`` (robustness min(a - b, b - a) = -|a - b|, as MoonLight's);
        ``a != b`` as its negation (|a - b|).  Both sides are real terms."""
        a, b = self.term(f.left), self.term(f.right)
        eq = ast.And(ast.Compare(">=", a, b, span=f.span), ast.Compare("<=", a, b, span=f.span), span=f.span)
        return eq if f.op == "==" else ast.Not(eq, span=f.span)

    def _interval(self, op: str, iv: ast.Interval) -> ast.Interval:
        """The interval with names resolved to steps (``inf``: math.inf), or an error and [0, 0]."""
        def at(v: ast.Step) -> Span:
            return self._name_span(iv.span, v) if isinstance(v, str) else iv.span

        lo, hi = self._step(op, iv.lo, at(iv.lo), False), self._step(op, iv.hi, at(iv.hi), True)
        if lo is None or hi is None:
            return ast.Interval(0, 0, span=iv.span)
        shown = f"[{iv.lo}, {iv.hi}]"  # as written: names stay names
        if lo < 0 or hi < 0:
            self.error(iv.span, f"interval bounds of '{op}' must be non-negative, found {shown}")
        elif lo > hi:
            self.error(iv.span, f"interval {shown} of '{op}' is empty: its lower bound exceeds its upper")
        else:
            return ast.Interval(lo, hi, span=iv.span)
        return ast.Interval(0, 0, span=iv.span)

    def _bound(self, op: str, b: ast.DistBound) -> ast.DistBound:
        fn = b.function
        kind = self.kinds.get(fn, ("", None))[0]
        if fn != BUILTIN_DISTANCE and kind != "edge":
            what = f"'{fn}' is {_KIND_WORDS[kind]}" if kind else f"'{fn}' is not declared"
            fix = did_you_mean(fn, [*self.edges, BUILTIN_DISTANCE]) or f"; use 'hops' or declare 'edge {fn};'"
            self.error(self._name_span(b.span, fn), f"unknown distance function in '{op}': {what}{fix}")
        allowed = BOUND_OPS[op]
        if b.op not in allowed:
            forms = [f"'{fn} in [d1, d2]'" if o == "in" else f"'{fn} {o} d'" for o in allowed]
            got = f"'{fn} in [d1, d2]'" if b.op == "in" else f"'{fn} {b.op} d'"
            self.error(b.span, f"'{op}' takes a distance bound {', '.join(forms[:-1])} or {forms[-1]}, not {got}")
        hi = self._bound_end(b.hi, op, upper=True)
        lo = self._bound_end(b.lo, op, upper=False) if b.lo is not None else None
        if b.op in (">", ">=") and isinstance(hi, ast.Num) and math.isinf(hi.value):
            self.error(hi.span, f"'{fn} {b.op} inf' admits no route; the bound of '{op}' must be finite")
        for t in (lo, hi):
            if isinstance(t, ast.Num) and t.value < 0:
                self.error(t.span, f"distance bounds must be non-negative, found {t.value:g}")
        if isinstance(lo, ast.Num) and isinstance(hi, ast.Num) and lo.value > hi.value >= 0:
            self.error(b.span, f"distance range [{lo.value:g}, {hi.value:g}] is empty")
        elif op in WALK_OPS and fn != BUILTIN_DISTANCE and isinstance(lo, ast.Num) and lo.value > 0:
            d = f"{hi.value:g}" if isinstance(hi, ast.Num) else "d"
            self.error(b.span, f"'{op}' with a lower bound > 0 on real edge weights ('{fn} in [{lo.value:g}, {d}]') "
                       f"is not supported (admissible walk lengths are unbounded); use hops, or a lower bound of 0 "
                       f"('{fn} <= {d}')")
        return ast.DistBound(fn, b.op, hi, lo, span=b.span)

    def _bound_end(self, t: ast.Term, op: str, upper: bool) -> ast.Term:
        """A folded distance bound; ``inf`` is allowed as the upper end (``hops in [5, inf]``, ``dist <= inf``)."""
        if isinstance(t, ast.Name) and t.name == INF:
            if upper:
                return ast.Num(math.inf, span=t.span)
            self.error(t.span, f"the lower end of a distance range of '{op}' cannot be inf")
            return ast.Num(0.0, span=t.span)
        return self.term(t, constant="a distance bound")

    def formula(self, f: ast.Formula) -> ast.Formula:
        """The normalised form of ``f``; problems are recorded, never raised."""
        match f:
            case ast.BoolConst():
                return f
            case ast.AttrTest(attribute=None):
                return self._bare(f)
            case ast.AttrTest():
                return self._test(f)
            case ast.Ref():
                return self._ref(f)
            case ast.Compare(op="==" | "!="):
                return self._equal(f)
            case ast.Compare(op=op, left=a, right=b):
                return ast.Compare(op, self.term(a), self.term(b), span=f.span)
            case ast.Not(operand=g):
                return ast.Not(self.formula(g), span=f.span)
            case ast.And() | ast.Or() | ast.Implies() | ast.Iff():
                return type(f)(self.formula(f.left), self.formula(f.right), span=f.span)
            case ast.Temporal(op=op, interval=iv, operand=g):
                return ast.Temporal(op, self._interval(op, iv), self.formula(g), span=f.span)
            case ast.TemporalBinary(op=op, interval=iv, left=a, right=b):
                return ast.TemporalBinary(op, self._interval(op, iv), self.formula(a), self.formula(b), span=f.span)
            case ast.Reach(bound=bd, left=a, right=b):
                return ast.Reach(self._bound("reach", bd), self.formula(a), self.formula(b), span=f.span)
            case ast.Surround(bound=bd, left=a, right=b):
                return ast.Surround(self._bound("surround", bd), self.formula(a), self.formula(b), span=f.span)
            case ast.Escape(bound=bd, operand=g):
                return ast.Escape(self._bound("escape", bd), self.formula(g), span=f.span)
            case ast.Spatial(op=op, bound=bd, operand=g):
                return ast.Spatial(op, self._bound(op, bd), self.formula(g), span=f.span)
        raise TypeError(f"not a formula: {f!r}")  # pragma: no cover - a bug, not user input


def _nodes(f: object) -> list[object]:
    """Every AST node under ``f`` (``f`` included)."""
    out, stack = [], [f]
    while stack:
        node = stack.pop()
        out.append(node)
        for name in getattr(node, "__dataclass_fields__", {}):
            child = getattr(node, name)
            if hasattr(child, "__dataclass_fields__"):
                stack.append(child)
            elif isinstance(child, tuple):
                stack.extend(c for c in child if hasattr(c, "__dataclass_fields__"))
    return out
