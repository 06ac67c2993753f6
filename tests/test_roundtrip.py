"""Round trips: random AST -> print -> parse == AST; print is idempotent; examples, docs and fixtures."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from strategies import PARAM_VALUE, formulas, programs, terms

import strelc
from strelc.syntax import ast
from strelc.syntax.parser import parse, parse_formula, parse_term
from strelc.syntax.printer import format_formula, format_program, format_source, format_term

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = Path(__file__).resolve().parent / "fixtures"
LETS = ("q0", "q1")


@settings(max_examples=60, deadline=None)
@given(formulas(max_leaves=10, arithmetic=True))
def test_checked_formula_round_trip(f: ast.Formula) -> None:
    text = format_formula(f)
    assert parse_formula(text) == f
    assert format_formula(parse_formula(text)) == text


@settings(max_examples=60, deadline=None)
@given(formulas(max_leaves=10, checked=False, lets=LETS))
def test_unchecked_formula_round_trip(f: ast.Formula) -> None:
    text = format_formula(f)
    assert parse_formula(text, lets=frozenset(LETS)) == f


@settings(max_examples=60, deadline=None)
@given(terms(max_leaves=8))
def test_term_round_trip(t: ast.Term) -> None:
    text = format_term(t)
    assert parse_term(text) == t


@settings(max_examples=40, deadline=None)
@given(programs(arithmetic=True, parametric=True))
def test_program_round_trip(p: ast.Program) -> None:
    text = format_program(p)
    assert parse(text) == p
    assert format_program(parse(text)) == text


@settings(max_examples=30, deadline=None)
@given(programs(parametric=True))
def test_random_programs_check_and_keep_their_horizon(p: ast.Program) -> None:
    """Checked from the AST and from its text, the spec is the same (a parametric one bound to
    PARAM_VALUE: its parameters become that number wherever they stand)."""
    text = format_program(p)
    a, b = strelc.check(p), strelc.check(text)
    values = {k: PARAM_VALUE for k in a.specs[0].params}
    bound = a.spec("phi", values)
    assert bound.formula == b.spec("phi", values).formula
    assert bound.horizon == b.spec("phi", values).horizon
    assert not any(isinstance(t, ast.Name) and t.name in values for t in _walk(bound.formula))


def _walk(x: object) -> list[object]:
    """Every node below ``x`` (dataclass fields, tuples)."""
    out: list[object] = []
    todo = [x]
    while todo:
        n = todo.pop()
        out.append(n)
        if isinstance(n, tuple):
            todo.extend(n)
        else:
            todo.extend(getattr(n, f) for f in getattr(n, "__dataclass_fields__", {}))
    return out


def _files() -> list[Path]:
    return sorted((ROOT / "examples").glob("*.strel")) + sorted(FIXTURES.glob("*.strel"))


@pytest.mark.parametrize("path", _files(), ids=lambda p: p.name)
def test_files_round_trip_and_are_canonical(path: Path) -> None:
    text = path.read_text()
    program = parse(text, str(path))
    assert parse(format_program(program)) == program
    assert format_source(text, program) == text, f"{path.name} is not canonical (run strelc fmt -i)"


def test_identity_fixture_lines_print_back_unchanged() -> None:
    """Like sqlglot's identity.sql: each declaration line is already canonical."""
    lines = [ln for ln in (FIXTURES / "identity.strel").read_text().splitlines() if ln and not ln.startswith("#")]
    assert len(lines) >= 30
    program = parse("\n".join(lines))
    assert format_program(program).splitlines() == lines


def _doc_blocks() -> list[str]:
    """The strel blocks of language.md, less the error examples: a block whose next block is a console
    run that reports errors is meant not to parse (tests/test_docs_run.py checks that output)."""
    text = (ROOT / "docs" / "language.md").read_text()
    found = re.finditer(r"```strel\n(.*?)```\s*(```console\n(.*?)```)?", text, flags=re.S)
    return [m.group(1) for m in found if "error:" not in (m.group(3) or "")]


def test_docs_have_strel_blocks() -> None:
    assert len(_doc_blocks()) >= 6


@pytest.mark.parametrize("block", _doc_blocks())
def test_every_docs_block_round_trips(block: str) -> None:
    """Blocks are whole programs or single formulas; both print and parse back to the same AST."""
    try:
        program = parse(block)
    except strelc.StrelSyntaxError:
        for line in block.strip().splitlines():
            formula = line.split("#", 1)[0].strip()
            if formula:
                f = parse_formula(formula)
                assert parse_formula(format_formula(f)) == f
        return
    assert parse(format_program(program)) == program
    assert parse(format_source(block, program)) == program


def test_format_source_keeps_comments_and_paragraphs() -> None:
    text = "# head\n\nsignal x;   # the x\n# before\nspec p = (x > 1);\n\n\n# tail\n"
    out = format_source(text, parse(text))
    assert out == "# head\n\nsignal x;  # the x\n# before\nspec p = x > 1;\n\n# tail\n"
    assert format_source(out, parse(out)) == out
