"""Known identities of the semantics, checked on the fast implementation (and on the reference).

* soundness: robust > 0 implies the boolean verdict true, robust < 0 implies false;
* the counting robustness keeps the sign (paper Thm. 2, in its weak form: rho_c > 0 implies
  rho > 0 and rho_c < 0 implies rho < 0; sigma_dist is 0 at the bound, so rho_c may be 0);
* somewhere / everywhere duality, and somewhere = true reach on values within [-rho_max, rho_max];
* smooth max/min: 0 <= smax - max <= ln(n)/beta (equality when all values are equal), and
  smooth semantics converge to the exact ones as beta grows.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import reference as ref
from hypothesis import given, settings
from hypothesis import strategies as st
from test_conformance import ATOMS, BOUNDS, FORMULAS, TRACES, fast

from strelc.backends.numpy import NumpyBackend
from strelc.lower import kernels
from strelc.lower.config import Params
from strelc.syntax import ast

SETTINGS = settings(max_examples=40, deadline=None)


@SETTINGS
@given(FORMULAS, TRACES())
def test_robust_sign_decides_boolean_verdict(f: ast.Formula, trace: ref.Trace) -> None:
    robust, _ = fast(f, trace)
    verdict, _ = fast(f, trace, semantics="boolean")
    assert np.all(verdict[robust > 0])
    assert not np.any(verdict[robust < 0])
    # the same for the reference and the direct Python-bool evaluator
    exact = ref.evaluate(f, trace)
    truth = ref.evaluate_bool(f, trace)
    assert np.all(truth[exact > 0]) and not np.any(truth[exact < 0])


@SETTINGS
@given(FORMULAS, TRACES(), st.sampled_from([(2.0, 1.0), (0.5, 4.0)]))
def test_counting_keeps_the_sign(f: ast.Formula, trace: ref.Trace, ks: tuple[float, float]) -> None:
    robust, _ = fast(f, trace)
    counting, _ = fast(f, trace, semantics="counting", k_d=ks[0], k_R=ks[1])
    assert np.all(robust[counting > 0] > 0)
    assert np.all(robust[counting < 0] < 0)


@SETTINGS
@given(BOUNDS(ref.REACH_OPS), FORMULAS, TRACES(), st.sampled_from(["robust", "counting"]))
def test_somewhere_everywhere_duality(b: ast.DistBound, f: ast.Formula, trace: ref.Trace, sem: str) -> None:
    every, _ = fast(ast.Spatial("everywhere", b, f), trace, semantics=sem)
    some_not, _ = fast(ast.Spatial("somewhere", b, ast.Not(f)), trace, semantics=sem)
    np.testing.assert_allclose(every, -some_not, rtol=0, atol=1e-12)
    # and in the reference: everywhere phi = max... min over admissible endpoints of phi
    literal = ref.evaluate(ast.Spatial("everywhere", b, f), trace)
    inner = ref.evaluate(f, trace)
    for t in range(literal.shape[0]):
        succ = ref.successors(trace, t, b.function)
        for l in range(literal.shape[1]):
            tg = ref.reach_targets(succ, l, None, inner[t], ref.ref_bound(b))
            assert literal[t, l] == min(tg.values(), default=np.inf)


@SETTINGS
@given(BOUNDS(ref.REACH_OPS), ATOMS, TRACES())
def test_somewhere_is_true_reach_on_atoms(b: ast.DistBound, a: ast.Formula, trace: ref.Trace) -> None:
    """true reach[b] phi = min(rho_max, somewhere[b] phi): equal when |phi| <= rho_max (attribute atoms)."""
    a = ast.AttrTest("role", "a") if isinstance(a, ast.Compare) else a
    some, _ = fast(ast.Spatial("somewhere", b, a), trace)
    reach, _ = fast(ast.Reach(b, ast.BoolConst(True), a), trace)
    np.testing.assert_array_equal(some, reach)


def test_smooth_max_error_bound() -> None:
    B = NumpyBackend()
    rng = np.random.default_rng(1)
    for n in (1, 2, 5, 40):
        for beta in (0.5, 3.0, 100.0):
            x = rng.normal(size=(200, n)) * 3
            err = kernels.smax(B, x, -1, beta) - x.max(-1)
            assert np.all(err >= -1e-12) and np.all(err <= math.log(n) / beta + 1e-12)
            err_min = x.min(-1) - kernels.smin(B, x, -1, beta)
            assert np.all(err_min >= -1e-12) and np.all(err_min <= math.log(n) / beta + 1e-12)
            # the bound is attained when all n values are equal
            same = np.full((1, n), 0.7)
            assert kernels.smax(B, same, -1, beta)[0] - 0.7 == pytest.approx(math.log(n) / beta, abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(FORMULAS, TRACES())
def test_smooth_converges_to_exact(f: ast.Formula, trace: ref.Trace) -> None:
    exact = ref.evaluate(f, trace, Params(), empty="strelc")
    T, n = np.asarray(trace.adjacency).shape[:2]
    errors = []
    for beta in (1.0, 10.0, 100.0, 1e4):
        smooth, _ = fast(f, trace, beta=beta)
        err = float(np.max(np.abs(smooth - exact)))
        assert err <= ref.smooth_error_bound(f, n, beta, n_steps=T) + 1e-9
        errors.append(err)
    assert errors[-1] <= ref.smooth_error_bound(f, n, 1e4, n_steps=T) + 1e-9 < 0.05
