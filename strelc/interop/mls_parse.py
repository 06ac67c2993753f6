"""A reader of MoonLight scripts (.mls), with MoonLight's own precedence.

MoonLight's grammar (``MoonLightScript.g4``) is one left-recursive ANTLR rule, so an
operator's precedence is its position in the rule: earlier binds tighter, binary operators
associate to the left, and a prefix operator's operand takes every operator that binds
tighter than the prefix itself.  From tightest to loosest:

    ->   |   &   until   since   reach   escape eventually globally once historically
    somewhere everywhere next   < <= == >= >   + - %   * /   !   unary + -

so ``!a reach b`` is ``!(a reach b)``, ``globally a | b`` is ``globally (a | b)`` and
``a & b -> c`` is ``a & (b -> c)``.  This module only parses: :mod:`strelc.interop.mls_import`
turns the tree into strelc syntax.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from strelc.diagnostics import StrelSyntaxError, error_from
from strelc.source import Source, Span


@dataclass(frozen=True)
class Tok:
    kind: str  # "id", "int", "real", "end", or the punctuation / keyword itself
    text: str
    start: int
    end: int


@dataclass(frozen=True)
class Node:
    """A MoonLight expression: ``kind`` as in the grammar's labels, ``args`` its parts."""

    kind: str
    args: tuple = ()
    span: Span = field(default=Span(0, 0, 0, 0))
    text: str = ""  # the operator, name or literal as written


@dataclass(frozen=True)
class Interval:
    lo: Node
    hi: Node
    span: Span


@dataclass(frozen=True)
class VarDecl:
    type: str  # int, real, bool or an enum type's name
    name: str
    span: Span


@dataclass(frozen=True)
class Script:
    """A parsed script: declarations in their grammar order, formulas in file order."""

    source: Source
    types: tuple[tuple[str, tuple[str, ...], Span], ...]
    constants: tuple[tuple[str, Node, Span], ...]
    signals: tuple[VarDecl, ...]
    edges: tuple[VarDecl, ...]
    domain: str
    formulas: tuple[tuple[str, tuple[VarDecl, ...], Node, Span, bool], ...]  # name, parameters, body, span, default
    #: ``/* strelc attribute role: a, b */``: the attribute ``role`` passed as signals role_a, role_b (+-1)
    attributes: dict[str, tuple[tuple[str, ...], Span]] = field(default_factory=dict)
    #: ``/* strelc attribute role: a = 1, b = 2 */``: the attribute ``role`` passed as one integer-coded
    #: signal ``role`` (code -> label), and where each comment is
    codes: dict[str, dict[float, str]] = field(default_factory=dict)
    code_spans: dict[str, Span] = field(default_factory=dict)


KEYWORDS = frozenset("""const formula default int real bool type minmax boolean domain signal space edges until since
reach escape eventually globally once historically somewhere everywhere next inf true false atan2 hypot max min pow
abs acos asin atan cbrt ceil cos cosh exp expm1 floor log log10 log1p signum sin sinh sqrt tan""".split())
UNARY_FUNCTIONS = frozenset("abs acos asin atan cbrt ceil cos cosh exp expm1 floor log log10 log1p signum sin sinh "
                            "sqrt tan".split())
BINARY_FUNCTIONS = frozenset(("atan2", "hypot", "max", "min", "pow"))
_PUNCT = ("->", "<=", "=<", "==", ">=", "=>", "(", ")", "[", "]", "{", "}", ",", ";", "=", "?", ":", "|", "&", "!",
          "<", ">", "+", "-", "%", "*", "/")
_TOKEN = re.compile(r"(?P<ws>[ \t\r\n\f]+)|(?P<comment>/\*.*?\*/)|(?P<real>(\d*\.\d+|\d+\.)([eE]-?\d+)?)"
                    r"|(?P<int>\d+)|(?P<id>[A-Za-z_][A-Za-z0-9_]*)|(?P<punct>"
                    + "|".join(re.escape(p) for p in _PUNCT) + ")", re.S)

#: Binary operators and their precedence (higher binds tighter; the grammar's order).
BINARY: dict[str, int] = {"->": 27, "|": 26, "&": 25, "until": 24, "since": 23, "reach": 22,
                          "<": 13, "<=": 13, "=<": 13, "==": 13, ">=": 13, "=>": 13, ">": 13,
                          "+": 12, "-": 12, "%": 12, "*": 11, "/": 11}
