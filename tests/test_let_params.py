"""Lets with parameters (``let near(d) = nearest < d;`` used as ``near(0.3)``) and specs used by
name in later specs: what they inline to, their errors (line, column, message), ``--lets``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import strelc
from strelc.cli import main
from strelc.syntax.printer import format_formula

HEAD = "attribute role: {a, b};\nsignal x, nearest;\nedge dist;\nconst r = 0.5;\nconst k = 2;\n"


def _body(text: str, spec: str = "p") -> str:
    return format_formula(strelc.check(HEAD + text).spec(spec).formula)


@pytest.mark.parametrize(("text", "inlined"), [
    ("let near(d) = nearest < d;\nspec p = near(0.3);", "nearest < 0.3"),
    ("let near(d) = nearest < d;\nspec p = near(r / 2) | near(k);", "nearest < 0.25 | nearest < 2"),
    ("let soon(n) = F[0, n] (x > 0);\nspec p = soon(k + 1);", "F[0, 3] (x > 0)"),
    ("let after(n, m) = G[n, m] (x > 0);\nspec p = after(1, k);", "G[1, 2] (x > 0)"),
    ("let late(n) = F[n, inf] (x > 0);\nspec p = late(k);", "F[2, inf] (x > 0)"),
    ("let linked(d) = a reach[dist <= d] b;\nspec p = linked(2 * r);", "(role == a) reach[dist <= 1] (role == b)"),
    ("let ring(lo, hi) = escape[hops in [lo, hi]] a;\nspec p = ring(1, 3);", "escape[hops in [1, 3]] (role == a)"),
    ("let near(d) = nearest < d;\nlet both(d, n) = G[0, n] near(d + r);\nspec p = both(0.1, 4);",
     "G[0, 4] (nearest < 0.6)"),
    ("let near(d) = nearest < d;\nspec p = near(0.3) & near(0.3);", "nearest < 0.3 & nearest < 0.3"),
    ("spec q = G[0, 3] (x > 0);\nspec p = q & F x > 1;", "G[0, 3] (x > 0) & F (x > 1)"),
    ("spec q = x > 0;\nspec s = q | a;\nspec p = !s;", "!(x > 0 | role == a)"),
])
def test_inlined(text: str, inlined: str) -> None:
    assert _body(text) == inlined


def test_specs_as_formulas_keep_their_horizon_and_values(tmp_path: Path) -> None:
    text = HEAD + "spec q = F[0, 3] (x > 0);\nspec p = q & G[0, 3] (x > 0);\n"
    c = strelc.check(text)
    assert c.spec("p").horizon == 3
    rng = np.random.default_rng(1)
    tr = strelc.Trace({"x": rng.normal(size=(6, 2)), "nearest": rng.normal(size=(6, 2))},
                      {"role": np.array(["a", "b"])}, np.ones((6, 2, 2), bool), {"dist": np.ones((6, 2, 2))})
    got = strelc.compile(text, spec="p")(tr).values
    want = strelc.compile(HEAD + "spec p = F[0, 3] (x > 0) & G[0, 3] (x > 0);")(tr).values
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize(("text", "line", "column", "message"), [
    ("let near(d) = nearest < d;\nspec p = near;", 2, 10, "let 'near' takes 1 argument (d), got 0"),
    ("let near(d) = nearest < d;\nspec p = near(1, 2);", 2, 10, "let 'near' takes 1 argument (d), got 2"),
    ("let q = x > 0;\nspec p = q(1);", 2, 10, "let 'q' takes no arguments, got 1"),
    ("let near(d) = nearest < e;\nspec p = near(1);", 1, 25, "unknown name 'e'"),
    ("let near(dist0) = nearest < dist1;\nspec p = near(1);", 1, 29, "unknown name 'dist1'; did you mean 'dist0'?"),
    ("let soon(n) = F[0, m] x > 0;\nspec p = soon(1);", 1, 20,
     "interval ends of 'F' are numbers, constants or inf; unknown name 'm'"),
    ("let near(d) = nearest < d;\nspec p = near(x);", 2, 15,
     "argument 1 of 'near' must be a constant, but 'x' is a signal"),
    ("let soon(n) = F[0, n] x > 0;\nspec p = soon(0 - 1.5);", 2, 10,
     "in 'soon(0 - 1.5)': interval bounds of 'F' must be non-negative, found [0, n] (line 6 of let 'soon')"),
    ("let soon(n) = F[n, 3] x > 0;\nspec p = soon(4);", 2, 10,
     "in 'soon(4)': interval [n, 3] of 'F' is empty: its lower bound exceeds its upper (line 6 of let 'soon')"),
    ("let ring(d) = escape[hops > d] a;\nspec p = ring(0 - 1);", 2, 10,
     "in 'ring(0 - 1)': distance bounds must be non-negative, found -1 (line 6 of let 'ring')"),
    ("let f(n) = x > n & f(n);\nspec p = f(1);", 1, 5, "let 'f' is defined in terms of itself (f -> f)"),
    ("let f(n) = g(n);\nlet g(n) = f(n + 1);\nspec p = f(1);", 1, 5,
     "let 'f' is defined in terms of itself (f -> g -> f)"),
    ("let f(x) = x > 0;\nspec p = f(1);", 1, 7,
     "parameter 'x' of let 'f' has the name of a signal 'x'; give it another name"),
    ("let f(n, n) = x > n;\nspec p = f(1, 2);", 1, 10, "parameter 'n' is listed twice in let 'f'"),
    ("let f(inf) = x > 0;\nspec p = f(1);", 1, 7,
     "parameter 'inf' of let 'f' has the name of the built-in 'inf'; give it another name"),
    ("spec p = q;\nspec q = x > 0;", 1, 10,
     "spec 'q' is declared below this one (line 7); a spec may use only the specs declared above it"),
    ("spec p = q;\nspec q = p & x > 0;", 1, 10, "spec 'q' is declared below this one (line 7), and 'q' uses 'p': "
     "a cycle; a spec may use only the specs declared above it"),
    ("spec p = x > 0 & p;", 1, 18, "spec 'p' cannot use itself"),
    ("spec q = x > 0;\nlet l = q;\nspec p = l;", 2, 9,
     "'q' is a spec; a let cannot use a spec (a later spec can); make the shared part a let"),
])
def test_errors(text: str, line: int, column: int, message: str) -> None:
    with pytest.raises(strelc.StrelError) as e:
        strelc.check(HEAD + text)
    d = e.value.diagnostics[0]
    assert (d.line - HEAD.count("\n"), d.column, d.message) == (line, column, message)


def test_an_error_in_the_body_is_reported_once() -> None:
    with pytest.raises(strelc.StrelError) as e:
        strelc.check(HEAD + "let soon(n) = F[0, n] (y > 0);\nspec p = soon(1) & soon(2);\n")
    assert [d.message for d in e.value.diagnostics] == ["unknown name 'y'"]


def test_caret_under_the_use(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "p.strel"
    f.write_text("signal x;\nlet soon(n) = F[n, 2] (x > 0);\nspec p = x > 1 & soon(3);\n")
    assert main(["check", str(f)]) == 1
    assert capsys.readouterr().err == (
        f"{f}:3:18: error: in 'soon(3)': interval [n, 2] of 'F' is empty: its lower bound exceeds its upper "
        "(line 2 of let 'soon')\n    spec p = x > 1 & soon(3);\n                     ^~~~~~~\n")


def test_round_trip_keeps_parameters_and_arguments() -> None:
    text = HEAD + "let near(d) = nearest < d;\nlet soon(n, d) = F[0, n] near(d);\nspec q = soon(k, r * 2);\n" \
        "spec p = q & near(0.3) | !soon(1, 0.5);\n"
    assert strelc.format(text) == text
    assert strelc.parse(strelc.format(text)) == strelc.parse(text)


def test_lets_of_lists_each_use_for_the_lets_columns() -> None:
    text = Path("examples/manet.strel").read_text()
    text = text.replace("let collision_free = G[0, 13] (nearest > safe);",
                        "let apart(d) = G[0, 13] (nearest > d);\nlet collision_free = apart(safe);")
    text = text.replace("spec phi = collision_free", "spec phi = apart(0.1) & collision_free")
    c = strelc.check(text)
    assert [s.name for s in c.lets_of("phi")] == ["apart(0.15)", "collision_free", "connected", "at_goal",
                                                  "apart(0.1)"]


def test_export_to_moonlight_keeps_spec_references_and_let_parameters() -> None:
    from strelc.interop import export_mls

    script = export_mls(strelc.check("signal x;\nspec a = F[0, 2] x > 0;\nspec b = a & x < 1;\n"))
    assert script.splitlines()[-1] == "formula b = (a & (x < 1));"
    script = export_mls(strelc.check("signal x;\nlet near(d) = x < d;\nspec b = near(1);\n"))
    assert script.splitlines()[-2:] == ["formula near(real d) = (x < d);", "formula b = near(1);"]
