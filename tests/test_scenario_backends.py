"""Scenario methods compute in the library of the array they are given (docs/agents.md): the docs'
objective with torch tensors that require grad, and the one-line errors of the natural mistakes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from strelc.agents import load_scenario
from strelc.diagnostics import StrelError, TraceError

torch = pytest.importorskip("torch")
SCENARIO = Path(__file__).resolve().parents[1] / "examples" / "manet" / "scenario.toml"


@pytest.fixture(scope="module")
def s():  # type: ignore[no-untyped-def]
    return load_scenario(SCENARIO)


def controls(s, batch: int = 3) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.random.default_rng(0).uniform(-0.3, 0.3, (batch, s.horizon, s.n_controlled, 2))


def test_the_docs_objective_with_torch_tensors_that_require_grad(s) -> None:  # type: ignore[no-untyped-def]
    un = controls(s)
    u = torch.tensor(un, requires_grad=True)
    r = s.rollout(u)  # no backend named: torch, from u
    assert isinstance(r.positions, torch.Tensor)
    cost = s.cost(u)
    assert isinstance(cost, torch.Tensor) and cost.requires_grad
    objective = s.monitor("torch")(r).team[..., 0] - cost
    objective.sum().backward()
    assert u.grad is not None and u.grad.shape == u.shape and torch.isfinite(u.grad).all()
    # the same numbers as NumPy's
    np.testing.assert_allclose(cost.detach().numpy(), s.cost(un), rtol=1e-12)
    want = s.monitor("numpy")(s.rollout(un)).team[..., 0] - s.cost(un)
    np.testing.assert_allclose(objective.detach().numpy(), want, rtol=1e-9, atol=1e-12)
    # cost's gradient: 2 gamma u where the bounds leave u as it is (|u| <= 0.2 here)
    inside = np.abs(un) < 0.2
    v = torch.tensor(un, requires_grad=True)
    s.cost(v).sum().backward()
    np.testing.assert_allclose(v.grad.numpy()[inside], 2 * s.gamma * un[inside], rtol=1e-12)


def test_a_numpy_monitor_names_the_monitor_for_a_grad_tensor(s) -> None:  # type: ignore[no-untyped-def]
    r = s.rollout(torch.tensor(controls(s), requires_grad=True))
    with pytest.raises(TraceError, match=r"computes with numpy, but '\w+' is a torch array that carries a "
                                         r"gradient; use a torch monitor .*scenario.monitor\('torch'\)"):
        s.monitor("numpy")(r)


def test_scenario_monitor_given_the_rollout_shows_the_right_call(s) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(StrelError, match=r"not the Rollout to evaluate: call the monitor it returns, "
                                         r"scenario.monitor\(\)\(rollout\)$"):
        s.monitor(s.rollout(controls(s)))
    with pytest.raises(StrelError, match=r"scenario.monitor\('torch'\)\(rollout\)"):
        s.monitor(s.rollout(torch.tensor(controls(s))))
    with pytest.raises(StrelError, match=r"takes a backend name .*got a dict"):
        s.monitor({"x": 1})


def test_jax_arrays_stay_jax(s) -> None:  # type: ignore[no-untyped-def]
    jnp = pytest.importorskip("jax.numpy")
    import jax

    u = jnp.asarray(controls(s, 2), dtype=jnp.float32)
    c = s.cost(u)
    assert isinstance(c, jax.Array)
    g = jax.grad(lambda v: s.cost(v).sum())(u)
    np.testing.assert_allclose(np.asarray(g), 2 * s.gamma * np.clip(np.asarray(u), -0.2, 0.2) * (np.abs(u) < 0.2),
                               rtol=1e-5, atol=1e-7)
