"""A dynamics model registered from Python (tests/user_dynamics.py, the glider) through the whole
control half: synthesis, a dataset, training (imitation, fine-tuning, DAgger), evaluation of the RNN
under noise; and (slow) the receding horizon under noise and a plot.  Tiny sizes: this checks that it runs and is
consistent, not how well."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from tiny_learning import ROOT
from user_dynamics import GLIDER

from strelc.agents import load_scenario
from strelc.backends import get_backend


def glider_scenario(folder: Path) -> Path:
    text = (ROOT / "examples/manet/scenario.toml").read_text()
    text = text.replace('model = "single_integrator"       # q[k+1] = q[k] + u[k]\nbounds = [-0.2, 0.2]',
                        'model = "user_dynamics:glider"\ndt = 1.0')
    text = text.replace('file = "../manet.strel"', f'file = "{ROOT / "examples/manet.strel"}"')
    assert "user_dynamics:glider" in text
    path = folder / "glider.toml"
    path.write_text(text)
    return path


def test_a_user_model_runs_through_synth_dataset_train_and_evaluate(tmp_path: Path) -> None:
    from strelc.learn import SerialExecutor, load_dataset
    from strelc.learn.controller import load_controller, train_controller
    from strelc.learn.dagger import dagger
    from strelc.learn.evaluate import evaluate
    from strelc.learn.generate import generate
    from strelc.learn.jobs import JobSpec
    from strelc.learn.settings import DaggerSettings, FitSettings, ModelSettings, TrainSettings, TuneSettings
    from strelc.synth import Problem, solve

    path = glider_scenario(tmp_path)
    s = load_scenario(path)
    assert s.dynamics.spec is GLIDER and s.dynamics.state_size == 4
    r = solve(Problem.from_scenario(s, seed=0), "sqp", iterations=5)  # synthesis
    B = get_backend("numpy")
    states = s.dynamics.states(B, s.initial_state(B, r.trace.positions[0]), r.controls, applied=True)
    np.testing.assert_allclose(r.trace.positions[:, list(s.controlled)], states[..., :2], atol=1e-12)

    spec = JobSpec.from_file(path, method="sqp", options=(("iterations", 5),))
    rep = generate(spec, tmp_path / "ds", range(6), SerialExecutor(), progress=False)  # a dataset
    assert rep.ok == 6
    data = load_dataset(tmp_path / "ds")
    assert data.manifest["scenario"]["dynamics"] == "user_dynamics:glider"

    settings = TrainSettings(ModelSettings(hidden=8, layers=1), FitSettings(epochs=3, val_fraction=0.34),
                             TuneSettings(steps=2, batch=4, validate=4))
    _keep_all(tmp_path / "ds")
    train_controller(tmp_path / "ds", tmp_path / "m.pt", settings)  # imitation, then fine-tuning
    ctl = load_controller(tmp_path / "m.pt")
    assert ctl.normalizer.n_features == 2 * 2  # the velocity of both endDevices
    rounds = DaggerSettings(rounds=1, starts=2, epochs=2, copies=1, iterations=3, fallback="none")
    out = dagger(tmp_path / "ds", tmp_path / "d.pt", dataclasses.replace(settings, dagger=rounds), progress=False)
    assert out["rounds"] == 1
    summary = evaluate(tmp_path / "d.pt", path, tmp_path / "e", n=3, batch_teams=0, plot=1, progress=False,
                       noise=0.02)
    assert summary["n"] == 3 and 0.0 <= summary["success_rate"] <= 1.0
    with np.load(tmp_path / "e" / "rollouts.npz") as z:  # the glider's steps under the disturbance
        q, u = z["positions"][:, :, list(s.controlled)], z["controls"]
    from strelc.synth.mpc import disturbance

    push = np.stack([disturbance(1_000_000 + i, 0.02, s.horizon, 2) for i in range(3)])
    v = np.zeros_like(q[:, 0])
    for k in range(s.horizon):
        v = 0.5 * v + u[:, k]
        np.testing.assert_allclose(q[:, k + 1], q[:, k] + v + push[:, k], atol=1e-9)  # the push: positions only



@pytest.mark.slow  # a compilation of its own (the tail objective); the default run has the case study's
def test_the_receding_horizon_and_plots_on_a_user_model(tmp_path: Path) -> None:
    """The receding horizon re-plans from the state reached (velocities included): its run is the
    glider's under its controls and the disturbance, replayed blind."""
    from strelc.agents.plot import rollout_figures, save_figure
    from strelc.agents.simulate import OpenLoop, simulate
    from strelc.synth.mpc import RecedingHorizon, disturbance
    from strelc.synth.sqp import SQP

    s = load_scenario(glider_scenario(tmp_path))
    run = RecedingHorizon(first=SQP(iterations=3), replan=SQP(iterations=2)).run(s, seed=1, noise=0.02)
    assert len(run.step_seconds) == s.horizon - 1 and np.all(np.abs(run.controls) <= 0.15 + 1e-12)  # its own box
    replay = simulate(s, OpenLoop(run.controls), run.positions[0], disturbance(1, 0.02, s.horizon, 2)[None])
    np.testing.assert_array_equal(replay.positions[0], run.positions)
    save_figure(rollout_figures(s, run.controls, steps=[0, 6, 13], initial=run.positions[0]), tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 1000


def _keep_all(folder: Path) -> None:
    """Mark every stored run kept (a 5-iteration SQP rarely satisfies the spec; training only needs runs)."""
    from strelc.learn import load_dataset

    data = load_dataset(folder)
    for rec in data.records():
        rec["kept"] = True
        data.write(rec)
