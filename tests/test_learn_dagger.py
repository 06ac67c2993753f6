"""DAgger rounds: the tracking targets, the relabel job, resuming, the CLI's checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from tiny_learning import ROOT, SCENARIO, straight_line_dataset, straight_lines

from strelc import seeds as seeds_
from strelc.agents import load_scenario
from strelc.cli import main
from strelc.learn.closed_loop import closed_loop, initial_states, score
from strelc.learn.controller import load_controller
from strelc.learn.dagger import (
    FIRST_SEED,
    dagger,
    learnt_folders,
    relabelled_starts,
    round_sequences,
    round_settings,
    tracking_runs,
)
from strelc.learn.modelfile import read_model
from strelc.learn.settings import DaggerSettings, FitSettings, ModelSettings, TrainSettings, TuneSettings
from strelc.learn.store import load_dataset


def plans_of(s, seeds: range) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.stack([s.rollout(straight_lines(s, q0), initial=q0).positions
                     for q0 in s.sample_initial(len(seeds), seed=0)])


def test_tracking_targets_step_back_onto_the_plan() -> None:
    s = load_scenario(SCENARIO)
    plans = plans_of(s, range(3))
    ctrl = list(s.controlled)
    own = plans.copy()
    own[:, 1:, ctrl] += 0.05  # a controller that ran 0.05 off the plan in x and y after its first step
    q, u, _ = tracking_runs(s, plans, own, copies=2, noise=0.0, seed=0)
    assert q.shape == (9, 14, 7, 2) and u.shape == (9, 13, 2, 2)
    want = np.clip(plans[:, 1:, ctrl] - own[:, :-1, ctrl], -0.2, 0.2)  # dt = 1, the box [-0.2, 0.2]
    np.testing.assert_allclose(u[:3], want)
    assert np.abs(u[:3, 0] - np.diff(plans[:, :2, ctrl], axis=1)[:, 0]).max() < 1e-12  # step 0: still on the plan
    assert np.abs(u[:3, 1:] - np.diff(plans[:, 1:, ctrl], axis=1)).max() > 0.01  # then it steers back
    # without noise, tracking a plan from its own start is the plan: its controls, its positions
    controls = np.diff(plans[:, :, ctrl], axis=1)
    for c in (1, 2):
        np.testing.assert_allclose(u[3 * c: 3 * c + 3], controls, atol=1e-12)
        np.testing.assert_allclose(q[3 * c: 3 * c + 3], plans, atol=1e-12)
    noisy_q, noisy_u, _ = tracking_runs(s, plans, own, copies=1, noise=0.02, seed=5)
    again_q, _, _ = tracking_runs(s, plans, own, copies=1, noise=0.02, seed=5)
    np.testing.assert_array_equal(noisy_q, again_q)  # seeded
    steps = np.diff(noisy_q[3:, :, ctrl], axis=1)
    assert 0 < np.abs(steps - noisy_u[3:]).max() < 0.2 and np.all(np.abs(steps) <= 0.2 + 1e-12)


def test_the_window_keeps_the_last_rounds_relabel_sets(tmp_path: Path) -> None:
    names = {w: [p.name for p in learnt_folders(tmp_path, 5, w)] for w in (0, 1, 3, 9)}
    assert names[0] == names[9] == [f"relabel-r{i}" for i in range(1, 6)]
    assert names[1] == ["relabel-r5"] and names[3] == ["relabel-r3", "relabel-r4", "relabel-r5"]
    assert [p.name for p in learnt_folders(tmp_path, 2, 3)] == ["relabel-r1", "relabel-r2"]


def test_focus_learns_the_failed_starts_more_often(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    s = load_scenario(SCENARIO)
    plans = plans_of(s, range(3))
    ctrl = list(s.controlled)
    records = [{"seed": 10 + i, "status": "ok", "satisfied": i != 2, "positions": plans[i],
                "controls": np.diff(plans[i][:, ctrl], axis=0), "policy_positions": plans[i],
                "policy_satisfied": i != 1} for i in range(3)]  # start 1: the controller failed; 2: no label

    class Folder:
        def records(self) -> list[dict[str, object]]:
            return records

    import strelc.learn.store

    monkeypatch.setattr(strelc.learn.store, "load_dataset", lambda folder: Folder())
    per_start = 2 + 2  # the plan, the controller's run, two noisy runs
    for focus, want in ((1, {10: per_start, 11: per_start}), (3, {10: per_start, 11: 3 * per_start})):
        q, u, ids, _ = round_sequences(s, [tmp_path], DaggerSettings(copies=2, focus=focus), seed=0)
        assert dict(zip(*np.unique(ids, return_counts=True), strict=True)) == want and len(q) == len(u) == len(ids)
    q, _, ids, _ = round_sequences(s, [tmp_path], DaggerSettings(copies=2, noise=0.03, focus=3), seed=0)
    noisy = q[ids == 11][-6:]  # the failed start's six noisy runs differ from each other
    assert len({np.round(x, 9).tobytes() for x in noisy}) == 6


def test_a_round_sets_its_own_batch_and_fine_tuning_steps() -> None:
    base = TrainSettings(fit=FitSettings(batch_size=64), finetune=TuneSettings(steps=1000))
    assert round_settings(base) == base  # unset: the [fit] and [finetune] values
    mine = round_settings(base.but(dagger={"batch_size": 256, "finetune_steps": 50}))
    assert (mine.fit.batch_size, mine.finetune.steps, mine.fit.epochs) == (256, 50, base.fit.epochs)


def test_screening_relabels_every_failure_and_a_share_of_the_successes() -> None:
    s = load_scenario(SCENARIO)
    model = ROOT / "examples" / "manet" / "rnn.pt"
    block = list(range(FIRST_SEED + 60, FIRST_SEED + 120))  # round 2's starts, 60 a round
    q, _ = closed_loop(s, load_controller(model), initial_states(s, block))
    ok = score(s, q)["satisfied"]
    failed = [x for x, o in zip(block, ok, strict=True) if not o]
    assert 5 < len(failed) < 55  # the shipped model fails some of them, not all
    d = read_model(model)
    assert relabelled_starts(s, d, 2, DaggerSettings(starts=60), seed=0) == (block, None)  # 1: every start, no screen
    only, rate = relabelled_starts(s, d, 2, DaggerSettings(starts=60, successes=0.0), seed=0)
    assert only == failed and rate == pytest.approx(ok.mean())
    half, _ = relabelled_starts(s, d, 2, DaggerSettings(starts=60, successes=0.5), seed=0)
    assert set(failed) < set(half) < set(block) and half == sorted(half)
    assert 0.2 < (len(half) - len(failed)) / ok.sum() < 0.8
    assert relabelled_starts(s, d, 2, DaggerSettings(starts=60, successes=0.5), seed=0)[0] == half  # seeded


def test_a_round_relabels_the_controllers_runs_and_resumes(tmp_path: Path) -> None:
    ds = straight_line_dataset(tmp_path / "ds")
    rounds = DaggerSettings(rounds=1, starts=3, epochs=3, copies=1, iterations=15, fallback="none", finetune_steps=2)
    settings = TrainSettings(ModelSettings(hidden=16, layers=2), FitSettings(epochs=10, lr=1e-2),
                             TuneSettings(validate=8), rounds)
    out = dagger(ds, tmp_path / "m.pt", settings, progress=False)
    work = tmp_path / "m.pt.dagger"
    assert out["rounds"] == 1 and out["best_round"] in (0, 1) and len(out["val_success"]) == 2
    s = load_scenario(SCENARIO)
    relabel = load_dataset(work / "relabel-r1")
    assert relabel.manifest["settings"]["method"] == "relabel"
    assert len(relabel.manifest["settings"]["policy_sha256"]) == 64
    recs = relabel.records()
    assert [r["seed"] for r in recs] == [FIRST_SEED, FIRST_SEED + 1, FIRST_SEED + 2]
    first = load_controller(work / "r0.pt")
    for r in recs:  # the policy run is round 0's closed loop from the seed's start; the label is re-checked
        own, _ = closed_loop(s, first, s.sample_initial(1, seed=r["seed"]))
        np.testing.assert_allclose(r["policy_positions"], own[0], atol=1e-6)
        assert r["policy_satisfied"] == bool(score(s, own)["satisfied"][0])
        assert r["satisfied"] == bool(score(s, r["positions"][None])["satisfied"][0])
        assert r["method"] == "sqp"
    before = (work / "r1.pt").read_bytes()
    again = dagger(ds, tmp_path / "m.pt", settings, progress=False)  # a rerun: nothing redone
    assert (work / "r1.pt").read_bytes() == before and again["val_success"] == out["val_success"]
    best = load_controller(tmp_path / "m.pt")
    assert best.info["history"]["dagger_best_round"] == out["best_round"]
    assert best.info["history"]["dagger"][0]["starts"] == 3
    import torch

    stored = torch.load(work / "r1.pt", weights_only=True)  # the round keeps what it ran
    assert stored["dagger"]["epochs"] == 3 and stored["train"]["finetune"]["validate"] == 8
    # the round fine-tuned for its own 2 steps; round 0 (finetune.steps = 0) did not
    assert stored["train"]["finetune"]["steps"] == 2
    assert stored["history"]["dagger_round"]["finetune_best_step"] in (0, 2)
    assert "finetune" not in torch.load(work / "r0.pt", weights_only=True)["history"]
    assert (tmp_path / "m.dagger.png").stat().st_size > 1000


def test_a_screened_round_relabels_the_failures_and_a_drawn_share_of_the_successes(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``[dagger] successes`` < 1 end to end, through ``strelc train``: the round's relabel set is round
    0's failures on the round's starts and the seeded draw of its successes, the round records the
    screened rate, and the progress bar counts the round's own fine-tuning steps."""
    ds = straight_line_dataset(tmp_path / "ds")
    start = str(ROOT / "examples" / "manet" / "rnn.pt")
    assert main(["train", str(ds), "--out", str(tmp_path / "m.pt"), "--start", start,
                 "--dagger", "1", "--dagger-starts", "8", "--dagger-epochs", "2", "--dagger-copies", "1",
                 "--dagger-iterations", "10", "--dagger-fallback", "none", "--dagger-successes", "0.5",
                 "--finetune", "5", "--dagger-finetune-steps", "2", "--finetune-validate", "4", "--seed", "3"]) == 0
    bars = [line for line in capsys.readouterr().err.replace("\r", "\n").splitlines() if line.startswith("finetune")]
    assert any(" 2/2 " in b for b in bars) and not any("/5 " in b for b in bars)
    work = tmp_path / "m.pt.dagger"
    s = load_scenario(SCENARIO)
    block = [FIRST_SEED + i for i in range(8)]
    q, _ = closed_loop(s, load_controller(work / "r0.pt"), initial_states(s, block))
    ok = score(s, q)["satisfied"]
    drawn = seeds_.screening_rng(3 + 1).random(8) < 0.5  # the fit seed + the round
    expected = [x for x, o, d in zip(block, ok, drawn, strict=True) if not o or d]
    assert 0 < ok.sum() < 8 and any(o and d for o, d in zip(ok, drawn, strict=True))  # both kinds are tested
    assert len(expected) < 8
    recs = load_dataset(work / "relabel-r1").records()
    assert [r["seed"] for r in recs] == expected
    entry = read_model(work / "r1.pt")["history"]["dagger_round"]
    assert entry["relabelled"] == len(expected) and entry["starts"] == 8
    assert entry["policy_success"] == pytest.approx(ok.mean())
    for r in recs:  # each relabelled run is round 0's closed loop from that start
        assert r["policy_satisfied"] == bool(ok[block.index(r["seed"])])


def test_dagger_cli_checks_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ds = straight_line_dataset(tmp_path / "ds", n=2)
    for argv, match in ((["--dagger", "-1"], "dagger.rounds (--dagger) must be >= 0, got -1"),
                        (["--workers", "2"], "run the DAgger relabelling; give --dagger"),
                        (["--dagger", "1", "--dagger-window", "-1"], "dagger.window (--dagger-window) must be >= 0"),
                        (["--dagger", "1", "--dagger-focus", "0"], "dagger.focus (--dagger-focus) must be >= 1, got 0"),
                        (["--dagger", "1", "--scheduler", "tcp://x:1"], "--scheduler needs --executor dask")):
        assert main(["train", str(ds), "--out", str(tmp_path / "m.pt"), *argv]) == 1
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and match in err, err
    assert main(["train", str(ds), "--out", str(tmp_path / "m.pt"), "--dagger", "1", "--start",
                 str(tmp_path / "missing.pt")]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no such model file" in err, err
    assert not (tmp_path / "m.pt.dagger").exists()  # nothing made for a run that cannot start
