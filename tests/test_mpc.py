"""Receding-horizon control: re-planning from the state reached beats the open-loop plan under a disturbance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from strelc.agents import load_scenario
from strelc.synth import PSO, PSOSQP
from strelc.synth.mpc import RecedingHorizon

pytest.importorskip("jax")

HARD = Path(__file__).resolve().parents[1] / "examples" / "manet" / "hard.toml"


@pytest.fixture(scope="module")
def hard():  # type: ignore[no-untyped-def]
    return load_scenario(HARD)


def test_replanning_recovers_from_a_disturbance_the_open_loop_plan_does_not(hard) -> None:  # type: ignore[no-untyped-def]
    mpc = RecedingHorizon(first=PSOSQP(PSO(particles=32, iterations=40)))
    # seed 3: re-planning satisfies with a margin (0.13, the open loop ends at -0.037), so the
    # floating-point differences between CPUs (XLA's kernels differ on Intel and AMD) cannot flip the verdict
    run = mpc.run(hard, seed=3, noise=0.06)
    assert run.satisfied and run.exact_robustness > 0
    assert run.open_loop_satisfied is False
    assert len(run.step_seconds) == hard.horizon - 1
    # the realised positions are the applied controls plus the same disturbance the open loop got
    ctrl = list(hard.controlled)
    disturbance = np.diff(run.positions[:, ctrl], axis=0) - run.controls
    blind = np.diff(run.open_loop_positions[:, ctrl], axis=0) - run.open_loop_controls
    np.testing.assert_allclose(disturbance, blind, atol=1e-12)
    assert 0.04 < disturbance.std() < 0.08
    np.testing.assert_array_equal(run.controls[0], run.open_loop_controls[0])  # step 0 follows the plan
    assert not np.allclose(run.controls[1:], run.open_loop_controls[1:])  # later steps re-plan
    assert np.all(np.abs(run.controls) <= 0.2 + 1e-12)
    np.testing.assert_array_equal(run.positions[:, 2:], np.broadcast_to(run.positions[0, 2:], (14, 5, 2)))
    again = mpc.run(hard, seed=3, noise=0.06)
    np.testing.assert_array_equal(again.positions, run.positions)


def test_evaluate_mpc_is_a_resumable_closed_loop_run_under_each_starts_disturbance(tmp_path: Path) -> None:
    from strelc.learn import SerialExecutor, load_dataset
    from strelc.learn.closed_loop import initial_states, score
    from strelc.learn.evaluate import evaluate_mpc
    from strelc.synth.mpc import disturbance

    s = evaluate_mpc(HARD, tmp_path / "e", n=2, noise=0.06, compare=True, executor=SerialExecutor(), plot=2,
                     progress=False)
    assert s["controller"] == "mpc" and s["failed"] == 0 and s["ms_per_replan"] > 0
    assert (tmp_path / "e" / "trajectories.png").stat().st_size > 1000
    scenario = load_scenario(HARD)
    recs = load_dataset(tmp_path / "e" / "mpc").records()
    assert [r["seed"] for r in recs] == [1_000_000, 1_000_001]
    ctrl = list(scenario.controlled)
    for r in recs:
        np.testing.assert_array_equal(r["positions"][0], initial_states(scenario, [r["seed"]])[0])
        push = disturbance(r["seed"], 0.06, scenario.horizon, len(ctrl))
        np.testing.assert_allclose(np.diff(r["positions"][:, ctrl], axis=0) - r["controls"], push, atol=1e-12)
        plan = np.diff(r["open_loop_positions"][:, ctrl], axis=0) - push  # the blind plan met the same push
        assert np.all(np.abs(plan) <= 0.2 + 1e-12)
    sc = score(scenario, np.stack([r["positions"] for r in recs]))
    assert s["success_rate"] == np.mean(sc["exact_robustness"] > 0) == np.mean(sc["satisfied"])
    blind = score(scenario, np.stack([r["open_loop_positions"] for r in recs]))
    assert s["compare"]["success_rate"] == np.mean(blind["satisfied"])
    stamp = (tmp_path / "e" / "mpc" / "jobs" / "seed-1000000.npz").stat().st_mtime_ns
    again = evaluate_mpc(HARD, tmp_path / "e", n=2, noise=0.06, compare=True, executor=SerialExecutor(), plot=0,
                         progress=False)  # resumed: nothing re-run, the same summary
    assert (tmp_path / "e" / "mpc" / "jobs" / "seed-1000000.npz").stat().st_mtime_ns == stamp
    assert again == s


def test_behind_the_separation_filter_every_applied_step_keeps_its_distance(hard) -> None:  # type: ignore[no-untyped-def]
    """Seed 4 without noise: the receding horizon brings an endDevice 0.404 from another agent (the spec's
    0.15 is kept by the objective alone: the synthesis problem has no separation constraint); behind a
    filter of 0.45 every realised step keeps 0.451.  Step 0 is the same PSO+SQP plan, filtered."""
    from strelc.agents.separation import SeparationFilter
    from strelc.backends import get_backend

    mpc = RecedingHorizon(first=PSOSQP(PSO(particles=32, iterations=40)))
    shield = SeparationFilter(0.45)
    bare, safe = mpc.run(hard, seed=4), mpc.run(hard, seed=4, shield=shield)

    def closest(p: np.ndarray) -> float:
        d = np.linalg.norm(p[:, :2, None] - p[:, None], axis=-1)
        d[:, [0, 1], [0, 1]] = np.inf
        return float(d[1:].min())

    assert bare.filter_changed is None and closest(bare.positions) < 0.451
    assert safe.filter_changed is not None and 0 < safe.filter_changed < hard.horizon
    assert closest(safe.positions) >= 0.451 - 1e-12
    step0 = shield.bind(hard)(get_backend("numpy"), bare.positions[:1], bare.controls[:1])[0]
    np.testing.assert_array_equal(safe.controls[0], step0)
    np.testing.assert_array_equal(safe.open_loop_controls, bare.open_loop_controls)  # the blind plan: unfiltered


def test_strelc_evaluate_runs_the_receding_horizon_behind_the_filter(tmp_path: Path,  # type: ignore[no-untyped-def]
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from strelc.cli import main
    from strelc.learn import load_dataset

    out = tmp_path / "e"
    argv = ["evaluate", str(HARD), "--controller", "mpc", "-n", "2", "--seed", "4", "--workers", "1", "--plot", "0",
            "--quiet", "--out", str(out)]
    assert main([*argv, "--filter-separation", "0.45", "--filter-slack", "0.002"]) == 0
    assert "receding horizon + separation filter 0.45 (changed " in capsys.readouterr().out
    s = json.loads((out / "summary.json").read_text())
    recs = load_dataset(out / "mpc").records()
    changed = sum(r["filter_changed"] for r in recs)
    assert s["filter"] == {"kind": "separation", "separation": 0.45, "slack": 0.002, "sweeps": 3,
                           "changed_team_steps": changed / (2 * 13), "trained": False} and changed > 0
    for r in recs:
        p = r["positions"]
        d = np.linalg.norm(p[:, :2, None] - p[:, None], axis=-1)
        d[:, [0, 1], [0, 1]] = np.inf
        assert d[1:].min() >= 0.452 - 1e-12
    # the filtered runs are their own dataset: the same folder without the filter is refused, in one line
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "other settings" in err, err
