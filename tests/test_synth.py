"""Synthesis: the optimisers on known functions, on the case study, through the CLI, and their errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scenarios import write_scenario

from strelc.agents import load_scenario
from strelc.cli import main
from strelc.synth import LBFGS, PSO, PSOSQP, SCP, SQP, Chain, Constraint, Problem, SynthError, get_method, solve
from strelc.synth.optimize import FunctionProblem

pytest.importorskip("jax")

ROOT = Path(__file__).resolve().parents[1]
MANET = ROOT / "examples" / "manet" / "scenario.toml"
SHIFT = np.array([0.3, -0.7, 0.55, 1.0])


def quadratic() -> FunctionProblem:
    """(x - c)^2 on [-1, 0.8]^4: the optimum clips c's last component at the bound."""
    return FunctionProblem(lambda x: float(np.sum((x - SHIFT) ** 2)), lambda x: 2 * (x - SHIFT),
                           -np.ones(4), 0.8 * np.ones(4))


def double_well() -> FunctionProblem:
    """sum_i (x_i^2 - 1)^2 + 0.3 x_i on [-2, 2]^2: a local minimum near (0.96, 0.96) (f = 0.59) and the
    global one near (-1.04, -1.04) (f = -0.61)."""
    f = lambda x: float(np.sum((x * x - 1) ** 2 + 0.3 * x))  # noqa: E731
    g = lambda x: 4 * x * (x * x - 1) + 0.3  # noqa: E731
    return FunctionProblem(f, g, -2 * np.ones(2), 2 * np.ones(2))


OPTIMUM = np.minimum(SHIFT, 0.8)


@pytest.mark.parametrize("opt", [PSO(particles=32, iterations=200), SQP(), SCP(iterations=200), LBFGS()],
                         ids=["pso", "sqp", "scp", "lbfgs"])
def test_optimisers_find_a_bounded_quadratic_optimum(opt) -> None:  # type: ignore[no-untyped-def]
    r = opt.minimize(quadratic(), seed=0)
    np.testing.assert_allclose(r.x, OPTIMUM, atol=1e-3)
    assert r.loss == pytest.approx(0.2**2, abs=1e-5)  # (1.0 - 0.8)^2 from the clipped component


def test_sqp_alone_stalls_on_a_multimodal_function_pso_sqp_does_not() -> None:
    start = np.array([1.0, 1.0])
    alone = SQP().minimize(double_well(), x0=start)
    assert alone.loss == pytest.approx(0.58829, abs=1e-4)  # the local minimum next to the start
    assert np.all(alone.x > 0.9)
    hybrid = PSOSQP(PSO(particles=16, iterations=30)).minimize(double_well(), seed=1, x0=start)
    assert hybrid.loss == pytest.approx(-0.61086, abs=1e-4)
    assert np.all(hybrid.x < -1.0)


def test_sqp_uses_the_supplied_gradient() -> None:
    p = quadratic()
    r = SQP().minimize(p, x0=np.zeros(4))
    assert p.gradients == p.evaluations > 0  # every call takes the gradient: no finite differences
    np.testing.assert_allclose(r.x, OPTIMUM, atol=1e-6)
    # a wrong gradient (the true one negated) sends SLSQP uphill to a corner of the box
    wrong = FunctionProblem(p.fun, lambda x: -2 * (x - SHIFT), p.lower, p.upper)
    assert SQP().minimize(wrong, x0=np.zeros(4)).loss > 1.0


def _ball(radius: float, dim: int) -> Constraint:
    """||x|| <= radius, as one norm constraint on the identity map."""
    return Constraint("ball", (1, dim), lambda X: X[:, None, :], lambda x: (x[None], np.eye(dim)[None]),
                      np.array([-np.inf]), np.array([radius]), kind="norm", affine=True)


def _halfspace(dim: int) -> Constraint:
    """x_0 + x_1 >= 1, as a box on the map x -> x_0 + x_1."""
    a = np.zeros(dim)
    a[:2] = 1.0
    return Constraint("half", (1, 1), lambda X: (X @ a)[:, None, None], lambda x: (np.array([[a @ x]]), a[None, None]),
                      np.array([[1.0]]), np.array([[np.inf]]), affine=True)


