"""The control problems of docs/agents.md: state costs, unbounded controls, initial velocities, constraints
that bind (checked on the written trace), one agent without a [graph]."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scenarios import write_far

from strelc.agents import load_scenario
from strelc.cli import main
from strelc.synth import Problem, solve

pytest.importorskip("jax")

LIMITS = "[constraints]\nposition = [[-1.0, 10.0], [-1.0, 1.0]]\nspeed = 1.0\n"


def _files(tmp_path: Path, limits: str = LIMITS) -> Path:
    return write_far(tmp_path, extra=limits)


@pytest.mark.parametrize("method", ["sqp", "scp", "pso+sqp"])
def test_a_position_box_and_a_speed_limit_bind_on_the_written_trace(tmp_path: Path, method: str, capsys) -> None:  # type: ignore[no-untyped-def]
    """max x6 + y6 with y <= 1 and |v| <= 1: the agent climbs to the box's top and runs at the speed limit.
    Read back from trace.npz (the signals x, y; v_k = q_k+1 - q_k with dt = 1), not from the optimiser."""
    out = tmp_path / method
    assert main(["synth", str(_files(tmp_path)), "--method", method, "--seed", "0", "--out", str(out), "--quiet",
                 "--no-plot"]) == 0
    assert "satisfied; constraints hold" in capsys.readouterr().out
    with np.load(out / "trace.npz") as z:
        q = np.stack([z["signal/x"], z["signal/y"]], axis=-1)[:, 0]  # (T, 2) of the one agent
    speeds = np.linalg.norm(np.diff(q, axis=0), axis=-1)
    assert speeds.max() <= 1.0 + 1e-6 and speeds.max() >= 0.99  # the speed limit binds
    assert q[:, 1].max() <= 1.0 + 1e-6 and q[:, 1].max() >= 0.99  # the box's top binds
    assert q[-1].sum() > 5.0  # and the spec holds: x6 + y6 >= 5
    summary = json.loads((out / "summary.json").read_text())
    assert summary["constraints_satisfied"] is True and summary["satisfied"] is True
    assert summary["seed"] is None and summary["optimizer_seed"] == 0  # a fixed start takes --seed for the optimiser
    with np.load(out / "controls.npz") as z:
        np.testing.assert_allclose(z["states"][:, 0, :2], q, atol=1e-12)
        np.testing.assert_allclose(z["states"][:-1, 0, 2:], np.diff(q, axis=0), atol=1e-12)  # v_k = q_k+1 - q_k


def test_without_the_constraints_the_same_problem_leaves_the_box(tmp_path: Path) -> None:
    s = load_scenario(_files(tmp_path, limits=""))
    r = solve(Problem.from_scenario(s), "sqp")
    q = np.asarray(r.trace.positions)[:, 0]
    assert q[:, 1].max() > 1.5 and np.linalg.norm(np.diff(q, axis=0), axis=-1).max() > 1.5
    assert r.constraints_satisfied  # nothing to violate


def test_the_pso_penalty_reports_a_violation_it_cannot_remove(tmp_path: Path) -> None:
    """A speed limit of 0.1 cannot hold where the start already moves at 0.5: the result says so."""
    f = _files(tmp_path, limits="[constraints]\nspeed = 0.1\n")
    f.write_text(f.read_text().replace("velocities = [[0.0, 0.0]]", "velocities = [[0.5, 0.0]]"))
    r = solve(Problem.from_scenario(load_scenario(f)), "sqp")
    assert not r.constraints_satisfied and r.constraint_violation == pytest.approx(0.4, abs=1e-9)  # |v_0| - 0.1


ROOT = Path(__file__).resolve().parents[1]


def test_heading_start_aims_at_the_goal_box_the_spec_states() -> None:
    from strelc.synth.starts import start_point

    s = load_scenario(ROOT / "examples" / "stl" / "reach_avoid.toml")
    p = Problem.from_scenario(s)
    u = p.controls(start_point(p, "heading"))
    np.testing.assert_allclose(u[0, 0], (np.array([7.5, 8.5]) - [1.0, 2.0]) / 10)  # the goal box's centre in H steps
    assert np.all(u[1:] == 0) and s.signals.builtin == ("x", "y")  # a double integrator holds the velocity
    np.testing.assert_allclose(np.asarray(s.rollout(u).positions)[-1, 0], [1.0, 2.0] + 9 * u[0, 0])
    assert np.all(start_point(p, "zero") == 0)
    a, b = start_point(p, "random", seed=3), start_point(p, "random", seed=3)
    assert np.array_equal(a, b) and np.all(np.abs(a) <= 1.0)


def test_cli_start_is_for_local_methods(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["synth", str(_files(tmp_path)), "--start", "heading", "--out", str(tmp_path / "o")]) == 1
    assert capsys.readouterr().err.strip() == ("error: --start applies to sqp, scp and lbfgs, not to auto "
                                               "(name one with --method)")
    assert main(["synth", str(_files(tmp_path)), "--method", "pso+sqp", "--start", "heading", "--out",
                 str(tmp_path / "o")]) == 1
    assert capsys.readouterr().err.strip() == ("error: --start applies to sqp, scp and lbfgs, not to pso+sqp "
                                               "(PSO draws its own swarm)")


def test_straight_line_particles_hold_a_velocity_on_a_double_integrator(tmp_path: Path) -> None:
    s = load_scenario(_files(tmp_path, limits=""))
    p = Problem.from_scenario(s)
    w = np.random.default_rng(0).uniform(-1, 1, (6, 1, 2))
    np.testing.assert_allclose(np.asarray(s.rollout(p.straight_lines(w)).states)[1:, :, 2:], w, atol=1e-15)


CHEAP = """horizon = 2
[spec]
file = "reach.strel"
[semantics]
name = "robust"
[agents]
count = 1
[initial]
positions = [[0.0, 0.0]]
[dynamics]
model = "single_integrator"
dt = 1.0
bounds = "none"
[cost]
control = 10.0
"""


@pytest.mark.parametrize("method", ["sqp", "pso+sqp", "scp", "lbfgs"])
def test_min_robustness_returns_a_satisfying_end_the_cost_would_not_buy(tmp_path: Path, method: str) -> None:
    """max (x_2 - 1) - 10 |u|^2 with x_2 = u_0 + u_1: the optimum u = (0.05, 0.05) ends at x_2 = 0.1, rho = -0.9.
    With min_robustness = 0.1 the cheapest end with rho >= 0.1 is u = (0.55, 0.55): rho = 0.1, cost 6.05."""
    (tmp_path / "reach.strel").write_text("signal x, y;\nspec arrive = F[2, 2] (x >= 1);\n")
    f = tmp_path / "reach.toml"
    f.write_text(CHEAP)
    free = solve(Problem.from_scenario(load_scenario(f)), method, seed=0)
    assert not free.satisfied and free.exact_robustness == pytest.approx(-0.9, abs=1e-4)
    f.write_text(CHEAP + "[synth]\nmin_robustness = 0.1\n")
    s = load_scenario(f)
    assert s.min_robustness == 0.1
    r = solve(Problem.from_scenario(s), method, seed=0)
    assert r.satisfied and r.exact_robustness == pytest.approx(0.1, abs=1e-4)
    np.testing.assert_allclose(r.controls[:, 0, 0], [0.55, 0.55], atol=1e-3)
    assert r.cost == pytest.approx(6.05, abs=1e-2) and r.constraints_satisfied


def test_pso_sqp_repairs_an_end_the_cost_bought(tmp_path: Path) -> None:
    """max (x_2 - 1) - 4 |u|^2 with x_2 = u_0 + u_1: the optimum u = (0.125, 0.125) ends at x_2 = 0.25, rho = -0.75,
    cost 0.125 (a shortfall within 10 x the cost), so PSO+SQP's repair runs: the cheapest end with rho >= 0.05 is
    u = (0.525, 0.525), cost 4 x 2 x 0.525^2 = 2.205 (exact semantics: the smooth robustness is the exact one)."""
    from strelc.synth import PSOSQP

    (tmp_path / "reach.strel").write_text("signal x, y;\nspec arrive = F[2, 2] (x >= 1);\n")
    f = tmp_path / "reach.toml"
    f.write_text(CHEAP.replace("control = 10.0", "control = 4.0"))
    s = load_scenario(f)
    off = solve(Problem.from_scenario(s), PSOSQP(repair=None), seed=0)
    assert not off.satisfied and off.exact_robustness == pytest.approx(-0.75, abs=1e-4) and "repair" not in off.info
    r = solve(Problem.from_scenario(s), "pso+sqp", seed=0)
    assert r.satisfied and r.exact_robustness == pytest.approx(0.05, abs=1e-4)
    np.testing.assert_allclose(r.controls[:, 0, 0], [0.525, 0.525], atol=1e-3)
    assert r.cost == pytest.approx(2.205, abs=1e-2) and r.summary()["repair"] == "satisfied"
    # a shortfall far above the cost (10 |u|^2: rho = -0.9 against cost 0.05) is left alone, and said so
    f.write_text(CHEAP)
    left = solve(Problem.from_scenario(load_scenario(f)), "pso+sqp", seed=0)
    assert not left.satisfied and left.info["repair"] == "skipped"


def test_pso_sqp_leaves_a_satisfying_end_as_it_is(tmp_path: Path) -> None:
    from strelc.synth import PSOSQP

    s = load_scenario(_files(tmp_path, limits=""))
    a = solve(Problem.from_scenario(s), PSOSQP(repair=None), seed=1)
    b = solve(Problem.from_scenario(s), "pso+sqp", seed=1)
    assert a.satisfied and "repair" not in b.info
    np.testing.assert_array_equal(a.controls, b.controls)


def test_the_cost_of_tanh_bounded_controls_is_of_what_the_agents_applied(tmp_path: Path) -> None:
    """tanh bounds are not idempotent: a Result's controls are applied already, so its cost is 10 sum |u|^2 of
    them (``Scenario.cost(applied=True)``), not of tanh squashed twice."""
    (tmp_path / "reach.strel").write_text("signal x, y;\nspec arrive = F[2, 2] (x >= 1);\n")
    f = tmp_path / "reach.toml"
    f.write_text(CHEAP.replace('bounds = "none"', 'bounds = [-0.4, 0.4]\nbound_mode = "tanh"'))
    s = load_scenario(f)
    r = solve(Problem.from_scenario(s), "sqp", seed=0)
    u = r.controls
    assert np.all(np.abs(u) < 0.4) and np.abs(u).max() > 0.01
    assert r.cost == pytest.approx(10.0 * float(np.sum(u**2)), rel=1e-12)
    assert float(s.cost(u, applied=True)) == pytest.approx(r.cost, rel=1e-12)
    squashed = 0.4 * np.tanh(u / 0.4)
    assert float(s.cost(u)) == pytest.approx(10.0 * float(np.sum(squashed**2)), rel=1e-12) and float(s.cost(u)) < r.cost
