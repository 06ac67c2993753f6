"""Closed loop of a trained controller: reproducible, batched equals one team at a time; CLI errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from tiny_learning import ROOT, SCENARIO, straight_line_dataset

from strelc.agents import load_scenario
from strelc.cli import main
from strelc.learn.closed_loop import closed_loop, initial_states
from strelc.learn.controller import load_controller, train_controller
from strelc.learn.evaluate import evaluate
from strelc.learn.settings import FitSettings, ModelSettings, TrainSettings, TuneSettings


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small controller trained (briefly) on a hand-made dataset of straight-line runs."""
    root = tmp_path_factory.mktemp("learn")
    straight_line_dataset(root / "ds")
    out = train_controller(root / "ds", root / "m.pt", TrainSettings(
        ModelSettings(hidden=16, layers=2), FitSettings(epochs=40, lr=1e-2), TuneSettings(steps=2)))
    assert (root / "m.loss.png").exists() and not (root / "m.pt.ckpt").exists()
    assert np.isfinite(out["finetune_objective"]) and 1 <= out["best_epoch"] <= 40
    return root / "m.pt"


def test_closed_loop_is_reproducible_and_batched_equals_single(model: Path, tmp_path: Path) -> None:
    a = evaluate(model, SCENARIO, tmp_path / "a", n=6, batch_teams=20, plot=2, progress=False)
    b = evaluate(model, SCENARIO, tmp_path / "b", n=6, batch_teams=0, plot=0, progress=False)
    for k in ("success_rate", "success_rate_smooth", "mean_robustness", "mean_exact_robustness"):
        assert a[k] == b[k], k
    with np.load(tmp_path / "a" / "rollouts.npz") as za, np.load(tmp_path / "b" / "rollouts.npz") as zb:
        np.testing.assert_array_equal(za["positions"], zb["positions"])
        assert za["positions"].shape == (6, 14, 7, 2)
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    keys = {"success_rate", "success_rate_smooth", "mean_robustness", "ms_per_step", "ms_per_trajectory"}
    assert keys <= set(summary)
    assert summary["held_out"] and summary["batched"]["teams"] == 20
    assert (tmp_path / "a" / "trajectories.png").stat().st_size > 1000
    s, ctl = load_scenario(SCENARIO), load_controller(model)
    q0 = initial_states(s, range(5))
    together, _ = closed_loop(s, ctl, q0)
    alone = np.concatenate([closed_loop(s, ctl, q[None])[0] for q in q0])
    # float32 steps: one team takes BLAS's vector product, a batch the matrix one (another summation order)
    np.testing.assert_allclose(together, alone, atol=1e-6)
    # the folded network and its steppers are made once per controller: a later run starts from a zero
    # state and gives what a freshly loaded controller gives
    assert ctl.cache
    np.testing.assert_array_equal(closed_loop(s, ctl, q0[:1])[0], alone[:1])
    np.testing.assert_array_equal(closed_loop(s, ctl, q0)[0], together)
    np.testing.assert_array_equal(closed_loop(s, load_controller(model), q0[3:4])[0], alone[3:4])
    import torch

    from strelc.learn.finetune import torch_closed_loop

    with torch.no_grad():  # the folded NumPy loop against the plain torch one (network on every agent's z[k])
        reference, _ = torch_closed_loop(s, ctl.torch_model, ctl.normalizer, torch.as_tensor(q0))
    np.testing.assert_allclose(together, reference.numpy(), atol=1e-5)
    fixed = together[:, :, [i for i in range(7) if i not in s.controlled]]
    np.testing.assert_array_equal(fixed, np.repeat(fixed[:, :1], 14, axis=1))  # only the endDevices move
    assert np.all(np.abs(np.diff(together, axis=1)) <= 0.2 + 1e-12)  # the control bounds hold


def one_line_error(argv: list[str], capsys: pytest.CaptureFixture[str], match: str) -> None:
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err and match in err, err


