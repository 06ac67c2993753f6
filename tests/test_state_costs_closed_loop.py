"""State cost terms and constraints in the closed loops: the receding horizon's tail objective and
fine-tuning's objective are the scenario's whole [cost] on the states of the run (checked by hand)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("jax")

from scenarios import write_far  # noqa: E402

from strelc.agents import load_scenario  # noqa: E402
from strelc.agents.rollout import trace_of  # noqa: E402

COST = '[cost]\ncontrol = 0.05\nvelocity = 0.1\nterminal = { weight = 0.5, target = [3.0, 2.0] }\n'


def _scenario(tmp_path: Path, extra: str = COST):  # type: ignore[no-untyped-def]
    return load_scenario(write_far(tmp_path, velocities="[[0.2, -0.1]]", dt=0.5, extra=extra))


def _by_hand(s, q: np.ndarray, v: np.ndarray, u: np.ndarray, since: int = 0) -> float:  # type: ignore[no-untyped-def]
    """0.05 sum_{j>=since} |u_j|^2 + 0.1 sum_{j<H} |v_j|^2 + 0.5 |q_H - (3, 2)|^2 for one agent."""
    H = s.horizon
    return float(0.05 * np.sum(u[since:] ** 2) + 0.1 * np.sum(v[:H] ** 2) + 0.5 * np.sum((q[H] - [3.0, 2.0]) ** 2))


def test_the_receding_horizons_tail_objective_is_the_whole_cost_on_the_states_reached(tmp_path: Path) -> None:
    """At k = 2 after a disturbed past: J = rho(whole trajectory) - (control cost of u[2:] + velocity and
    terminal terms of every state, past and planned), the states integrated here in NumPy."""
    from strelc.synth.mpc import TailObjective

    s = _scenario(tmp_path)
    H, k, dt = s.horizon, 2, 0.5
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, (H, 1, 2))
    q, v = np.zeros((H + 1, 1, 2)), np.zeros((H + 1, 1, 2))
    v[0] = [0.2, -0.1]
    for j in range(H):
        q[j + 1], v[j + 1] = q[j] + dt * v[j], v[j] + dt * u[j]
        if j < k:  # the past met a disturbance on the whole state
            q[j + 1] += rng.normal(0, 0.1, 2)
            v[j + 1] += rng.normal(0, 0.1, 2)
    states = np.concatenate([q, v], axis=-1)
    past, known = q.copy(), states.copy()
    past[k + 1:], known[k + 1:] = 9.0, 9.0  # padding: never read
    rho = float(s.monitor("numpy")(trace_of(s, q)).team[0])
    expected = rho - _by_hand(s, q, v, u, since=k)
    objective = TailObjective(s)
    loss, grad = objective.loss_and_grad(u[k:].ravel(), past, k, known)
    assert loss == pytest.approx(-expected, abs=1e-10)
    h = 1e-6  # and the gradient is that of this value
    for i in (0, 5):
        e = np.zeros(grad.size)
        e[i] = h
        up, _ = objective.loss_and_grad(u[k:].ravel() + e, past, k, known)
        down, _ = objective.loss_and_grad(u[k:].ravel() - e, past, k, known)
        assert grad[i] == pytest.approx((up - down) / (2 * h), abs=1e-6)


def test_the_receding_horizon_honours_the_speed_limit_on_every_replan(tmp_path: Path) -> None:
    from strelc.synth import SQP
    from strelc.synth.mpc import RecedingHorizon

    s = _scenario(tmp_path, "[cost]\nvelocity = 0.01\n[constraints]\nspeed = 0.8\n")
    run = RecedingHorizon(first=SQP(iterations=40), replan=SQP(iterations=20)).run(s)
    assert run.states is not None
    speeds = np.linalg.norm(run.states[:, 0, 2:], axis=-1)
    assert speeds.max() <= 0.8 + 1e-6 and speeds.max() >= 0.79  # the limit binds, re-plans included
    np.testing.assert_allclose(run.states[:, 0, :2], run.positions[:, 0], atol=1e-12)
    cost = float(s.cost(run.controls, states=run.states))  # what the mpc dataset job records
    assert cost == pytest.approx(0.01 * float(np.sum(run.states[:-1, 0, 2:] ** 2)), rel=1e-12)


def test_the_fine_tuning_objective_subtracts_the_state_cost_of_the_run(tmp_path: Path) -> None:
    from strelc.learn.features import Normalizer, control_scale, state_features
    from strelc.learn.finetune import Target, run_loop, tuning_objective
    from strelc.learn.model import LSTMController

    s = _scenario(tmp_path)
    torch.manual_seed(0)
    q0 = np.zeros((4, 1, 2)) + np.random.default_rng(1).normal(0, 0.5, (4, 1, 2))
    u = np.random.default_rng(2).uniform(-0.5, 0.5, (4, s.horizon, 1, 2))
    pos = np.asarray(s.rollout(u, initial=q0).positions)
    norm = Normalizer.fit(pos, control_scale(s), s.horizon, s.controlled, state_features(s, pos, u))
    model = LSTMController(norm.n_inputs, 2, 8, 1)
    model.eval()
    q = torch.as_tensor(q0)
    objective, rob = tuning_objective(s, model, norm, Target(s, margin=10.0), q)
    with torch.no_grad():
        loop = run_loop(s, model, norm, q)
    pos, ctl = loop.positions.numpy(), loop.controls.numpy()
    vel = np.concatenate([np.diff(pos, axis=1) / 0.5, np.zeros((4, 1, 1, 2))], axis=1)  # v_k = (q_k+1 - q_k) / dt
    costs = [_by_hand(s, pos[i], vel[i], ctl[i]) for i in range(4)]
    assert min(costs) > 0.1
    np.testing.assert_allclose(costs, s.cost(loop.controls, states=loop.states).numpy(), rtol=1e-9)
    assert float(objective.detach()) == pytest.approx(float(np.mean(rob["smooth"].detach().numpy() - costs)), rel=1e-9)
