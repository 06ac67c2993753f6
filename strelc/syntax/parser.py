"""STREL text -> :class:`strelc.syntax.ast.Program`.

The grammar (``strelc.grammar/strel.lark``) has one expression ladder for terms and
formulas; the transformer below sorts each result into a term or a formula and reports
misuse (``(a & b) + 1``) as a syntax error at the offending span.  Lark's exceptions are
translated into one :class:`StrelSyntaxError` whose message names what was expected in
words (``expected ';' after the spec``), never Lark's token names.
"""

from __future__ import annotations

import io
import re
from functools import lru_cache
from importlib import resources
from typing import Any

import lark
from lark import Lark, Token, Transformer, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken, VisitError

from strelc.diagnostics import Diagnostic, StrelSyntaxError, render_all
from strelc.source import Source, Span
from strelc.suggest import did_you_mean, nearest
from strelc.syntax import ast

__all__ = ["FUNCTIONS", "KEYWORDS", "parse", "parse_formula", "parse_term"]

#: Functions of terms: name -> (fewest, most arguments; None: any number).
FUNCTIONS: dict[str, tuple[int, int | None]] = {"abs": (1, 1), "sqrt": (1, 1), "min": (2, None), "max": (2, None),
                                                "exp": (1, 1), "log": (1, 1), "pow": (2, 2), "sin": (1, 1),
                                                "cos": (1, 1)}

#: Words the grammar reserves; they cannot name a signal, label, constant, ``let`` or spec.
KEYWORDS: frozenset[str] = frozenset(
    "signal attribute edge const let spec true false not and or implies iff F G O H U S eventually always once"
    " historically until since reach escape somewhere everywhere surround in".split()
)

TERM_NODES = (ast.Num, ast.Name, ast.Neg, ast.BinOp, ast.Call)


@lru_cache(maxsize=1)
def _lark() -> Lark:
    """The LALR parser, built once from the grammar shipped in the package (its tables kept in the
    compile cache: building them is most of a first parse)."""
    from strelc import cache

    text = resources.files("strelc.grammar").joinpath("strel.lark").read_text(encoding="utf-8")
    options: dict[str, Any] = {"parser": "lalr", "lexer": "basic", "propagate_positions": True,
                               "maybe_placeholders": False, "start": ["start", "expr"]}
    key = cache.digest("lark", text, sorted(options.items()), lark.__version__)
    blob = None if key is None else cache.load("lark", key)
    if blob is not None and key is not None:
        try:
            return Lark.load(io.BytesIO(blob))
        except Exception as e:  # a damaged entry: build afresh
            cache.bad_entry("lark", key, e)
    parser = Lark(text, **options)
    if key is not None and cache.directory() is not None:
        buf = io.BytesIO()
        parser.save(buf)
        cache.store("lark", key, buf.getvalue())
    return parser


def _span(meta: Any) -> Span:
    if getattr(meta, "empty", True):
        return ast.NOSPAN
    return Span(meta.line, meta.column, meta.end_line, meta.end_column, meta.start_pos, meta.end_pos)


def _tspan(tok: Token) -> Span:
    return Span(tok.line or 0, tok.column or 0, tok.end_line or 0, tok.end_column or 0, tok.start_pos or 0,
                tok.end_pos or 0)


def _untimed(meta: Any) -> ast.Interval:
    """The interval of an operator written without one (``F phi``, ``phi U psi``): [0, inf]."""
    return ast.Interval(0, "inf", span=_span(meta))


class _SoftError(Exception):
    """A grammatical mistake found while building the AST (reported with the others)."""


