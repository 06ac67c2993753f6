"""Parametric specs (``spec phi(LB, UB) = G[LB, UB] (x >= y);``): values given when compiling or
monitoring, checked like constants; a threshold parameter as an array argument of the monitor
(a batched sweep, jax/torch gradients against finite differences); the command line and scenarios."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import strelc
from strelc.cli import main
from strelc.traces import Trace, save_npz

SRC = ("attribute role: {a, b};\nsignal x, y;\nedge dist;\n"
       "spec phi(LB, UB) = G[LB, UB] (x >= y);\n"
       "spec near(th, d) = a reach[dist <= d] (x > th);\n"
       "let above(c) = x > c;\n"
       "spec sweep(th) = F[0, 2] above(th) & G[0, 1] (y < 2 * th);\n")


def _trace(T: int = 6, N: int = 3, seed: int = 0) -> Trace:
    rng = np.random.default_rng(seed)
    adj = rng.random((T, N, N)) < 0.6
    return Trace({"x": rng.normal(size=(T, N)), "y": rng.normal(size=(T, N))}, {"role": np.array(["a", "b", "a"])},
                 adj, {"dist": rng.random((T, N, N)) * 2})


@pytest.mark.parametrize(("spec", "params", "written"), [
    ("phi", {"LB": 0, "UB": 2}, "G[0, 2] (x >= y)"),
    ("phi", {"LB": 1, "UB": 3.0}, "G[1, 3] (x >= y)"),
    ("phi", {"LB": np.int64(1), "UB": np.float64(2)}, "G[1, 2] (x >= y)"),
    ("near", {"th": 0.25, "d": 1.5}, "a reach[dist <= 1.5] (x > 0.25)"),
    ("sweep", {"th": 0.5}, "F[0, 2] (x > 0.5) & G[0, 1] (y < 1)"),
])
def test_values_equal_the_spec_written_with_the_numbers(spec: str, params: dict[str, float], written: str) -> None:
    tr = _trace()
    got = strelc.compile(SRC, spec=spec, params=params)
    want = strelc.compile(SRC + f"spec w = {written};\n", spec="w")
    np.testing.assert_array_equal(got(tr).values, want(tr).values)
    assert got.spec.horizon == want.spec.horizon


def test_check_lists_a_parametric_spec_unbound() -> None:
    prog = strelc.check(SRC)
    phi = prog.specs[0]
    assert phi.params == ("LB", "UB") and phi.unbound and phi.shown == "phi(LB, UB)"
    bound = prog.spec("phi", {"LB": 0, "UB": 2})
    assert bound.shown == "phi(LB=0, UB=2)" and bound.horizon == 2 and not bound.unbound


def _error(params: dict[str, object], spec: str = "phi", arrays: tuple[str, ...] = ()) -> str:
    with pytest.raises(strelc.StrelError) as e:
        strelc.compile(SRC, spec=spec, params=params, array_params=arrays)  # type: ignore[arg-type]
    return str(e.value)


def test_parameter_errors_name_the_spec_and_the_parameter() -> None:
    assert _error({"LB": 0}) == ("<string>: error: spec 'phi': parameter 'UB' has no value (give it: "
                                 "params={'UB': ...}, --param UB=..., or UB = ... under [spec.params] of a scenario)")
    assert _error({"LB": 0, "UB": 1, "K": 2}) == \
        "<string>: error: spec 'phi' has no parameter 'K' (its parameters: LB, UB)"
    assert _error({"LB": 0, "UB": "two"}) == \
        "<string>: error: spec 'phi': parameter 'UB' must be a finite real number, got 'two'"
    assert _error({"LB": True, "UB": 2}) == \
        "<string>: error: spec 'phi': parameter 'LB' must be a finite real number, got True"
    assert _error({"LB": 0, "UB": float("inf")}) == \
        "<string>: error: spec 'phi': parameter 'UB' must be a finite real number, got inf"
    assert _error({"LB": 0, "UB": 1}, arrays=("UB",)) == \
        "<string>: error: spec 'phi': parameter 'UB' is given twice (a value and an array argument)"
    assert _error({"th": 1}, spec="sweep", arrays=("th",)) == \
        "<string>: error: spec 'sweep': parameter 'th' is given twice (a value and an array argument)"
    # the values are checked like constants, at the place they reach
    msg = _error({"LB": 3, "UB": 1})
    assert msg.splitlines()[0] == ("<string>:4:21: error: in spec 'phi(LB=3, UB=1)': interval [LB, UB] of 'G' is "
                                   "empty: its lower bound exceeds its upper")
    msg = _error({"LB": 0}, arrays=("UB",))
    assert msg.splitlines()[0] == ("<string>:4:26: error: in spec 'phi(LB=0, UB=[])': interval ends of 'G' must be "
                                   "numbers known when compiling, but parameter 'UB' of spec 'phi' is an array "
                                   "argument of the monitor (only a threshold in a comparison may be)")
    msg = _error({"th": 0}, spec="near", arrays=("d",))
    assert msg.splitlines()[0].startswith("<string>:5:36: error: in spec 'near(th=0, d=[])': a distance bound must "
                                          "be a number known when compiling, but parameter 'd' of spec 'near'")


def test_a_real_step_count_without_times_names_the_parameter() -> None:
    m = strelc.compile(SRC, spec="phi", params={"LB": 0, "UB": 1.5})
    with pytest.raises(strelc.TraceError) as e:
        m(_trace())
    assert str(e.value) == ("error: spec 'phi(LB=0, UB=1.5)': interval [0, 1.5] of 'G' (line 4, column 20) "
                            "(parameter 'UB' = 1.5) is not a whole number of steps, and the trace has no sampling "
                            "times to read it in (Trace(time=...), or the .npz key 'time' or 'dt')")
    tr = _trace()
    timed = Trace(tr.signals, tr.attributes, tr.adjacency, tr.edges, time=np.arange(6) * 0.5)  # UB = 3 samples
    want = strelc.compile(SRC + "spec w = G[0, 3] (x >= y);\n", spec="w")(tr).values
    np.testing.assert_array_equal(m(timed).values, want)


def test_a_parametric_spec_cannot_be_used_by_name() -> None:
    with pytest.raises(strelc.StrelCheckError) as e:
        strelc.check(SRC + "spec later = phi & true;\n")
    assert e.value.diagnostics[0].message == ("spec 'phi' has parameters (LB, UB); another spec cannot use it by "
                                              "name: make it a let with parameters and use it with values")


def test_parameter_names_are_checked_like_a_lets() -> None:
    with pytest.raises(strelc.StrelCheckError) as e:
        strelc.check("signal x;\nspec p(x, k, k) = F[0, k] (x > 0);\n")
    assert [d.message for d in e.value.diagnostics] == [
        "parameter 'x' of spec 'p' has the name of a signal 'x'; give it another name",
        "parameter 'k' is listed twice in spec 'p'"]


# ----------------------------------------------------------- a threshold as an array argument

THS = np.array([-0.5, 0.1, 0.4, 1.2])


def test_one_compilation_serves_a_batched_sweep() -> None:
    tr = _trace()
    m = strelc.compile(SRC, spec="sweep", array_params=["th"], beta=4.0)
    got = m(tr, params={"th": THS})
    assert got.values.shape == (4, 6, 3) and got.team.shape == (4, 6)
    for k, th in enumerate(THS):
        one = strelc.compile(SRC, spec="sweep", params={"th": float(th)}, beta=4.0)(tr)
        np.testing.assert_allclose(got.values[k], one.values, rtol=0, atol=1e-12)
    # a scalar, and a batch that broadcasts against a batched trace
    np.testing.assert_allclose(m(tr, params={"th": 0.4}).values, got.values[2], rtol=0, atol=1e-12)
    with pytest.raises(strelc.TraceError, match="missing the values of array parameter 'th'"):
        m(tr)
    with pytest.raises(strelc.TraceError, match="'LB' is not an array parameter of this monitor"):
        m(tr, params={"th": 1.0, "LB": 2.0})
    with pytest.raises(strelc.StrelError, match="the online monitor takes no array parameters"):
        m.online()


def _fd(m: strelc.lower.monitor.Monitor, tr: Trace, ths: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of sum over t of the team value at each threshold (NumPy)."""
    def f(v: np.ndarray) -> np.ndarray:
        return np.asarray(m(tr, params={"th": v}).team).sum(axis=-1)
    return (f(ths + h) - f(ths - h)) / (2 * h)


