"""Dynamics.step and the state of every model; models registered from Python; one-line errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from tiny_learning import ROOT
from user_dynamics import GLIDER

from strelc.agents import load_scenario
from strelc.agents.dynamics import Dynamics, Model, known_models, register_dynamics, unregister_dynamics
from strelc.backends import get_backend
from strelc.diagnostics import ScenarioError, StrelError

B = get_backend("numpy")


def test_step_hand_worked_for_every_builtin_model() -> None:
    u = np.array([[0.1, 0.2]])
    s = Dynamics().step(B, np.array([[1.0, 2.0]]), u)
    np.testing.assert_allclose(s, [[1.1, 2.2]])
    d = Dynamics("double_integrator", dt=0.5)
    s = d.step(B, np.array([[1.0, 2.0, 0.4, -0.2]]), u)  # q += dt v (the old v), v += dt u
    np.testing.assert_allclose(s, [[1.2, 1.9, 0.45, -0.1]])
    uni = Dynamics("unicycle", bounds=None, dt=2.0)
    s = uni.step(B, np.array([[0.0, 0.0, np.pi / 2]]), np.array([[0.3, 0.1]]))
    np.testing.assert_allclose(s, [[0.0, 0.6, np.pi / 2 + 0.2]], atol=1e-15)


def test_initial_state_layout() -> None:
    q = np.array([[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(Dynamics().initial_state(B, q), q)
    np.testing.assert_array_equal(Dynamics("double_integrator").initial_state(B, q), [[1, 2, 0, 0], [3, 4, 0, 0]])
    np.testing.assert_array_equal(Dynamics("unicycle").initial_state(B, q, np.array([[0.5], [-1.0]])),
                                  [[1, 2, 0.5], [3, 4, -1.0]])
    with pytest.raises(StrelError, match=r"rest of the initial state must have shape \(\*batch, n, 1\)"):
        Dynamics("unicycle").initial_state(B, q, np.zeros((2, 2)))


@pytest.mark.parametrize("model", ["single_integrator", "double_integrator", "unicycle", "glider"])
def test_integrate_is_the_steps(model: str) -> None:
    """integrate (what rollouts use) is initial_state then step, step, ...: positions of the states."""
    rng = np.random.default_rng(3)
    d = Dynamics(model, dt=0.7)
    q0, u = rng.normal(size=(5, 3, 2)), rng.uniform(-0.3, 0.3, size=(5, 4, 3, 2))
    s = d.initial_state(B, q0)
    out = [s[..., :2]]
    for k in range(4):
        s = d.step(B, s, d.admissible(B, u[:, k]))
        out.append(s[..., :2])
    np.testing.assert_array_equal(d.integrate(B, q0, u), np.stack(out, axis=1))
    assert d.states(B, d.initial_state(B, q0), u).shape == (5, 5, 3, d.state_size)


def test_glider_by_hand_and_on_torch_and_jax() -> None:
    d = Dynamics("glider")
    assert d.bounds is not None and d.state_size == 4 and "glider" in known_models()
    q = d.integrate(B, np.zeros((1, 2)), np.full((2, 1, 2), 0.1))
    np.testing.assert_allclose(q[:, 0, 0], [0.0, 0.1, 0.25])  # v: 0.1, 0.05 + 0.1
    u = np.random.default_rng(0).uniform(-0.2, 0.2, size=(3, 1, 2))
    for be in ("torch", "jax"):
        Bb = get_backend(be)
        got = Bb.to_numpy(d.integrate(Bb, Bb.asarray(np.zeros((1, 2))), Bb.asarray(u)))
        np.testing.assert_allclose(got, d.integrate(B, np.zeros((1, 2)), u), atol=1e-12)


def test_user_model_from_a_scenario_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    text = (ROOT / "examples/manet/scenario.toml").read_text().replace(
        'model = "single_integrator"       # q[k+1] = q[k] + u[k]\nbounds = [-0.2, 0.2]',
        'model = "user_dynamics:glider"')
    assert "glider" in text
    path = tmp_path / "glider.toml"
    path.write_text(text.replace('file = "../manet.strel"', f'file = "{ROOT / "examples/manet.strel"}"'))
    s = load_scenario(path)
    assert s.dynamics.model == "user_dynamics:glider" and s.dynamics.spec is GLIDER
    assert s.dynamics.bounds is not None and s.dynamics.bounds.hi == (0.15, 0.15)  # the model's own box
    r = s.rollout(np.full((s.horizon, 2, 2), 0.1))
    np.testing.assert_allclose(r.positions[2, 0] - r.positions[0, 0], [0.25, 0.25])  # 0.1 + 0.15


def test_one_line_errors() -> None:
    with pytest.raises(StrelError, match=r"unknown dynamics 'bicycle' \(expected one of: single_integrator,") as e:
        Dynamics("bicycle")
    assert "\n" not in str(e.value)
    with pytest.raises(StrelError, match="cannot import module 'no_such_module'"):
        Dynamics("no_such_module:car")
    register_dynamics(Model("bad_shape", 3, lambda B, s, u, dt: s[..., :2] + u))
    try:
        with pytest.raises(StrelError, match=r"dynamics 'bad_shape': step returned shape \(2, 2\) for a state of "
                                             r"shape \(2, 3\)"):
            Dynamics("bad_shape").integrate(B, np.zeros((2, 2)), np.zeros((1, 2, 2)))
    finally:
        unregister_dynamics("bad_shape")
    with pytest.raises(StrelError, match="state_size must be an integer >= 2"):
        Model("tiny", 1, lambda B, s, u, dt: s)
    with pytest.raises(StrelError, match="registered already"):
        register_dynamics(dataclasses.replace(GLIDER))


def test_unknown_model_in_a_scenario_names_the_key(tmp_path) -> None:  # type: ignore[no-untyped-def]
    text = (ROOT / "examples/manet/scenario.toml").read_text().replace('"single_integrator"', '"car"')
    path = tmp_path / "car.toml"
    path.write_text(text.replace('file = "../manet.strel"', f'file = "{ROOT / "examples/manet.strel"}"'))
    with pytest.raises(ScenarioError, match=r"car.toml:\d+:\d+: error: key 'dynamics.model': unknown dynamics 'car'"):
        load_scenario(path)