@v_args(meta=True)
class _Build(Transformer):  # type: ignore[type-arg]
    """Lark tree -> AST.  One method per grammar alias."""

    def __init__(self, source: Source, let_names: frozenset[str]) -> None:
        super().__init__()
        self.source = source
        self.let_names = let_names
        self.errors: list[Diagnostic] = []

    # -- helpers -----------------------------------------------------------------
    def _err(self, span: Span, message: str) -> None:
        self.errors.append(Diagnostic(message, span, source=self.source))

    def formula(self, node: Any) -> ast.Formula:
        """Coerce an expression result to a formula (a bare name is a label or a ``let``)."""
        if isinstance(node, ast.Name):
            if node.name in self.let_names:
                return ast.Ref(node.name, span=node.span)
            return ast.AttrTest(None, node.name, span=node.span)
        if isinstance(node, TERM_NODES):
            self._err(node.span, "expected a formula here, found an arithmetic term (compare it, e.g. 'x > 0')")
            return ast.BoolConst(True, span=node.span)
        return node  # type: ignore[no-any-return]

    def term(self, node: Any) -> ast.Term:
        """Coerce an expression result to an arithmetic term."""
        if isinstance(node, TERM_NODES):
            return node  # type: ignore[return-value]
        self._err(node.span, "expected a number, a signal or a constant here, found a formula")
        return ast.Num(0.0, span=node.span)

    def _decl_name(self, tok: Token) -> str:
        name = str(tok)
        if name in KEYWORDS:
            self._err(_tspan(tok), f"'{name}' is a reserved word and cannot be declared")
        return name

    # -- declarations ------------------------------------------------------------
    def start(self, meta: Any, ch: list[Any]) -> ast.Program:
        return ast.Program(tuple(ch), span=_span(meta))

    def name_list(self, meta: Any, ch: list[Token]) -> tuple[str, ...]:
        return tuple(self._decl_name(t) for t in ch)

    def signal_decl(self, meta: Any, ch: list[Any]) -> ast.SignalDecl:
        return ast.SignalDecl(ch[0], span=_span(meta))

    def attribute_decl(self, meta: Any, ch: list[Any]) -> ast.AttributeDecl:
        return ast.AttributeDecl(self._decl_name(ch[0]), ch[1], span=_span(meta))

    def edge_decl(self, meta: Any, ch: list[Any]) -> ast.EdgeDecl:
        return ast.EdgeDecl(ch[0], span=_span(meta))

    def const_decl(self, meta: Any, ch: list[Any]) -> ast.ConstDecl:
        return ast.ConstDecl(self._decl_name(ch[0]), self.term(ch[1]), span=_span(meta))

    def params(self, meta: Any, ch: list[Token]) -> tuple[str, ...]:
        return tuple(self._decl_name(t) for t in ch)

    def let_decl(self, meta: Any, ch: list[Any]) -> ast.LetDecl:
        params = ch[1] if len(ch) == 3 else ()
        return ast.LetDecl(self._decl_name(ch[0]), self.formula(ch[-1]), params, span=_span(meta))

    def spec_decl(self, meta: Any, ch: list[Any]) -> ast.SpecDecl:
        params = ch[1] if len(ch) == 3 else ()
        return ast.SpecDecl(self._decl_name(ch[0]), self.formula(ch[-1]), params, span=_span(meta))

    # -- boolean -----------------------------------------------------------------
    def _bin(self, cls: type, meta: Any, ch: list[Any]) -> Any:
        return cls(self.formula(ch[0]), self.formula(ch[1]), span=_span(meta))

    def iff(self, meta: Any, ch: list[Any]) -> ast.Iff:
        return self._bin(ast.Iff, meta, ch)  # type: ignore[no-any-return]

    def implies(self, meta: Any, ch: list[Any]) -> ast.Implies:
        return self._bin(ast.Implies, meta, ch)  # type: ignore[no-any-return]

    def or_(self, meta: Any, ch: list[Any]) -> ast.Or:
        return self._bin(ast.Or, meta, ch)  # type: ignore[no-any-return]

    def and_(self, meta: Any, ch: list[Any]) -> ast.And:
        return self._bin(ast.And, meta, ch)  # type: ignore[no-any-return]

    def not_(self, meta: Any, ch: list[Any]) -> ast.Not:
        return ast.Not(self.formula(ch[0]), span=_span(meta))

    def true(self, meta: Any, ch: list[Any]) -> ast.BoolConst:
        return ast.BoolConst(True, span=_span(meta))

    def false(self, meta: Any, ch: list[Any]) -> ast.BoolConst:
        return ast.BoolConst(False, span=_span(meta))

    # -- temporal ----------------------------------------------------------------
    def step(self, meta: Any, ch: list[Token]) -> int | float:
        """A whole number of steps, or a real interval end (time units, for a trace with times)."""
        text = str(ch[-1])
        value = int(text) if text.isdigit() else float(text)
        return -value if len(ch) == 2 else value

    def step_name(self, meta: Any, ch: list[Token]) -> str:
        return str(ch[0])

    def interval(self, meta: Any, ch: list[int]) -> ast.Interval:
        return ast.Interval(ch[0], ch[1], span=_span(meta))

    def _temporal(self, op: str, meta: Any, ch: list[Any]) -> ast.Temporal:
        iv = ch[0] if len(ch) == 2 else _untimed(meta)
        return ast.Temporal(op, iv, self.formula(ch[-1]), span=_span(meta))  # type: ignore[arg-type]

    def _binary_temporal(self, op: str, meta: Any, ch: list[Any]) -> ast.TemporalBinary:
        iv = ch[1] if len(ch) == 3 else _untimed(meta)
        return ast.TemporalBinary(op, iv, self.formula(ch[0]), self.formula(ch[-1]), span=_span(meta))  # type: ignore[arg-type]

    def eventually(self, meta: Any, ch: list[Any]) -> ast.Temporal:
        return self._temporal("F", meta, ch)

    def always(self, meta: Any, ch: list[Any]) -> ast.Temporal:
        return self._temporal("G", meta, ch)

    def once(self, meta: Any, ch: list[Any]) -> ast.Temporal:
        return self._temporal("O", meta, ch)

    def historically(self, meta: Any, ch: list[Any]) -> ast.Temporal:
        return self._temporal("H", meta, ch)

    def until(self, meta: Any, ch: list[Any]) -> ast.TemporalBinary:
        return self._binary_temporal("U", meta, ch)

    def since(self, meta: Any, ch: list[Any]) -> ast.TemporalBinary:
        return self._binary_temporal("S", meta, ch)

    # -- spatial -----------------------------------------------------------------
    def bound(self, meta: Any, ch: list[Any]) -> ast.DistBound:
        func, op, hi = ch
        if op in ("==", "!="):
            self._err(_tspan(op), f"a distance bound uses <=, <, >, >= or 'in', not '{op}'")
            op = "<="
        return ast.DistBound(str(func), str(op), self.term(hi), span=_span(meta))  # type: ignore[arg-type]

    def bound_in(self, meta: Any, ch: list[Any]) -> ast.DistBound:
        func, lo, hi = ch
        return ast.DistBound(str(func), "in", self.term(hi), self.term(lo), span=_span(meta))

    def reach(self, meta: Any, ch: list[Any]) -> ast.Reach:
        return ast.Reach(ch[1], self.formula(ch[0]), self.formula(ch[2]), span=_span(meta))

    def surround(self, meta: Any, ch: list[Any]) -> ast.Surround:
        return ast.Surround(ch[1], self.formula(ch[0]), self.formula(ch[2]), span=_span(meta))

    def escape(self, meta: Any, ch: list[Any]) -> ast.Escape:
        return ast.Escape(ch[0], self.formula(ch[1]), span=_span(meta))

    def somewhere(self, meta: Any, ch: list[Any]) -> ast.Spatial:
        return ast.Spatial("somewhere", ch[0], self.formula(ch[1]), span=_span(meta))

    def everywhere(self, meta: Any, ch: list[Any]) -> ast.Spatial:
        return ast.Spatial("everywhere", ch[0], self.formula(ch[1]), span=_span(meta))

    # -- atoms and terms ---------------------------------------------------------
    def compare(self, meta: Any, ch: list[Any]) -> ast.Formula:
        left, op, right = ch
        span = _span(meta)
        if op in ("==", "!=") and isinstance(left, ast.Name) and isinstance(right, ast.Name):
            # 'role == router' or 'x == y': the checker knows which (AttrTest falls back to terms)
            test = ast.AttrTest(left.name, right.name, span=span)
            return test if op == "==" else ast.Not(test, span=span)
        return ast.Compare(str(op), self.term(left), self.term(right), span=span)  # type: ignore[arg-type]

    def bin_op(self, meta: Any, ch: list[Any]) -> ast.BinOp:
        return ast.BinOp(str(ch[1]), self.term(ch[0]), self.term(ch[2]), span=_span(meta))  # type: ignore[arg-type]

    def neg(self, meta: Any, ch: list[Any]) -> ast.Neg:
        return ast.Neg(self.term(ch[1]), span=_span(meta))

    def num(self, meta: Any, ch: list[Token]) -> ast.Num:
        return ast.Num(float(ch[0]), span=_span(meta))

    def name(self, meta: Any, ch: list[Token]) -> ast.Name:
        return ast.Name(str(ch[0]), span=_span(meta))

    def call(self, meta: Any, ch: list[Any]) -> ast.Call | ast.Ref:
        func, args = str(ch[0]), tuple(self.term(a) for a in ch[1:])
        span = _span(meta)
        if func in self.let_names:  # a parametric let: near(0.3)
            return ast.Ref(func, args, span=span)
        if func not in FUNCTIONS:
            hint = did_you_mean(func, FUNCTIONS)
            self._err(_tspan(ch[0]), f"unknown function '{func}'{hint} (known: {', '.join(FUNCTIONS)})")
            return ast.Call("abs", args[:1], span=span)
        lo, hi = FUNCTIONS[func]
        if len(args) < lo or (hi is not None and len(args) > hi):
            want = f"exactly {lo} argument{'s' if lo > 1 else ''}" if hi == lo else f"at least {lo} arguments"
            self._err(_tspan(ch[0]), f"{func}() takes {want}, got {len(args)}")
        return ast.Call(func, args, span=span)  # type: ignore[arg-type]


