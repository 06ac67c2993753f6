"""Bad inputs: each asserts the exact line, column and message of its first diagnostic.

Every snippet follows HEADER (4 lines), so a snippet's line 1 is line 5 of the file.
"""

from __future__ import annotations

import pytest

import strelc
from strelc import StrelCheckError, StrelError, StrelSyntaxError

HEADER = "attribute role: {coordinator, router, endDevice};\nsignal x, y;\nedge dist;\nconst r = 0.4;\n"

CASES = [
    ('spec phi = router & endDevice\nspec psi = router;', 1, 30, "expected ';' after the spec"),
    ('spec phi = F;', 1, 13, "expected a formula or term after 'F', found ';'"),
    ('spec phi = G ;', 1, 14, "expected a formula or term after 'G', found ';'"),
    ('spec phi = (router & endDevice;', 1, 31, "expected ')' before ';'"),
    ('spec phi = router & & endDevice;', 1, 21, "expected a formula or term after '&', found '&'"),
    ('spec phi = router reach endDevice;', 1, 24, "'reach' needs a distance bound, e.g. 'reach[hops <= 2]'"),
    ('spec phi = router);', 1, 18, "unexpected ')' without a matching '('"),
    ('signal F;', 1, 8, "'F' is a reserved word and cannot be used as a name"),
    ('spec phi = (router & x) + 1 > 2;', 1, 13, 'expected a number, a signal or a constant here, found a formula'),
    ('spec phi = foo(x) > 1;', 1, 12, "unknown function 'foo' (known: abs, sqrt, min, max, exp, log, pow, sin, cos)"),
    ('spec phi = x == (y > 0);', 1, 18, 'expected a number, a signal or a constant here, found a formula'),
    ('spec phi = router @ endDevice;', 1, 19, "unexpected character '@'"),
    ('spec phi = ', 1, 12, "expected a formula or term after '=', found end of file"),
    ('router & endDevice;', 1, 1, "expected a declaration (signal, attribute, edge, const, let or spec), found 'router'"),  # noqa: E501
    ('spec phi = x < y < 1;', 1, 18, "comparisons do not chain; join them with '&' (e.g. 'a < b & b < c')"),
    ('spec phi = x + ;', 1, 16, "expected a formula or term after '+', found ';'"),
    ('attribute kind {a};', 1, 16, "expected ':' after 'kind', found '{'"),
    ('signal a b;', 1, 9, "expected ';' after the signal declaration"),
    ('spec phi = escape[hops == 2] router;', 1, 24, "a distance bound uses <=, <, >, >= or 'in', not '=='"),
    ('spec phi = reach[hops <= 1] router;', 1, 12, "'reach' needs a formula on its left, e.g. 'a reach[hops <= 2] b'"),
    ('const c = 1', 1, 12, "expected ';' after the constant"),
    ('spec phi = F[0, ] router;', 1, 17, "expected an interval end (a number, a constant or inf), found ']'"),
    ('spec phi = min(x) > 0;', 1, 12, 'min() takes at least 2 arguments, got 1'),
    ('spec phi = x > 0 U ;', 1, 20, "expected a formula or term after 'U', found ';'"),
    ('signal x;', 1, 8, "'x' is already declared as a signal at line 2"),
    ('spec phi = unknown;', 1, 12, "unknown name 'unknown'"),
    ('spec phi = role == boss;', 1, 12, "'boss' is not a label of attribute 'role' (its labels: coordinator, router, endDevice)"),  # noqa: E501
    ('spec phi = x;', 1, 12, "'x' is a signal, not a formula; compare it, e.g. 'x > 0'"),
    ('spec phi = router + 1 > 0;', 1, 12, "'router' is a label of attribute 'role', not a number"),
    ('spec phi = F[5, 3] router;', 1, 13, "interval [5, 3] of 'F' is empty: its lower bound exceeds its upper"),
    ('spec phi = G[-1, 2] router;', 1, 13, "interval bounds of 'G' must be non-negative, found [-1, 2]"),
    ('spec phi = router reach[euclid <= 1] endDevice;', 1, 25, "unknown distance function in 'reach': 'euclid' is not declared; use 'hops' or declare 'edge euclid;'"),  # noqa: E501
    ('spec phi = escape[hops <= 1] router;', 1, 18, "'escape' takes a distance bound 'hops > d', 'hops >= d' or 'hops in [d1, d2]', not 'hops <= d'"),  # noqa: E501
    ('spec phi = router surround[hops in [0, 1]] endDevice;', 1, 27, "'surround' takes a distance bound 'hops <= d' or 'hops < d', not 'hops in [d1, d2]'"),  # noqa: E501
    ('spec phi = router reach[hops > 1] endDevice;', 1, 24, "'reach' takes a distance bound 'hops <= d', 'hops < d' or 'hops in [d1, d2]', not 'hops > d'"),  # noqa: E501
    ('spec phi = somewhere[hops <= -1] router;', 1, 30, 'distance bounds must be non-negative, found -1'),
    ('spec phi = somewhere[dist <= x] router;', 1, 30, "a distance bound must be a constant, but 'x' is a signal"),
    ('let a = b;\nlet b = a;\nspec phi = a;', 1, 5, "let 'a' is defined in terms of itself (a -> b -> a)"),
    ('let a = a & router;\nspec phi = a;', 1, 5, "let 'a' is defined in terms of itself (a -> a)"),
    ('const k = 1 / 0;', 1, 11, 'division by zero'),
    ('const k = k2;\nconst k2 = 1;', 1, 11, "constant 'k2' is used before its value is known; a constant may use only constants declared above it"),  # noqa: E501
    ('spec phi = x > sqrt(-1);', 1, 16, 'square root of a negative number (-1)'),
    ('attribute power: {low, router};\nspec phi = router;', 2, 12, "label 'router' belongs to several attributes (role, power); write e.g. 'role == router'"),  # noqa: E501
    ('spec phi = role;', 1, 12, "'role' is an attribute, not a formula; test it, e.g. 'role == coordinator'"),
    ('spec phi = dist > 1;', 1, 12, "'dist' is a distance function; use it in a bound such as 'reach[dist <= 1]'"),
    ('edge hops;', 1, 6, "'hops' is the built-in hop-count distance and cannot be redeclared"),
    ('attribute power: {low, low};', 1, 24, "label 'low' is listed twice in attribute 'power'"),
    ('spec phi = x == router;', 1, 12, "'router' is a label of attribute 'role', not a number"),
    ('spec phi = boss == router;', 1, 12, "'boss' in 'boss == router' is not an attribute ('boss' is not declared)"),
    ('spec phi = everywhere[dist in [2, 1]] router;', 1, 22, 'distance range [2, 1] is empty'),
    ('spec phi = true;\nspec phi = false;', 2, 6, "'phi' is already declared as a spec at line 5"),
    ('attribute x2: {x};', 1, 16, "label 'x' of attribute 'x2' clashes with a signal 'x'"),
    ('const c = x + 1;', 1, 11, "the value of constant 'c' must be a constant, but 'x' is a signal"),
    # misspelt operators and near-miss symbols: what was found, and the nearest keyword
    ('spec phi = router reahc[dist <= 1.5] endDevice;', 1, 19, "unknown operator 'reahc'; did you mean 'reach'?"),
    ('spec phi = g[0, 5] x > 0;', 1, 12, "unknown operator 'g'; did you mean 'G'?"),
    ('spec phi = evently[0, 5] x > 0;', 1, 12, "unknown operator 'evently'; did you mean 'eventually'?"),
    ('spec phi = evently x > 0;', 1, 12, "unknown operator 'evently'; did you mean 'eventually'?"),
    ('spec phi = x > 0 untill[0, 2] router;', 1, 18, "unknown operator 'untill'; did you mean 'until'?"),
    ('spec phi = x > 0 adn router;', 1, 18, "unknown operator 'adn'; did you mean 'and'?"),
    ('spec phi = foo[0, 2] router;', 1, 12,
     "unknown operator 'foo' (operators written with '[...]': F, G, O, H, U, S, reach, escape, ...)"),
    ('spec phi = role = router;', 1, 17,
     "unexpected '='; did you mean '==' (an attribute test, e.g. 'role == router')?"),
    ('spec phi = x > 0 y > 0;', 1, 18,
     "expected an operator or ';' before 'y': two operands side by side (join them with e.g. '&' or '|')"),
    ('spec phi = x =< 1;', 1, 14, "unknown operator '=<'; did you mean '<='?"),
    ('spec phi = x => 1;', 1, 14, "unknown operator '=>'; did you mean '>=' (or '->' for an implication)?"),
    ('spec phi = x > 0 && router;', 1, 18, "unknown operator '&&'; did you mean '&'?"),
    ('spec phi = x > 0 || router;', 1, 18, "unknown operator '||'; did you mean '|'?"),
    ('sepc phi = true;', 1, 1, "expected a declaration (signal, attribute, edge, const, let or spec), found 'sepc'; "
     "did you mean 'spec'?"),
    ('spec phi = Sqrt(x) > 1;', 1, 12,
     "unknown function 'Sqrt'; did you mean 'sqrt'? (known: abs, sqrt, min, max, exp, log, pow, sin, cos)"),
    # unknown names: the nearest declared name of the kind the place needs
    ('spec phi = Router;', 1, 12, "unknown name 'Router'; did you mean 'router'?"),
    ('spec phi = F[0, 2] Y > 0;', 1, 20, "unknown name 'Y'; did you mean 'y'?"),
    ('spec phi = role == routr;', 1, 12,
     "'routr' is not a label of attribute 'role'; did you mean 'router'? (its labels: coordinator, router, endDevice)"),
    ('spec phi = Role == router;', 1, 12,
     "'Role' in 'Role == router' is not an attribute ('Role' is not declared); did you mean 'role'?"),
    ('spec phi = router reach[dst <= 1] endDevice;', 1, 25,
     "unknown distance function in 'reach': 'dst' is not declared; did you mean 'dist'?"),
    ('spec phi = (x > 0) reach[foo <= 2] (x > 1);', 1, 26,
     "unknown distance function in 'reach': 'foo' is not declared; use 'hops' or declare 'edge foo;'"),
    # what the monitor would refuse is refused here, at its place
    ('spec phi = x / (r - r) > 1;', 1, 12, 'division by zero (the divisor is the constant 0)'),
    ('spec phi = router reach[dist in [0.5, 1]] endDevice;', 1, 24,
     "'reach' with a lower bound > 0 on real edge weights ('dist in [0.5, 1]') is not supported (admissible walk "
     "lengths are unbounded); use hops, or a lower bound of 0 ('dist <= 1')"),
    ('spec phi = everywhere[dist in [r, 1]] router;', 1, 22,
     "'everywhere' with a lower bound > 0 on real edge weights ('dist in [0.4, 1]') is not supported (admissible "
     "walk lengths are unbounded); use hops, or a lower bound of 0 ('dist <= 1')"),
]


