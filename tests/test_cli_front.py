"""``strelc check`` and ``strelc fmt``: output, exit codes, stdin, in-place rewriting."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from strelc.cli import main

ROOT = Path(__file__).resolve().parent.parent
MANET = str(ROOT / "examples" / "manet.strel")


def run(argv: list[str], capsys: pytest.CaptureFixture[str], stdin: str | None = None,
        monkeypatch: pytest.MonkeyPatch | None = None) -> tuple[int, str, str]:
    if stdin is not None:
        assert monkeypatch is not None
        monkeypatch.setattr(sys, "stdin", io.StringIO(stdin))
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_check_manet(capsys: pytest.CaptureFixture[str]) -> None:
    assert run(["check", MANET], capsys) == (0, "phi: horizon 13\n", "")


def test_check_several_files_prefixes_names(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    other = tmp_path / "b.strel"
    other.write_text("attribute role: {a};\nspec p = O[0, 4] a;\nspec q = F[1, 2] O[0, 3] a;\n")
    code, out, err = run(["check", MANET, str(other)], capsys)
    assert code == 0 and err == ""
    assert out.splitlines() == [f"{MANET}: phi: horizon 13", f"{other}: p: horizon 0, past horizon 4",
                                f"{other}: q: horizon 2, past horizon 2"]


def test_check_reports_errors_with_exit_1_and_goes_on(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.strel"
    bad.write_text("signal x;\nspec p = F (x > 0;\n")
    code, out, err = run(["check", str(bad), MANET], capsys)
    assert code == 1
    assert f"{MANET}: phi: horizon 13" in out
    head = f"{bad}:2:18: error: expected ')' before ';'"
    assert err == f"{head}\n    spec p = F (x > 0;\n                     ^\n"


def test_check_all_errors_of_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.strel"
    bad.write_text("signal x;\nspec p = nothing;\nspec q = G[4, 1] x > 0;\n")
    code, _, err = run(["check", str(bad)], capsys)
    assert code == 1
    assert [ln.split(": error: ")[0] for ln in err.splitlines() if ": error: " in ln] == [f"{bad}:2:10", f"{bad}:3:11"]


def test_check_reads_stdin(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    assert run(["check", "-"], capsys, "signal x;\nspec s = G[0, 2] x > 0;\n", monkeypatch) == (0, "s: horizon 2\n", "")
    code, _, err = run(["check", "-"], capsys, "spec s = ", monkeypatch)
    assert code == 1 and err.startswith("<stdin>:1:10: error: expected a formula or term after '='")


def test_check_file_without_spec(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lib = tmp_path / "lib.strel"
    lib.write_text("signal x;\n")
    assert run(["check", str(lib)], capsys) == (0, "no spec declared\n", "")


def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert run(["check"], capsys)[0] == 2
    assert run(["fmt"], capsys)[0] == 2
    assert run(["fmt", "--check", "-i", MANET], capsys)[0] == 2
    assert run(["check", "--bogus", MANET], capsys)[0] == 2


def test_missing_file_is_a_user_error(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(["check", "/nonexistent.strel"], capsys)
    assert code == 1 and "/nonexistent.strel: error: cannot read the file" in err
    assert run(["fmt", "/nonexistent.strel"], capsys)[0] == 1


UGLY = "# keep me\nsignal x,y ;   # signals\n\n\nspec  p = ((x > 1)) and not (y<2) ;\n"
PRETTY = "# keep me\nsignal x, y;  # signals\n\nspec p = x > 1 & !(y < 2);\n"


def test_fmt_prints_canonical_text(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "u.strel"
    f.write_text(UGLY)
    assert run(["fmt", str(f)], capsys) == (0, PRETTY, "")
    assert f.read_text() == UGLY


def test_fmt_check(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "u.strel"
    f.write_text(UGLY)
    code, out, err = run(["fmt", "--check", str(f)], capsys)
    assert (code, out) == (1, "") and "not in canonical form" in err
    assert run(["fmt", "--check", MANET], capsys) == (0, "", "")


def test_fmt_in_place_is_atomic_and_idempotent(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "u.strel"
    f.write_text(UGLY)
    os.chmod(f, 0o640)
    assert run(["fmt", "-i", str(f)], capsys) == (0, "", "")
    assert f.read_text() == PRETTY
    assert (f.stat().st_mode & 0o777) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["u.strel"]  # no temporary file left
    assert run(["fmt", "-i", str(f)], capsys) == (0, "", "")
    assert f.read_text() == PRETTY


def test_fmt_in_place_leaves_a_bad_file_alone(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "bad.strel"
    f.write_text("spec p = (;\n")
    code, _, err = run(["fmt", "-i", str(f)], capsys)
    assert code == 1 and f"{f}:1:11: error:" in err
    assert f.read_text() == "spec p = (;\n"


def test_fmt_stdin(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    assert run(["fmt", "-"], capsys, UGLY, monkeypatch) == (0, PRETTY, "")
    assert run(["fmt", "-i", "-"], capsys, UGLY, monkeypatch)[0] == 2


def test_console_script_runs() -> None:
    exe = Path(sys.executable).with_name("strelc")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-c", "from strelc.cli import entry; entry()"]
    res = subprocess.run([*cmd, "check", MANET], capture_output=True, text=True, timeout=60)
    assert (res.returncode, res.stdout) == (0, "phi: horizon 13\n")