# ------------------------------------------------------------------------- errors

_DECL_WORDS = {
    "signal": "signal declaration",
    "attribute": "attribute declaration",
    "edge": "edge declaration",
    "const": "constant",
    "let": "let definition",
    "spec": "spec",
}
_SPATIAL_KW = {"reach", "escape", "somewhere", "everywhere", "surround"}
_BINARY_KW = {"U", "S", "until", "since", "reach", "surround"}
_EXAMPLE = {"U": "[0, 5]", "S": "[0, 5]", "until": "[0, 5]", "since": "[0, 5]", "reach": "[hops <= 2]",
            "surround": "[hops <= 2]"}
_WORDS = {
    "NAME": "a name",
    "NUMBER": "a number",
    "CMP": "a comparison (<, <=, >, >=, ==)",
    "$END": "end of file",
}
_EXPR_START = {"NAME", "NUMBER", "LPAR"}
#: Operators written with a bracket after them, and the word operators, for "did you mean".
_BRACKET_OPS = ("F", "G", "O", "H", "U", "S", "eventually", "always", "once", "historically", "until", "since",
                "reach", "escape", "somewhere", "everywhere", "surround")
_BINARY_WORDS = ("and", "or", "implies", "iff", "until", "since", "reach", "surround")
_PREFIX_WORDS = ("not", "eventually", "always", "once", "historically", "escape", "somewhere", "everywhere")
#: Near-misses of symbolic operators: what was typed -> what was meant.
_SYMBOL_FIXES = {"=<": "'<='", "=>": "'>=' (or '->' for an implication)", "<>": "'!='", "&&": "'&'", "||": "'|'",
                 "=": "'==' (an attribute test, e.g. 'role == router')"}
