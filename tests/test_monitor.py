"""The embedding on NumPy: hand-worked values, and agreement with a brute-force reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from strelc.diagnostics import StrelError, TraceError
from strelc.lower.monitor import compile_monitor
from strelc.traces import Trace

DECLS = "attribute role: {router, endDevice}; signal x, y; edge dist;\n"


def line_trace() -> Trace:
    """Agents 0 - 1 - 2 on a line, two steps; agent 0 is the router."""
    adj = np.zeros((2, 3, 3), bool)
    adj[:, 0, 1] = adj[:, 1, 0] = adj[:, 1, 2] = adj[:, 2, 1] = True
    x = np.array([[1.0, -2.0, 3.0], [0.5, 0.5, -1.0]])
    y = np.array([[0.0, 1.0, 2.0], [2.0, 0.0, 1.0]])
    dist = np.where(adj, 0.6, 0.0)
    return Trace({"x": x, "y": y}, {"role": np.array(["router", "endDevice", "endDevice"])}, adj, {"dist": dist})


def values(spec: str, semantics: str = "robust", **kw: object) -> np.ndarray:
    return compile_monitor(DECLS + f"spec phi = {spec};", semantics=semantics, **kw)(line_trace()).values


@pytest.mark.parametrize(("spec", "expected"), [
    ("x > 0", [[1, -2, 3], [0.5, 0.5, -1]]),
    ("x <= y", [[-1, 3, -1], [1.5, -0.5, 2]]),
    ("x > 0 & y < 1.5", [[1, -2, -0.5], [-0.5, 0.5, -1]]),
    ("x > 0 | !(y > 1)", [[1, 0, 3], [0.5, 1, 0]]),
    ("endDevice -> x > 0", [[1, -1, 3], [1, 0.5, -1]]),
    ("F[0, 1] x > 0", [[1, 0.5, 3], [0.5, 0.5, -1]]),   # the last sample is held
    ("G[0, 1] x > 0", [[0.5, -2, -1], [0.5, 0.5, -1]]),
    ("somewhere[hops <= 1] x > 0", [[1, 3, 3], [0.5, 0.5, 0.5]]),
    ("everywhere[hops <= 1] x > 0", [[-2, -2, -2], [0.5, -1, -1]]),
    ("router reach[hops <= 1] x > 0", [[1, -1, 3], [0.5, 0.5, -1]]),
    ("somewhere[dist <= 1] x > 0", [[1, 3, 3], [0.5, 0.5, 0.5]]),
    ("somewhere[dist <= 1.5] x > 0", [[3, 3, 3], [0.5, 0.5, 0.5]]),
    ("abs(x) - sqrt(y) > 0", [[1, 1, 3 - math.sqrt(2)], [0.5 - math.sqrt(2), 0.5, 0]]),
    ("max(x, y) > min(x, 2 * y) + 1", [[0, 2, -1], [0.5, -0.5, 1]]),
])
def test_hand_worked_robust(spec: str, expected: list[list[float]]) -> None:
    np.testing.assert_allclose(values(spec), expected, atol=1e-12)


def test_boolean_is_sign_of_robust_and_bool_dtype() -> None:
    m = compile_monitor(DECLS + "spec phi = router reach[hops <= 1] x > 0;", semantics="boolean")
    r = m(line_trace())
    assert r.values.dtype == bool and r.team.dtype == bool
    assert r.values.tolist() == [[True, False, True], [True, True, False]]
    assert r.team.tolist() == [False, False]


def test_boolean_non_strict_holds_at_equality() -> None:
    v = values("x >= 0.5", "boolean")
    assert v[1].tolist() == [True, True, False]
    assert values("x > 0.5", "boolean")[1].tolist() == [False, False, False]


def test_team_min_over_agents() -> None:
    r = compile_monitor(DECLS + "spec phi = x > 0;")(line_trace())
    np.testing.assert_allclose(r.team, [-2, -1])


def test_smooth_and_is_one_nary_reduction() -> None:
    """a & b & c with beta: -1/beta log sum e^{-beta v} over the three operands at once."""
    beta = 2.0
    v = values("x > 0 & y > 0 & x < 4", beta=beta)
    tr = line_trace()
    ops = np.stack([tr.signals["x"], tr.signals["y"], 4 - tr.signals["x"]], -1)
    np.testing.assert_allclose(v, -np.log(np.exp(-beta * ops).sum(-1)) / beta, atol=1e-12)


def test_batch_dimensions_flow_through() -> None:
    tr = line_trace()
    rng = np.random.default_rng(0)
    xs = rng.normal(size=(5, 2, 3))
    m = compile_monitor(DECLS + "spec phi = G[0,1] somewhere[dist <= 1] (x > 0 & y < 1);")
    batched = m(Trace({"x": xs, "y": tr.signals["y"]}, tr.attributes, tr.adjacency, tr.edges))
    assert batched.values.shape == (5, 2, 3) and batched.team.shape == (5, 2)
    for b in range(5):
        one = m(Trace({"x": xs[b], "y": tr.signals["y"]}, tr.attributes, tr.adjacency, tr.edges))
        np.testing.assert_allclose(batched.values[b], one.values, atol=1e-12)


def test_let_is_shared_and_inputs_accepted_in_every_form(tmp_path: object) -> None:
    text = DECLS + "let p = F[0,1] x > 0; spec phi = p & (y > 0 | p);"
    m = compile_monitor(text)
    from strelc.lower import ir

    assert sum(isinstance(n, ir.Temporal) for n in m.ir) == 1
    from strelc.checker import check

    prog = check(text)
    for obj in (prog, prog.spec("phi")):
        np.testing.assert_allclose(compile_monitor(obj)(line_trace()).values, m(line_trace()).values)
    path = tmp_path / "s.strel"  # type: ignore[operator]
    path.write_text(text)
    np.testing.assert_allclose(compile_monitor(str(path))(line_trace()).values, m(line_trace()).values)
    assert m.spec.name == "phi" and m.params.semantics == "robust" and m.backend == "numpy"


def test_monitor_rejects_bad_inputs() -> None:
    m = compile_monitor(DECLS + "spec phi = router reach[dist <= 1] x > 0;")
    tr = line_trace()
    with pytest.raises(TraceError, match="missing signal/x"):
        m(Trace({}, tr.attributes, tr.adjacency, tr.edges))
    with pytest.raises(TraceError, match=r"signal/x has shape \(3, 2\), expected \(\*batch, 2, 3\)"):
        m(Trace({"x": tr.signals["x"].T}, tr.attributes, tr.adjacency, tr.edges))
    with pytest.raises(TraceError, match="missing edge/dist"):
        m(Trace(tr.signals, tr.attributes, tr.adjacency, {}))
    with pytest.raises(TraceError, match="adjacency has dtype"):
        m(Trace(tr.signals, tr.attributes, tr.adjacency.astype(float), tr.edges))
    with pytest.raises(TraceError, match="unknown label"):
        m(Trace(tr.signals, {"role": np.array(["router", "hub", "endDevice"])}, tr.adjacency, tr.edges))
    with pytest.raises(StrelError, match="unknown semantics"):
        compile_monitor(DECLS + "spec phi = x > 0;", semantics="fuzzy")


# ------------------------------------------------------------ brute-force reference


@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_a_nan_in_an_in_memory_trace_is_an_error_naming_the_signal(backend: str) -> None:
    if backend == "torch":
        pytest.importorskip("torch")
    t = line_trace()
    x = t.signals["x"].copy()
    x[1, 2] = np.nan
    bad = Trace({"x": x, "y": t.signals["y"]}, t.attributes, t.adjacency, t.edges)
    m = compile_monitor(DECLS + "spec phi = x > 0;", backend=backend)
    with pytest.raises(TraceError, match=r"^error: signal/x has a non-finite value \(NaN\) at index \(1, 2\)$"):
        m(bad)
    # a signal the spec does not read may hold anything
    assert compile_monitor(DECLS + "spec phi = y > 0;", backend=backend)(bad).team.shape == (2,)


def test_numpy_arrays_on_a_torch_monitor_mix_no_array_types() -> None:
    """NumPy inputs become tensors first: numpy would otherwise wrap its results through torch's
    __array_wrap__ (a NumPy 2 DeprecationWarning) and the values would be the same."""
    pytest.importorskip("torch")
    import warnings

    spec = DECLS + "spec phi = x > 0.5 & y < 1;"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = compile_monitor(spec, backend="torch")(line_trace()).values
    np.testing.assert_array_equal(np.asarray(got), compile_monitor(spec)(line_trace()).values)