def test_jax_gradient_with_respect_to_the_threshold_matches_finite_differences() -> None:
    jax = pytest.importorskip("jax")  # in float64: tests/conftest.py
    import jax.numpy as jnp

    tr = _trace()
    ref = _fd(strelc.compile(SRC, spec="sweep", array_params=["th"], beta=4.0), tr, THS)
    m = strelc.compile(SRC, spec="sweep", backend="jax", array_params=["th"], beta=4.0)
    jtr = Trace({k: jnp.asarray(v) for k, v in tr.signals.items()}, tr.attributes, jnp.asarray(tr.adjacency),
                {k: jnp.asarray(v) for k, v in tr.edges.items()})
    grad = jax.grad(lambda th: m(jtr, params={"th": th}).team.sum())(jnp.asarray(THS))
    np.testing.assert_allclose(np.asarray(grad), ref, rtol=1e-5, atol=1e-7)
    assert np.all(np.abs(ref) > 1e-3)  # a gradient that says something


def test_torch_gradient_with_respect_to_the_threshold_matches_finite_differences() -> None:
    torch = pytest.importorskip("torch")
    tr = _trace()
    ref = _fd(strelc.compile(SRC, spec="sweep", array_params=["th"], beta=4.0), tr, THS)
    m = strelc.compile(SRC, spec="sweep", backend="torch", array_params=["th"], beta=4.0)
    ttr = Trace({k: torch.as_tensor(v) for k, v in tr.signals.items()}, tr.attributes, torch.as_tensor(tr.adjacency),
                {k: torch.as_tensor(v) for k, v in tr.edges.items()})
    th = torch.tensor(THS, dtype=torch.float64, requires_grad=True)
    m(ttr, params={"th": th}).team.sum().backward()
    assert th.grad is not None
    np.testing.assert_allclose(th.grad.numpy(), ref, rtol=1e-5, atol=1e-7)