_SYMBOL_WORD = {"=": "unexpected '='"}
_IDENT_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_TOKEN_RE = re.compile(r"#[^\n]*|\s+|<->|->|<=|>=|==|!=|[A-Za-z_][A-Za-z0-9_]*|(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?|.")


def _describe_terminal(name: str) -> str:
    if name in _WORDS:
        return _WORDS[name]
    for t in _lark().terminals:
        if t.name == name and isinstance(t.pattern, lark.lexer.PatternStr):
            return f"'{t.pattern.value}'"
    return name.lower()


def _tokens_before(text: str, pos: int) -> list[tuple[str, int]]:
    """(text, offset) of the tokens before ``pos``, comments and blanks skipped."""
    out = []
    for m in _TOKEN_RE.finditer(text, 0, pos):
        s = m.group(0)
        if not s.isspace() and not s.startswith("#"):
            out.append((s, m.start()))
    return out


def _position(text: str, offset: int) -> tuple[int, int]:
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


def _point(text: str, offset: int, width: int = 1) -> Span:
    line, col = _position(text, offset)
    return Span(line, col, line, col + width, offset, offset + width)


def _syntax_message(text: str, err: UnexpectedInput) -> tuple[str, Span]:
    """A message in the user's words, and where to point, for a Lark exception."""
    if isinstance(err, UnexpectedCharacters):
        at = err.pos_in_stream or 0
        ch = text[at] if at < len(text) else ""
        return f"unexpected character '{ch}'", _point(text, at)
    if isinstance(err, UnexpectedToken):
        tok = err.token
        at_end = tok.type == "$END"
        pos = len(text) if at_end else tok.start_pos or 0
        expected = set(err.expected)
    elif isinstance(err, UnexpectedEOF):
        at_end, pos, expected = True, len(text), set(err.expected)
        tok = None
    else:  # pragma: no cover - lark raises only the kinds above
        return str(err), _point(text, 0)
    before = _tokens_before(text, pos)
    prev = before[-1] if before else None
    found = "end of file" if at_end or tok is None else f"'{tok}'"
    here = _point(text, pos, 1 if at_end or tok is None else max(1, len(str(tok))))
    after_prev = _point(text, prev[1] + len(prev[0])) if prev else here
    decl = None
    for s, _ in reversed(before):  # the keyword of the declaration being parsed, if any
        if s == ";":
            break
        if s in _DECL_WORDS:
            decl = _DECL_WORDS[s]
            break

    if prev and prev[0] in _SPATIAL_KW and "LSQB" in expected:
        return f"'{prev[0]}' needs a distance bound, e.g. '{prev[0]}[hops <= 2]'", after_prev
    near = _near_miss(text, tok, prev, expected)
    if near is not None:
        return near
    if tok is not None and str(tok) in KEYWORDS and expected == {"NAME"}:
        return f"'{tok}' is a reserved word and cannot be used as a name", here
    if tok is not None and tok.type == "CMP" and "CMP" not in expected:
        return "comparisons do not chain; join them with '&' (e.g. 'a < b & b < c')", here
    if tok is not None and str(tok) in _BINARY_KW and _EXPR_START <= expected:
        return f"'{tok}' needs a formula on its left, e.g. 'a {tok}{_EXAMPLE[str(tok)]} b'", here
    if tok is not None and tok.type == "RPAR" and "RPAR" not in expected:
        return "unexpected ')' without a matching '('", here
    if expected and "NUMBER" in expected and expected <= {"MINUS", "NUMBER", "NAME"}:
        return f"expected an interval end (a number, a constant or inf), found {found}", here
    if "SEMICOLON" in expected and decl is not None:
        return f"expected ';' after the {decl}", after_prev
    if (expected <= {"RPAR", "COMMA"} and "RPAR" in expected) or ("RPAR" in expected and not _EXPR_START & expected):
        return f"expected ')' before {found}", here
    if _EXPR_START <= expected:
        what = "a formula or term"
        if prev is not None:
            return f"expected {what} after '{prev[0]}', found {found}", here
        return f"expected {what}, found {found}", here
    if decl is None and "SPEC" in expected:
        hint = did_you_mean(str(tok), _DECL_WORDS) if tok is not None and tok.type == "NAME" else ""
        return f"expected a declaration (signal, attribute, edge, const, let or spec), found {found}{hint}", here
    if tok is not None and tok.type == "RPAR":
        return "unexpected ')'", here
    words = sorted({_describe_terminal(e) for e in expected})
    if len(words) > 6 or not words:
        return f"unexpected {found}", here
    listed = ", ".join(words[:-1]) + (" or " if len(words) > 1 else "") + words[-1]
    where = f" after '{prev[0]}'" if prev else ""
    return f"expected {listed}{where}, found {found}", here


