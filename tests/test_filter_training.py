"""Training through the separation filter ([filter] of a recipe): the model file records it, every
closed loop of the model applies it (evaluate, DAgger's screening and relabelling), fine-tuning's
objective is the filtered loop's, and the recipe's and the command line's errors are one line."""

from __future__ import annotations

import copy
import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

import torch
from tiny_learning import ROOT, SCENARIO, straight_line_dataset

from strelc.agents import load_scenario
from strelc.agents.dynamics import Bounds, Dynamics
from strelc.agents.separation import Filtered, SeparationFilter
from strelc.agents.simulate import simulate
from strelc.cli import main
from strelc.diagnostics import StrelError
from strelc.learn.closed_loop import LSTMPolicy, closed_loop, controller_policy, initial_states, score
from strelc.learn.controller import controller_from_dict, load_controller, train_controller
from strelc.learn.dagger import Relabel, relabelled_starts
from strelc.learn.finetune import Target, exploration_objective, run_loop, tuning_objective, validation_success
from strelc.learn.modelfile import read_model, write_model
from strelc.learn.settings import (
    DaggerSettings,
    FilterSettings,
    FitSettings,
    ModelSettings,
    SettingsError,
    TrainSettings,
    TuneSettings,
    load_recipe,
)

HARD = ROOT / "examples" / "manet" / "hard.toml"
HARD_RNN = ROOT / "examples" / "manet" / "hard-rnn.pt"
F = SeparationFilter(0.15)
R = 0.151


@pytest.fixture(scope="module")
def hard():  # type: ignore[no-untyped-def]
    return load_scenario(HARD)


@pytest.fixture(scope="module")
def filtered_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """hard-rnn.pt's network with the filter recorded, as training behind it writes it."""
    path = tmp_path_factory.mktemp("m") / "hard-f.pt"
    write_model(path, {**read_model(HARD_RNN), "filter": F.to_dict()})
    return path


def min_gap(s, q: np.ndarray) -> float:  # type: ignore[no-untyped-def]
    """Brute force: the least distance from a controlled agent to any other over steps 1.. of runs q."""
    d = np.linalg.norm(q[:, :, :, None] - q[:, :, None], axis=-1)
    d[:, :, np.arange(s.n_agents), np.arange(s.n_agents)] = np.inf
    return float(d[:, 1:, list(s.controlled)].min())


def test_a_model_with_the_filter_runs_behind_it_and_bare_on_request(hard, filtered_model: Path) -> None:  # type: ignore[no-untyped-def]
    ctl, bare = load_controller(filtered_model), load_controller(HARD_RNN)
    assert ctl.shield == F and bare.shield is None and ctl.bare().shield is None
    q0 = initial_states(hard, range(1_000_000, 1_000_030))
    behind, u = closed_loop(hard, ctl, q0)
    expect, eu = closed_loop(hard, bare, q0, shield=F)
    np.testing.assert_array_equal(behind, expect)
    np.testing.assert_array_equal(u, eu)
    plain = closed_loop(hard, bare, q0)[0]
    np.testing.assert_array_equal(closed_loop(hard, ctl.bare(), q0)[0], plain)
    assert not np.array_equal(plain, behind) and min_gap(hard, behind) >= R - 1e-12 > min_gap(hard, plain)


def test_evaluate_scores_the_model_as_trained_and_no_filter_its_network(hard, filtered_model: Path,  # type: ignore[no-untyped-def]
                                                                         tmp_path: Path) -> None:
    from strelc.learn.evaluate import evaluate

    kw = {"n": 40, "batch_teams": 0, "plot": 0, "progress": False}
    trained = evaluate(filtered_model, HARD, tmp_path / "f", **kw)
    flag = evaluate(HARD_RNN, HARD, tmp_path / "flag", shield=F, **kw)
    bare = evaluate(filtered_model, HARD, tmp_path / "b", bare=True, **kw)
    plain = evaluate(HARD_RNN, HARD, tmp_path / "p", **kw)
    q0 = initial_states(hard, range(1_000_000, 1_000_040))
    ok = score(hard, closed_loop(hard, load_controller(HARD_RNN), q0, shield=F)[0])["exact_robustness"] > 0
    assert trained["success_rate"] == flag["success_rate"] == ok.mean()
    assert trained["filter"]["trained"] is True and flag["filter"]["trained"] is False
    assert trained["filter"]["changed_team_steps"] == flag["filter"]["changed_team_steps"] > 0
    assert bare["filter"] is None and bare["success_rate"] == plain["success_rate"] != trained["success_rate"]


