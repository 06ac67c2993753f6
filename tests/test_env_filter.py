"""strelc.env behind the separation filter: the checkers, a hand-worked head-on step, the filtered
closed loop's trajectories, one filter call per vector step, bad input."""

from __future__ import annotations

import dataclasses
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

import strelc.env
from strelc.agents import heading_controls, load_scenario, scenario_from_dict
from strelc.agents.separation import Filtered, SeparationFilter
from strelc.agents.simulate import OpenLoop, simulate
from strelc.backends import get_backend
from strelc.diagnostics import StrelError
from strelc.env import EnvError
from strelc.learn.closed_loop import initial_states

ROOT = Path(__file__).resolve().parents[1]
HARD = ROOT / "examples" / "manet" / "hard.toml"
SHIELD = SeparationFilter(0.15)
R = 0.151  # separation + slack
HEAD_ON = 151  # the sampler puts the two endDevices 0.344 apart, every fixed agent more than 1.3 away


@pytest.fixture(scope="module")
def scenario():  # type: ignore[no-untyped-def]
    return load_scenario(HARD)


def straight(scenario, q0: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The hand-made baseline: straight lines to the goal disc (H, nc, 2), arriving at step 12."""
    qc = q0[list(scenario.controlled)]
    return heading_controls(scenario, 0.2 * qc / np.linalg.norm(qc, axis=-1, keepdims=True), 12, initial=q0)


def test_gymnasium_checker_behind_the_filter(scenario) -> None:  # type: ignore[no-untyped-def]
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # an unbounded observation box and no render modes are warned about
        check_env(strelc.env.make(scenario, shield=SHIELD), skip_render_check=True)


def test_pettingzoo_parallel_api_behind_the_filter(scenario) -> None:  # type: ignore[no-untyped-def]
    from pettingzoo.test import parallel_api_test

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(strelc.env.make_parallel(scenario, shield=SHIELD), num_cycles=20)


def test_head_on_the_two_endDevices_stop_separation_plus_slack_apart(scenario) -> None:  # type: ignore[no-untyped-def]
    """Each heads for the other at 0.1: they would end 0.344 - 0.2 = 0.144 < 0.151 apart.  Each takes half
    the correction along their line, so the midpoint stays and they end exactly 0.151 apart: control
    (d - r) / 2 towards the other."""
    env = strelc.env.make(scenario, shield=SHIELD)
    env.reset(seed=HEAD_ON)
    q = env.teams.positions[0, 0].copy()
    d = np.linalg.norm(q[1] - q[0])
    assert d == pytest.approx(0.344, abs=1e-3)
    e = (q[1] - q[0]) / d
    u = np.stack([0.1 * e, -0.1 * e])
    _, _, _, _, info = env.step(u)
    by_hand = np.stack([(d - R) / 2 * e, -(d - R) / 2 * e])
    np.testing.assert_allclose(env.teams.controls[0, 0], by_hand, atol=1e-12)
    p = env.teams.positions[0, 1]
    assert np.linalg.norm(p[1] - p[0]) == pytest.approx(R, abs=1e-12)
    assert np.linalg.norm(p[:2, None] - p[None, 2:], axis=-1).min() > 1.0  # the fixed agents played no part
    np.testing.assert_array_equal(p[2:], q[2:])
    # the env's step is the filter called directly on the same controls, bit for bit
    direct = SHIELD.bind(scenario)(get_backend("numpy"), q[None], u[None])[0]
    np.testing.assert_array_equal(env.teams.controls[0, 0], direct)
    np.testing.assert_array_equal(p[:2], q[:2] + direct)
    assert info["filter_correction"] == pytest.approx(np.sqrt(2) * (0.1 - (d - R) / 2), abs=1e-12)
    # a step the filter leaves alone: no correction
    _, _, _, _, info = env.step(np.stack([-0.05 * e, 0.05 * e]))
    assert info["filter_correction"] == 0.0


def test_the_filtered_env_runs_the_filtered_closed_loop(scenario) -> None:  # type: ignore[no-untyped-def]
    """Straight lines through the teams behind the filter give Filtered(OpenLoop(plan)) run by simulate
    from the same starts, step for step; the vector, single and parallel envs give the same."""
    from strelc.learn.closed_loop import score

    seeds = list(range(1000000, 1000008))
    q0 = initial_states(scenario, seeds)
    plan = np.stack([straight(scenario, q) for q in q0])  # (B, H, nc, 2)
    run = simulate(scenario, Filtered(scenario, OpenLoop(plan.copy()), SHIELD), q0)
    bare = simulate(scenario, OpenLoop(plan.copy()), q0)
    teams = strelc.env.Teams(scenario, len(seeds), shield=SHIELD)  # the core every env steps (no autoreset)
    vec = strelc.env.make_vector(scenario, len(seeds), shield=SHIELD)
    teams.reset(np.array(seeds))
    vec.reset(seed=seeds[0])
    moved = []
    for k in range(scenario.horizon):
        out = teams.step(plan[:, k])
        *_, infos = vec.step(plan[:, k])
        np.testing.assert_array_equal(infos["filter_correction"], np.linalg.norm(out.correction, axis=-1))
        moved.append(infos["filter_correction"])
    np.testing.assert_array_equal(teams.positions, np.asarray(run.positions))
    np.testing.assert_array_equal(teams.controls, np.asarray(run.controls))
    scores = score(scenario, np.asarray(run.positions))
    np.testing.assert_allclose(infos["exact_robustness"], scores["exact_robustness"], atol=1e-12)
    changed = np.stack(moved, axis=1) > 0  # (B, H)
    assert changed.any() and not changed.all()  # the filter had work to do here, and not everywhere
    np.testing.assert_allclose(np.stack(moved, axis=1),
                               np.linalg.norm(np.asarray(run.controls) - np.asarray(bare.controls), axis=(-2, -1)),
                               atol=1e-12)
    p = teams.positions
    gaps = np.linalg.norm(p[:, :, :2, None] - p[:, :, None, :], axis=-1)
    gaps[..., [0, 1], [0, 1]] = np.inf
    assert gaps[:, 1:].min() >= R - 1e-12  # every step keeps separation + slack
    j = int(np.flatnonzero(changed.any(axis=1))[0])
    single, par = strelc.env.make(scenario, shield=SHIELD), strelc.env.make_parallel(scenario, shield=SHIELD)
    single.reset(seed=seeds[j])
    par.reset(seed=seeds[j])
    for k in range(scenario.horizon):
        _, _, _, _, info = single.step(plan[j, k])
        *_, infos_par = par.step({"agent_1": plan[j, k, 0], "agent_2": plan[j, k, 1]})
        assert info["filter_correction"] == moved[k][j]
        own = [infos_par[a]["filter_agent_correction"] for a in ("agent_1", "agent_2")]
        assert infos_par["agent_1"]["filter_correction"] == info["filter_correction"]
        assert np.hypot(*own) == pytest.approx(info["filter_correction"], abs=1e-15)
    np.testing.assert_array_equal(single.teams.positions[0], teams.positions[j])
    np.testing.assert_array_equal(par.teams.positions[0], teams.positions[j])


def test_the_vector_env_filters_all_teams_in_one_call(scenario) -> None:  # type: ignore[no-untyped-def]
    vec = strelc.env.make_vector(scenario, 6, shield=SHIELD)
    calls = []
    inner = vec.teams.projection
    assert inner is not None

    def spy(B, positions, u):  # type: ignore[no-untyped-def]
        calls.append(u.shape)
        return inner(B, positions, u)

    vec.teams.projection = spy  # type: ignore[assignment]
    vec.reset(seed=0)
    for _ in range(3):
        vec.step(np.zeros((6, 2, 2)))
    assert calls == [(6, 2, 2)] * 3


def test_without_the_filter_nothing_is_reported(scenario) -> None:  # type: ignore[no-untyped-def]
    env = strelc.env.make(scenario)
    env.reset(seed=HEAD_ON)
    assert env.teams.projection is None and "filter_correction" not in env.step(np.zeros((2, 2)))[4]


def test_bad_filters_are_one_line(scenario) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(StrelError, match=r"separation must be a positive number, got -0\.1$"):
        SeparationFilter(-0.1)
    with pytest.raises(EnvError, match=r"shield must be a strelc.agents.separation.SeparationFilter, got float 0.15$"):
        strelc.env.make(scenario, shield=0.15)  # type: ignore[arg-type]
    data = tomllib.loads(HARD.read_text())
    data["dynamics"]["model"] = "unicycle"
    uni = scenario_from_dict(data, str(HARD), base=HARD.parent)
    vector = lambda s, shield: strelc.env.make_vector(s, 2, shield=shield)  # noqa: E731
    for make in (strelc.env.make, strelc.env.make_parallel, vector):
        with pytest.raises(EnvError) as e:
            make(uni, shield=SHIELD)
        assert "\n" not in str(e.value) and "needs position control" in str(e.value) and "unicycle" in str(e.value)
    tanh = dataclasses.replace(scenario, dynamics=dataclasses.replace(
        scenario.dynamics, bounds=dataclasses.replace(scenario.dynamics.bounds, mode="tanh")), _monitors={})
    with pytest.raises(EnvError, match="needs clipped control bounds"):
        strelc.env.make(tanh, shield=SHIELD)


def test_the_straight_lines_behind_the_filter_pass_257_of_the_held_out_starts(scenario) -> None:  # type: ignore[no-untyped-def]
    """docs/rl.md's (and benchmarks/env_filter.py's) numbers: the baseline through the vector env from
    strelc evaluate's 275 held-out starts, bare and behind SeparationFilter(0.15)."""
    seeds = np.arange(1_000_000, 1_000_275)
    q0 = initial_states(scenario, seeds)
    plan = np.stack([straight(scenario, q) for q in q0])
    wins = []
    for shield in (None, SHIELD):
        vec = strelc.env.make_vector(scenario, len(seeds), shield=shield)
        vec.reset(seed=int(seeds[0]))
        for k in range(scenario.horizon):
            *_, infos = vec.step(plan[:, k])
        wins.append(int(np.sum(infos["exact_robustness"] > 0)))
    assert wins == [130, 257]