def _is_word(s: str) -> bool:
    return bool(_IDENT_RE.match(s)) and s not in KEYWORDS


def _near_miss(text: str, tok: Token | None, prev: tuple[str, int] | None,
               expected: set[str]) -> tuple[str, Span] | None:
    """A misspelt operator ("unknown operator 'reahc'; did you mean 'reach'?"), or None.

    Three shapes are recognised: a word before ``[`` that is no operator (``g[0, 5]``,
    ``a reahc[hops <= 1] b``), a stray word where an operator must follow an operand
    (``a adn b``, ``x > 0 y > 0``, ``evently x > 0``), and a symbol near-miss (``=<``, ``&&``, ``=``).
    """
    if tok is None or tok.type == "$END":
        return None
    word, start = str(tok), tok.start_pos or 0
    after = text[tok.end_pos or start:].lstrip()[:1]
    operand_done = "AMPERSAND" in expected  # the parser has a whole operand and wants an operator
    if tok.type == "LSQB" and operand_done and prev is not None and _is_word(prev[0]):
        return _unknown_operator(text, prev[0], prev[1], _BRACKET_OPS)
    if tok.type == "NAME" and operand_done and after == "[":
        return _unknown_operator(text, word, start, _BRACKET_OPS)
    if tok.type == "NAME" and operand_done:
        if nearest(word, _BINARY_WORDS) is not None:
            return _unknown_operator(text, word, start, _BINARY_WORDS)
        if prev is not None and _is_word(prev[0]) and nearest(prev[0], _PREFIX_WORDS) is not None:
            return _unknown_operator(text, prev[0], prev[1], _PREFIX_WORDS)
        return (f"expected an operator or ';' before '{word}': two operands side by side "
                "(join them with e.g. '&' or '|')", _point(text, start, len(word)))
    glued = text[start:start + 2]
    if prev is not None and prev[1] + len(prev[0]) == start and prev[0] + word in _SYMBOL_FIXES:
        glued, start = prev[0] + word, prev[1]
    elif tok.type != "EQUAL" or glued not in _SYMBOL_FIXES:
        glued = word
    if glued in _SYMBOL_FIXES and (glued != "=" or operand_done):
        what = _SYMBOL_WORD.get(glued, f"unknown operator '{glued}'")
        return f"{what}; did you mean {_SYMBOL_FIXES[glued]}?", _point(text, start, len(glued))
    return None


