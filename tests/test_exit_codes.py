"""Exit codes for scripts: every one the README lists is strelc's, and `strelc synth
--require-satisfied` exits 3 on an unsatisfied run (0 without it)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from scenarios import write_scenario

from strelc.cli import ExitCode, main

ROOT = Path(__file__).resolve().parents[1]


def test_the_readme_lists_every_exit_code() -> None:
    readme = (ROOT / "README.md").read_text()
    table = readme[readme.index("Exit codes, for scripts"):]
    listed = [int(m) for m in re.findall(r"^\| (\d+) \|", table, flags=re.M)]
    assert listed == sorted(int(c) for c in ExitCode)


@pytest.mark.parametrize(("spec", "require", "code"), [
    ("F[0, 4] (x > 50)", True, ExitCode.NOT_SATISFIED),  # out of reach: full speed gets x to 0.8
    ("F[0, 4] (x > 50)", False, ExitCode.OK),
    ("F[0, 4] (x > 0.1)", True, ExitCode.OK),
])
def test_require_satisfied(tmp_path: Path, capsys: pytest.CaptureFixture[str], spec: str, require: bool,
                           code: int) -> None:
    write_scenario(tmp_path, f"signal x, y; spec p = {spec};")
    out = tmp_path / "run"
    argv = ["synth", str(tmp_path / "s.toml"), "--method", "pso", "--particles", "8", "--iterations", "5",
            "--no-plot", "--quiet", "--out", str(out), *(["--require-satisfied"] if require else [])]
    assert main(argv) == code
    text = capsys.readouterr().out
    assert ("NOT satisfied" in text) == (code == ExitCode.NOT_SATISFIED or not require)
    assert (out / "summary.json").exists()  # written either way


def test_a_bug_exits_4_with_its_traceback(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import strelc.cli.check as check

    def broken(args: object) -> int:
        raise RuntimeError("boom")

    monkeypatch.setattr(check, "run", broken)
    assert main(["check", str(ROOT / "examples" / "manet.strel")]) == ExitCode.INTERNAL == 4
    err = capsys.readouterr().err
    assert "Traceback" in err and "RuntimeError: boom" in err and "internal error" in err
