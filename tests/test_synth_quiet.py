"""The convex solvers of SCP print nothing unless `strelc synth --verbose` asks (OSQP writes from C:
captured at the file descriptors)."""

from __future__ import annotations

from pathlib import Path

import pytest

from strelc.cli import main

pytest.importorskip("cvxpy")
SCENARIO = Path(__file__).resolve().parents[1] / "examples" / "manet" / "scenario.toml"


def test_scp_is_silent_unless_verbose(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    argv = ["synth", str(SCENARIO), "--method", "scp", "--iterations", "2", "--backend", "torch", "--quiet",
            "--no-plot", "--out", str(tmp_path / "o")]
    assert main(argv) == 0
    quiet = capfd.readouterr()
    assert quiet.out.splitlines()[0].startswith("manet [scp, fixed start]: ")
    assert len(quiet.out.splitlines()) == 2 and "OSQP" not in quiet.out + quiet.err
    assert main([*argv, "--verbose"]) == 0
    loud = capfd.readouterr()
    assert "OSQP" in loud.out + loud.err


def test_verbose_applies_to_the_scp_methods(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["synth", str(SCENARIO), "--method", "pso", "--verbose", "--out", str(tmp_path / "o")]) == 1
    assert "--verbose applies to scp and pso+scp" in capsys.readouterr().err
