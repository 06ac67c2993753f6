"""Kept against satisfied: `strelc dataset --summary` says why satisfied runs were dropped, and
`strelc train` warns (naming --keep strict) when it would learn from few of them."""

from __future__ import annotations

from pathlib import Path

import pytest
from tiny_learning import SCENARIO, straight_lines

from strelc.agents import load_scenario
from strelc.cli import main
from strelc.learn import JobSpec, open_dataset
from strelc.learn.generate import keep_note


def mostly_unkept(folder: Path, n: int = 6, kept: int = 2) -> Path:
    """``n`` satisfied straight-line runs of which only the first ``kept`` pass the smooth rule."""
    s = load_scenario(SCENARIO)
    data = open_dataset(folder, JobSpec.from_file(SCENARIO), range(n))
    for seed in range(n):
        q0 = s.sample_initial(1, seed=seed)[0]
        u = straight_lines(s, q0)
        rob = 0.01 if seed < kept else -0.05  # smooth below eps_min, exact above 0
        data.write({"seed": seed, "status": "ok", "initial": q0, "positions": s.rollout(u, initial=q0).positions,
                    "controls": u, "robustness": rob, "exact_robustness": 0.02, "satisfied": True,
                    "kept": seed < kept, "cost": 0.0, "seconds": 0.0, "compile_seconds": 0.0})
    return folder


def test_keep_note_only_when_the_kept_set_is_small_or_far_smaller() -> None:
    assert keep_note(kept=60, satisfied=60, satisfied_not_kept=0) is None
    assert keep_note(kept=80, satisfied=100, satisfied_not_kept=20) is None  # most kept, and many
    note = keep_note(kept=10, satisfied=59, satisfied_not_kept=49)
    assert note is not None and "49 of the 59 satisfied runs are not kept" in note and "--keep strict" in note
    assert keep_note(kept=100, satisfied=300, satisfied_not_kept=200) is not None  # far smaller


def test_summary_shows_kept_against_satisfied_and_why(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ds = mostly_unkept(tmp_path / "ds")
    assert main(["dataset", "--summary", str(ds)]) == 0
    out = capsys.readouterr().out
    assert "kept (smooth robustness >= 0.001): 2 (33.3%)" in out
    assert "satisfied (exact robustness > 0): 6 (100.0%)" in out
    assert "4 of the 6 satisfied runs are not kept: their smooth robustness is below eps_min = 0.001" in out
    assert "--keep strict" in out


def test_train_warns_before_learning_from_few_kept_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ds = mostly_unkept(tmp_path / "ds")
    args = ["train", str(ds), "--out", str(tmp_path / "m.pt"), "--epochs", "1", "--hidden", "4", "--layers", "1",
            "--quiet"]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "strelc train: warning: 4 of the 6 satisfied runs are not kept" in err
    assert "from the 2 kept runs unless given --keep strict" in err
    assert main([*args[:3], str(tmp_path / "s.pt"), *args[4:], "--keep", "strict"]) == 0
    assert "warning" not in capsys.readouterr().err