def test_evaluate_refuses_conflicting_filters_in_one_line(filtered_model: Path, tmp_path: Path,  # type: ignore[no-untyped-def]
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    for argv, match in (([str(filtered_model), str(HARD), "--filter-separation", "0.2"],
                         "was trained behind the separation filter 0.15"),
                        ([str(HARD_RNN), str(HARD), "--no-filter", "--filter-separation", "0.15"],
                         "--no-filter scores a filtered model's bare network; not with --filter-separation"),
                        ([str(HARD), "--controller", "mpc", "--no-filter"], "not with --controller mpc")):
        assert main(["evaluate", *argv, "--out", str(tmp_path / "e"), "-n", "2", "--quiet"]) == 1
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "Traceback" not in err and match in err, err


def test_a_filtered_model_on_dynamics_the_filter_cannot_take_is_one_line(hard, filtered_model: Path) -> None:  # type: ignore[no-untyped-def]
    tanh = dataclasses.replace(hard, dynamics=Dynamics(bounds=Bounds.symmetric(0.2, "tanh")))
    with pytest.raises(StrelError, match=r"needs clipped control bounds; .* bound_mode = 'tanh'"):
        controller_policy(tanh, load_controller(filtered_model))
    controller_policy(tanh, load_controller(filtered_model).bare())  # the bare network runs there


def test_the_fine_tuning_objective_through_the_filter_is_the_filtered_numpy_loops(hard) -> None:  # type: ignore[no-untyped-def]
    """In float64 (the network's float32 weights, widened) the torch objective behind the filter is the
    NumPy filtered closed loop's capped robustness less its cost; the exploration's noisy runs and the
    validation are filtered too, and the gradient reaches every weight."""
    ctl = load_controller(HARD_RNN)
    model, norm = copy.deepcopy(ctl.torch_model).double(), ctl.normalizer
    q0 = initial_states(hard, range(900_000, 900_024))
    run = simulate(hard, Filtered(hard, LSTMPolicy(hard, ctl, folded=False), F), q0, fast=False)
    sc = score(hard, np.asarray(run.positions))
    assert min_gap(hard, np.asarray(run.positions)) >= R - 1e-12
    expect = np.mean(np.minimum(sc["robustness"], 0.05) - hard.cost(np.asarray(run.controls), states=run.states))
    objective, rob = tuning_objective(hard, model, norm, Target(hard), torch.as_tensor(q0), F)
    assert abs(float(objective.detach()) - expect) < 1e-6
    np.testing.assert_allclose(rob["smooth"].detach().numpy(), sc["robustness"], atol=1e-6)
    bare, _ = tuning_objective(hard, model, norm, Target(hard), torch.as_tensor(q0))
    assert abs(float(bare.detach()) - expect) > 1e-4  # the filter acts on these starts
    objective.backward()
    grads = [p.grad for p in model.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads) and any(g.abs().sum() > 0 for g in grads)
    assert validation_success(hard, model, norm, q0, F) == sc["satisfied"].mean()
    noisy = run_loop(hard, model, norm, torch.as_tensor(q0), 0.05, torch.Generator().manual_seed(0), F)
    assert min_gap(hard, noisy.positions.detach().numpy()) >= R - 1e-12
    cfg = TuneSettings(explore=0.05, explore_runs=2)
    term = exploration_objective(hard, model, norm, Target(hard), torch.as_tensor(q0[:4]), cfg,
                                 torch.Generator().manual_seed(0), F)
    assert torch.isfinite(term)


def test_dagger_screens_and_relabels_with_the_filtered_controller(hard) -> None:  # type: ignore[no-untyped-def]
    d = {**read_model(HARD_RNN), "filter": F.to_dict()}
    rounds = DaggerSettings(starts=60, successes=0.0)
    only, rate = relabelled_starts(hard, d, 1, rounds, seed=0)
    block = list(range(2_000_000, 2_000_060))
    ok = score(hard, closed_loop(hard, load_controller(HARD_RNN), initial_states(hard, block), shield=F)[0])
    assert only == [s for s, o in zip(block, ok["satisfied"], strict=True) if not o]
    assert rate == pytest.approx(ok["satisfied"].mean())
    bare_only, bare_rate = relabelled_starts(hard, read_model(HARD_RNN), 1, rounds, seed=0)
    assert bare_rate < rate and set(only) < set(bare_only)  # the filter saves some of the bare failures
    import io

    buf = io.BytesIO()
    torch.save(d, buf)
    ctl = Relabel(buf.getvalue()).controller(hard)
    assert ctl.shield == F  # the relabel job's policy run (and so SQP's warm start) is the filtered loop


def test_training_behind_the_filter_records_it(tmp_path: Path) -> None:
    ds = straight_line_dataset(tmp_path / "ds")
    settings = TrainSettings(ModelSettings(hidden=8, layers=1), FitSettings(epochs=2),
                             TuneSettings(steps=2, batch=4, validate=8, every=1),
                             filter=FilterSettings(separation=0.15, sweeps=2))
    train_controller(ds, tmp_path / "m.pt", settings)
    d = read_model(tmp_path / "m.pt")
    assert d["filter"] == SeparationFilter(0.15, sweeps=2).to_dict() == d["history"]["finetune"]["filter"]
    assert d["train"]["filter"] == {"separation": 0.15, "slack": 1e-3, "sweeps": 2}
    ctl = controller_from_dict(d)
    s = load_scenario(SCENARIO)
    q0 = initial_states(s, range(900_000, 900_008))
    assert validation_success(s, ctl.torch_model, ctl.normalizer, q0, ctl.shield) == \
        d["history"]["finetune"]["val_success"][-1]  # validation ran behind the filter
    np.testing.assert_array_equal(closed_loop(s, ctl, q0)[0], closed_loop(s, ctl.bare(), q0, shield=ctl.shield)[0])
    again = tmp_path / "again.pt"  # fine-tuned again without [filter]: the new model is bare
    train_controller(ds, again, settings.but(filter={"separation": None}), start=tmp_path / "m.pt")
    assert read_model(again)["filter"] is None and read_model(again)["train"]["filter"]["separation"] is None


def test_the_recipe_and_flags_of_the_filter(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "ok.toml").write_text("[filter]\nseparation = 0.15\nsweeps = 4\n")
    assert load_recipe(tmp_path / "ok.toml").filter.shield() == SeparationFilter(0.15, sweeps=4)
    assert TrainSettings().filter.shield() is None  # off by default
    shipped = load_recipe(ROOT / "examples" / "manet" / "hard-filter-dagger.toml")  # the documented recipe
    assert shipped.filter.shield() == F and (shipped.dagger.iterations, shipped.dagger.fallback) == (15, "none")
    fresh = load_recipe(ROOT / "examples" / "manet" / "hard-filter.toml")  # from the dataset, behind the filter
    assert fresh.filter.shield() == F
    assert (fresh.fit.epochs, fresh.finetune.steps) == (100, 300)
    assert (fresh.dagger.rounds, fresh.dagger.finetune_steps) == (14, 300)
    long = load_recipe(ROOT / "examples" / "manet" / "hard-filter-long.toml")  # the same, twice the fine-tuning
    assert long.but(finetune={"validate": 1024, "every": 25}, dagger={"finetune_steps": 300}) == fresh
    wide = load_recipe(ROOT / "examples" / "manet" / "hard-filter-wide.toml")  # the same, a wider LSTM, 9 rounds
    assert wide.but(model={"hidden": 64}, dagger={"rounds": 14}) == fresh
    select = load_recipe(ROOT / "examples" / "manet" / "hard-select.toml")  # the same, the 3 best rounds kept
    assert select.dagger.select == 3 and select.but(dagger={"select": 1}) == fresh
    for text, match in (("[filter]\nseparation = 0\n", "filter.separation (--filter-separation) must be > 0, got 0.0"),
                        ("[filter]\nsweeps = 0\n", "filter.sweeps (--filter-sweeps) must be >= 1"),
                        ("[filter]\nseperation = 0.1\n", "unknown key 'filter.seperation'")):
        (tmp_path / "bad.toml").write_text(text)
        with pytest.raises(SettingsError, match=re.escape(match)) as e:
            load_recipe(tmp_path / "bad.toml")
        assert "bad.toml:2:" in e.value.message.splitlines()[0]
    ds = straight_line_dataset(tmp_path / "ds", n=4)
    for argv, match in ((["--filter-separation", "-1"], "must be > 0"),
                        (["--filter-slack", "-1"], "filter.slack (--filter-slack) must be >= 0")):
        assert main(["train", str(ds), "--out", str(tmp_path / "m.pt"), "--quiet", *argv]) == 1
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "Traceback" not in err and match in err, err