def _unknown_operator(text: str, word: str, start: int, candidates: tuple[str, ...]) -> tuple[str, Span]:
    hint = did_you_mean(word, candidates)
    if not hint:
        hint = f" (operators written with '[...]': {', '.join(_BRACKET_OPS[:6])}, reach, escape, ...)"
    return f"unknown operator '{word}'{hint}", _point(text, start, len(word))


#: Syntax errors one file reports at most (each further one costs a parse of the file).
MAX_SYNTAX_ERRORS = 20


def _recovering_parse(text: str, source: Source) -> tuple[Any, list[Diagnostic], list[str]]:
    """Parse a whole file; after a syntax error, blank the declaration it is in (up to its ';',
    newlines kept so every position stays) and parse again, so the later declarations are read
    and their mistakes reported too.  The tree (None if nothing after the last error could be
    saved), the syntax diagnostics and the blanked texts."""
    diags: list[Diagnostic] = []
    skipped: list[str] = []
    current = text
    while True:
        try:
            return _lark().parse(current, start="start"), diags, skipped
        except UnexpectedInput as e:
            message, span = _syntax_message(current, e)
            diags.append(Diagnostic(message, span, source=source))
            cut = _blank_declaration(current, span.start)
            if cut is None or len(diags) >= MAX_SYNTAX_ERRORS:
                return None, diags, skipped
            current, gone = cut
            skipped.append(gone)


