"""Scenario-aware commands: `strelc monitor --scenario S.toml TRACE` evaluates with the scenario's spec,
semantics and parameters (the values synth reports), `strelc check S.toml` checks a scenario and its
spec together."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from strelc.agents import load_scenario
from strelc.cli import main
from strelc.traces import load_npz

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "examples" / "manet" / "scenario.toml"
TRACE = ROOT / "examples" / "manet_trace.npz"


def monitor_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, object]:
    assert main(["monitor", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)  # type: ignore[no-any-return]


def test_monitor_with_the_scenario_gives_synths_values(capsys: pytest.CaptureFixture[str]) -> None:
    s = load_scenario(SCENARIO)
    trace = load_npz(TRACE)
    smooth = float(s.monitor("numpy")(trace).team[0])  # what synth calls the smooth robustness
    exact = float(s.monitor("numpy", beta=None)(trace).team[0])
    row = monitor_json(capsys, "--scenario", str(SCENARIO), str(TRACE))
    assert (row["spec"], row["semantics"], row["beta"]) == ("phi", "counting", 20.0)
    assert row["team"] == pytest.approx(smooth, abs=1e-12)
    row = monitor_json(capsys, "--scenario", str(SCENARIO), str(TRACE), "--exact")
    assert row["beta"] is None and row["team"] == pytest.approx(exact, abs=1e-12)
    plain = monitor_json(capsys, str(ROOT / "examples" / "manet.strel"), str(TRACE), "--spec", "phi")
    assert plain["semantics"] == "robust" and plain["team"] != pytest.approx(smooth)  # the defaults differ
    # an option given on the command line wins over the scenario's (its rho_max = 4 stays)
    row = monitor_json(capsys, "--scenario", str(SCENARIO), str(TRACE), "--semantics", "robust")
    same = monitor_json(capsys, str(ROOT / "examples" / "manet.strel"), str(TRACE), "--spec", "phi", "--rho-max", "4")
    assert row["semantics"] == "robust" and row["team"] == same["team"] != plain["team"]
    np.testing.assert_allclose(row["values"], same["values"])


@pytest.mark.parametrize(("argv", "message"), [
    (["--scenario", str(SCENARIO)], "--scenario S.toml needs a TRACE"),
    (["--scenario", str(SCENARIO), "x.strel", str(TRACE)], "with --scenario give only TRACE"),
    ([str(TRACE)], "give SPEC and TRACE, or --scenario S.toml TRACE"),
])
def test_monitor_scenario_usage(capsys: pytest.CaptureFixture[str], argv: list[str], message: str) -> None:
    assert main(["monitor", *argv]) == 1
    assert message in capsys.readouterr().err


def test_check_a_scenario_and_its_spec(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(SCENARIO)]) == 0
    assert capsys.readouterr().out == ("scenario manet: 7 agents (2 controlled), horizon 13, counting, beta 20; "
                                       "phi: horizon 13\n")
    (tmp_path / "manet.strel").write_text((ROOT / "examples" / "manet.strel").read_text())
    short = SCENARIO.read_text().replace('"../manet.strel"', '"manet.strel"').replace("horizon = 13", "horizon = 9")
    (tmp_path / "s.toml").write_text(short)
    assert main(["check", str(tmp_path / "s.toml"), str(SCENARIO)]) == 1  # each file checked, the worst status
    captured = capsys.readouterr()
    assert "horizon 9 is shorter than the horizon of spec 'phi', hrz(phi) = 13" in captured.err
    assert captured.out.startswith(f"{SCENARIO}: scenario manet")