@pytest.mark.parametrize("opt", [PSO(particles=64, iterations=300, patience=300), SQP(), SCP(iterations=200),
                                 LBFGS(), Chain(PSO(particles=16, iterations=20), SCP())],
                         ids=["pso", "sqp", "scp", "lbfgs", "pso+scp"])
def test_optimisers_honour_constraints(opt) -> None:  # type: ignore[no-untyped-def]
    """(x - c)^2 over the unit ball, c outside it: the optimum is c / |c| (a norm constraint that binds); with
    x_0 + x_1 >= 1 on top, (x - (-2, 0))^2 is minimised on the segment of the half-plane inside the ball."""
    c = np.array([2.0, 1.0, 0.0, -1.0])
    p = FunctionProblem(lambda x: float(np.sum((x - c) ** 2)), lambda x: 2 * (x - c), np.full(4, -np.inf),
                        np.full(4, np.inf), box=(-2 * np.ones(4), 2 * np.ones(4)), constraints=(_ball(1.0, 4),))
    r = opt.minimize(p, seed=0)
    np.testing.assert_allclose(r.x, c / np.linalg.norm(c), atol=2e-3 if "pso" in opt.name else 1e-4)
    assert r.violation <= (1e-3 if "pso" in opt.name else 1e-6)
    # two constraints, both binding: the point of the half-plane x0 + x1 >= 1 inside the unit ball closest to
    # (-2, 0): on the circle and the line, x = (0, 1)
    d = np.array([-2.0, 0.0, 0.0, 0.0])
    q = FunctionProblem(lambda x: float(np.sum((x - d) ** 2)), lambda x: 2 * (x - d), np.full(4, -np.inf),
                        np.full(4, np.inf), box=(-2 * np.ones(4), 2 * np.ones(4)),
                        constraints=(_ball(1.0, 4), _halfspace(4)))
    r = opt.minimize(q, seed=0)
    np.testing.assert_allclose(r.x, [0.0, 1.0, 0.0, 0.0], atol=3e-3 if "pso" in opt.name else 1e-4)


def test_chain_of_pso_and_sqp_is_pso_sqp_and_composes() -> None:
    start = np.array([1.0, 1.0])
    a = PSOSQP(PSO(particles=16, iterations=30)).minimize(double_well(), seed=1, x0=start)
    b = Chain(PSO(particles=16, iterations=30), SQP()).minimize(double_well(), seed=1, x0=start)
    assert b.method == "pso+sqp" and a.method == "pso+sqp"
    np.testing.assert_array_equal(a.x, b.x)
    assert a.history == b.history and a.nit == b.nit == b.info["pso_iterations"] + b.info["sqp_iterations"]
    assert all(np.diff(b.history) <= 0)  # the best loss so far, across both stages
    c = Chain(PSO(particles=16, iterations=30), SCP()).minimize(double_well(), seed=1, x0=start)
    assert c.method == "pso+scp" and c.fun == pytest.approx(-0.61086, abs=1e-4)


def test_scp_repeats_are_bit_identical_in_one_process() -> None:
    p = double_well()
    runs = [SCP().minimize(p, x0=np.array([0.3, -0.2])) for _ in range(3)]
    assert all(np.array_equal(r.x, runs[0].x) and r.history == runs[0].history for r in runs)


def test_pso_is_seeded() -> None:
    a, b, c = (PSO(particles=16, iterations=20).minimize(double_well(), seed=s) for s in (5, 5, 6))
    np.testing.assert_array_equal(a.x, b.x)
    assert a.history == b.history
    assert not np.array_equal(a.x, c.x)


# ----------------------------------------------------------------------------- the case study

@pytest.fixture(scope="module")
def manet():  # type: ignore[no-untyped-def]
    return load_scenario(MANET)


SMALL = {"pso": PSO(particles=32, iterations=40)}