def test_cli_errors_are_one_line(model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    one_line_error(["train", str(tmp_path / "nothing"), "--out", str(tmp_path / "m.pt")], capsys, "no dataset here")
    one_line_error(["dataset", "--summary", str(tmp_path / "nothing")], capsys, "no dataset here")
    one_line_error(["evaluate", str(tmp_path / "missing.pt"), str(SCENARIO), "--out", str(tmp_path / "e")], capsys,
                   "no such model file")
    other = tmp_path / "other.toml"
    text = SCENARIO.read_text().replace("horizon = 13 ", "horizon = 14 ").replace('"../manet.strel"',
                                                                                   f'"{ROOT / "examples/manet.strel"}"')
    other.write_text(text)
    one_line_error(["evaluate", str(model), str(other), "--out", str(tmp_path / "e")], capsys,
                   "was trained for scenario 'manet'")
    # a single-integrator controller on the double-integrator team (another state, another input size)
    one_line_error(["evaluate", str(model), str(ROOT / "examples/manet/double.toml"), "--out", str(tmp_path / "e")],
                   capsys, "(dynamics single_integrator there, double_integrator here)")
    ds = model.parent / "ds"
    one_line_error(["dataset", str(SCENARIO), "-n", "2", "--out", str(ds), "--method", "pso", "--quiet"], capsys,
                   "other settings (method 'pso+sqp' there, 'pso' now)")
    one_line_error(["dataset", str(SCENARIO), "-n", "2", "--out", str(tmp_path / "x"), "--method", "pso",
                    "--option", "bogus=1"], capsys, "bad --option")


def test_the_subcommands_are_registered() -> None:
    r = subprocess.run([sys.executable, "-c", "from strelc.cli import entry; entry()", "--help"], capture_output=True,
                       text=True)
    for name in ("dataset", "train", "evaluate"):
        assert name in r.stdout


def test_rnn_closed_loop_meets_each_starts_disturbance(model: Path, tmp_path: Path) -> None:
    from strelc.synth.mpc import disturbance

    s, ctl = load_scenario(SCENARIO), load_controller(model)
    seeds = np.arange(1_000_000, 1_000_004)
    summary = evaluate(model, SCENARIO, tmp_path / "n", n=4, batch_teams=0, plot=0, progress=False, noise=0.05)
    assert summary["noise"] == 0.05 and summary["controller"] == "rnn"
    with np.load(tmp_path / "n" / "rollouts.npz") as z:
        positions, controls = z["positions"], z["controls"]
    ctrl = list(s.controlled)
    pushes = np.stack([disturbance(int(i), 0.05, s.horizon, len(ctrl)) for i in seeds])
    step = np.diff(positions[:, :, ctrl], axis=1) - controls  # single integrator, dt = 1
    np.testing.assert_allclose(step, pushes, atol=1e-12)
    calm, _ = closed_loop(s, ctl, initial_states(s, seeds))
    assert not np.allclose(calm, positions)  # the noise changed the run...
    np.testing.assert_array_equal(calm[:, 0], positions[:, 0])  # ...from the same starts


def test_evaluate_paths_must_match_the_controller(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    one_line_error(["evaluate", str(SCENARIO), "--out", str(tmp_path / "e")], capsys, "expected MODEL.pt SCENARIO.toml")
    one_line_error(["evaluate", "m.pt", str(SCENARIO), "--controller", "mpc", "--out", str(tmp_path / "e")], capsys,
                   "expected SCENARIO.toml --controller mpc")
    one_line_error(["evaluate", str(SCENARIO), "--controller", "mpc", "--noise", "-1", "--out", str(tmp_path / "e")],
                   capsys, "--noise >= 0")


def test_finetuning_resumes_to_the_same_weights_and_keeps_the_best_validated(model: Path, tmp_path: Path) -> None:
    import copy

    import torch

    from strelc.learn.finetune import TuneSettings, finetune, validation_success

    s, ctl = load_scenario(SCENARIO), load_controller(model)
    cfg = TuneSettings(steps=4, batch=6, lr=3e-3, validate=12, every=2)
    whole = copy.deepcopy(ctl.torch_model)
    h = finetune(s, whole, ctl.normalizer, settings=cfg, seed=3, checkpoint=tmp_path / "a.ckpt")
    assert h["val_step"] == [0, 2, 4] and h["best_step"] in (0, 2, 4) and len(h["objective"]) == 4
    starts = initial_states(s, np.arange(900_000, 900_012))
    assert validation_success(s, whole, ctl.normalizer, starts) == max(h["val_success"])  # the best weights kept

    class Stop(Exception):
        pass

    def stop_after_2(step: int, logs: dict[str, float]) -> None:
        if step == 2:
            raise Stop

    part = copy.deepcopy(ctl.torch_model)
    with pytest.raises(Stop):
        finetune(s, part, ctl.normalizer, settings=cfg, seed=3, checkpoint=tmp_path / "b.ckpt", callback=stop_after_2)
    resumed = copy.deepcopy(ctl.torch_model)
    h2 = finetune(s, resumed, ctl.normalizer, settings=cfg, seed=3, checkpoint=tmp_path / "b.ckpt")
    assert h2["objective"] == h["objective"] and h2["val_success"] == h["val_success"]
    for (k, a), b in zip(whole.state_dict().items(), resumed.state_dict().values(), strict=True):
        assert torch.equal(a, b), k
    from strelc.learn.trainer import TrainError

    with pytest.raises(TrainError, match="other settings"):
        finetune(s, resumed, ctl.normalizer, settings=TuneSettings(steps=5, batch=6, validate=12, every=2),
                 checkpoint=tmp_path / "b.ckpt")


def test_the_score_function_estimate_is_the_gradient_of_the_expected_reward() -> None:
    """A reward flat in the control (a step at 0.5) has no pathwise gradient; the estimate of
    d/dtheta E[1(theta + noise > 0.5)] for noise N(0, 0.1^2) at theta = 0.4 is phi(-1) / 0.1 = 2.42."""
    import torch

    from strelc.learn.finetune import score_function_objective

    gen = torch.Generator().manual_seed(0)
    theta = torch.tensor(0.4, dtype=torch.float64, requires_grad=True)
    sigma, S, K = 0.1, 4000, 4
    noise = torch.randn(S, K, 1, generator=gen, dtype=torch.float64) * sigma
    rewards = ((theta.detach() + noise[..., 0]) > 0.5).double()
    def mean() -> torch.Tensor:
        return theta * torch.ones(S, K, 1, dtype=torch.float64)

    (grad,) = torch.autograd.grad(score_function_objective(rewards, noise, mean(), sigma), theta)
    want = float(np.exp(-0.5) / np.sqrt(2 * np.pi) / sigma)
    assert abs(float(grad) - want) < 0.1, (float(grad), want)  # seeds 0-4 give 2.37-2.45
    same = torch.ones(S, K, dtype=torch.float64)  # every run of a start scores the same: no gradient
    (zero,) = torch.autograd.grad(score_function_objective(same, noise, mean(), sigma), theta)
    assert float(zero) == 0.0
    with pytest.raises(ValueError, match="at least two runs"):
        score_function_objective(rewards[:, :1], noise[:, :1], mean()[:, :1], sigma)


def test_exploration_changes_the_fine_tuning_reproducibly(model: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    import copy

    import torch

    from strelc.learn.finetune import TuneSettings, finetune

    s, ctl = load_scenario(SCENARIO), load_controller(model)

    def tuned(explore: float) -> list[torch.Tensor]:
        m = copy.deepcopy(ctl.torch_model)
        cfg = TuneSettings(steps=3, batch=4, lr=3e-3, validate=0, explore=explore, explore_starts=3,
                           explore_runs=2, explore_weight=1.0)
        finetune(s, m, ctl.normalizer, settings=cfg, seed=1)
        return list(m.state_dict().values())

    plain, a, b = tuned(0.0), tuned(0.05), tuned(0.05)
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))  # seeded: the same noise again
    assert max(float((x - y).abs().max()) for x, y in zip(plain, a, strict=True)) > 1e-6
    assert main(["train", str(model.parent / "ds"), "--out", str(tmp_path / "t.pt"), "--start", str(model),
                 "--finetune", "2", "--finetune-explore", "-0.1"]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--finetune-explore" in err, err


def test_train_start_fine_tunes_a_stored_model(model: Path, tmp_path: Path) -> None:
    assert main(["train", str(model.parent / "ds"), "--out", str(tmp_path / "t.pt"), "--start", str(model),
                 "--finetune", "2", "--finetune-validate", "8", "--quiet"]) == 0
    tuned = load_controller(tmp_path / "t.pt")
    assert tuned.info["history"]["finetune"]["val_step"] == [0, 2]
    assert not (tmp_path / "t.pt.tune.ckpt").exists()
    assert (tmp_path / "t.loss.png").stat().st_size > 1000  # imitation and fine-tuning panels


def test_the_history_plot_draws_the_fine_tuning_panel(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    from strelc.learn import trainer

    drawn = {}
    keep = trainer._plot_finetune

    def spy(ax, tune):  # type: ignore[no-untyped-def]
        keep(ax, tune)
        drawn.update({line.get_gid(): line for a in ax.figure.axes for line in a.get_lines()})

    history = {"train": [1.0, 0.5], "val": [1.2, 0.9], "best_epoch": 2,
               "finetune": {"objective": [-0.3, -0.2, -0.1], "val_step": [0, 3], "val_success": [0.4, 0.7],
                            "best_step": 3}}
    monkeypatch.setattr(trainer, "_plot_finetune", spy)
    trainer.plot_history(history, tmp_path / "h.png")
    plt.close("all")
    assert list(drawn["val_success"].get_ydata()) == [0.4, 0.7]
    assert list(drawn["best_step"].get_xdata()) == [3, 3]
    assert len(drawn["objective"].get_ydata()) == 3
