"""MoonLight import/export without MoonLight: its precedence, round trips and error positions."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from hypothesis import given, settings
from strategies import programs

import strelc
from strelc.cli import main
from strelc.diagnostics import StrelError
from strelc.interop import export_mls, import_mls
from strelc.syntax import ast

HEAD = "signal { real a; real b; real c; }\nspace { edges { int hop; real dist; } }\ndomain minmax;\n"
A, B, C = (ast.Compare(">", ast.Name(n), ast.Num(0.0)) for n in "abc")


def body(formula: str) -> ast.Formula:
    """The strelc formula of a one-formula MoonLight script over atoms (a > 0), (b > 0), (c > 0)."""
    for letter, atom in (("A", "(a > 0)"), ("B", "(b > 0)"), ("C", "(c > 0)")):
        formula = formula.replace(letter, atom)
    prog = import_mls(HEAD + f"formula p = {formula};\n")
    (spec,) = [d for d in prog.decls if isinstance(d, ast.SpecDecl)]
    return spec.body


HOPS1 = ast.DistBound("hops", "<=", ast.Num(1.0))


@pytest.mark.parametrize(("mls", "expected"), [
    ("!A reach (hop)[0, 1] B", ast.Not(ast.Reach(HOPS1, A, B))),          # strelc: (!A) reach B
    ("globally A | B", ast.Temporal("G", ast.Interval(0, "inf"), ast.Or(A, B))),
    ("!A & B", ast.Not(ast.And(A, B))),
    ("A & B -> C", ast.And(A, ast.Implies(B, C))),                         # '->' binds tightest
    ("A -> B -> C", ast.Implies(ast.Implies(A, B), C)),                    # and to the left
    ("A until [0, 2] B & C", ast.TemporalBinary("U", ast.Interval(0, 2), A, ast.And(B, C))),
    ("A & B until [0, 2] C", ast.TemporalBinary("U", ast.Interval(0, 2), ast.And(A, B), C)),
    ("eventually [1, 3] A reach (dist)[0, 2] B",
     ast.Temporal("F", ast.Interval(1, 3), ast.Reach(ast.DistBound("dist", "<=", ast.Num(2.0)), A, B))),
    ("escape (hop)[2, inf] A", ast.Escape(ast.DistBound("hops", ">=", ast.Num(2.0)), A)),
    ("somewhere (dist)[1, 3] A",
     ast.Spatial("somewhere", ast.DistBound("dist", "in", ast.Num(3.0), ast.Num(1.0)), A)),
    ("somewhere [0, 2] A", ast.Spatial("somewhere", ast.DistBound("hops", "<=", ast.Num(2.0)), A)),  # 1 per edge
    ("{A} | B", ast.Or(A, B)),
])
def test_moonlight_precedence(mls: str, expected: ast.Formula) -> None:
    assert body(mls) == expected


def test_arithmetic_and_functions() -> None:
    got = body("((pow(a, 2) - (-b)) >= hypot(a, c))")  # without the inner parentheses, MoonLight reads a - (.. >= ..)
    sq = ast.Call("sqrt", (ast.BinOp("+", ast.BinOp("^", ast.Name("a"), ast.Num(2.0)),
                                      ast.BinOp("^", ast.Name("c"), ast.Num(2.0))),))
    a2 = ast.BinOp("^", ast.Name("a"), ast.Num(2.0))
    assert got == ast.Compare(">=", ast.BinOp("-", a2, ast.Neg(ast.Name("b"))), sq)


def test_script_declarations() -> None:
    text = ("type Kind = sensor | relay;\nconst k = 3;\nsignal { Kind kind; real battery; }\n"
            "space { edges { int hop; real dist; } }\ndomain boolean;\n"
            "formula isRelay = (kind == relay);\n"
            "formula p = globally [0, k] (isRelay reach (hop)[0, 2] (battery > 0.5));\n")
    prog = import_mls(text)
    kinds = [type(d).__name__ for d in prog.decls]
    assert kinds == ["AttributeDecl", "SignalDecl", "EdgeDecl", "ConstDecl", "LetDecl", "SpecDecl"]
    assert prog.decls[0] == ast.AttributeDecl("kind", ("sensor", "relay"))
    assert prog.decls[2] == ast.EdgeDecl(("dist",))  # hop is strelc's built-in hops
    assert prog.decls[4] == ast.LetDecl("isRelay", ast.AttrTest("kind", "relay"))
    strelc.check(prog)


@pytest.mark.parametrize(("mls", "line", "col", "message"), [
    ("signal { bool b; }\ndomain boolean;\nformula p = b;\n", 1, 10, "boolean signal 'b' has no strelc form"),
    (HEAD + "formula p = (a > 0 | b > 0);\n", 4, 18, "reads '0 | b' here as a value"),
    (HEAD + "formula p (bool k) = globally [0, 1] (a > 0);\n", 4, 12, "parameter 'k' of formula 'p' must be int"),
    (HEAD + "formula p = (cos(a) > 0);\n", 4, 14, "'cos' has no strelc form"),
    (HEAD + "formula p = eventually [0, a] (a > 0);\n", 4, 28, "a time bound must be a number, a constant, a param"),
    (HEAD + "formula p = (a > 0) reach (a)[0, 1] (b > 0);\n", 4, 28, "a distance must be an edge variable"),
    (HEAD + "formula p = somewhere (a > 0);\n", 4, 13, "needs a distance interval"),
    (HEAD + "formula p = (a > 0) &;\n", 4, 22, "expected an expression, found ';'"),
    (HEAD + "formula p = Q(1) & (a > 0);\n", 4, 13, "unknown formula 'Q'"),
    (HEAD + "formula q (int k) = (a > k);\nformula p = q(1, 2);\n", 5, 13, "formula 'q' takes 1 argument"),
    (HEAD + "formula p = (a > 0);\n// a comment\n", 5, 1, "'//' starts no comment"),
    ("monitor m {\n" + HEAD + "formula p = (a > 0);\n}\n", 1, 1, "blocks are the syntax of older"),
    (HEAD + "formula p = globally #[ a ]#;\n", 4, 22, "is the atom syntax of older"),
    (HEAD + "formula p = (a > 0) @ (b > 0);\n", 4, 21, "unexpected character '@'"),
])
def test_import_errors_point_into_the_script(mls: str, line: int, col: int, message: str) -> None:
    with pytest.raises(StrelError, match=message) as e:
        import_mls(mls, "s.mls")
    assert (e.value.line, e.value.column) == (line, col)
    assert e.value.render().splitlines()[-1].index("^") == col - 1 + 4  # the caret under the spot


@pytest.mark.parametrize(("strel", "line", "col", "message"), [
    ("signal x;\nedge w;\nspec p = (x > 0) reach[w < 2] (x > 1);\n", 3, 23, "distance intervals are closed"),
    ("signal x;\nspec p = (x > 0) surround[hops <= 2] (x > 1);\n", 2, 10, "no 'surround'"),
    ("signal next;\nspec p = next > 0;\n", 1, 1, "'next' is a MoonLight keyword"),
])
def test_export_errors_point_into_the_spec(strel: str, line: int, col: int, message: str) -> None:
    with pytest.raises(StrelError, match=message) as e:
        export_mls(strelc.check(strel, "s.strel"))
    assert (e.value.line, e.value.column) == (line, col)


def _for_moonlight(node: object) -> object:
    """The closest form MoonLight can write: its intervals are closed, it has no <-> nor surround, a
    range from 0 is written [0, d], and labels are tested through their attribute."""
    if isinstance(node, ast.Iff):
        a, b = _for_moonlight(node.left), _for_moonlight(node.right)
        return ast.And(ast.Implies(a, b), ast.Implies(b, a))
    if isinstance(node, ast.Surround):
        return ast.Reach(_for_moonlight(node.bound), _for_moonlight(node.left), _for_moonlight(node.right))
    if isinstance(node, ast.Escape):
        b = node.bound
        return ast.Escape(dataclasses.replace(b, op=">=") if b.op == ">" else b, _for_moonlight(node.operand))
    if isinstance(node, ast.DistBound):  # of reach, somewhere, everywhere
        if node.op == "<" or (node.op == "in" and node.lo == ast.Num(0.0)):
            return ast.DistBound(node.function, "<=", node.hi)
        return node
    if isinstance(node, ast.AttrTest) and node.attribute is None:
        return ast.AttrTest("role", node.label)
    if dataclasses.is_dataclass(node) and not isinstance(node, type):
        return dataclasses.replace(node, **{f.name: _for_moonlight(getattr(node, f.name))
                                            for f in dataclasses.fields(node) if f.name != "span"})
    if isinstance(node, tuple):
        return tuple(_for_moonlight(x) for x in node)
    return node


def _used(prog: ast.Program) -> bool:
    """Every let is referenced (an unreferenced MoonLight formula imports as a spec)."""
    from strelc.checker.model import _names

    used = set().union(*(_names(d.body) for d in prog.decls if isinstance(d, ast.LetDecl | ast.SpecDecl)))
    return all(d.name in used for d in prog.decls if isinstance(d, ast.LetDecl))


@settings(max_examples=60, deadline=None)
@given(programs(parametric=True))
def test_round_trip_keeps_the_ast(prog: ast.Program) -> None:
    prog = _for_moonlight(prog)  # type: ignore[assignment]
    if not _used(prog):
        prog = ast.Program(tuple(d for d in prog.decls if not isinstance(d, ast.LetDecl)))
        if any(isinstance(d, ast.SpecDecl) and _refs(d.body) for d in prog.decls):
            return
    text = strelc.format(prog)
    script = export_mls(strelc.check(text))
    back = import_mls(script, "exported.mls")
    assert back == prog, script


def _refs(f: ast.Formula) -> bool:
    from strelc.checker.model import _names

    return bool(_names(f) & {"q0", "q1"})


def test_cli_import_export(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mls, back = tmp_path / "manet.mls", tmp_path / "manet.strel"
    assert main(["export", "--mls", "examples/manet.strel", "-o", str(mls)]) == 0
    assert "formula connected = (globally [3, 13] ((role_endDevice > 0) -> " in mls.read_text()
    assert main(["import", str(mls), "-o", str(back)]) == 0
    from strelc.traces import load_npz

    trace = load_npz("examples/manet_trace.npz")  # the same values (x^2 went out as x * x)
    original, imported = (strelc.compile(p, spec="phi")(trace).values for p in ("examples/manet.strel", str(back)))
    assert (original == imported).all()
    bad = tmp_path / "bad.mls"
    bad.write_text(HEAD + "formula p = globally (a > 0) | a;\n")
    assert main(["import", str(bad), "-o", str(tmp_path / "out.strel")]) == 1
    err = capsys.readouterr().err
    assert f"{bad}:4:32: error: 'a' is a signal, not a formula" in err and not (tmp_path / "out.strel").exists()


def test_attribute_passed_as_label_signals() -> None:
    text = ("/* strelc attribute kind: sensor, relay */\nsignal { real kind_sensor; real kind_relay; real b; }\n"
            "domain minmax;\nformula p = (kind_relay > 0) | (b > 1);\n")
    prog = import_mls(text)
    assert prog.decls[:2] == (ast.AttributeDecl("kind", ("sensor", "relay")), ast.SignalDecl(("b",)))
    assert prog.decls[2] == ast.SpecDecl("p", ast.Or(ast.AttrTest("kind", "relay"),
                                                     ast.Compare(">", ast.Name("b"), ast.Num(1.0))))
    with pytest.raises(StrelError, match="tests it only as 'kind_relay > 0'") as e:
        import_mls(text.replace("(kind_relay > 0)", "(kind_relay > 1)"))
    assert (e.value.line, e.value.column) == (4, 14)
    with pytest.raises(StrelError, match="needs the signals kind_relay") as e:
        import_mls(text.replace("real kind_relay; ", ""))
    assert (e.value.line, e.value.column) == (1, 1)