def test_problem_maps_decisions_to_controls(manet) -> None:  # type: ignore[no-untyped-def]
    p = Problem.from_scenario(manet, seed=4)
    np.testing.assert_array_equal(p.initial, manet.sample_initial(1, seed=4)[0])
    assert p.shape == (13, 2, 2) and p.dim == 52
    lo, hi = p.bounds
    assert np.all(lo == -0.2) and np.all(hi == 0.2)
    u = np.arange(52.0).reshape(13, 2, 2)
    np.testing.assert_array_equal(p.controls(p.vector(u)), u)
    # the batched loss is the rollout's robustness minus the cost, row by row, and matches NumPy
    X = np.random.default_rng(0).uniform(lo, hi, size=(3, 52))
    f = p.loss(X)
    for row, x in zip(f, X, strict=True):
        r = manet.rollout(p.controls(x), initial=p.initial)
        want = float(manet.monitor("numpy")(r).team[0]) - float(manet.cost(p.controls(x)))
        assert -row == pytest.approx(want, abs=1e-9)
    v, g = p.loss_and_grad(X[0])
    assert v == pytest.approx(f[0], abs=1e-12)
    e = np.zeros(52)
    e[7] = 1e-6
    fd = (p.loss(X[0] + e)[0] - p.loss(X[0] - e)[0]) / 2e-6
    assert g[7] == pytest.approx(fd, rel=1e-4, abs=1e-7)


def test_pso_sqp_satisfies_the_case_study_and_is_reproducible(manet) -> None:  # type: ignore[no-untyped-def]
    a = solve(Problem.from_scenario(manet, seed=2), "pso+sqp", seed=2, **SMALL)
    b = solve(Problem.from_scenario(manet, seed=2), "pso+sqp", seed=2, **SMALL)
    assert a.satisfied and a.exact_robustness > 0 and a.robustness >= 0.001
    assert a.history == b.history and a.robustness == b.robustness
    np.testing.assert_array_equal(a.controls, b.controls)
    assert all(np.diff(a.history) >= -1e-12)  # best-so-far never decreases
    # the reported numbers are those of the returned trajectory, on the exact semantics
    exact = manet.monitor("numpy", beta=None)(a.trace)
    assert float(exact.team[0]) == pytest.approx(a.exact_robustness, abs=1e-12)
    assert a.cost == pytest.approx(0.01 * float(np.sum(a.controls**2)), abs=1e-12)
    assert np.all(np.abs(a.controls) <= 0.2 + 1e-12)


def test_a_user_optimiser_plugs_in(manet) -> None:  # type: ignore[no-untyped-def]
    class RandomSearch:
        name = "random"

        def minimize(self, problem, seed=None, callback=None, x0=None):  # type: ignore[no-untyped-def]
            rng = np.random.default_rng(seed)
            lo, hi = problem.bounds
            X = rng.uniform(lo, hi, size=(64, problem.dim))
            f = problem.loss(X)
            return problem.result(X[f.argmin()], self.name, history=[-f.min()], iterations=1)

    r = solve(Problem.from_scenario(manet, seed=1), RandomSearch(), seed=0)
    assert r.method == "random" and r.evaluations == 64 and r.iterations == 1
    assert r.objective == pytest.approx(r.history[0], abs=1e-9)
    with pytest.raises(SynthError, match="not an optimiser"):
        get_method(object())  # type: ignore[arg-type]
    with pytest.raises(SynthError, match="unknown method 'bfgs'"):
        get_method("bfgs")


def test_scp_reports_progress_and_improves(manet) -> None:  # type: ignore[no-untyped-def]
    seen = []
    r = solve(Problem.from_scenario(manet, seed=3), "scp", callback=seen.append)
    assert [s.iteration for s in seen] == list(range(1, len(seen) + 1))
    assert r.history[-1] > r.history[0] and r.satisfied
    # no state carried from one solve to the next (the cached solver was once warm-started from the last solve)
    scp = SCP()
    again = [solve(Problem.from_scenario(manet, seed=s), scp) for s in (3, 4, 3)]
    np.testing.assert_array_equal(again[0].controls, r.controls)
    np.testing.assert_array_equal(again[2].controls, r.controls)
    assert again[2].history == r.history


