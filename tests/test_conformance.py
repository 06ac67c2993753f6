"""The brute-force reference checks itself, then the fast implementation must match it.

Part 1 (self-checks) compares the reference's merged-state walk search with raw walk
enumeration and simple-path enumeration on tiny graphs, which also demonstrates the
classical facts the fast implementation relies on: with a zero lower bound simple paths
suffice for reach and escape; with a positive lower bound walks matter.

Part 2 (conformance) runs hypothesis-generated formulas, graphs and signals through the
reference and through ``strelc.compile`` for every semantics.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
import reference as ref
from hypothesis import given, settings
from hypothesis import strategies as st

import strelc
from strelc.checker.model import CheckedSpec
from strelc.diagnostics import UnsupportedError
from strelc.lower.config import Params
from strelc.syntax import ast, printer

FORMULAS, TRACES, BOUNDS, ATOMS = ref._strategies()
SETTINGS = settings(max_examples=40, deadline=None)


# ------------------------------------------------------------------- part 1: self-checks


def _raw_reach(succ, l, rho1, rho2, bound, max_edges):  # type: ignore[no-untyped-def]
    """The definition, literally: every walk up to ``max_edges`` edges, every position on it."""
    best = -np.inf
    # depth-first over walks: (last node, prefix length, min rho1 over the strict prefix, edges)
    stack = [(l, Fraction(0), np.inf, 0)]
    while stack:
        node, d, bott, k = stack.pop()
        if bound.admits(d):
            best = max(best, min(rho2[node], bott))
        if k < max_edges:
            for j, w in succ[node]:
                stack.append((j, d + w, min(bott, rho1[node]), k + 1))
    return best


def _raw_escape(succ, l, rho, bound, walks):  # type: ignore[no-untyped-def]
    dist = ref.shortest_distances(succ, l)
    best = -np.inf
    for w in walks:
        if bound.admits(dist[w[-1]]):
            best = max(best, min(rho[j] for j in w))
    return best


def _max_edges_needed(succ, bound) -> int:  # type: ignore[no-untyped-def]
    """Edges an optimal walk needs at most.

    Finite ``hi``: a walk longer than hi/min_w edges is too long.  No ``hi``: in a walk of
    M > N edges some cycle of at most N edges (weight <= N max_w) sits before the endpoint;
    deleting it keeps the endpoint, never lowers the bottleneck, and keeps the walk past lo
    while its length exceeds lo + N max_w, so M <= max(N, (lo + N max_w) / min_w) suffices.
    """
    ws = [w for row in succ for _, w in row]
    if not ws:
        return 0
    n = len(succ)
    if bound.hi is not None:
        return int(bound.hi / min(ws))
    return max(n, int((bound.lo + n * max(ws)) / min(ws)) + 1)


def _tiny(seed: int, n: int, t: int = 1):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    return ref.random_trace(rng, n, t, p=0.6), rng


@pytest.mark.parametrize("seed", range(30))
def test_reference_reach_equals_raw_walk_enumeration(seed: int) -> None:
    """Merged-state search == every walk up to the proven length cap (so the cap is never hit)."""
    bounded, rng = _tiny(seed, n=3 + seed % 2)
    unbounded = bounded_to_unit_weights(ref.random_trace(rng, 3, 1, p=0.7))
    for b in (ast.DistBound("hops", "in", ast.Num(3), ast.Num(2)), ast.DistBound("w", "<=", ast.Num(2.5)),
              ast.DistBound("w", ">", ast.Num(1.5)), ast.DistBound("hops", ">=", ast.Num(2)),
              ast.DistBound("w", "in", ast.Num(2), ast.Num(2)), ast.DistBound("w", "<", ast.Num(1)),
              ast.DistBound("w", ">=", ast.Num(0))):
        bound = ref.ref_bound(b)
        trace = bounded if bound.hi is not None else unbounded
        succ = ref.successors(trace, 0, bound.function)
        cap = _max_edges_needed(succ, bound)
        rho1 = rng.integers(-3, 4, size=len(succ)).astype(float)
        rho2 = rng.integers(-3, 4, size=len(succ)).astype(float)
        for l in range(len(succ)):
            assert ref.reach_point(succ, l, rho1, rho2, bound) == _raw_reach(succ, l, rho1, rho2, bound, cap)
            assert ref.reach_point(succ, l, None, rho2, bound) == _raw_reach(
                succ, l, np.full(len(succ), np.inf), rho2, bound, cap)


def bounded_to_unit_weights(trace: ref.Trace) -> ref.Trace:
    """Weights in {1, 2}, so that the walk cap of an unbounded range stays small for the raw enumeration."""
    w = np.where(np.asarray(trace.edges["w"]) > 1.0, 2.0, 1.0) * np.asarray(trace.adjacency)
    return ref.Trace(trace.signals, trace.attributes, trace.adjacency, {"w": w})


@pytest.mark.parametrize("seed", range(30))
def test_zero_lower_bound_simple_paths_suffice(seed: int) -> None:
    """lo = 0: max over simple paths == max over all walks up to N+1 edges == reference."""
    trace, rng = _tiny(seed, n=2 + seed % 3)
    succ = ref.successors(trace, 0, "w")
    n = len(succ)
    rho1 = rng.integers(-3, 4, size=n).astype(float)
    rho2 = rng.integers(-3, 4, size=n).astype(float)
    for b in (ast.DistBound("w", "<=", ast.Num(2)), ast.DistBound("w", "<", ast.Num(3)),
              ast.DistBound("hops", "<=", ast.Num(10))):
        bound = ref.ref_bound(b)
        s = ref.successors(trace, 0, bound.function)
        for l in range(n):
            simple = -np.inf
            for p in ref.simple_paths(s, l):
                d = ref.walk_length(s, p)
                for i in range(len(p)):
                    if bound.admits(d[i]):
                        simple = max(simple, min([rho2[p[i]], *(rho1[p[j]] for j in range(i))]))
            assert simple == _raw_reach(s, l, rho1, rho2, bound, n + 1) == ref.reach_point(s, l, rho1, rho2, bound)


@pytest.mark.parametrize("seed", range(30))
def test_reference_escape_equals_raw_walks_and_simple_paths(seed: int) -> None:
    trace, rng = _tiny(seed, n=2 + seed % 3)
    for b in (ast.DistBound("hops", ">", ast.Num(1)), ast.DistBound("w", "in", ast.Num(2), ast.Num(1)),
              ast.DistBound("w", "<=", ast.Num(1.5)), ast.DistBound("hops", ">=", ast.Num(0))):
        bound = ref.ref_bound(b)
        succ = ref.successors(trace, 0, bound.function)
        n = len(succ)
        rho = rng.integers(-3, 4, size=n).astype(float)
        for l in range(n):
            e = ref.escape_point(succ, l, rho, bound)
            assert e == _raw_escape(succ, l, rho, bound, ref.walks(succ, l, n + 1))
            assert e == _raw_escape(succ, l, rho, bound, ref.simple_paths(succ, l))


def test_positive_lower_bound_walks_matter() -> None:
    """Path 0 - 1 (weight 1): reach[hops in [2,2]] at 0 exists only by the walk 0,1,0."""
    adj = np.array([[[False, True], [True, False]]])
    trace = ref.Trace(signals={}, attributes={}, adjacency=adj, edges={})
    succ = ref.successors(trace, 0, "hops")
    bound = ref.ref_bound(ast.DistBound("hops", "in", ast.Num(2), ast.Num(2)))
    rho1, rho2 = np.array([5.0, 3.0]), np.array([4.0, -7.0])
    # walk 0,1,0: min(rho2(0), rho1(0), rho1(1)) = min(4, 5, 3) = 3; no simple path has 2 hops
    assert ref.reach_point(succ, 0, rho1, rho2, bound) == 3.0
    assert all(len(p) <= 2 for p in ref.simple_paths(succ, 0))
    # escape uses the shortest-path distance: nothing is 2 hops away, so no admissible endpoint
    assert ref.escape_point(succ, 0, rho1, bound) == -np.inf


def test_exact_fraction_lengths() -> None:
    assert ref.ref_bound(ast.DistBound("w", "<", ast.Num(0.5))).admits(Fraction(1, 2)) is False
    assert ref.ref_bound(ast.DistBound("w", "<=", ast.Num(0.5))).admits(Fraction(1, 2)) is True


@SETTINGS
@given(FORMULAS, TRACES())
def test_boolean_semantics_matches_direct_bool_evaluator(f: ast.Formula, trace: ref.Trace) -> None:
    """The numeric evaluator with +-1 atoms and the Python-bool evaluator agree everywhere."""
    numeric = ref.evaluate(f, trace, Params(semantics="boolean"))
    assert np.all(np.isin(numeric, [-1.0, 1.0, -np.inf, np.inf]))
    np.testing.assert_array_equal(numeric > 0, ref.evaluate_bool(f, trace))


# ----------------------------------------------------------------- part 2: conformance

def fast(f: ast.Formula, trace: ref.Trace, semantics: str = "robust", beta: float | None = None,
         **params: object) -> tuple[np.ndarray, np.ndarray]:
    """Values (T, N) and team (T,) of the fast numpy implementation on a hand-built formula."""
    spec = CheckedSpec("phi", f, 0, 0, ast.NOSPAN)
    result = strelc.compile(spec, backend="numpy", semantics=semantics, beta=beta, **params)(trace)
    return np.asarray(result.values), np.asarray(result.team)


def _close(a: np.ndarray, b: np.ndarray, f: ast.Formula, atol: float = 1e-9) -> None:
    np.testing.assert_allclose(a, b, rtol=0, atol=atol, err_msg=printer.format_formula(f))


@SETTINGS
@given(FORMULAS, TRACES())
def test_robust_matches_reference(f: ast.Formula, trace: ref.Trace) -> None:
    # the exact robust default is the literal definition (-inf over no endpoint, +inf for a min)
    values, team = fast(f, trace)
    literal = ref.evaluate(f, trace, Params())
    _close(values, literal, f)
    _close(team, ref.team(literal), f)
    # empty="finite" is the finite convention of docs/semantics.md; same signs as the definition:
    # sign() is monotone, so it commutes with every min / max / negation, and E is negative like -inf.
    finite, team_f = fast(f, trace, empty="finite")
    expected = ref.evaluate(f, trace, Params(), empty="strelc")
    _close(finite, expected, f)
    _close(team_f, ref.team(expected), f)
    np.testing.assert_array_equal(np.sign(finite), np.sign(literal), err_msg=printer.format_formula(f))


@SETTINGS
@given(FORMULAS, TRACES())
def test_boolean_matches_reference(f: ast.Formula, trace: ref.Trace) -> None:
    values, team = fast(f, trace, semantics="boolean")
    assert values.dtype == bool
    expected = ref.evaluate_bool(f, trace)
    np.testing.assert_array_equal(values, expected, err_msg=printer.format_formula(f))
    np.testing.assert_array_equal(team, expected.all(axis=1))


@SETTINGS
@given(FORMULAS, TRACES(), st.sampled_from([(2.0, 1.0, 1.0), (0.5, 3.0, 0.5)]))
def test_counting_matches_reference(f: ast.Formula, trace: ref.Trace, ks: tuple[float, float, float]) -> None:
    k_d, k_R, k_ag = ks
    p = Params(semantics="counting", k_d=k_d, k_R=k_R, k_ag=k_ag)
    values, team = fast(f, trace, semantics="counting", k_d=k_d, k_R=k_R, k_ag=k_ag)
    expected = ref.evaluate(f, trace, p, empty="strelc")
    _close(values, expected, f)
    _close(team, ref.team(expected, p), f)


@SETTINGS
@given(FORMULAS, TRACES(), st.sampled_from([2.0, 20.0, 500.0]))
def test_smooth_robust_within_error_bound(f: ast.Formula, trace: ref.Trace, beta: float) -> None:
    values, team = fast(f, trace, beta=beta)
    exact = ref.evaluate(f, trace, Params(), empty="strelc")
    T, n = np.asarray(trace.adjacency).shape[:2]
    bound = ref.smooth_error_bound(f, n, beta, n_steps=T)
    assert np.all(np.abs(values - exact) <= bound + 1e-9), (printer.format_formula(f), bound)
    assert np.all(np.abs(team - exact.min(axis=1)) <= bound + np.log(n) / beta + 1e-9)


@st.composite
def _counting_smooth_formulas(draw: st.DrawFn) -> ast.Formula:
    """Spatial operators over exact operands (atoms, negated atoms), under smooth boolean/temporal ones.

    The counts R+ / R- are taken from exact signs of the operands; with exact operands they
    are the reference's counts, so the error bound applies.
    """
    leaf = st.one_of(ATOMS, ATOMS.map(ast.Not))
    spatial = st.one_of(
        st.builds(ast.Reach, BOUNDS(ref.REACH_OPS), leaf, leaf),
        st.builds(ast.Escape, BOUNDS(ref.ESCAPE_OPS), leaf),
        st.builds(ast.Spatial, st.sampled_from(("somewhere", "everywhere")), BOUNDS(ref.REACH_OPS), leaf),
    )
    outer = st.one_of(
        spatial,
        st.builds(ast.And, spatial, st.one_of(spatial, leaf)),
        st.builds(ast.Or, spatial, st.one_of(spatial, leaf)),
        st.builds(ast.Temporal, st.sampled_from(("F", "G", "O", "H")), st.just(ast.Interval(0, 2)), spatial),
    )
    return draw(outer)


@SETTINGS
@given(_counting_smooth_formulas(), TRACES(), st.sampled_from([2.0, 20.0, 500.0]))
def test_smooth_counting_within_error_bound(f: ast.Formula, trace: ref.Trace, beta: float) -> None:
    values, _ = fast(f, trace, semantics="counting", beta=beta)
    exact = ref.evaluate(f, trace, Params(semantics="counting"), empty="strelc")
    bound = ref.smooth_error_bound(f, np.asarray(trace.adjacency).shape[1], beta, counting=True)
    assert np.all(np.abs(values - exact) <= bound + 1e-9), (printer.format_formula(f), bound)


@settings(max_examples=25, deadline=None)
@given(FORMULAS, TRACES(max_n=4, max_t=3))
def test_text_pipeline_matches_reference(f: ast.Formula, trace: ref.Trace) -> None:
    """print -> parse -> check -> lower -> evaluate gives the reference's values too."""
    text = (f"signal x, y;\nattribute role: {{a, b, c}};\nedge w;\n"
            f"spec phi = {printer.format_formula(f)};\n")
    values = np.asarray(strelc.compile(text)(trace).values)
    _close(values, ref.evaluate(f, trace, Params()), f)


