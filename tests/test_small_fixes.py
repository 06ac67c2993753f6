"""The small ones a new user hit: TOML syntax errors with a caret, the short-horizon error naming the
spec, an exact zero printed without a sign, keep-out discs drawn like goal discs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scenarios import scenario_text, write_scenario

import strelc
from strelc.agents import load_scenario
from strelc.agents.goals import goal_discs, keepout_discs
from strelc.cli import main
from strelc.cli.synth import fixed

pytest.importorskip("matplotlib")


def scenario(tmp_path: Path, spec: str, horizon: int = 4, text: str | None = None) -> Path:
    return write_scenario(tmp_path, spec, text, horizon=horizon)


def test_a_toml_syntax_error_has_its_line_column_and_caret(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = scenario(tmp_path, "signal x, y; spec p = x > 0;", text=scenario_text(horizon=4).replace(
        "[agents]", "[agents"))
    assert main(["synth", str(f), "--out", str(tmp_path / "o")]) == 1
    lines = capsys.readouterr().err.splitlines()
    assert lines == [f"{f}:6:8: error: not valid TOML: Expected ']' at the end of a table declaration",
                     "    [agents", "           ^"]


def test_the_short_horizon_error_names_the_spec(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = scenario(tmp_path, "signal x, y; spec mission = F[0, 6] (x > 1);", horizon=3)
    assert main(["synth", str(f), "--out", str(tmp_path / "o")]) == 1
    assert "shorter than the horizon of spec 'mission', hrz(mission) = 6" in capsys.readouterr().err


def test_an_exact_zero_prints_without_a_sign(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert fixed(-0.0) == "0.0000" and fixed(-1e-3) == "-0.0010" and fixed(0.1359) == "0.1359"
    # !(x > 0) at x = 0 is -(0 - 0) = -0.0: the table prints 0
    (tmp_path / "z.strel").write_text("signal x;\nspec z = !(x > 0);\n")
    np.savez(tmp_path / "z.npz", adjacency=np.zeros((1, 1, 1), bool), **{"signal/x": np.zeros((1, 1))})
    assert main(["monitor", str(tmp_path / "z.strel"), str(tmp_path / "z.npz")]) == 0
    out = capsys.readouterr().out
    assert "-0" not in out and out.splitlines()[-1].split() == ["team", "0"]


def test_keep_out_discs_are_drawn_like_goal_discs(tmp_path: Path) -> None:
    from strelc.agents.plot import rollout_figures

    spec = ("signal x, y; const r = 0.2;\n"
            "spec p = G[0, 4] (sqrt((x - 0.5)^2 + y^2) > r) & F[3, 4] (sqrt((x - 1)^2 + (y - 1)^2) <= 0.3);")
    f = scenario(tmp_path, spec)
    formula = strelc.load(str(tmp_path / "s.strel")).spec("p").formula
    assert keepout_discs(formula) == [((0.5, 0.0), 0.2)]
    assert goal_discs(formula) == [((1.0, 1.0), 0.3)]
    fig = rollout_figures(load_scenario(f), None, [0, 4])
    ax = fig.axes[0]
    (disc,) = [a for a in ax.get_children() if a.get_gid() == "keepout"]
    assert tuple(disc.center) == (0.5, 0.0) and disc.radius == 0.2
    assert [a for a in ax.get_children() if a.get_gid() == "goal"]
    texts = [t.get_text() for t in fig.legends[0].get_texts()] if fig.legends else \
        [t.get_text() for a in fig.axes if a.get_legend() for t in a.get_legend().get_texts()]
    assert "keep out (from the spec)" in texts