# ----------------------------------------------------------------------------- errors

def _scenario(tmp_path: Path, spec: str, horizon: int = 4, controlled: str = "[1]") -> Path:
    return write_scenario(tmp_path, spec, horizon=horizon, controlled=controlled, beta=20.0)


def test_an_unsatisfiable_spec_ends_unsatisfied_not_in_an_exception(tmp_path: Path) -> None:
    f = _scenario(tmp_path, "signal x, y; spec far = F[0, 4] (x > 50);")
    r = solve(Problem.from_scenario(load_scenario(f)), "pso+sqp", seed=0, pso=PSO(particles=8, iterations=5))
    assert not r.satisfied and r.exact_robustness == pytest.approx(0.8 - 50)  # best found: full speed along x


def test_a_non_finite_objective_names_method_and_iteration(tmp_path: Path) -> None:
    f = _scenario(tmp_path, "signal x, y; spec bad = F[0, 4] (x / (x - x) > 0);")
    with pytest.raises(SynthError, match=r"pso: non-finite objective value at iteration 0"):
        solve(Problem.from_scenario(load_scenario(f)), "pso", seed=0, particles=8, iterations=3)


def test_cli_synth_writes_every_file_and_the_trace_rechecks(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "run"
    assert main(["synth", str(MANET), "--seed", "2", "--particles", "32", "--iterations", "40", "--out", str(out),
                 "--quiet"]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("manet [auto: pso+sqp, seed 2]: satisfied; robustness ")
    assert sorted(p.name for p in out.iterdir()) == ["controls.npz", "summary.json", "trace.npz", "trajectory.png"]
    summary = json.loads((out / "summary.json").read_text())
    for key in ("method", "seed", "robustness", "exact_robustness", "satisfied", "cost", "seconds", "compile_seconds"):
        assert key in summary
    assert summary["method"] == "pso+sqp" and summary["seed"] == 2 and summary["satisfied"] is True
    # an independent re-check of the written trace: the boolean semantics holds, the exact value matches
    assert main(["monitor", str(ROOT / "examples" / "manet.strel"), str(out / "trace.npz"), "--semantics",
                 "counting", "--rho-max", "4", "--json"]) == 0
    rechecked = json.loads(capsys.readouterr().out)
    assert rechecked["team"] == pytest.approx(summary["exact_robustness"], abs=1e-9)
    assert main(["monitor", str(ROOT / "examples" / "manet.strel"), str(out / "trace.npz"), "--semantics",
                 "boolean", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["team"] is True
    with np.load(out / "controls.npz") as z:
        assert z["controls"].shape == (13, 2, 2) and z["initial"].shape == (7, 2)
    assert main(["plot", str(MANET), "--controls", str(out / "controls.npz"), "-o", str(tmp_path / "p.png")]) == 0


@pytest.mark.parametrize(("argv", "message"), [
    (["--method", "bfgs"],
     "unknown method 'bfgs' (expected one of: auto, pso, sqp, pso+sqp, scp, pso+scp, lbfgs, pso-knots+lbfgs)"),
    (["--particles", "0"], "--particles must be a positive integer, got 0"),
    (["--method", "sqp", "--particles", "8"],
     "--particles applies to pso, pso+sqp, pso+scp and pso-knots+lbfgs, not to sqp"),
])
def test_cli_synth_usage_errors_are_one_line(tmp_path: Path, capsys, argv, message) -> None:  # type: ignore[no-untyped-def]
    assert main(["synth", str(MANET), "--out", str(tmp_path / "o"), *argv]) == 1
    err = capsys.readouterr().err.strip()
    assert err == f"error: {message}"


def test_cli_synth_scenario_errors(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    short = _scenario(tmp_path, "signal x, y; spec p = F[0, 6] (x > 1);", horizon=3)
    assert main(["synth", str(short), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.endswith("horizon 3 is shorter than the horizon of spec 'p', hrz(p) = 6; "
                        "the robustness at time 0 would read past the plan") and "\n" not in err
    nobody = _scenario(tmp_path, "signal x, y; spec p = F[0, 2] (x > 1);", controlled="[]")
    assert main(["synth", str(nobody), "--out", str(tmp_path / "o")]) == 1
    assert "agents.controlled" in capsys.readouterr().err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_cli_synth_interrupted_leaves_no_file(tmp_path: Path, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    import strelc.cli.synth as cli_synth

    def interrupt(opt, quiet):  # type: ignore[no-untyped-def]
        def callback(progress):  # type: ignore[no-untyped-def]
            if progress.iteration == 2:
                raise KeyboardInterrupt
        return None, callback

    monkeypatch.setattr(cli_synth, "_progress", interrupt)
    out = tmp_path / "run"
    f = _scenario(tmp_path, "signal x, y; spec p = F[0, 4] (x > 1);")
    assert main(["synth", str(f), "--method", "pso", "--particles", "8", "--out", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert list(out.iterdir()) == []


def test_scp_takes_user_convex_constraints(manet) -> None:  # type: ignore[no-untyped-def]
    cp = pytest.importorskip("cvxpy")
    scp = SCP(constraints=lambda u: [cp.norm(u[:, 2 * i:2 * i + 2], axis=1) <= 0.15 for i in range(2)])
    r = solve(Problem.from_scenario(manet, seed=3), scp)
    speeds = np.linalg.norm(r.controls, axis=-1)
    assert speeds.max() <= 0.15 + 1e-6 and speeds.max() > 0.14  # the limit binds (a box alone allows 0.28)


def test_summary_is_strict_json_with_infinities() -> None:
    from strelc.synth import Result

    r = Result("sqp", 1, np.zeros((1, 1, 2)), None, 0.5, float("-inf"), False, 0.0, 0.5, 1.0, 2.0, 3, 4,  # type: ignore[arg-type]
               [float("-inf"), 0.2], {"cpu_seconds": 0.9})
    text = json.dumps(r.summary(), allow_nan=False)  # raises on a bare inf/NaN
    back = json.loads(text)
    assert back["exact_robustness"] == "-Infinity" and float(back["exact_robustness"]) == float("-inf")
    assert back["history"] == ["-Infinity", 0.2] and back["cpu_seconds"] == 0.9 and back["smooth_success"] is True


def test_scp_solves_again_cold_a_warm_step_outside_the_trust_region() -> None:
    """A warm-started re-solve that hands back a step of twice the radius (what OSQP through cvxpy was seen to
    do) is solved again cold: every step SCP takes keeps to its radius, and the optimum is the same."""
    opt = SCP(iterations=200)
    p = quadratic()
    opt.prepare(p)
    qp, d, r_par = opt._subproblem(p)[0], opt._subproblem(p)[1], opt._subproblem(p)[4]
    real = qp.solve
    calls = {"warm": 0, "cold": 0}
    radii: list[float] = []

    def flaky(*args, warm_start=False, **kw):  # type: ignore[no-untyped-def]
        out = real(*args, warm_start=warm_start, **kw)
        calls["warm" if warm_start else "cold"] += 1
        if warm_start:
            d.value = np.full(len(d.value), 2.0 * r_par.value)  # a step of the previous radius: outside this one
        return out

    qp.solve = flaky
    before = opt._solve

    def record(problem, x, g, radius, hess, cold):  # type: ignore[no-untyped-def]
        step, status = before(problem, x, g, radius, hess, cold)
        assert step is not None and np.max(np.abs(step)) <= radius * (1 + 1e-6) + 1e-9
        radii.append(radius)
        return step, status

    opt._solve = record  # type: ignore[method-assign]
    r = opt.minimize(p)
    assert calls["warm"] > 0 and calls["cold"] >= calls["warm"] and len(radii) > 1
    np.testing.assert_allclose(r.x, OPTIMUM, atol=1e-4)