#: Prefix operators and the precedence their operand is read at.
PREFIX: dict[str, int] = {"escape": 21, "eventually": 20, "globally": 19, "once": 18, "historically": 17,
                          "somewhere": 16, "everywhere": 15, "next": 14, "!": 10, "+": 3, "-": 3}
_HINT = re.compile(r"/\*\s*strelc attribute\s+([A-Za-z_]\w*)\s*:\s*(.*?)\s*\*/", re.S)
_LABEL = re.compile(r"^[A-Za-z_]\w*$")
_TEMPORAL = ("eventually", "globally", "once", "historically")
_SPATIAL = ("escape", "somewhere", "everywhere", "next")


def tokenize(source: Source) -> list[Tok]:
    """The tokens of a script; where the text stops being MoonLight's, a ``bad`` token whose text is the
    message (the parser reports it when it gets there, so an earlier mistake is reported first)."""
    text, out, pos = source.text, [], 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None or text.startswith(("//", "#["), pos):
            if text.startswith("/*", pos):
                why = "unterminated comment"
            elif text.startswith("//", pos):
                why = "'//' starts no comment in a MoonLight script (MoonLight 0.3.1 stops here too); write /* ... */"
            elif text.startswith("#[", pos):
                why = ("'#[ ... ]#' is the atom syntax of older MoonLight versions (MoonLight 0.3.1 rejects it too); "
                       "write the comparison in parentheses")
            else:
                why = f"unexpected character '{text[pos]}'"
            out.append(Tok("bad", why, pos, pos + (1 if why.startswith("unexpected") else 2)))
            return out
        kind = m.lastgroup
        if kind not in ("ws", "comment"):
            word = m.group()
            k = word if (kind == "punct" or (kind == "id" and word in KEYWORDS)) else kind
            out.append(Tok(k, word, m.start(), m.end()))  # type: ignore[arg-type]
        pos = m.end()
    out.append(Tok("end", "", len(text), len(text)))
    return out


def span_of(source: Source, start: int, end: int) -> Span:
    def lc(off: int) -> tuple[int, int]:
        line = source.text.count("\n", 0, off) + 1
        return line, off - (source.text.rfind("\n", 0, off) + 1) + 1

    (l1, c1), (l2, c2) = lc(start), lc(max(end, start))
    return Span(l1, c1, l2, c2, start, end)


def _error(source: Source, start: int, end: int, message: str) -> StrelSyntaxError:
    return error_from(source, span_of(source, start, max(end, start + 1)), message, StrelSyntaxError)  # type: ignore[return-value]


