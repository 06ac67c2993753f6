"""The fine-tuning target (``[finetune] target``): the capped smooth or exact robustness, or their
mean, checked on closed loops of the shipped hard-layout controller against the NumPy monitors and a
brute-force collision margin, and in a fine-tuning run."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

import torch

from strelc.agents import load_scenario
from strelc.learn.closed_loop import initial_states, score
from strelc.learn.controller import load_controller
from strelc.learn.finetune import Target, run_loop, tuning_objective

MANET = Path(__file__).resolve().parents[1] / "examples" / "manet"
BRUSH, CLEAR = 1_000_028, 1_000_002  # held-out starts: a brush with router 5 at step 2; satisfied by 0.1058


@pytest.fixture(scope="module")
def hard() -> tuple:
    s, ctl = load_scenario(MANET / "hard.toml"), load_controller(MANET / "hard-rnn.pt")
    q0 = torch.as_tensor(initial_states(s, np.array([BRUSH, CLEAR])), dtype=torch.float64)
    with torch.no_grad():
        positions = run_loop(s, ctl.torch_model, ctl.normalizer, q0).positions
    return s, ctl, q0, positions


def test_the_exact_target_of_a_collision_brush_is_its_margin_and_pushes_away_from_the_router(hard: tuple) -> None:
    """From BRUSH the first endDevice (agent 0) passes router 5 (agent 4) at 0.055 at step 2 and
    nothing else fails: Ag- = 2 of 7 agents, so rho = sigma_ag(5, 2) (d - 0.15), sigma_ag = sigmoid(3)
    (docs/semantics.md), and its gradient is sigmoid(3) times the unit vector from the router to the
    endDevice there, zero at every other agent and step."""
    s, _, _, positions = hard
    q = positions[0].numpy()
    d = np.linalg.norm(q[:, :, None] - q[:, None, :], axis=-1) + np.diag(np.full(7, np.inf))
    k, a, b = np.unravel_index(np.argmin(d), d.shape)
    assert (k, a, b) == (2, 0, 4) and 0.05 < d[k, a, b] < 0.06
    assert np.sum(d < 0.15) == 2  # the one pair, once
    sig3 = 1 / (1 + math.exp(-3))
    want = sig3 * (d[k, a, b] - 0.15)
    p = positions[:1].clone().requires_grad_(True)
    value, rob = Target(s, "exact")(p)
    assert float(value.detach()[0]) == pytest.approx(want, rel=1e-9)
    assert float(rob["exact"].detach()[0]) == pytest.approx(float(score(s, q[None])["exact_robustness"][0]), abs=1e-12)
    (g,) = torch.autograd.grad(value.sum(), p)
    away = (q[k, a] - q[k, b]) / np.linalg.norm(q[k, a] - q[k, b])
    np.testing.assert_allclose(g[0, k, a].numpy(), sig3 * away, rtol=1e-9)
    g[0, k, a] = g[0, k, b] = 0  # the router's own entry mirrors it; a fixed agent's position is no control
    assert float(g.abs().max()) == 0.0
    smooth, _ = Target(s, "smooth")(p)  # the default's gradient reaches every agent and step
    (gs,) = torch.autograd.grad(smooth.sum(), p)
    assert int((gs[0].abs().sum(-1) > 1e-12).sum()) > 50


def test_each_target_is_capped_and_the_mix_is_the_mean(hard: tuple) -> None:
    s, _, _, positions = hard
    ref = score(s, positions.numpy())
    sm, ex = ref["robustness"], ref["exact_robustness"]
    assert ex[1] == pytest.approx(0.1058, abs=1e-4) and ex[0] < 0 and 0.01 < sm[1] < 0.05  # smooth: 0.020
    for kind, margin, exact_margin, want in [
            ("smooth", 0.05, None, np.minimum(sm, 0.05)),
            ("exact", 0.05, None, np.minimum(ex, 0.05)),
            ("exact", 0.05, 0.2, np.minimum(ex, 0.2)),  # its own cap: the clear start's whole 0.1058
            ("mix", 0.05, 0.1, (np.minimum(sm, 0.05) + np.minimum(ex, 0.1)) / 2)]:
        got, rob = Target(s, kind, margin, exact_margin)(positions)
        np.testing.assert_allclose(got.numpy(), want, rtol=1e-12, err_msg=kind)
        assert set(rob) == ({"smooth", "exact"} if kind == "mix" else {kind})
    with pytest.raises(ValueError, match="smooth, exact or mix"):
        Target(s, "strict")


def test_the_exact_objective_moves_the_network_and_subtracts_the_cost(hard: tuple) -> None:
    s, ctl, q0, _ = hard
    model = ctl.torch_model
    model.zero_grad()
    objective, _ = tuning_objective(s, model, ctl.normalizer, Target(s, "exact"), q0)
    with torch.no_grad():
        loop = run_loop(s, model, ctl.normalizer, q0)
    cost = s.cost(loop.controls, states=loop.states).numpy()
    want = np.minimum(score(s, loop.positions.numpy())["exact_robustness"], 0.05) - cost
    assert float(objective.detach()) == pytest.approx(float(np.mean(want)), rel=1e-7)  # float32 net
    objective.backward()
    assert sum(float(p.grad.norm()) for p in model.parameters()) > 1e-3
    model.zero_grad()


def test_fine_tuning_on_the_exact_target_logs_strict_batch_success(hard: tuple) -> None:
    import copy

    from strelc.learn.finetune import finetune
    from strelc.learn.settings import SettingsError, TuneSettings

    s, ctl, _, _ = hard
    model = copy.deepcopy(ctl.torch_model)
    cfg = TuneSettings(steps=2, batch=4, validate=0, target="exact", explore=0.03, explore_starts=2, explore_runs=2)
    h = finetune(s, model, ctl.normalizer, settings=cfg)
    assert len(h["exact_success"]) == 2 and "smooth_success" not in h
    assert all(x in (0.0, 0.25, 0.5, 0.75, 1.0) for x in h["exact_success"])
    assert h["settings"]["target"] == "exact" and h["settings"]["exact_margin"] is None
    with pytest.raises(SettingsError, match=r"finetune.target \(--finetune-target\) must be one of smooth, exact"):
        TuneSettings(target="strict")