# ---------------------------------------------------------------- the command line, scenarios


def test_cli_monitor_and_check_take_param(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec, npz = tmp_path / "p.strel", tmp_path / "t.npz"
    spec.write_text(SRC)
    save_npz(npz, _trace())
    assert main(["check", str(spec)]) == 0
    assert capsys.readouterr().out.splitlines()[:2] == ["phi(LB, UB): parametric (horizon once LB, UB are given)",
                                                        "near(th, d): parametric (horizon once th, d are given)"]
    assert main(["check", str(spec), "--param", "LB=1", "--param", "UB=4"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "phi(LB=1, UB=4): horizon 4"
    assert main(["check", str(spec), "--param", "Q=1"]) == 1
    assert capsys.readouterr().err.strip() == f"{spec}: error: --param Q: no spec of the file has a parameter 'Q'"
    assert main(["monitor", str(spec), str(npz), "--spec", "phi", "--param", "LB=0", "--param", "UB=2", "--json"]) == 0
    import json

    row = json.loads(capsys.readouterr().out)
    want = strelc.compile(SRC, spec="phi", params={"LB": 0, "UB": 2})(_trace()).values[0]
    np.testing.assert_array_equal(row["values"], want)
    assert main(["monitor", str(spec), str(npz), "--spec", "phi", "--param", "LB=0", "--param", "LB=1"]) == 1
    assert capsys.readouterr().err.strip() == "error: --param: parameter 'LB' is given twice (0 and 1)"
    assert main(["monitor", str(spec), str(npz), "--spec", "phi", "--param", "LB=0"]) == 1
    assert "spec 'phi': parameter 'UB' has no value" in capsys.readouterr().err
    assert main(["monitor", str(spec), str(npz), "--spec", "phi", "--param", "LB=zero", "--param", "UB=1"]) == 1
    assert capsys.readouterr().err.strip() == "error: --param LB=zero: the value must be a real number"
    # every spec of the file: each parametric spec takes the parameters it has
    assert main(["monitor", str(spec), str(npz), "--param", "LB=0", "--param", "UB=2", "--param", "th=0.1",
                 "--param", "d=1", "--json"]) == 0
    assert [json.loads(x)["spec"] for x in capsys.readouterr().out.splitlines()] == ["phi", "near", "sweep"]
    assert main(["monitor", str(spec), str(npz), "--param", "LB=0", "--param", "Q=1"]) == 1
    assert "--param Q: no spec of the file has a parameter 'Q'" in capsys.readouterr().err


def test_cli_compile_takes_param(tmp_path: Path) -> None:
    from generated import load_module

    spec, out = tmp_path / "p.strel", tmp_path / "phi.py"
    spec.write_text(SRC)
    assert main(["compile", str(spec), "--spec", "phi", "--param", "LB=1", "--param", "UB=3", "-o", str(out)]) == 0
    tr = _trace()
    values, _ = load_module(out).robustness(tr.signals, tr.attributes, tr.adjacency, tr.edges)
    want = strelc.compile(SRC + "spec w = G[1, 3] (x >= y);\n", spec="w")(tr).values
    np.testing.assert_array_equal(values, want)


def test_fmt_keeps_spec_parameters(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "p.strel"
    f.write_text("signal x, y;\nspec  phi( LB,UB )=G[LB,UB] x>=y ;  # bounds\n")
    assert main(["fmt", str(f)]) == 0
    assert capsys.readouterr().out == "signal x, y;\nspec phi(LB, UB) = G[LB, UB] (x >= y);  # bounds\n"


MINIMAL = """
horizon = 3
[agents]
controlled = [1]
[agents.attributes]
role = ["a", "b"]
[initial]
positions = [[0.0, 0.0], [1.0, 0.0]]
[graph]
rules = [{ kind = "proximity", radius = 1.5 }]
[spec]
file = 's.strel'
name = 'phi'
"""


def test_scenario_spec_params(tmp_path: Path) -> None:
    from strelc.agents import load_scenario
    from strelc.diagnostics import ScenarioError

    (tmp_path / "s.strel").write_text("signal x, y;\nspec phi(LB, UB) = G[LB, UB] (x >= y);\n")
    f = tmp_path / "ok.toml"
    f.write_text(MINIMAL + "params = { LB = 0, UB = 2 }\n")
    s = load_scenario(f)
    assert s.spec_params == {"LB": 0, "UB": 2} and s.monitor().spec.horizon == 2
    f.write_text(MINIMAL + "params = { LB = 0 }\n")
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    assert e.value.diagnostics[0].message.startswith("key 'spec.params': spec 'phi': parameter 'UB' has no value")
    f.write_text(MINIMAL + "params = { LB = 0, UB = 'x' }\n")
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    assert e.value.diagnostics[0].message == "key 'spec.params.UB': expected a number (the value of the spec's " \
                                             "parameter), got 'x'"


def test_cli_monitor_lets_shows_the_lets_the_parameters_reach(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    """``--lets`` of ``sweep(th) = F[0, 2] above(th) & ...`` with th = 0.5 reports ``above(0.5)``
    (a let use that exists only once the value is known), and no horizon warning where the trace
    is long enough."""
    import json

    spec, npz = tmp_path / "p.strel", tmp_path / "t.npz"
    spec.write_text(SRC)
    save_npz(npz, _trace())
    assert main(["monitor", str(spec), str(npz), "--spec", "sweep", "--param", "th=0.5", "--lets", "--json"]) == 0
    out = capsys.readouterr()
    row = json.loads(out.out)
    assert list(row["lets"]) == ["above(0.5)"] and "looks" not in out.err
    want = strelc.compile(SRC + "spec w = x > 0.5;\n", spec="w")(_trace())
    np.testing.assert_array_equal(row["lets"]["above(0.5)"]["values"], want.values[0])
    assert main(["monitor", str(spec), str(npz), "--spec", "sweep", "--param", "th=0.5", "--lets"]) == 0
    assert "above(0.5)" in capsys.readouterr().out.splitlines()[1]
    from strelc.lets import monitor_lets

    results = monitor_lets(strelc.check(SRC), _trace(), spec="sweep", params={"th": 0.5})
    assert list(results) == ["sweep", "above(0.5)"]
    np.testing.assert_array_equal(results["above(0.5)"].values, want.values)