class _Parser:
    def __init__(self, source: Source) -> None:
        self.source = source
        self.toks = tokenize(source)
        self.i = 0

    # -- tokens ------------------------------------------------------------------------
    @property
    def tok(self) -> Tok:
        t = self.toks[self.i]
        if t.kind == "bad":
            raise _error(self.source, t.start, t.end, t.text)
        return t

    def peek(self, k: int = 1) -> Tok:
        return self.toks[min(self.i + k, len(self.toks) - 1)]  # a bad token is reported when it is taken

    def take(self) -> Tok:
        t = self.tok
        self.i += 1
        return t

    def expect(self, kind: str, what: str | None = None) -> Tok:
        if self.tok.kind != kind:
            got = "the end of the file" if self.tok.kind == "end" else f"'{self.tok.text}'"
            raise self.error(self.tok, f"expected {what or repr(kind)}, found {got}")
        return self.take()

    def error(self, tok: Tok, message: str) -> StrelSyntaxError:
        return _error(self.source, tok.start, tok.end, message)

    def span(self, start: int) -> Span:
        return span_of(self.source, start, self.toks[self.i - 1].end)

    # -- the script ---------------------------------------------------------------------
    def script(self) -> Script:
        types, consts, edges, formulas = [], [], [], []
        while self.tok.kind == "type":
            t0 = self.take()
            name = self.expect("id", "a type name").text
            self.expect("=")
            elems = [self.expect("id", "a type element").text]
            while self.tok.kind == "|":
                self.take()
                elems.append(self.expect("id", "a type element").text)
            self.expect(";")
            types.append((name, tuple(elems), self.span(t0.start)))
        while self.tok.kind == "const":
            t0 = self.take()
            name = self.expect("id", "a constant name").text
            self.expect("=")
            value = self.expression()
            self.expect(";")
            consts.append((name, value, self.span(t0.start)))
        if self.tok.text == "monitor":
            raise self.error(self.tok, "'monitor NAME { ... }' blocks are the syntax of older MoonLight versions "
                             "(MoonLight 0.3.1 rejects them too); a script declares its signals, space, domain and "
                             "formulas at the top level")
        self.expect("signal", "'signal' (a script declares its signals after its types and constants)")
        signals = self.variables()
        if self.tok.kind == "space":
            self.take()
            self.expect("{")
            self.expect("edges", "'edges'")
            edges = self.variables()
            self.expect("}")
        self.expect("domain", "'domain'")
        domain = self.take()
        if domain.kind not in ("minmax", "boolean"):
            raise self.error(domain, "expected 'minmax' or 'boolean' after 'domain'")
        self.expect(";")
        while self.tok.kind != "end":
            t0 = self.tok
            default = self.tok.kind == "default"
            if default:
                self.take()
            self.expect("formula", "'formula'")
            name = self.expect("id", "a formula name").text
            params = []
            if self.tok.kind == "(":
                self.take()
                params.append(self.var(None))
                while self.tok.kind == ",":
                    self.take()
                    params.append(self.var(None))
                self.expect(")")
            self.expect("=")
            body = self.expression()
            self.expect(";", "';' after the formula")
            formulas.append((name, tuple(params), body, self.span(t0.start), default))
        if not formulas:
            raise self.error(self.tok, "a MoonLight script needs at least one formula")
        labels, codes, spans = self.attribute_hints()
        return Script(self.source, tuple(types), tuple(consts), tuple(signals), tuple(edges), domain.text,
                      tuple(formulas), labels, codes, spans)

    def attribute_hints(self) -> tuple[dict[str, tuple[tuple[str, ...], Span]], dict[str, dict[float, str]],
                                       dict[str, Span]]:
        """The ``/* strelc attribute role: a, b */`` comments (an attribute passed as +-1 signals role_a,
        role_b) and the ``/* strelc attribute role: a = 1, b = 2 */`` ones (one integer-coded signal)."""
        out: dict[str, tuple[tuple[str, ...], Span]] = {}
        codes: dict[str, dict[float, str]] = {}
        spans: dict[str, Span] = {}
        for m in _HINT.finditer(self.source.text):
            items = [x.strip() for x in m.group(2).split(",")]
            span = span_of(self.source, m.start(), m.end())
            if m.group(1) in out or m.group(1) in codes:
                raise _error(self.source, m.start(), m.end(), f"attribute '{m.group(1)}' has two strelc comments")
            if all("=" in x for x in items):
                pairs = [tuple(y.strip() for y in x.split("=", 1)) for x in items]
                try:
                    coded = {float(c): lab for lab, c in pairs if _LABEL.match(lab) and float(c).is_integer()}
                except ValueError:
                    coded = {}
                if len(coded) != len(pairs) or len({lab for lab, _ in pairs}) != len(pairs):
                    raise _error(self.source, m.start(), m.end(), "expected 'strelc attribute NAME: label = code, "
                                 "...' (distinct labels, distinct whole-number codes) in this comment")
                codes[m.group(1)], spans[m.group(1)] = coded, span
                continue
            labels = tuple(items)
            if not all(_LABEL.match(x) for x in labels) or len(set(labels)) != len(labels):
                raise _error(self.source, m.start(), m.end(), "expected 'strelc attribute NAME: label, label, ...' "
                             "(distinct names) or 'strelc attribute NAME: label = code, ...' in this comment")
            out[m.group(1)] = (labels, span)
        return out, codes, spans

    def variables(self) -> list[VarDecl]:
        """``{ type name; ... }`` (at least one)."""
        self.expect("{")
        out = [self.var(";")]
        while self.tok.kind != "}":
            out.append(self.var(";"))
        self.take()
        return out

    def var(self, end: str | None) -> VarDecl:
        t = self.tok
        if t.kind not in ("int", "real", "bool", "id"):
            raise self.error(t, "expected a type (int, real, bool or a declared type)")
        self.take()
        name = self.expect("id", "a variable name")
        if end is not None:
            self.expect(end)
        return VarDecl(t.text, name.text, span_of(self.source, t.start, name.end))

    # -- expressions, by precedence climbing (ANTLR's reading of the left-recursive rule) ----
    def expression(self, prec: int = 0) -> Node:
        start = self.tok.start
        left = self.primary()
        while True:
            op = self.tok
            q = BINARY.get(op.kind)
            if q is None or q < prec:
                return left
            self.take()
            if op.kind in ("until", "since"):
                iv = self.interval() if self.tok.kind == "[" else None
                right = self.expression(q + 1)
                left = Node(op.kind, (iv, left, right), self.span(start), op.text)
            elif op.kind == "reach":
                dist = self.distance(required_interval=True)
                iv = self.interval()
                right = self.expression(q + 1)
                left = Node("reach", (dist, iv, left, right), self.span(start), op.text)
            else:
                right = self.expression(q + 1)
                left = Node("rel" if q == 13 else "bin", (left, right), self.span(start), op.text)

    def distance(self, required_interval: bool) -> Node | None:
        """An optional ``(expression)`` before an interval: MoonLight's distance function."""
        if self.tok.kind != "(":
            return None
        if not required_interval and not self._paren_then_interval():
            return None
        self.take()
        d = self.expression()
        self.expect(")")
        return d

    def _paren_then_interval(self) -> bool:
        depth, j = 0, self.i
        while self.toks[j].kind not in ("end", "bad"):
            k = self.toks[j].kind
            depth += k in ("(", "{", "[")
            depth -= k in (")", "}", "]")
            if depth == 0:
                return j + 1 < len(self.toks) and self.toks[j + 1].kind == "["
            j += 1
        return False

    def interval(self) -> Interval:
        t0 = self.expect("[", "an interval '[a, b]'")
        lo = self.expression()
        self.expect(",")
        hi = self.expression()
        self.expect("]")
        return Interval(lo, hi, self.span(t0.start))

    def primary(self) -> Node:
        t = self.tok
        k = t.kind
        if k in ("(", "{"):
            self.take()
            inner = self.expression()
            if k == "(" and self.tok.kind == "?":
                raise self.error(self.tok, "MoonLight's conditional '(c ? a : b)' has no strelc form")
            self.expect(")" if k == "(" else "}")
            return Node("group", (inner,), self.span(t.start))
        if k in PREFIX:
            self.take()
            if k in _TEMPORAL:
                iv = self.interval() if self.tok.kind == "[" else None
                arg = self.expression(PREFIX[k])
                return Node(k, (iv, arg), self.span(t.start), t.text)
            if k in _SPATIAL:
                dist = self.distance(required_interval=k in ("escape", "next"))
                iv = self.interval() if self.tok.kind == "[" or k in ("escape", "next") else None
                arg = self.expression(PREFIX[k])
                return Node(k, (dist, iv, arg), self.span(t.start), t.text)
            arg = self.expression(PREFIX[k])
            return Node("not" if k == "!" else "sign", (arg,), self.span(t.start), t.text)
        if k == "id":
            self.take()
            if self.tok.kind == "(":
                self.take()
                args = [] if self.tok.kind == ")" else [self.expression()]
                while self.tok.kind == ",":
                    self.take()
                    args.append(self.expression())
                self.expect(")")
                return Node("call", tuple(args), self.span(t.start), t.text)
            return Node("ref", (), self.span(t.start), t.text)
        if k in ("int", "real", "inf", "true", "false"):
            self.take()
            return Node(k, (), self.span(t.start), t.text)
        if k in UNARY_FUNCTIONS or k in BINARY_FUNCTIONS:
            self.take()
            self.expect("(")
            args = [self.expression()]
            if k in BINARY_FUNCTIONS:
                self.expect(",")
                args.append(self.expression())
            self.expect(")")
            return Node("fn", tuple(args), self.span(t.start), t.text)
        got = "the end of the file" if k == "end" else f"'{t.text}'"
        raise self.error(t, f"expected an expression, found {got}")


def parse_script(text: str, name: str = "<string>") -> Script:
    """Parse MoonLight script text (raises StrelSyntaxError at the .mls line and column)."""
    return _Parser(Source(name, text)).script()
