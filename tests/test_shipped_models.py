"""The shipped controllers (examples/manet/hard-rnn.pt, rnn.pt, hard-filter.pt, filter.pt and the selections
hard-select.pt, select.pt) load, fit their layouts and reproduce the numbers docs/results.md gives for them
("The shipped controllers")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from strelc.agents import load_scenario
from strelc.learn.closed_loop import check_fits, closed_loop, initial_states, rates, score
from strelc.learn.controller import load_controller
from strelc.seeds import HELD_OUT

ROOT = Path(__file__).resolve().parents[1]
MANET = ROOT / "examples" / "manet"

# model, layout, strict successes of the 275 held-out starts, exact robustness of the first three
DOCUMENTED = [
    ("hard-rnn.pt", "hard.toml", 212, (-0.071463, -0.009334, 0.1058)),
    ("rnn.pt", "scenario.toml", 192, (0.122742, -0.038538, 0.053609)),
    ("hard-filter.pt", "hard.toml", 266, (0.104831, 0.047883, 0.158692)),  # runs behind its separation filter
    ("filter.pt", "scenario.toml", 231, (0.171429, 0.026098, 0.060274)),  # the same recipe on the shipped layout
    ("hard-select.pt", "hard.toml", 271, (0.104831, 0.047883, 0.189531)),  # hard-filter.pt + two more rounds' networks
    ("select.pt", "scenario.toml", 233, (0.2258, 0.026098, 0.060274)),  # filter.pt + two more rounds' networks
]


@pytest.mark.parametrize(("model", "layout", "successes", "first"), DOCUMENTED)
def test_shipped_model_reproduces_its_documented_numbers(model: str, layout: str, successes: int,
                                                         first: tuple[float, float, float]) -> None:
    s = load_scenario(MANET / layout)
    ctl = load_controller(MANET / model)
    check_fits(s, ctl, model)
    q0 = initial_states(s, HELD_OUT.take(275))
    sc = score(s, closed_loop(s, ctl, q0)[0])
    np.testing.assert_allclose(sc["exact_robustness"][:3], first, atol=1e-5)
    assert int(np.sum(sc["exact_robustness"] > 0)) == successes
    assert rates(sc["robustness"], sc["exact_robustness"], sc["satisfied"])["success_rate"] == successes / 275


def test_shipped_models_are_small() -> None:
    import torch

    for model, *_ in DOCUMENTED:
        networks = 1 + len(torch.load(MANET / model, weights_only=True).get("alternatives", []))
        assert (MANET / model).stat().st_size < 600_000 * networks


@pytest.mark.parametrize("model", ["hard-rnn", "rnn"])
def test_each_shipped_model_was_trained_with_its_recipe(model: str) -> None:
    import torch

    from strelc.learn.settings import load_recipe

    recipe = load_recipe(MANET / f"{model}.toml")
    ran = torch.load(MANET / f"{model}.pt", weights_only=True)["train"]
    assert (ran["epochs"], ran["finetune_steps"], ran["finetune_explore"]) == \
        (recipe.fit.epochs, recipe.finetune.steps, recipe.finetune.explore) == (200, 1000, 0.03)
    assert (ran["hidden"], ran["layers"], ran["distances"], ran["lr"]) == \
        (recipe.model.hidden, recipe.model.layers, recipe.model.distances, recipe.fit.lr)


@pytest.mark.parametrize(("model", "layout", "best_round"), [("hard-filter.pt", "hard.toml", 10),
                                                             ("filter.pt", "scenario.toml", 14)])
def test_the_filtered_models_were_trained_with_their_recipe_and_run_behind_their_filter(
        model: str, layout: str, best_round: int) -> None:
    import torch

    from strelc.agents.separation import SeparationFilter
    from strelc.learn.settings import load_recipe

    recipe = load_recipe(MANET / "hard-filter.toml")
    d = torch.load(MANET / model, weights_only=True)
    assert {"select": 1, **d["train"]["dagger"]} == recipe.to_dict()["dagger"]  # made before select existed: 1
    assert d["train"]["fit"]["epochs"] == recipe.fit.epochs == 100
    assert d["train"]["filter"] == recipe.to_dict()["filter"]
    assert d["history"]["dagger_best_round"] == best_round
    assert d["scenario"]["file"].endswith(layout)
    ctl = load_controller(MANET / model)
    assert recipe.filter.shield() == SeparationFilter(0.15)
    s = load_scenario(MANET / layout)
    q0 = initial_states(s, HELD_OUT.take(40))
    bare = score(s, closed_loop(s, ctl.bare(), q0)[0])["exact_robustness"]
    filtered = score(s, closed_loop(s, ctl, q0)[0])["exact_robustness"]
    assert not np.allclose(bare, filtered)  # the filter is on by default, and changes some runs


@pytest.mark.parametrize(("model", "single", "rounds"), [("hard-select.pt", "hard-filter.pt", [10, 7, 11]),
                                                         ("select.pt", "filter.pt", [14, 7, 1])])
def test_the_selections_keep_their_recipes_three_best_rounds(model: str, single: str, rounds: list[int]) -> None:
    import torch

    from strelc.learn.settings import load_recipe

    recipe = load_recipe(MANET / "hard-select.toml")
    d = torch.load(MANET / model, weights_only=True)
    assert d["train"]["dagger"] == recipe.to_dict()["dagger"] and recipe.dagger.select == 3
    assert d["history"]["dagger_selection"] == rounds and len(d["alternatives"]) == 2
    rates = d["history"]["dagger_val_success"]
    assert sorted(range(len(rates)), key=lambda r: (-rates[r], r))[:3] == rounds
    first = torch.load(MANET / single, weights_only=True)["state_dict"]  # the best round is the single-network model
    assert all(torch.equal(d["state_dict"][k], first[k]) for k in first)
