"""A syntax error does not hide the rest of the file: the parser skips to the next ';' and the
declarations after it are parsed and checked (docs/language.md, "Errors")."""

from __future__ import annotations

from pathlib import Path

import pytest

import strelc
from strelc.cli import main
from strelc.diagnostics import StrelSyntaxError

TEAM = """attribute role: {drone, base};
signal x;
spec linked = drone reahc[hops <= 1] base;
spec home = F[0, 5] Base;
spec far = x > 0 y > 0;
spec ok = x > 1;
"""


def test_every_error_of_the_file_at_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "team.strel"
    f.write_text(TEAM)
    assert main(["check", str(f)]) == 1
    err = capsys.readouterr().err
    heads = [line for line in err.splitlines() if ": error: " in line]
    assert heads == [f"{f}:3:21: error: unknown operator 'reahc'; did you mean 'reach'?",
                     f"{f}:4:21: error: unknown name 'Base'; did you mean 'base'?",
                     f"{f}:5:18: error: expected an operator or ';' before 'y': two operands side by side "
                     "(join them with e.g. '&' or '|')"]


def test_a_skipped_declaration_causes_no_later_error() -> None:
    # 'near' is declared only by the broken let: its uses are not reported again; 'y' is truly unknown
    text = "signal x;\nlet near = x <;\nspec a = near & x > 0;\nspec b = F[0, 2] y > 0;\n"
    with pytest.raises(StrelSyntaxError) as e:
        strelc.check(text)
    assert [(d.line, d.column, d.message) for d in e.value.diagnostics] == [
        (2, 15, "expected a formula or term after '<', found ';'"), (4, 18, "unknown name 'y'")]
    with pytest.raises(StrelSyntaxError) as e:  # a broken declaration of signals: their uses are not errors
        strelc.check("signal x y;\nspec a = x > 0 & y > 0;\nspec b = z > 0;\n")
    assert [d.line for d in e.value.diagnostics] == [1, 3]


def test_recovery_ends_without_a_following_semicolon() -> None:
    with pytest.raises(StrelSyntaxError) as e:
        strelc.parse("signal x;\nspec a = x >;\nspec b = x > 0")
    assert [(d.line, d.message) for d in e.value.diagnostics] == [
        (2, "expected a formula or term after '>', found ';'"), (3, "expected ';' after the spec")]
    assert e.value.recovered is None  # nothing after the last error parsed: no program for the checker
