"""route_count='simple': exact simple-route counts against hand-worked values and brute force.

The fast counter (strelc/lower/routes.py) merges enumeration states; the reference
(tests/reference.py) lists every simple path one by one.  Both count, per agent l, the simple
paths from l with at least one edge whose length (reach) or whose endpoint's shortest-path
distance (escape) is in the bound, split by the sign of the route value.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import reference as ref
from hypothesis import given, settings
from hypothesis import strategies as st

import strelc
from strelc.checker.model import CheckedSpec
from strelc.codegen import generate
from strelc.diagnostics import UnsupportedError
from strelc.lower.config import Params
from strelc.lower.monitor import compile_monitor
from strelc.lower.routes import escape_route_counts, reach_route_counts
from strelc.lower.spatial import Bound
from strelc.syntax import ast, printer
from strelc.traces import Trace

FORMULAS, TRACES, BOUNDS, ATOMS = ref._strategies()


@st.composite
def spatial_formulas(draw: st.DrawFn) -> ast.Formula:
    """A spatial operator (possibly nested once) over atoms: where the two route counts differ most."""
    a, b = draw(ATOMS), draw(ATOMS)
    kind = draw(st.sampled_from(("reach", "escape", "somewhere", "everywhere", "surround")))
    if kind == "reach":
        f: ast.Formula = ast.Reach(draw(BOUNDS(ref.REACH_OPS)), a, b)
    elif kind == "escape":
        f = ast.Escape(draw(BOUNDS(ref.ESCAPE_OPS)), a)
    elif kind == "surround":
        f = ast.Surround(draw(BOUNDS(ref.SURROUND_OPS)), a, b)
    else:
        f = ast.Spatial(kind, draw(BOUNDS(ref.REACH_OPS)), a)
    if draw(st.booleans()):
        f = ast.Reach(draw(BOUNDS(ref.REACH_OPS)), draw(ATOMS), f)
    return f


def _np() -> object:
    from strelc.backends.numpy import NumpyBackend

    return NumpyBackend()


def sigmoid(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


def square() -> np.ndarray:
    adj = np.zeros((1, 4, 4), bool)
    for a, b in [(0, 1), (1, 2), (2, 3), (3, 0)]:
        adj[0, a, b] = adj[0, b, a] = True
    return adj


# --------------------------------------------------------------------- worked example


def test_square_worked_example() -> None:
    """Square 0-1-2-3-0, y = (-1, 1, 1, 1), somewhere[hops <= 2] y > 0, k_R = 1, k_d = 2 (docs/semantics.md).

    Agent 2, 'targets': targets 1 (+), 3 (+), 0 (best route 2,1,0 ends at y = -1: -) -> R+ = 2,
    R- = 1, sigma_routes = max(sigmoid(-1), sigmoid(1)) = 0.731.  'simple': routes 2,1 (+),
    2,1,0 (-), 2,3 (+), 2,3,0 (-) -> R+ = 2, R- = 2, sigma_routes = max(sigmoid(-2), sigmoid(0)) = 0.5.
    Agent 1: 'targets' 0 (-), 2 (+), 3 (+) -> 0.731; 'simple' 1,0 (-), 1,0,3 (+), 1,2 (+),
    1,2,3 (+) -> R+ = 3, R- = 1 -> sigmoid(2) = 0.881 (two routes reach the same target 3).
    The value is 1 (y = 1 one hop away); a hop bound normalises half a hop out, so sigma_dist^<=(1/2.5) =
    tanh(1.2) = 0.834 caps neither (agent 0: R+ = 3, sigma_routes = sigmoid(3) = 0.953, capped by it).
    """
    y = np.array([[-1.0, 1.0, 1.0, 1.0]])
    text = "signal y; spec phi = somewhere[hops <= 2] y > 0;"
    tgt = compile_monitor(text, semantics="counting", k_d=2.0).robustness({"y": y}, {}, square(), {}).values[0]
    smp = compile_monitor(text, semantics="counting", k_d=2.0, route_count="simple").robustness(
        {"y": y}, {}, square(), {}).values[0]
    assert tgt[1] == pytest.approx(sigmoid(1)) and tgt[2] == pytest.approx(sigmoid(1))
    assert smp[1] == pytest.approx(sigmoid(2)) and smp[2] == pytest.approx(0.5)
    assert tgt[0] == smp[0] == pytest.approx(math.tanh(1.2))  # agent 0: capped by sigma_dist in both
    plus, minus = reach_route_counts(_np(), None, y, square(), None, Bound(0.0, 2.0))
    np.testing.assert_array_equal(plus, [[4, 3, 2, 3]])  # agent 3: 3,2 / 3,2,1 / 3,0,1 (+), 3,0 (-)
    np.testing.assert_array_equal(minus, [[0, 1, 2, 1]])


def test_complete_graph_counts_are_exact() -> None:
    """K_12, reach[hops <= 11]: (n-1)!/(n-1-k)! simple routes of k edges, about 1.1e8 in all, merged exactly."""
    n = 12
    adj = ~np.eye(n, dtype=bool)[None]
    total = sum(math.factorial(n - 1) // math.factorial(n - 1 - k) for k in range(1, n))
    y = np.ones((1, n))
    y[0, 0] = -1.0  # routes ending at agent 0 violate; from agent 0 itself: the start is not the end
    plus, minus = reach_route_counts(_np(), None, y, adj, None, Bound(0.0, 11.0))
    ending_at_0 = sum(math.factorial(n - 2) // math.factorial(n - 1 - k) for k in range(1, n))  # from l != 0
    assert plus[0, 0] == total and minus[0, 0] == 0
    assert plus[0, 1] + minus[0, 1] == total and minus[0, 1] == ending_at_0
    # x <= 0 at agent 0 blocks every route through it (as a start or interior node)
    x = np.ones((1, n))
    x[0, 0] = -1.0
    plus, minus = reach_route_counts(_np(), x, np.ones((1, n)), adj, None, Bound(0.0, 2.0, hi_open=False))
    assert plus[0, 0] == 0 and minus[0, 0] == 11 + 11 * 10
    assert plus[0, 1] == 11 + 10 * 10 and minus[0, 1] == 10  # routes 1,0,j pass x(0) <= 0


# ------------------------------------------------------------ brute force, counts


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 7), st.sampled_from([0.3, 0.5, 0.8]),
       st.sampled_from([(0.0, 2.0, False, False), (0.0, 1.5, True, True), (1.0, 3.0, False, False),
                        (0.5, math.inf, True, False), (2.0, 2.0, False, False), (0.0, math.inf, False, False)]),
       st.booleans())
def test_counts_match_simple_path_enumeration(seed: int, n: int, p: float, b: tuple, hops: bool) -> None:
    tr = ref.random_trace(np.random.default_rng(seed), n, 1, p)
    lo, hi, lo_open, hi_open = b
    fn = "hops" if hops else "w"
    rb = ref.RefBound(fn, ref.Fraction(lo), None if math.isinf(hi) else ref.Fraction(hi), lo_open, hi_open)
    succ = ref.successors(tr, 0, fn)
    rho1, rho2 = tr.signals["x"][0], tr.signals["y"][0]
    w = None if hops else tr.edges["w"]
    plus, minus = reach_route_counts(_np(), tr.signals["x"], tr.signals["y"], tr.adjacency, w,
                                     Bound(lo, hi, lo_open, hi_open))
    for l in range(n):
        assert (plus[0, l], minus[0, l]) == ref.reach_simple_routes(succ, l, rho1, rho2, rb), l
    adm = np.array([[rb.admits(d) for d in ref.shortest_distances(succ, l)] for l in range(n)])
    plus, minus = escape_route_counts(_np(), tr.signals["x"], tr.adjacency, adm[None])
    for l in range(n):
        assert (plus[0, l], minus[0, l]) == ref.escape_simple_routes(succ, l, rho1, rb), l


# ------------------------------------------------------------ monitor vs reference


def fast(f: ast.Formula, trace: Trace, **params: object) -> tuple[np.ndarray, np.ndarray]:
    spec = CheckedSpec("phi", f, 0, 0, ast.NOSPAN)
    result = strelc.compile(spec, backend="numpy", semantics="counting", route_count="simple", **params)(trace)
    return np.asarray(result.values), np.asarray(result.team)


@settings(max_examples=40, deadline=None)
@given(st.one_of(FORMULAS, spatial_formulas()), TRACES(max_n=6),
       st.sampled_from([(2.0, 1.0, 1.0), (0.5, 3.0, 0.5)]))
def test_simple_counting_matches_reference(f: ast.Formula, trace: Trace, ks: tuple[float, float, float]) -> None:
    k_d, k_R, k_ag = ks
    p = Params(semantics="counting", k_d=k_d, k_R=k_R, k_ag=k_ag, route_count="simple")
    values, team = fast(f, trace, k_d=k_d, k_R=k_R, k_ag=k_ag)
    expected = ref.evaluate(f, trace, p, empty="strelc")
    msg = printer.format_formula(f)
    np.testing.assert_allclose(values, expected, rtol=0, atol=1e-9, err_msg=msg)
    np.testing.assert_allclose(team, ref.team(expected, p), rtol=0, atol=1e-9, err_msg=msg)


def test_simple_differs_from_targets_on_random_graphs() -> None:
    """Fixed spatial specs on 30 random 5-agent graphs: 'simple' == its reference, and differs from 'targets' often."""
    texts = ["x > 0 reach[hops <= 2] y > 0", "escape[w > 0.5] x > -1", "somewhere[w <= 2] y > 0.5",
             "x > -1 surround[hops <= 1] y > 0"]
    rng = np.random.default_rng(11)
    differ = 0
    for _ in range(30):
        trace = ref.random_trace(rng, 5, 1, 0.6)
        for body in texts:
            text = f"signal x, y; edge w; attribute role: {{a, b, c}}; spec phi = {body};"
            m = compile_monitor(text, semantics="counting", k_d=0.5, route_count="simple")
            got = m(trace).values
            want = ref.evaluate(m.spec.formula, trace, Params(semantics="counting", k_d=0.5, route_count="simple"),
                                empty="strelc")
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9, err_msg=body)
            targets = compile_monitor(text, semantics="counting", k_d=0.5)(trace).values
            differ += int(not np.allclose(got, targets))
    assert differ >= 10, differ


# ------------------------------------------------------------- backends and limits

TEXT = "signal x, y; edge w; spec phi = (x > 0) reach[w <= 2] (y > 0) & escape[hops > 1] (x > -0.5);"


def test_torch_counts_on_host_and_generated_module() -> None:
    torch = pytest.importorskip("torch")
    tr = ref.random_trace(np.random.default_rng(4), 6, 3, 0.5)
    m_np = compile_monitor(TEXT, semantics="counting", beta=6.0, route_count="simple")
    want = m_np(tr)
    m_t = compile_monitor(TEXT, backend="torch", semantics="counting", beta=6.0, route_count="simple")
    x = torch.tensor(tr.signals["x"], requires_grad=True)
    got = m_t.robustness({"x": x, "y": torch.tensor(tr.signals["y"])}, {}, torch.tensor(tr.adjacency),
                         {"w": torch.tensor(tr.edges["w"])})
    np.testing.assert_allclose(got.values.detach().numpy(), want.values, atol=1e-12)
    got.values.sum().backward()
    assert x.grad is not None and np.isfinite(x.grad.numpy()).all()
    ns: dict[str, object] = {}
    exec(compile(generate(m_np), "<generated>", "exec"), ns)  # the generated monitor module
    values, team = ns["robustness"](tr.signals, tr.attributes, tr.adjacency, tr.edges)  # type: ignore[operator]
    np.testing.assert_array_equal(values, want.values)
    np.testing.assert_array_equal(team, want.team)


def test_jax_and_large_teams_are_refused() -> None:
    pytest.importorskip("jax")
    tr = ref.random_trace(np.random.default_rng(5), 5, 2, 0.5)
    m = compile_monitor(TEXT, backend="jax", semantics="counting", route_count="simple")
    with pytest.raises(UnsupportedError, match=r"jax\.jit"):
        m(tr)
    big = ref.random_trace(np.random.default_rng(5), 13, 1, 0.3)
    with pytest.raises(UnsupportedError, match="13 agents is more than 12"):
        compile_monitor(TEXT, semantics="counting", route_count="simple")(big)
    # 'targets' (the default) has no such limit
    assert np.isfinite(compile_monitor(TEXT, semantics="counting")(big).values).all()