@settings(max_examples=30, deadline=None)
@given(st.data(), TRACES())
def test_kernel_bounds_beyond_the_checker(data: st.DataObject, trace: ref.Trace) -> None:
    """Bounds the checker refuses (reach[hops > d], escape[hops <= d]) are still exact in the kernels."""
    hops = st.sampled_from(("<=", "<", ">", ">=", "in"))
    b = data.draw(BOUNDS(("<=", "<", ">", ">=", "in")))
    b = ast.DistBound("hops", b.op, b.hi, b.lo) if b.op in (">", ">=", "in") else b
    a1, a2 = data.draw(ATOMS), data.draw(ATOMS)
    data.draw(hops)
    for f in (ast.Reach(b, a1, a2), ast.Spatial("somewhere", b, a2), ast.Escape(b, a1)):
        values, _ = fast(f, trace)
        _close(values, ref.evaluate(f, trace, Params()), f)


def test_weighted_reach_with_positive_lower_bound_is_refused() -> None:
    trace = ref.random_trace(np.random.default_rng(0), 3, 2)
    f = ast.Reach(ast.DistBound("w", "in", ast.Num(2.0), ast.Num(1.0)), ast.BoolConst(True), ast.BoolConst(True))
    with pytest.raises(UnsupportedError, match="lower distance bound"):
        fast(f, trace)