@pytest.mark.parametrize(("snippet", "line", "column", "message"), CASES, ids=[c[0][:40] for c in CASES])
def test_bad_input(snippet: str, line: int, column: int, message: str) -> None:
    with pytest.raises(StrelError) as info:
        strelc.check(HEADER + snippet, "t.strel")
    d = info.value.diagnostics[0]
    assert (d.line, d.column, d.message) == (line + 4, column, message)
    assert (info.value.line, info.value.column) == (line + 4, column)
    assert d.render().startswith(f"t.strel:{line + 4}:{column}: error: {message}")


def test_there_are_many_distinct_bad_inputs() -> None:
    assert len({c[0] for c in CASES}) >= 40
    assert len({c[3] for c in CASES}) >= 40


def test_syntax_and_check_errors_have_their_own_classes() -> None:
    with pytest.raises(StrelSyntaxError):
        strelc.parse("spec p = ;")
    with pytest.raises(StrelCheckError):
        strelc.check("spec p = nothing;")


def test_render_has_the_source_line_and_a_caret() -> None:
    with pytest.raises(StrelError) as info:
        strelc.check("signal x;\nspec p = F (x > 0;\n", "f.strel")
    assert str(info.value) == (
        "f.strel:2:18: error: expected ')' before ';'\n"
        "    spec p = F (x > 0;\n"
        "                     ^"
    )


