"""A selection (strelc.learn.selection): per start, the member network whose simulated run is most robust.

Checked against its definition on the shipped hard-layout networks: the selection's run of each start is
the run of the member with the highest exact robustness, bit for bit, and its robustness their maximum."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from strelc.agents import load_scenario
from strelc.learn.closed_loop import closed_loop, initial_states, score
from strelc.learn.controller import controller_from_dict, load_controller, member_entry
from strelc.learn.modelfile import read_model, write_model
from strelc.seeds import HELD_OUT

MANET = Path(__file__).resolve().parents[1] / "examples" / "manet"


@pytest.fixture(scope="module")
def hard():  # type: ignore[no-untyped-def]
    return load_scenario(MANET / "hard.toml")


def pair() -> dict:  # type: ignore[type-arg]
    """hard-filter.pt (behind its filter) with hard-rnn.pt's network as the alternative."""
    return {**read_model(MANET / "hard-filter.pt"), "alternatives": [member_entry(read_model(MANET / "hard-rnn.pt"))]}


def test_each_start_runs_the_member_whose_run_is_most_robust(hard) -> None:  # type: ignore[no-untyped-def]
    q0 = initial_states(hard, HELD_OUT.take(60))
    sel = controller_from_dict(pair())
    a = load_controller(MANET / "hard-filter.pt")
    b = replace(load_controller(MANET / "hard-rnn.pt"), shield=a.shield)  # the alternative runs behind the filter too
    qa, qb, qs = (closed_loop(hard, c, q0)[0] for c in (a, b, sel))
    ra, rb, rs = (score(hard, q)["exact_robustness"] for q in (qa, qb, qs))
    takes_b = rb > ra  # the first member on ties
    assert takes_b.any() and (~takes_b).any()  # both members run somewhere
    np.testing.assert_array_equal(qs, np.where(takes_b[:, None, None, None], qb, qa))
    np.testing.assert_array_equal(rs, np.maximum(ra, rb))
    assert int(np.sum(rs > 0)) >= max(int(np.sum(ra > 0)), int(np.sum(rb > 0)))


def test_a_selection_file_loads_with_its_filter_on_every_member(hard, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    write_model(tmp_path / "sel.pt", pair())
    ctl = load_controller(tmp_path / "sel.pt")
    assert len(ctl.alternatives) == 1 and ctl.shield is not None and ctl.alternatives[0].shield == ctl.shield
    assert ctl.alternatives[0].alternatives == ()
    bare = ctl.bare()
    assert bare.shield is None and bare.alternatives[0].shield is None
    q0 = initial_states(hard, HELD_OUT.take(20))
    ours = score(hard, closed_loop(hard, bare, q0)[0])["exact_robustness"]
    each = [score(hard, closed_loop(hard, c, q0)[0])["exact_robustness"]
            for c in (load_controller(MANET / "hard-filter.pt").bare(), load_controller(MANET / "hard-rnn.pt"))]
    np.testing.assert_array_equal(ours, np.maximum(*each))


def test_evaluate_says_how_often_each_network_ran(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from strelc.cli import main

    write_model(tmp_path / "sel.pt", pair())
    assert main(["evaluate", str(tmp_path / "sel.pt"), str(MANET / "hard.toml"), "-n", "12", "--out",
                 str(tmp_path / "ev"), "--plot", "0", "--batch-teams", "0", "--quiet"]) == 0
    s = json.loads((tmp_path / "ev" / "summary.json").read_text())
    assert s["selection"]["networks"] == 2 and sum(s["selection"]["chosen"]) == 12
    assert "RNN selection of 2 networks" in capsys.readouterr().out


def test_dagger_keeps_the_k_best_rounds_as_a_selection(hard, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from strelc.learn.dagger import _choose
    from strelc.learn.settings import TrainSettings

    work = tmp_path / "m.pt.dagger"
    work.mkdir()
    base, other = read_model(MANET / "hard-filter.pt"), read_model(MANET / "hard-rnn.pt")
    for r, net in enumerate((other, base, other)):  # round 0 is scored again; rounds 1 and 2 give their own
        write_model(work / f"r{r}.pt", {**base, **member_entry(net)})
    settings = TrainSettings().but(finetune={"validate": 16}, dagger={"rounds": 2, "select": 2},
                                   filter={"separation": 0.15})
    log = [{"val_starts": 16, "val_success": 0.9}, {"val_starts": 16, "val_success": 0.9}]
    got = _choose(work, tmp_path / "m.pt", log, hard, settings)
    d = read_model(tmp_path / "m.pt")
    rates = d["history"]["dagger_val_success"]
    assert rates[1:] == [0.9, 0.9] and 0.0 <= rates[0] <= 1.0
    want = sorted(range(3), key=lambda r: (-rates[r], r))[:2]  # the earlier round first on ties
    assert got["selection"] == d["history"]["dagger_selection"] == want and want[0] == got["best_round"]
    assert d["train"]["dagger"]["select"] == 2  # the file says how it was kept
    kept = read_model(work / f"r{want[1]}.pt")["state_dict"]
    alt = d["alternatives"][0]["state_dict"]
    assert all(np.array_equal(alt[k].numpy(), kept[k].numpy()) for k in kept)
    q0 = initial_states(hard, range(900_000, 900_016))  # the validation starts
    sat = score(hard, closed_loop(hard, controller_from_dict(d), q0)[0])["satisfied"]
    assert d["history"]["dagger_selection_val_success"] == float(np.mean(sat))


def test_one_round_kept_has_no_alternatives(hard, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from strelc.learn.dagger import _choose
    from strelc.learn.settings import TrainSettings

    work = tmp_path / "m.pt.dagger"
    work.mkdir()
    base = read_model(MANET / "hard-filter.pt")
    for r in range(2):
        write_model(work / f"r{r}.pt", base)
    settings = TrainSettings().but(finetune={"validate": 0}, dagger={"rounds": 1})
    got = _choose(work, tmp_path / "m.pt", [{}], hard, settings)
    assert got["best_round"] == 1 and got["selection"] == [1]  # without validation, the last round
    assert "alternatives" not in read_model(tmp_path / "m.pt")


def test_training_goes_on_from_the_first_network_of_a_selection(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from strelc.learn.controller import start_model

    d = pair()
    write_model(tmp_path / "sel.pt", d)
    got = start_model(tmp_path / "sel.pt", SimpleNamespace(manifest={"scenario": d["scenario"]}, root=tmp_path))
    assert "alternatives" not in got
    assert all(np.array_equal(got["state_dict"][k].numpy(), d["state_dict"][k].numpy()) for k in d["state_dict"])
