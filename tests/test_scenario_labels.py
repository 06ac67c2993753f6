"""A misspelt attribute label is an error when the scenario loads, at its TOML string, with a suggestion."""

from __future__ import annotations

from pathlib import Path

import pytest

from strelc.agents import load_scenario
from strelc.cli import main
from strelc.diagnostics import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = (ROOT / "examples" / "manet" / "scenario.toml").read_text()


def write(tmp_path: Path, text: str) -> Path:
    (tmp_path / "manet.strel").write_text((ROOT / "examples" / "manet.strel").read_text())
    p = tmp_path / "s.toml"
    p.write_text(text.replace('"../manet.strel"', '"manet.strel"'))
    return p


def test_a_wrong_label_is_reported_at_its_string_when_the_scenario_loads(tmp_path: Path) -> None:
    p = write(tmp_path, SCENARIO.replace('"coordinator", "router", "router"', '"coordinator", "rooter", "router"'))
    line = next(i for i, s in enumerate(p.read_text().splitlines(), 1) if "rooter" in s)
    col = p.read_text().splitlines()[line - 1].index("rooter") + 1
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    first = str(e.value).splitlines()[0]
    assert first == (f"{p}:{line}:{col}: error: key 'agents.attributes.role': agent 4's label 'rooter' is not one "
                     "that manet.strel declares for attribute 'role' (endDevice, router, coordinator); did you "
                     "mean 'router'?")
    shown = str(e.value).splitlines()
    assert shown[2].index("^~~~~~") == shown[1].index("rooter")


def test_a_wrong_label_in_a_multiline_list(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    listed = ('role = [\n    "endDevice", "endDevice",  # "rooter" in a comment is not counted\n'
              '    "coordinator", "router", "router", "cordinator", "router",\n]')
    text = SCENARIO.replace('role = ["endDevice", "endDevice", "coordinator", "router", "router", "coordinator", '
                            '"router"]', listed)
    assert text != SCENARIO
    p = write(tmp_path, text)
    lines = p.read_text().splitlines()
    line = next(i for i, s in enumerate(lines, 1) if "cordinator" in s)
    col = lines[line - 1].index('"cordinator"') + 2
    assert main(["synth", str(p), "--out", str(tmp_path / "out")]) == 1  # before any compilation
    err = capsys.readouterr().err
    assert err.startswith(f"{p}:{line}:{col}: error: key 'agents.attributes.role': agent 6's label 'cordinator'")
    assert "did you mean 'coordinator'?" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