def test_caret_underlines_the_whole_name() -> None:
    with pytest.raises(StrelError) as info:
        strelc.check("attribute role: {a};\nspec p = role == boss;\n", "f.strel")
    assert info.value.render().splitlines()[1:] == ["    spec p = role == boss;", "             ^~~~~~~~~~~~"]


def test_all_errors_of_a_file_are_reported_in_source_order() -> None:
    text = (
        "signal x;\n"
        "signal x;\n"                        # 2:8 duplicate
        "spec a = F[3, 1] (x > 0);\n"        # 3:11 empty interval
        "spec b = nothing & x;\n"            # 4:10 unknown, 4:20 signal as formula
        "spec c = escape[hops <= 1] x > 0;\n"  # 5:16 wrong bound
        "const k = 1 / 0;\n"                 # 6:11 division by zero
    )
    with pytest.raises(StrelCheckError) as info:
        strelc.check(text, "m.strel")
    got = [(d.line, d.column) for d in info.value.diagnostics]
    assert got == [(2, 8), (3, 11), (4, 10), (4, 20), (5, 16), (6, 11)]
    assert info.value.render().count("m.strel:") == 6


def test_syntax_errors_found_while_building_are_all_reported() -> None:
    with pytest.raises(StrelSyntaxError) as info:
        strelc.parse("spec a = sin(x, 1) > 0;\nspec b = foo(x) > 0;\n")
    assert [(d.line, d.column) for d in info.value.diagnostics] == [(1, 10), (2, 10)]


def test_errors_inside_a_let_are_reported_once_even_if_used_twice() -> None:
    with pytest.raises(StrelCheckError) as info:
        strelc.check("let a = nothing;\nspec p = a & a;\nspec q = a;\n")
    assert [(d.line, d.column, d.message) for d in info.value.diagnostics] == [(1, 9, "unknown name 'nothing'")]
