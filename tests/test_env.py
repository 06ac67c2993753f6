"""strelc.env: Gymnasium's and PettingZoo's checkers, seeding, rewards against the monitors, bad input."""

from __future__ import annotations

import copy
import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

import strelc.env
from strelc.agents import heading_controls, load_scenario, trace_of
from strelc.env import EnvError
from strelc.learn.closed_loop import closed_loop, initial_states, score

ROOT = Path(__file__).resolve().parents[1]
HARD = ROOT / "examples" / "manet" / "hard.toml"
SHIPPED = ROOT / "examples" / "manet" / "scenario.toml"
SHIPPED_MODEL = ROOT / "examples" / "manet" / "rnn.pt"


@pytest.fixture(scope="module")
def scenario():  # type: ignore[no-untyped-def]
    return load_scenario(HARD)


def straight(scenario, q0: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The hand-made baseline: straight lines to the goal disc (H, nc, 2)."""
    qc = q0[list(scenario.controlled)]
    targets = 0.2 * qc / np.linalg.norm(qc, axis=-1, keepdims=True)
    return heading_controls(scenario, targets, 12, initial=q0)


def episode(env, seed: int, controls: np.ndarray) -> tuple[list[np.ndarray], list[float], dict]:  # type: ignore[no-untyped-def]
    obs, _ = env.reset(seed=seed)
    seen, rewards, info = [obs], [], {}
    for k, u in enumerate(controls):
        obs, r, terminated, truncated, info = env.step(u)
        assert terminated == (k == len(controls) - 1) and not truncated
        seen.append(obs)
        rewards.append(r)
    return seen, rewards, info


@pytest.mark.parametrize("reward", ["sparse", "dense"])
def test_gymnasium_checker(scenario, reward: str) -> None:  # type: ignore[no-untyped-def]
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # an unbounded observation box and no render modes are warned about
        check_env(strelc.env.make(scenario, reward=reward), skip_render_check=True)


def test_pettingzoo_parallel_api(scenario) -> None:  # type: ignore[no-untyped-def]
    from pettingzoo.test import parallel_api_test

    env = strelc.env.make_parallel(scenario)
    assert env.possible_agents == ["agent_1", "agent_2"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the test warns where an agent misses a key or outlives the episode
        parallel_api_test(env, num_cycles=40)


def test_reset_seed_twice_gives_the_same_episode(scenario) -> None:  # type: ignore[no-untyped-def]
    env = strelc.env.make(scenario, reward="dense")
    u = np.random.default_rng(3).uniform(-0.3, 0.3, size=(scenario.horizon, 2, 2))
    a, b = episode(env, 17, u), episode(env, 17, u)
    assert all(np.array_equal(x, y) for x, y in zip(a[0], b[0], strict=True)) and a[1] == b[1]
    c = episode(env, 18, u)
    assert not np.array_equal(a[0][0], c[0][0])
    # the start is the sampler's seed-17 draw (a dataset's job 17); a plain reset() goes on with seed 18
    q0 = scenario.sample_initial(1, seed=17)[0]
    assert np.array_equal(env.reset(seed=17)[0], env.teams.encoder.inputs(q0, 0).astype(np.float32))
    assert env.reset()[1]["seed"] == 18 and np.array_equal(env.teams.positions[0, 0], initial_states(scenario, [18])[0])


def test_sparse_reward_is_the_synthesis_objective(scenario) -> None:  # type: ignore[no-untyped-def]
    env = strelc.env.make(scenario)
    q0 = scenario.sample_initial(1, seed=4)[0]
    u = straight(scenario, q0)
    _, rewards, info = episode(env, 4, u)
    tr = scenario.rollout(u, initial=q0)
    rho = float(scenario.monitor("numpy")(tr).team[0])
    assert info["robustness"] == pytest.approx(rho, abs=1e-12)
    assert info["exact_robustness"] == pytest.approx(float(scenario.monitor("numpy", beta=None)(tr).team[0]), abs=1e-12)
    assert np.sum(rewards) == pytest.approx(rho - float(scenario.cost(u)), abs=1e-12)
    assert rewards[:-1] == pytest.approx(-scenario.gamma * np.sum(u[:-1] ** 2, axis=(1, 2)), abs=1e-15)
    assert np.array_equal(env.teams.positions[0], tr.positions)


def test_dense_reward_follows_the_online_monitor(scenario) -> None:  # type: ignore[no-untyped-def]
    env = strelc.env.make(scenario, reward="dense")
    q0 = scenario.sample_initial(1, seed=9)[0]
    u = straight(scenario, q0)
    _, rewards, info = episode(env, 9, u)
    positions = env.teams.positions[0]
    cost = scenario.gamma * np.sum(u**2, axis=(1, 2))
    live = scenario.monitor("numpy").online(scenario.attribute_arrays)
    tr = trace_of(scenario, positions)
    phi = []
    for k in range(scenario.horizon + 1):  # the value of step 0 if the trace ended after sample k
        probe = copy.deepcopy(live)
        probe.update({s: v[k] for s, v in tr.signals.items()}, tr.adjacency[k], {e: v[k] for e, v in tr.edges.items()})
        live = probe
        first = copy.deepcopy(live).finish()
        phi.append(float(next(s.team for s in first if s.t == 0)) if k < scenario.horizon else None)
    phi[-1] = info["robustness"]
    np.testing.assert_allclose(np.array(rewards) + cost, np.diff(phi), atol=1e-12)
    assert np.sum(rewards) == pytest.approx(info["robustness"] - phi[0] - cost.sum(), abs=1e-12)


def test_vector_env_steps_the_single_env_teams(scenario) -> None:  # type: ignore[no-untyped-def]
    n = 5
    vec = strelc.env.make_vector(scenario, n)
    obs, info = vec.reset(seed=100)
    assert obs.shape == (n, vec.single_observation_space.shape[0]) and list(info["seed"]) == list(range(100, 105))
    q0 = initial_states(scenario, range(100, 105))
    u = np.stack([straight(scenario, q) for q in q0], axis=1)  # (H, n, nc, 2)
    for k in range(scenario.horizon):
        obs, r, term, trunc, infos = vec.step(u[k])
        assert term.all() == (k == scenario.horizon - 1) and not trunc.any()
    single = strelc.env.make(scenario)
    for j in range(n):
        seen, rewards, one = episode(single, 100 + j, u[:, j])
        assert np.array_equal(infos["final_obs"][j], seen[-1])
        assert infos["robustness"][j] == one["robustness"] and r[j] == rewards[-1]
    # all teams ended together and were reset to the next seeds
    assert list(infos["seed"]) == list(range(105, 110)) and np.array_equal(obs[0], single.reset(seed=105)[0])


def test_actions_outside_the_bounds_are_clipped(scenario) -> None:  # type: ignore[no-untyped-def]
    env = strelc.env.make(scenario)
    env.reset(seed=2)
    q = env.teams.positions[0, 0].copy()
    env.step(np.array([[5.0, -5.0], [0.1, 0.7]]))
    moved = env.teams.positions[0, 1] - q
    np.testing.assert_allclose(moved[[0, 1]], [[0.2, -0.2], [0.1, 0.2]])
    assert not moved[2:].any()


def test_the_lstm_acts_in_the_env_as_in_closed_loop() -> None:
    """With a model, the observation is exactly the network's input: its actions in the env give the
    closed loop's trajectory (the shipped controller of the shipped layout)."""
    import torch

    from strelc.learn.controller import load_controller

    ctl = load_controller(SHIPPED_MODEL)
    s = load_scenario(SHIPPED)
    env = strelc.env.make(s, model=SHIPPED_MODEL)
    obs, _ = env.reset(seed=1000000)
    positions, _ = closed_loop(s, ctl, initial_states(s, [1000000]))
    net, state = ctl.torch_model, None
    for _ in range(s.horizon):
        with torch.no_grad():
            y, state = net(torch.as_tensor(obs, dtype=torch.float32)[None, None], state)
        obs, *_ = env.step(y[0, 0].numpy().reshape(-1, 2) * ctl.normalizer.u_scale)
    np.testing.assert_allclose(env.teams.positions[0], positions[0], atol=1e-5)
    assert score(s, positions)["robustness"][0] == pytest.approx(env.teams.value(env.teams.positions)[0], abs=1e-4)


def test_bad_input_is_one_line(scenario, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    env = strelc.env.make(scenario)
    env.reset(seed=0)
    with pytest.raises(EnvError, match=r"action has shape \(4,\), expected \(2, 2\): the controls \(x, y\) "
                       r"of the controlled agents 1, 2$"):
        env.step(np.zeros(4))
    with pytest.raises(EnvError, match="non-finite"):
        env.step(np.full((2, 2), np.nan))
    with pytest.raises(EnvError, match="unknown reward mode 'shaped'"):
        strelc.env.make(scenario, reward="shaped")
    par = strelc.env.make_parallel(scenario)
    par.reset(seed=0)
    with pytest.raises(EnvError, match="missing agent_2"):
        par.step({"agent_1": np.zeros(2)})
    for _ in range(scenario.horizon):
        env.step(np.zeros((2, 2)))
    with pytest.raises(EnvError, match="call reset"):
        env.step(np.zeros((2, 2)))


def test_a_model_for_another_scenario_is_refused() -> None:
    other = dataclasses.replace(load_scenario(SHIPPED), horizon=10, _monitors={})
    with pytest.raises(EnvError) as e:
        strelc.env.make(other, model=SHIPPED_MODEL)
    assert "\n" not in str(e.value) and "trained for scenario 'manet'" in str(e.value) and "horizon 13 there, 10 here" \
        in str(e.value)


@pytest.mark.parametrize("model", ["double_integrator", "unicycle"])
def test_other_dynamics_step_as_the_rollout(model: str) -> None:
    import tomllib

    from strelc.agents import scenario_from_dict

    data = tomllib.loads(HARD.read_text())
    data["dynamics"]["model"] = model
    s = scenario_from_dict(data, str(HARD), base=HARD.parent)
    u = np.random.default_rng(5).uniform(-0.3, 0.3, size=(s.horizon, 2, 2))
    env = strelc.env.make(s)
    _, _, info = episode(env, 3, u)
    tr = s.rollout(u, initial=s.sample_initial(1, seed=3)[0])
    np.testing.assert_allclose(env.teams.positions[0], tr.positions, atol=1e-12)
    assert info["robustness"] == pytest.approx(float(s.monitor("numpy")(tr).team[0]), abs=1e-12)


def costly(model: str):  # type: ignore[no-untyped-def]
    """hard.toml on ``model`` with every cost term it allows: velocity (and a moving start) where the state
    has a velocity, position and terminal terms everywhere."""
    import tomllib

    from strelc.agents import scenario_from_dict

    data = tomllib.loads(HARD.read_text())
    data["dynamics"]["model"] = model
    data["cost"] = {"control": 0.3, "position": {"weight": 0.02, "target": [0.5, -0.25]},
                    "terminal": {"weight": 0.7, "target": [0.0, 0.1]}}
    if model == "double_integrator":
        data["cost"]["velocity"] = 0.4
        data["initial"]["velocities"] = [[0.15, -0.05], [-0.1, 0.2]]
    return scenario_from_dict(data, str(HARD), base=HARD.parent)


@pytest.mark.parametrize("model", ["single_integrator", "double_integrator", "unicycle"])
def test_sparse_return_is_the_objective_with_the_full_cost(model: str) -> None:
    s = costly(model)
    u = np.random.default_rng(6).uniform(-0.3, 0.3, size=(s.horizon, 2, 2))
    q0 = s.sample_initial(1, seed=8)[0]
    tr = s.rollout(u, initial=q0)
    rho = float(s.monitor("numpy")(tr).team[0])
    cost = float(s.cost(u, states=tr.states))
    # every term counts: without the state terms the cost is another number
    assert abs(cost - float(s.gamma * np.sum(tr.controls**2))) > 0.1
    env = strelc.env.make(s)
    _, rewards, info = episode(env, 8, u)
    np.testing.assert_allclose(env.teams.states[0], tr.states, atol=1e-12)
    assert info["robustness"] == pytest.approx(rho, abs=1e-12)
    assert np.sum(rewards) == pytest.approx(rho - cost, abs=1e-12)


def test_dense_costs_add_up_to_the_full_cost() -> None:
    """Each dense reward is Phi[k+1] - Phi[k] less step k's cost: the velocity and position terms of q_k, v_k
    (worked by hand here), the terminal term at the last step only."""
    s = costly("double_integrator")
    u = np.random.default_rng(7).uniform(-0.3, 0.3, size=(s.horizon, 2, 2))
    dense, sparse = strelc.env.make(s, reward="dense"), strelc.env.make(s)
    _, rewards, info = episode(dense, 5, u)
    _, sparse_rewards, _ = episode(sparse, 5, u)
    tr = s.rollout(u, initial=s.sample_initial(1, seed=5)[0])
    x = np.asarray(tr.states)  # (H+1, nc, 4): q, v
    a = np.asarray(tr.controls)
    assert np.array_equal(dense.teams.states[0], x)
    by_hand = (0.3 * np.sum(a**2, axis=(1, 2)) + 0.4 * np.sum(x[:-1, :, 2:] ** 2, axis=(1, 2))
               + 0.02 * np.sum((x[:-1, :, :2] - [0.5, -0.25]) ** 2, axis=(1, 2)))
    by_hand[-1] += 0.7 * np.sum((x[-1, :, :2] - [0.0, 0.1]) ** 2)
    np.testing.assert_allclose(-np.array(sparse_rewards[:-1]), by_hand[:-1], rtol=1e-13)
    phi = [float(dense.teams.value(dense.teams.positions[:, : k + 1])[0]) for k in range(s.horizon + 1)]
    np.testing.assert_allclose(np.array(rewards) + by_hand, np.diff(phi), atol=1e-12)
    cost = float(s.cost(u, states=tr.states))
    assert by_hand.sum() == pytest.approx(cost, abs=1e-12)
    assert np.sum(rewards) == pytest.approx(info["robustness"] - phi[0] - cost, abs=1e-12)