def _blank_declaration(text: str, pos: int) -> tuple[str, str] | None:
    """``text`` with the declaration holding offset ``pos`` (from after the ';' before it through the
    next ';') replaced by blanks, and the text removed; None when no ';' follows ``pos``."""
    semis = [m.start() for m in _TOKEN_RE.finditer(text) if m.group(0) == ";"]
    after = next((i for i in semis if i >= pos), None)
    if after is None:
        return None
    lo, hi = max((i for i in semis if i < pos), default=-1) + 1, after + 1
    gone = text[lo:hi]
    return text[:lo] + "".join(c if c == "\n" else " " for c in gone) + text[hi:], gone


def _build(text: str, name: str, start: str, lets: frozenset[str] | None) -> Any:
    source = Source(name, text)
    syntax: list[Diagnostic] = []
    skipped: list[str] = []
    if start == "start":
        tree, syntax, skipped = _recovering_parse(text, source)
        if tree is None:
            raise StrelSyntaxError(render_all(syntax), syntax)
    else:
        try:
            tree = _lark().parse(text, start=start)
        except UnexpectedInput as e:
            message, span = _syntax_message(text, e)
            d = Diagnostic(message, span, source=source)
            raise StrelSyntaxError(d.render(), [d]) from None
    if lets is None:
        lets = frozenset(str(t.children[0]) for t in tree.find_data("let_decl"))
    builder = _Build(source, lets)
    try:
        result = builder.transform(tree)
    except VisitError as e:  # pragma: no cover - a bug in the transformer, not the user's input
        raise e.orig_exc from None
    if builder.errors or syntax:
        diags = sorted([*syntax, *builder.errors], key=lambda d: (d.line, d.column))
        err = StrelSyntaxError(render_all(diags), diags)
        if syntax and not builder.errors:  # the rest of the file parsed: the checker can read it
            err.recovered = (result, tuple(skipped))
        raise err
    return builder, result


def parse(text: str, name: str = "<string>") -> ast.Program:
    """Parse a whole ``.strel`` file; raises :class:`StrelSyntaxError` listing every mistake found."""
    _, program = _build(text, name, "start", None)
    return program  # type: ignore[no-any-return]


def parse_formula(text: str, name: str = "<string>", lets: frozenset[str] = frozenset()) -> ast.Formula:
    """Parse one formula (a test, the command line); bare names in ``lets`` become :class:`ast.Ref`."""
    builder, result = _build(text, name, "expr", frozenset(lets))
    f = builder.formula(result)
    if builder.errors:
        raise StrelSyntaxError(render_all(builder.errors), builder.errors)
    return f  # type: ignore[no-any-return]


def parse_term(text: str, name: str = "<string>") -> ast.Term:
    """Parse one arithmetic term."""
    builder, result = _build(text, name, "expr", frozenset())
    t = builder.term(result)
    if builder.errors:
        raise StrelSyntaxError(render_all(builder.errors), builder.errors)
    return t  # type: ignore[no-any-return]
