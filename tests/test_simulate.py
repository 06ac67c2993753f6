"""simulate() and its policies: the loops it replaced, bit for bit; fast forms; every model; bad input.

``fixtures/old_loops.npz`` holds what the loops written before ``simulate`` (commit 438208c: the
NumPy closed loop, the torch closed loop with and without exploration, the blind plan under a
disturbance, DAgger's tracking runs, one receding-horizon run) gave on the case study and the
hard layout, from the inputs rebuilt below; the policies of ``simulate`` must give the same bits.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from tiny_learning import ROOT  # noqa: E402

from strelc.agents import load_scenario  # noqa: E402
from strelc.agents.dynamics import Dynamics  # noqa: E402
from strelc.agents.simulate import OpenLoop, Tracking, fast_form, simulate, track  # noqa: E402
from strelc.diagnostics import StrelError  # noqa: E402
from strelc.learn.closed_loop import LSTMPolicy, closed_loop, simulate_controller  # noqa: E402
from strelc.learn.controller import Controller  # noqa: E402
from strelc.learn.dagger import tracking_runs  # noqa: E402
from strelc.learn.features import Normalizer, control_scale, state_features  # noqa: E402
from strelc.learn.finetune import run_loop  # noqa: E402
from strelc.learn.model import LSTMController, NumpyLSTM  # noqa: E402
from strelc.synth.mpc import apply_open_loop  # noqa: E402

OLD = np.load(Path(__file__).parent / "fixtures" / "old_loops.npz")


def controller(s, seed: int = 3, features: bool = False) -> Controller:  # type: ignore[no-untyped-def]
    """A random (untrained) LSTM 2 x 16 with a normaliser fitted to scattered positions."""
    torch.manual_seed(seed)
    pos = s.sample_initial(20, seed=5)[:, None].repeat(s.horizon + 1, 1)
    pos = pos + np.random.default_rng(1).normal(0, 0.3, pos.shape)
    feats = None
    if features:
        u = np.random.default_rng(2).uniform(-0.2, 0.2, (20, s.horizon, s.n_controlled, 2))
        pos = np.asarray(s.rollout(u, initial=pos[:, 0]).positions)
        feats = state_features(s, pos, u)
    norm = Normalizer.fit(pos, control_scale(s), s.horizon, s.controlled, feats)
    m = LSTMController(norm.n_inputs, 2 * s.n_controlled, 16, 2)
    m.eval()
    return Controller(NumpyLSTM(m), norm, s.fingerprint(), {}, m)


def starts(s, n: int = 6) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.stack([s.sample_initial(1, seed=1_000_000 + i)[0] for i in range(n)])


def old_disturbance(seed: int | None, noise: float, horizon: int, n_controlled: int) -> np.ndarray:
    """The disturbance stream the fixture was made with (before strelc.seeds gave it its own key)."""
    rng = np.random.default_rng(None if seed is None else seed + 1_000_003)
    return noise * rng.standard_normal((horizon, n_controlled, 2))


@pytest.mark.parametrize("name", ["scenario", "hard"])
def test_policies_give_the_old_loops_bits(name: str) -> None:
    s = load_scenario(ROOT / "examples" / "manet" / f"{name}.toml")
    ctl, q = controller(s), starts(s)
    push = np.stack([old_disturbance(1_000_000 + i, 0.02, s.horizon, s.n_controlled) for i in range(6)])
    for key, d in (("cl", None), ("cln", push)):
        for fast in (True, False):  # the registered fast form and the plain loop
            run = simulate_controller(s, ctl, q, d, fast=fast)
            np.testing.assert_array_equal(run.positions, OLD[f"{key}_{name}_p"])
            np.testing.assert_array_equal(run.controls, OLD[f"{key}_{name}_u"])
    with torch.no_grad():
        loop = run_loop(s, ctl.torch_model, ctl.normalizer, torch.as_tensor(q))
        for got, key in zip(loop[:3], "puz", strict=True):
            np.testing.assert_array_equal(got.numpy(), OLD[f"tl_{name}_{key}"])
        loop = run_loop(s, ctl.torch_model, ctl.normalizer, torch.as_tensor(q), 0.05, torch.Generator().manual_seed(7))
        for got, key in zip((loop.positions, loop.controls, loop.noise), "pun", strict=True):
            np.testing.assert_array_equal(got.numpy(), OLD[f"tle_{name}_{key}"])
    rng = np.random.default_rng(0)  # the draws the fixture's script made, in its order
    rng.uniform(-0.3, 0.3, size=(3, 13, 2, 2))
    rng.normal(size=(7, 2))
    if name == "hard":
        rng.uniform(-0.2, 0.2, size=(s.horizon, 2, 2))
        rng.uniform(-0.2, 0.2, size=(6, s.horizon, 2, 2))
    plan = rng.uniform(-0.2, 0.2, size=(s.horizon, 2, 2))
    np.testing.assert_array_equal(apply_open_loop(s, q[0], plan, push[0]), OLD[f"ol_{name}"])
    plans = np.asarray(s.rollout(rng.uniform(-0.2, 0.2, size=(6, s.horizon, 2, 2)), initial=q).positions)
    tq, tu, te = tracking_runs(s, plans, OLD[f"cl_{name}_p"], 2, 0.03, 11)
    np.testing.assert_array_equal(tq, OLD[f"tr_{name}_q"])
    np.testing.assert_array_equal(tu, OLD[f"tr_{name}_u"])
    assert te is None


def test_receding_horizon_gives_the_old_loops_bits(monkeypatch: pytest.MonkeyPatch) -> None:
    import strelc.synth.mpc
    from strelc.synth.mpc import RecedingHorizon
    from strelc.synth.sqp import SQP

    monkeypatch.setattr(strelc.synth.mpc, "disturbance", old_disturbance)

    s = load_scenario(ROOT / "examples" / "manet" / "scenario.toml")
    r = RecedingHorizon(first=SQP(iterations=10), replan=SQP(iterations=3)).run(s, seed=1_000_001, noise=0.02)
    np.testing.assert_array_equal(r.positions, OLD["mpc_p"])
    np.testing.assert_array_equal(r.controls, OLD["mpc_u"])
    np.testing.assert_array_equal(r.open_loop_positions, OLD["mpc_olp"])
    np.testing.assert_array_equal([r.robustness, r.exact_robustness], OLD["mpc_v"])


def with_model(s, model: str, dt: float = 1.0):  # type: ignore[no-untyped-def]
    return dataclasses.replace(s, dynamics=Dynamics(model, s.dynamics.bounds, dt), _monitors={})


@pytest.mark.parametrize("model", ["single_integrator", "double_integrator", "unicycle"])
def test_folded_policy_against_the_plain_encoder(model: str) -> None:
    """The folded float32 network (the encoder folded into its first layer) against
    Normalizer.inputs and the plain float64 network, on every model (state features included)."""
    s = with_model(load_scenario(ROOT / "examples" / "manet" / "scenario.toml"), model, 0.5)
    ctl, q = controller(s, features=model != "single_integrator"), starts(s, 4)
    assert ctl.normalizer.n_features == {"single_integrator": 0, "double_integrator": 4, "unicycle": 4}[model]
    folded = simulate(s, LSTMPolicy(s, ctl), q, fast=False)
    plain = simulate(s, LSTMPolicy(s, ctl, folded=False), q)
    np.testing.assert_allclose(folded.positions, plain.positions, atol=1e-5)
    np.testing.assert_allclose(folded.controls, plain.controls, atol=1e-5)
    with torch.no_grad():  # and the torch policy (fine-tuning's), which reads the same encoder
        loop = run_loop(s, ctl.torch_model, ctl.normalizer, torch.as_tensor(q))
    np.testing.assert_allclose(loop.positions.numpy(), plain.positions, atol=1e-5)
    assert (fast_form(s, LSTMPolicy(s, ctl)) is not None) == (model == "single_integrator")


def test_disturbance_on_the_state_of_every_model() -> None:
    s = load_scenario(ROOT / "examples" / "manet" / "scenario.toml")
    q = starts(s, 2)
    zero = OpenLoop(np.zeros((s.horizon, 2, 2)))
    push = np.zeros((2, s.horizon, 2, 4))
    push[:, 0, :, 2] = 0.1  # a kick to the x velocity at step 0, none to the positions
    run = simulate(with_model(s, "double_integrator"), zero, q, push)
    np.testing.assert_allclose(run.positions[:, 3, list(s.controlled), 0] - q[:, list(s.controlled), 0], 0.2)
    np.testing.assert_allclose(run.states[:, -1, :, 2], 0.1)
    on_positions = np.full((2, s.horizon, 2, 2), 0.01)  # (.., 2): on the positions of any model
    uni = simulate(with_model(s, "unicycle"), zero, q, on_positions)
    np.testing.assert_allclose(uni.positions[:, -1, list(s.controlled)] - q[:, list(s.controlled)], 0.13)
    np.testing.assert_array_equal(uni.states[:, :, :, 2], 0.0)  # headings untouched
    np.testing.assert_array_equal(closed_loop(with_model(s, "unicycle"), controller(with_model(s, "unicycle"),
                                  features=True), q, on_positions)[0].shape, (2, 14, 7, 2))


@pytest.mark.parametrize("model", ["single_integrator", "double_integrator", "unicycle"])
def test_tracking_law_returns_to_the_plan(model: str) -> None:
    """From the plan's own states the tracking law reproduces the plan (zero noise), on every model."""
    s = with_model(load_scenario(ROOT / "examples" / "manet" / "scenario.toml"), model, 0.5)
    q = starts(s, 3)
    u = np.random.default_rng(4).uniform(-0.1, 0.1, (3, s.horizon, 2, 2))
    plans = np.asarray(s.rollout(u, initial=q).positions)
    from strelc.backends import get_backend

    B = get_backend("numpy")
    states = np.asarray(s.dynamics.states(B, s.initial_state(B, q), u))
    policy = Tracking(s, states, u)
    run = simulate(s, policy, q)
    np.testing.assert_allclose(run.positions, plans, atol=1e-9)
    off = states[:, 4] + np.array([0.05, -0.05] + [0.0] * (s.dynamics.state_size - 2))
    step = track(s, off, states, u, 4)
    assert step.shape == (3, 2, 2) and np.all(np.abs(step) <= 0.2)


def test_bad_input_is_one_line() -> None:
    s = load_scenario(ROOT / "examples" / "manet" / "scenario.toml")
    q = starts(s, 2)
    with pytest.raises(StrelError, match=r"OpenLoop.act returned controls of shape \(2, 1, 2\) at step 0; the "
                                         r"scenario needs \(2, 2, 2\)"):
        simulate(s, OpenLoop(np.zeros((s.horizon, 1, 2))), q)
    with pytest.raises(StrelError, match=r"initial positions must have shape \(B, 7, 2\) for scenario 'manet', "
                                         r"got \(2, 6, 2\)"):
        simulate(s, OpenLoop(np.zeros((s.horizon, 2, 2))), q[:, :6])
    with pytest.raises(StrelError, match=r"a disturbance must have shape \(2, 13, 2, 2\)"):
        simulate(s, OpenLoop(np.zeros((s.horizon, 2, 2))), q, np.zeros((2, 13, 2, 3)))
    with pytest.raises(StrelError, match="the controller reads 0 state features, the scenario's double_integrator "
                                         "dynamics give 4"):
        LSTMPolicy(with_model(s, "double_integrator"), controller(s))
