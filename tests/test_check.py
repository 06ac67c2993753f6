"""Checker: declarations, normalisation (let inlining, folding, attributes, bounds) and horizons."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from strategies import formulas

import strelc
from strelc.checker import check, horizons, load
from strelc.checker.model import CheckedProgram
from strelc.syntax import ast
from strelc.syntax.ast import AttrTest, Compare, DistBound, Interval, Name, Num, Reach, Temporal
from strelc.syntax.parser import parse_formula

ROOT = Path(__file__).resolve().parent.parent
HEADER = "attribute role: {coordinator, router, endDevice};\nsignal x, y;\nedge dist;\nconst r = 0.4;\n"


def spec_of(body: str) -> ast.Formula:
    return check(HEADER + f"spec p = {body};").spec("p").formula


def test_manet_has_horizon_13() -> None:
    c = load(ROOT / "examples" / "manet.strel")
    assert isinstance(c, CheckedProgram)
    (spec,) = c.specs
    assert (spec.name, spec.horizon, spec.past_horizon) == ("phi", 13, 0)
    assert c.decls.signals == ("x", "y", "nearest")
    assert dict(c.decls.attributes) == {"role": ("endDevice", "router", "coordinator")}
    assert c.decls.edges == ("dist",)
    assert dict(c.decls.constants) == {"safe": 0.15, "range": 2.0, "goal": 0.4}


def test_manet_formula_is_normalised() -> None:
    f = load(ROOT / "examples" / "manet.strel").spec().formula
    ed, router = AttrTest("role", "endDevice"), AttrTest("role", "router")
    collision = Temporal("G", Interval(0, 13), Compare(">", Name("nearest"), Num(0.15)))
    connected = Temporal("G", Interval(3, 13), ast.Implies(ed, Reach(DistBound("dist", "<=", Num(2.0)), ed, router)))
    dist = ast.Call("sqrt", (ast.BinOp("+", ast.BinOp("^", Name("x"), Num(2.0)), ast.BinOp("^", Name("y"), Num(2.0))),))
    goal = ast.Implies(ed, Temporal("F", Interval(12, 13), Compare("<=", dist, Num(0.4))))
    assert f == ast.And(ast.And(collision, connected), goal)


@pytest.mark.parametrize(
    "text",
    [
        "router reach[hops <= 1] endDevice",
        "escape[hops > 2] !endDevice",
        "coordinator surround[hops <= 2] endDevice",
        "endDevice reach[hops <= 2] router",
        "G[0, 13] (x > 0.15) & G[3, 13] (endDevice reach[dist <= 2] router) & F[12, 13] (sqrt(x^2 + y^2) <= 0.4)",
    ],
)
def test_paper_formulas_check(text: str) -> None:
    c = check(HEADER + f"spec p = {text};")
    assert c.spec().name == "p"


def test_constants_fold_and_labels_resolve() -> None:
    assert spec_of("x > 2 * r + 1") == Compare(">", Name("x"), Num(1.8))
    assert spec_of("x + (1 - 3) < abs(-r)") == Compare("<", ast.BinOp("+", Name("x"), Num(-2.0)), Num(0.4))
    assert spec_of("router") == AttrTest("role", "router")
    assert spec_of("role != router") == ast.Not(AttrTest("role", "router"))
    assert spec_of("somewhere[dist <= r / 2] router") == ast.Spatial(
        "somewhere", DistBound("dist", "<=", Num(0.2)), AttrTest("role", "router"))
    assert spec_of("escape[dist in [r, 2 * r]] endDevice").bound == DistBound(  # type: ignore[union-attr]
        "dist", "in", Num(0.8), Num(0.4))


def test_constants_may_use_earlier_constants() -> None:
    c = check("const a = 2;\nconst b = a^2 + min(a, 1);\nsignal x;\nspec p = x < b;")
    assert dict(c.decls.constants) == {"a": 2.0, "b": 5.0}
    assert c.spec().formula == Compare("<", Name("x"), Num(5.0))


def test_lets_are_inlined_and_may_nest() -> None:
    text = HEADER + "let near = x < r;\nlet safe = G[0, 2] near;\nspec p = F[1, 3] safe & near;"
    f = check(text).spec().formula
    near = Compare("<", Name("x"), Num(0.4))
    assert f == ast.And(Temporal("F", Interval(1, 3), Temporal("G", Interval(0, 2), near)), near)
    assert check(text).spec().horizon == 5


def test_several_specs_keep_their_order_and_spec_lookup() -> None:
    c = check(HEADER + "spec a = F[0, 2] router;\nspec b = O[1, 4] router;")
    assert [(s.name, s.horizon, s.past_horizon) for s in c.specs] == [("a", 2, 0), ("b", 0, 4)]
    assert c.spec().name == "b" and c.spec("a").horizon == 2
    with pytest.raises(strelc.StrelError, match="no spec named 'zz'"):
        c.spec("zz")


def test_shared_labels_are_fine_when_qualified() -> None:
    c = check("attribute a: {on, off};\nattribute b: {on};\nspec p = a == on & b == on & off;")
    assert c.spec().formula == ast.And(ast.And(AttrTest("a", "on"), AttrTest("b", "on")), AttrTest("a", "off"))


@pytest.mark.parametrize(
    ("text", "future", "past"),
    [
        ("router", 0, 0),
        ("x > 0 & !router", 0, 0),
        ("F[2, 5] router", 5, 0),
        ("G[0, 13] router", 13, 0),
        ("F[1, 2] G[3, 4] router", 6, 0),
        ("router U[1, 3] F[0, 2] router", 5, 0),
        ("O[1, 4] router", 0, 4),
        ("H[2, 3] F[0, 5] router", 3, 3),
        ("H[6, 7] F[0, 5] router", 0, 7),
        ("F[2, 4] O[0, 3] router", 4, 1),
        ("F[5, 6] O[0, 3] router", 6, 0),
        ("router S[1, 2] F[0, 4] router", 3, 2),
        ("F[0, 5] router S[2, 3] endDevice", 5, 3),
        ("O[0, 4] router U[2, 3] endDevice", 3, 4),
        ("F[2, 5] (router U[1, 3] H[1, 4] endDevice)", 8, 1),
        ("router reach[hops <= 1] F[0, 3] router | G[0, 1] endDevice", 3, 0),
        ("escape[hops > 1] G[2, 2] router <-> O[0, 9] endDevice", 2, 9),
    ],
)
def test_horizons(text: str, future: int, past: int) -> None:
    s = check(HEADER + f"spec p = {text};").spec()
    assert (s.horizon, s.past_horizon) == (future, past)


def _brute_horizon(f: ast.Formula) -> tuple[int, int]:
    """Latest future / earliest past time offset any atom is read at, by enumerating offsets."""
    offsets: set[int] = set()

    def visit(g: ast.Formula, shifts: set[int]) -> None:
        match g:
            case ast.Temporal(op=op, interval=iv, operand=h):
                sign = 1 if op in "FG" else -1
                visit(h, {s + sign * k for s in shifts for k in range(iv.lo, iv.hi + 1)})
            case ast.TemporalBinary(op=op, interval=iv, left=a, right=b):
                sign = 1 if op == "U" else -1
                visit(b, {s + sign * k for s in shifts for k in range(iv.lo, iv.hi + 1)})
                visit(a, {s + sign * k for s in shifts for k in range(0, iv.hi + 1)})
            case ast.BoolConst() | ast.AttrTest() | ast.Compare():
                offsets.update(shifts)
            case _:
                for child in (getattr(g, n) for n in ("operand", "left", "right") if hasattr(g, n)):
                    visit(child, shifts)

    visit(f, {0})
    return max(0, max(offsets)), max(0, -min(offsets))


@settings(max_examples=60, deadline=None)
@given(formulas(max_leaves=8, spatial=True, past=False))
def test_future_horizon_is_the_latest_step_read(f: ast.Formula) -> None:
    """For future-only formulas hrz is exactly the latest step any atom is read at."""
    assert horizons(f)[0] == _brute_horizon(f)[0]
    assert horizons(f)[1] == 0


@settings(max_examples=60, deadline=None)
@given(formulas(max_leaves=8))
def test_horizons_cover_every_step_read(f: ast.Formula) -> None:
    """With past operators mixed in, (hrz, past) bound the steps read (the paper's max(0, .) rule)."""
    fut, past = horizons(f)
    bf, bp = _brute_horizon(f)
    assert fut >= bf
    assert past >= bp


def test_check_accepts_programs_and_text_alike() -> None:
    text = HEADER + "spec p = F[0, 1] router;"
    from strelc.syntax.parser import parse

    assert check(parse(text)).spec().formula == check(text).spec().formula
    assert strelc.check(text).spec().horizon == 1
    assert strelc.load(str(ROOT / "examples" / "manet.strel")).spec().horizon == 13


def test_load_reports_a_missing_file() -> None:
    with pytest.raises(strelc.StrelError, match="cannot read the file"):
        load("/nonexistent/x.strel")


def test_checked_formula_from_parse_formula() -> None:
    assert parse_formula("router U[0,2] x > 1") == ast.TemporalBinary(
        "U", Interval(0, 2), AttrTest(None, "router"), Compare(">", Name("x"), Num(1.0)))
