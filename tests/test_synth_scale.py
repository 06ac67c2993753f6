"""Synthesis at scale: the ring layouts, the case study at finer steps, the knot parametrisation and
``--method auto``."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from strelc.agents import load_scenario
from strelc.agents.layouts import RING_TEAMS, Ring, fine, windows
from strelc.agents.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
SCALED = ROOT / "examples" / "ring" / "scaled.strel"
CASE = ROOT / "examples" / "manet" / "scenario.toml"


def test_the_scaled_spec_at_13_steps_is_the_case_study() -> None:
    case = load_scenario(CASE)
    data = tomllib.loads(CASE.read_text())
    data["spec"] = {"file": str(SCALED), "name": "phi", "params": {**windows(13), "goal": 0.4}}
    same = scenario_from_dict(data, str(CASE), base=CASE.parent)
    u = np.random.default_rng(0).uniform(-0.2, 0.2, size=(3, *case.zero_controls().shape))
    for beta in (None, 20.0):
        a = case.monitor("numpy", beta=beta)(case.rollout(u)).values
        b = same.monitor("numpy", beta=beta)(same.rollout(u)).values
        np.testing.assert_array_equal(a, b)


def test_fine_steps_scale_the_bound_and_the_windows() -> None:
    s = scenario_from_dict(fine(tomllib.loads(CASE.read_text()), 52, SCALED), str(CASE), base=CASE.parent)
    assert s.horizon == 52 and dict(s.spec_params) == {"T": 52, "T3": 12, "T12": 48, "goal": 0.4}
    assert s.dynamics.bounds is not None and np.allclose(s.dynamics.bounds.hi, 0.05)  # 0.2 x 13 / 52
    with pytest.raises(Exception, match="multiple of 13"):
        windows(50)


def test_ring_layouts_keep_their_agents_apart() -> None:
    for n, c in RING_TEAMS.items():
        ring = Ring(n, c)
        q = ring.starts(seed=3)
        assert q.shape == (n, 2) and ring.roles.count("endDevice") == c
        d = np.linalg.norm(q[:, None] - q[None], axis=-1) + np.eye(n) * 9
        assert d.min() >= 0.3 - 1e-12
        # the endDevices start outside every router and coordinator, which stay clear of the goal disc
        r = np.linalg.norm(q, axis=-1)
        assert r[:c].min() > r[c:].max() and r[c:].min() >= ring.goal + ring.gap - 10 * ring.jitter
    np.testing.assert_array_equal(Ring(14, 6).starts(1), Ring(14, 6).starts(1))
    assert Ring(7, 2).goal == 0.4 and Ring(100, 50).goal == pytest.approx(0.2 * np.sqrt(50) - 0.075)


def test_the_jitter_breaks_every_tie_between_distances_the_same_way_each_time() -> None:
    def distances(ring: Ring) -> np.ndarray:
        q = ring.infrastructure()
        return np.sort(np.linalg.norm(q[:, None] - q[None], axis=-1)[np.triu_indices(len(q), 1)])

    for n, c in RING_TEAMS.items():
        exact, moved = Ring(n, c, jitter=0.0), Ring(n, c)
        assert np.diff(distances(exact)).min() == 0.0  # exact circles: equal distances (ties on rule boundaries)
        assert np.diff(distances(moved)).min() > 0.0
        # the layout keeps its character: every agent within a few jitters of its place on the circle
        shift = np.linalg.norm(moved.infrastructure() - exact.infrastructure(), axis=-1)
        assert 0.0 < shift.max() < 5 * moved.jitter
    # a fixed generator, not the start seed: pinned values
    np.testing.assert_array_equal(Ring(14, 6).starts(1)[6:], Ring(14, 6).starts(2)[6:])
    np.testing.assert_allclose(Ring(14, 6).infrastructure()[:3], [[0.8649105215787449, -1.321048632913019e-05],
                                                                  [0.6116392467237751, 0.611585694470446],
                                                                  [-5.3566937316058145e-05, 0.8649341080621266]],
                               rtol=0, atol=1e-15)


# ----------------------------------------------------------------------------- knots

def test_the_hat_basis_interpolates_between_knots_by_hand() -> None:
    from strelc.synth.knots import hat_basis

    # 5 steps, 3 knots at t = 0, 2, 4: the odd steps are halfway between two knots
    np.testing.assert_array_equal(hat_basis(5, 3), [[1, 0, 0], [0.5, 0.5, 0], [0, 1, 0], [0, 0.5, 0.5], [0, 0, 1]])
    np.testing.assert_array_equal(hat_basis(3, 1), [[1], [1], [1]])  # one knot: the control held
    np.testing.assert_array_equal(hat_basis(3, 3), np.eye(3))  # a knot per step: the controls themselves
    with pytest.raises(ValueError, match=r"knots must be in 1\.\.3"):
        hat_basis(3, 4)


def test_the_knot_view_maps_controls_gradients_and_bounds_exactly() -> None:
    from strelc.synth.knots import KnotProblem
    from strelc.synth.optimize import FunctionProblem

    H, n = 5, 2  # decision = controls (5, 2, 2) flattened; loss = a . x, gradient a
    a = np.arange(H * n * 2, dtype=np.float64)
    base = FunctionProblem(lambda x: float(a @ x), lambda x: a, np.full(H * n * 2, -1.0), np.full(H * n * 2, 2.0))
    base_shape = (H, n, 2)
    view = KnotProblem(type("P", (), {"shape": base_shape, "dim": base.dim, "bounds": base.bounds,
                                      "f": base.f, "f_and_grad": base.f_and_grad})(), knots=3)
    assert view.shape == (3, n, 2) and view.dim == 12
    z = np.arange(12, dtype=np.float64)  # knot j of agent i, component c: 4 j + 2 i + c
    u = view.expand(z).reshape(H, n, 2)
    np.testing.assert_array_equal(u[0], [[0, 1], [2, 3]])  # step 0 = knot 0
    np.testing.assert_array_equal(u[1], [[2, 3], [4, 5]])  # step 1 = (knot 0 + knot 1) / 2
    np.testing.assert_array_equal(u[4], [[8, 9], [10, 11]])  # step 4 = knot 2
    f, g = view.f_and_grad(z)
    assert f == pytest.approx(a @ view.expand(z))
    # W^T a: knot 0 collects step 0 and half of step 1, knot 1 half of 1 and 3 and all of 2, ...
    A = a.reshape(H, 4)
    np.testing.assert_allclose(g.reshape(3, 4), [A[0] + A[1] / 2, A[1] / 2 + A[2] + A[3] / 2, A[3] / 2 + A[4]])
    np.testing.assert_array_equal(view.bounds[0], np.full(12, -1.0))
    np.testing.assert_allclose(view.project(view.expand(z) / 20), z / 20, atol=1e-12)  # exact on the span


# ----------------------------------------------------------------------------- auto

def test_auto_picks_by_the_decision_vector_and_says_so() -> None:
    from strelc.synth import choose
    from strelc.synth.auto import AUTO_MAX_DIM

    assert choose(52) == ("pso+sqp", f"52 decision variables <= {AUTO_MAX_DIM}")  # the case study
    assert choose(AUTO_MAX_DIM)[0] == "pso+sqp" and choose(AUTO_MAX_DIM + 1)[0] == "pso-knots+lbfgs"
    assert choose(624) == ("pso-knots+lbfgs", f"624 decision variables > {AUTO_MAX_DIM}")  # 24 agents x 13 steps


def test_auto_on_the_case_study_is_pso_sqp_with_the_same_controls(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    import json

    from strelc.cli import main

    outs = []
    for method in ("auto", "pso+sqp"):
        out = tmp_path / method.replace("+", "_")
        assert main(["synth", str(CASE), "--method", method, "--seed", "4", "--no-plot", "--quiet",
                     "--out", str(out)]) == 0
        outs.append(out)
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("manet [auto: pso+sqp, seed 4]: satisfied")
    auto, plain = (json.loads((o / "summary.json").read_text()) for o in outs)
    assert auto["method"] == "pso+sqp" and auto["auto"] == "52 decision variables <= 128" and "auto" not in plain
    a, b = (np.load(o / "controls.npz")["controls"] for o in outs)
    np.testing.assert_array_equal(a, b)


def test_a_small_ring_is_solved_by_auto() -> None:
    from strelc.synth import Problem, solve

    s = Ring(14, 6).scenario(SCALED, seed=0)
    r = solve(Problem.from_scenario(s), "auto", seed=0)
    assert r.method == "pso-knots+lbfgs" and r.info["auto"] == "156 decision variables > 128"
    assert r.satisfied and r.exact_robustness > 0 and r.info["satisfy"] == "not needed"


# ----------------------------------------------------------------------------- the satisfy stage

def test_the_cost_scaled_view_drops_the_share_of_the_cost_by_hand() -> None:
    from strelc.synth.optimize import FunctionProblem
    from strelc.synth.satisfy import CostScaled

    a = np.array([1.0, -2.0, 0.5])  # loss = ||x||^2 - a . x: the cost ||I x + 0||^2, the robustness a . x
    base = FunctionProblem(lambda x: float(x @ x - a @ x), lambda x: 2 * x - a, np.full(3, -5.0), np.full(3, 5.0),
                           quadratic=(np.eye(3), np.zeros(3)))
    view = CostScaled(base, 0.25)
    x = np.array([0.5, 1.0, -2.0])
    f, g = view.f_and_grad(x)
    assert f == pytest.approx(0.25 * 5.25 - (0.5 - 2.0 - 1.0))  # alpha ||x||^2 - a . x
    np.testing.assert_allclose(g, 0.5 * x - a)
    np.testing.assert_allclose(view.f(np.stack([x, 2 * x])), [f, 0.25 * 21.0 - 2 * (a @ x)])
    np.testing.assert_allclose(view.cost(x), [0.25 * 5.25])
    L, c = view.quadratic  # type: ignore[misc]
    assert np.sum((L @ x + c) ** 2) == pytest.approx(0.25 * 5.25)


def test_lbfgs_stops_at_the_first_iterate_where_until_holds() -> None:
    from strelc.synth import LBFGS
    from strelc.synth.optimize import FunctionProblem

    p = FunctionProblem(lambda x: float(np.sum((x - 3.0) ** 2)), lambda x: 2 * (x - 3.0), np.full(4, -9.0),
                        np.full(4, 9.0))
    full = LBFGS().minimize(p, x0=np.zeros(4))
    np.testing.assert_allclose(full.x, 3.0, atol=1e-6)
    seen: list[float] = []
    early = LBFGS(until=lambda x: seen.append(float(x[0])) is None and x[0] > 1.0).minimize(p, x0=np.zeros(4))
    assert early.nit == len(seen) and seen[-1] == early.x[0] > 1.0 and all(v <= 1.0 for v in seen[:-1])


def _pull(tmp_path: Path, gamma: float):  # type: ignore[no-untyped-def]
    """Agent 1 (controlled, from x = 0, at most 0.2 a step) must reach x >= 0.5 at step 3 or 4; agent 2 (x = 1)
    holds it. J = (x_4 - 0.5) - gamma sum_k |u_k|^2 is largest at u_k = (1 / (2 gamma), 0): x_4 = 2 / gamma."""
    from scenarios import write_scenario

    from strelc.agents import load_scenario
    from strelc.synth import Problem

    f = write_scenario(tmp_path, "signal x, y; spec p = F[3, 4] (x >= 0.5);", extra=f"[cost]\ncontrol = {gamma}\n")
    return Problem.from_scenario(load_scenario(f))


def test_satisfy_trades_the_cost_for_the_verdict_by_hand(tmp_path: Path) -> None:
    from strelc.synth import LBFGS, solve
    from strelc.synth.satisfy import Satisfy

    p = _pull(tmp_path, 20.0)
    plain = solve(p, LBFGS())
    assert not plain.satisfied and plain.exact_robustness == pytest.approx(0.1 - 0.5, abs=1e-5)  # x_4 = 2 / 20
    # half the cost: the optimum moves to x_4 = 2 / 10, still short: that end is dropped, the first stands
    half = solve(p, Satisfy(cost=0.5, inner=LBFGS()))
    assert half.info["satisfy"] == "failed" and half.info["satisfy_iterations"] > 0
    np.testing.assert_array_equal(half.controls, plain.controls)
    # no cost: L-BFGS climbs the robustness and stops at the first satisfying iterate it checks
    alone = solve(p, Satisfy(inner=LBFGS(), every=1))
    assert alone.satisfied and alone.info["satisfy"] == "kept" and alone.exact_robustness >= 0
    assert alone.cost > plain.cost and alone.iterations == plain.iterations + alone.info["satisfy_iterations"]
    # a satisfied end is left alone; a problem without a scenario has no verdict to consult
    easy = solve(_pull(tmp_path, 0.01), Satisfy(inner=LBFGS()))
    assert easy.satisfied and easy.info["satisfy"] == "not needed"
    with pytest.raises(ValueError, match=r"cost weight must be in \[0, 1\]"):
        Satisfy(cost=2.0)


def test_satisfy_at_another_beta_compiles_a_second_objective_once(tmp_path: Path) -> None:
    from strelc.synth import LBFGS, solve
    from strelc.synth.satisfy import Satisfy

    p = _pull(tmp_path, 20.0)
    st = Satisfy(beta=50.0, inner=LBFGS(), every=1)
    sharp = st._sharper(p)
    assert p.scenario.params.beta is None and sharp.scenario.params.beta == 50.0
    assert st._sharper(p).objective is sharp.objective and sharp.initial is p.initial
    r = solve(p, st)
    assert r.satisfied and r.info["satisfy"] == "kept" and r.evaluations > r.iterations
