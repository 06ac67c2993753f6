# ruff: noqa: B023  (the form and definition closures run inside the loop that binds them)
"""Every registered form of every operator against the operator's definition (strelc/lower/definitions.py).

One parametrised test per form table: a form is tested by being registered.  Each form runs
(``force_form=``) on every backend it applies to, at 5, 9 and 20 agents (and 100 for the NumPy
host-array forms), on every problem of a small grid (bounds, semantics, with and without rho1 and
host-known operands) that it applies to; values must equal the definition's, and on torch and jax
the gradients too.  A second test patches the definition's empty-set value and sees every form
follow it.
"""

from __future__ import annotations

import importlib.util
import math
from typing import Any

import numpy as np
import pytest

from strelc.backends import get_backend
from strelc.lower import definitions
from strelc.lower.bound import Bound
from strelc.lower.config import Params
from strelc.lower.spatial import ESCAPE_FORMS, REACH_FORMS, EscapeProblem, ReachProblem, escape, reach
from strelc.lower.temporal import TEMPORAL_FORMS, WindowProblem, temporal

INF = math.inf
BACKENDS = [b for b in ("numpy", "torch", "jax") if b == "numpy" or importlib.util.find_spec(b) is not None]
# (bound, hops): distance bounds on real weights, hop bounds on none
REACH_BOUNDS = [(Bound(0, 0.45), False), (Bound(0, 0.45, lo_open=True, hi_open=True), False), (Bound(0, INF), False),
                (Bound(0, 2), True), (Bound(1, 2), True), (Bound(2, INF, lo_open=True), True)]
ESCAPE_BOUNDS = [(Bound(0.3, INF, lo_open=True), False), (Bound(0.3, INF), False), (Bound(0, INF), False),
                 (Bound(0.2, 0.6), False), (Bound(1, INF, lo_open=True), True)]
PARAMS = [Params(), Params(beta=6.0), Params(semantics="counting"), Params(semantics="counting", beta=6.0)]
GRAD_PARAMS = {Params(beta=6.0), Params(semantics="counting", beta=6.0)}  # smooth: gradients without ties


def sizes(form_name: str) -> list[int]:
    return [5, 9, 20, 100] if form_name.startswith("np_") or "np_" in form_name else [5, 9, 20]


def graph(n: int, seed: int, labels: bool) -> tuple[np.ndarray, ...]:
    """Batch 2 x 3 steps of a geometric graph on n agents (agent 0 isolated: an empty set), signals
    (per-agent levels constant in time where ``labels``: host-known operands)."""
    rng = np.random.default_rng(seed)
    pos = rng.random((2, 3, n, 2))
    dist = np.linalg.norm(pos[..., :, None, :] - pos[..., None, :, :], axis=-1)
    adj = (dist < 1.6 / math.sqrt(n)) & ~np.eye(n, dtype=bool)
    adj[..., 0, :] = adj[..., :, 0] = False
    if labels:
        r1 = np.broadcast_to(rng.choice([-1.0, 1.0], n), (2, 3, n)).copy()
        r2 = np.broadcast_to(rng.choice([-1.0, 1.0], n), (2, 3, n)).copy()
    else:
        r1, r2 = rng.normal(size=(2, 2, 3, n))
    return r1, r2, adj, dist


def to(B: Any, name: str, x: np.ndarray, grad: bool = False) -> Any:
    if name == "torch":
        import torch

        return torch.tensor(x, dtype=torch.float64 if x.dtype != bool else torch.bool, requires_grad=grad)
    if name == "jax":
        import jax.numpy as jnp

        return jnp.asarray(x)
    return x


def check(name: str, run: Any, define: Any, arrays: list[np.ndarray], grad: bool) -> None:
    """run(B, *arrays) (the form) equals define(B, *arrays) (the definition): values, and gradients
    with respect to the float arrays on torch and jax where ``grad``."""
    B = get_backend(name)
    want = np.asarray(define(get_backend("numpy"), *arrays))
    if name == "jax":
        import jax

        jax.config.update("jax_enable_x64", True)
        got = np.asarray(jax.jit(lambda *xs: run(B, *xs))(*[to(B, name, a) for a in arrays]))
    else:
        got = definitions_free(B.to_numpy(run(B, *[to(B, name, a) for a in arrays])))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert not np.isnan(got).any()
    if not grad or name == "numpy":
        return
    floats = [i for i, a in enumerate(arrays) if a.dtype != bool]
    g_form, g_def = grads(name, B, run, arrays, floats), grads(name, B, define, arrays, floats)
    for a, b in zip(g_form, g_def, strict=True):
        assert np.isfinite(a).all()
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-8)


def definitions_free(x: np.ndarray) -> np.ndarray:
    return np.asarray(x)


def grads(name: str, B: Any, f: Any, arrays: list[np.ndarray], floats: list[int]) -> list[np.ndarray]:
    if name == "torch":
        import torch

        xs = [to(B, name, a, i in floats) for i, a in enumerate(arrays)]
        v = f(B, *xs)
        torch.where(torch.isfinite(v), v, torch.zeros_like(v)).sum().backward()
        return [np.zeros(arrays[i].shape) if xs[i].grad is None else xs[i].grad.numpy() for i in floats]
    import jax
    import jax.numpy as jnp

    def loss(*fs: Any) -> Any:
        xs = [to(B, name, a) for a in arrays]
        for i, x in zip(floats, fs, strict=True):
            xs[i] = x
        v = f(B, *xs)
        return jnp.sum(jnp.where(jnp.isfinite(v), v, 0.0))

    return [np.asarray(g) for g in jax.grad(loss, argnums=tuple(range(len(floats))))(*[jnp.asarray(arrays[i])
                                                                                        for i in floats])]


def reach_cases(n: int) -> list[tuple[Bound, bool, Params, bool, bool]]:
    """(bound, hops, params, somewhere, hinted)."""
    return [(b, hops, p, s, h) for b, hops in REACH_BOUNDS for p in PARAMS for s in (False, True) for h in (False, True)
            if not (s and h)]


def reach_problem(n: int, b: Bound, hops: bool, p: Params, s: bool, hint: Any, concrete: bool) -> ReachProblem:
    return ReachProblem(n, s, hops, b, p, hint, concrete, float(np.finfo(np.float64).tiny))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("form", REACH_FORMS, ids=lambda f: f.name)
def test_reach_forms_equal_the_definition(form: Any, backend: str) -> None:
    B = get_backend(backend)
    ran = 0
    for n in sizes(form.name):
        here = 0
        for k, (b, hops, p, s, hinted) in enumerate(reach_cases(n)):
            r1, r2, adj, dist = graph(n, k, hinted)
            hint = (tuple(r1[0, 0]), tuple(r2[0, 0])) if hinted else None
            concrete = B.concrete(to(B, backend, r2)) if backend != "jax" else False
            if not form.applies(reach_problem(n, b, hops, p, s, hint, concrete), B):
                continue
            if (backend == "jax" and here >= 1) or (n == 100 and here >= 2):
                continue  # compile time (jax) and the definition's time (100 agents): a sample suffices
            w = None if hops else dist

            def run(B: Any, r1: Any, r2: Any, adj: Any, *w: Any) -> Any:
                return reach(B, None if s else r1, r2, adj, w[0] if w else None, b, p, hint, force_form=form.name)

            def define(B: Any, r1: Any, r2: Any, adj: Any, *w: Any) -> Any:
                return definitions.reach_definition(B, None if s else r1, r2, adj, w[0] if w else None, b, p)

            arrays = [r1, r2, adj] + ([] if w is None else [w])
            check(backend, run, define, arrays, p in GRAD_PARAMS and not hinted and (backend != "jax" or n == 5))
            ran += 1
            here += 1
    if not ran:
        pytest.skip(f"form {form.name} applies to no problem on {backend}")


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("form", ESCAPE_FORMS, ids=lambda f: f.name)
def test_escape_forms_equal_the_definition(form: Any, backend: str) -> None:
    B = get_backend(backend)
    ran = 0
    for n in sizes(form.name):
        here = 0
        for k, ((b, hops), p) in enumerate((bh, p) for bh in ESCAPE_BOUNDS for p in PARAMS):
            rho, _, adj, dist = graph(n, 100 + k, False)
            concrete = backend != "jax"
            undirected = True if B.host_arrays and n > 8 else None
            if not form.applies(EscapeProblem(n, b, p, concrete, undirected), B):
                continue
            if (backend == "jax" and here >= 1) or (n == 100 and here >= 2):
                continue
            w = None if hops else dist

            def run(B: Any, rho: Any, adj: Any, *w: Any) -> Any:
                return escape(B, rho, adj, w[0] if w else None, b, p, force_form=form.name)

            def define(B: Any, rho: Any, adj: Any, *w: Any) -> Any:
                return definitions.escape_definition(B, rho, adj, w[0] if w else None, b, p)

            check(backend, run, define, [rho, adj] + ([] if w is None else [w]),
                  p in GRAD_PARAMS and (backend != "jax" or n == 5))
            ran += 1
            here += 1
    if not ran:
        pytest.skip(f"form {form.name} applies to no problem on {backend}")


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("form", TEMPORAL_FORMS, ids=lambda f: f.name)
def test_temporal_forms_equal_the_definition(form: Any, backend: str) -> None:
    B = get_backend(backend)
    x = np.random.default_rng(3).normal(size=(2, 9, 5))
    ran = 0
    for lo, hi in ((0, 3), (2, 2), (1, INF), (0, 20)):
        for past in (False, True):
            for reduce in ("max", "min"):
                for beta in (None, 4.0):
                    lo_, hi_ = definitions.offsets_definition(9, lo, hi)
                    if not form.applies(WindowProblem(9, lo_, hi_, beta), B):
                        continue

                    def run(B: Any, x: Any) -> Any:
                        return temporal(B, x, lo, hi, past=past, reduce=reduce, beta=beta, force_form=form.name)

                    def define(B: Any, x: Any) -> Any:
                        return definitions.temporal_definition(B, x, lo, hi, past=past, reduce=reduce, beta=beta)

                    check(backend, run, define, [x], beta is not None and ran < (1 if backend == "jax" else 4))
                    ran += 1
    if not ran:  # a form for a capability this backend lacks (test_every_temporal_form_applies_somewhere)
        pytest.skip(f"form '{form.name}' applies to no window problem on {backend}")


@pytest.mark.parametrize("form", TEMPORAL_FORMS, ids=lambda f: f.name)
def test_every_temporal_form_applies_somewhere(form: Any) -> None:
    problems = [WindowProblem(9, lo, hi, beta) for lo, hi in ((0, 3), (2, 2)) for beta in (None, 4.0)]
    assert any(form.applies(p, get_backend(b)) for p in problems for b in BACKENDS)


@pytest.mark.parametrize("backend", BACKENDS)
def test_until_and_team_equal_their_definitions(backend: str) -> None:
    from strelc.lower.smooth import team
    from strelc.lower.temporal import until

    x1, x2 = np.random.default_rng(4).normal(size=(2, 2, 8, 4))
    for lo, hi, past, beta in ((0, 3, False, None), (1, INF, False, 5.0), (0, 2, True, 5.0), (2, 4, True, None)):
        check(backend, lambda B, a, b: until(B, a, b, lo, hi, past=past, beta=beta),
              lambda B, a, b: definitions.until_definition(B, a, b, lo, hi, past=past, beta=beta), [x1, x2],
              beta is not None and backend != "jax")
    for p in PARAMS:
        check(backend, lambda B, v: team(B, v, p), lambda B, v: definitions.team_definition(B, v, p), [x1],
              p in GRAD_PARAMS and backend != "jax")


@pytest.mark.skipif("jax" not in BACKENDS, reason="jax is not installed")
def test_until_loop_form_equals_the_definition() -> None:
    """The folded until (jax: one fori_loop body) on windows from the loop's threshold, both directions,
    exact and smooth: values, and the smooth gradients."""
    from strelc.lower.temporal import UNTIL_LOOP_MIN, until

    x1, x2 = np.random.default_rng(5).normal(size=(2, 2, 14, 3))
    for lo, hi, past, beta in ((0, UNTIL_LOOP_MIN, False, None), (2, 11, False, 5.0), (0, INF, True, 5.0),
                               (1, 9, True, None), (3, 12, False, None)):
        check("jax", lambda B, a, b: until(B, a, b, lo, hi, past=past, beta=beta, force_form="loop"),
              lambda B, a, b: definitions.until_definition(B, a, b, lo, hi, past=past, beta=beta), [x1, x2],
              beta is not None)


@pytest.mark.parametrize("backend", [b for b in BACKENDS if b != "jax"])  # jax runs the same form code (eager: slow)
def test_every_form_follows_the_definitions_empty_set_value(backend: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Patch the definition's empty-set value: every reach and escape form, and the definition, change
    with it (agent 0 is isolated, so its sets are empty), under the default exact semantics."""
    B = get_backend(backend)
    monkeypatch.setattr(definitions, "EMPTY_SET", -7.25)
    seen = []
    for n in (5,) if backend == "jax" else (5, 20):
        r1, r2, adj, dist = graph(n, 1, True)
        hint = (tuple(r1[0, 0]), tuple(r2[0, 0]))
        concrete = backend != "jax"
        for form in REACH_FORMS:
            for b, hops in REACH_BOUNDS:
                if b.zero_ok or not form.applies(reach_problem(n, b, hops, Params(), False, hint, concrete), B):
                    continue
                v = B.to_numpy(reach(B, to(B, backend, r1), to(B, backend, r2), to(B, backend, adj),
                                     None if hops else to(B, backend, dist), b, Params(), hint, force_form=form.name))
                np.testing.assert_array_equal(np.asarray(v)[..., 0], -7.25)
                seen.append(form.name)
                break
        for form in ESCAPE_FORMS:
            b = Bound(0.3, INF, lo_open=True)
            undirected = True if B.host_arrays and n > 8 else None
            if form.applies(EscapeProblem(n, b, Params(), concrete, undirected), B):
                v = B.to_numpy(escape(B, to(B, backend, r1), to(B, backend, adj), to(B, backend, dist), b, Params(),
                                      force_form=form.name))
                np.testing.assert_array_equal(np.asarray(v)[..., 0], -7.25)
                seen.append(form.name)
    d = definitions.reach_definition(get_backend("numpy"), r1, r2, adj, dist, Bound(0, 0.45, lo_open=True), Params())
    assert (d[..., 0] == -7.25).all()
    # closure: somewhere (rho1 None); ball: a capacity or 200 agents (test_reach_ball_form_equals_the_definition)
    # witness: 200 agents (test_escape_witness_form_equals_the_definition)
    expected = {f.name for f in REACH_FORMS + ESCAPE_FORMS} - {"closure", "ball", "witness"}
    if backend != "numpy":
        expected -= {"np_ball", "np_capped", "np_chain", "np_chain_ball", "np_spanning", "sorted_np_blocks"}
    if backend == "jax":
        expected -= {"blocks", "sorted_blocks"}

    assert set(seen) == expected


BALL_CASES = [(b, hops, p, s) for b, hops in REACH_BOUNDS if b.finite and not b.needs_walks(hops) for p in PARAMS
              for s in (False, True)]


def ball_case(n: int, k: int, b: Bound, hops: bool, p: Params, s: bool, sized: str) -> tuple[Any, Any, list[Any]]:
    """The ball form and the definition of one case, and its arrays; ``sized`` "capacity": ``Params.ball``
    is the largest ball exactly (padding slots in the other rows)."""
    from strelc.lower.smooth import BIG
    from strelc.lower.spatial_sparse import np_ball_capacity

    r1, r2, adj, dist = graph(n, 200 + k, False)
    w = None if hops else dist
    cap = np_ball_capacity(np.where(adj, 1.0 if hops else dist, BIG), b.hi)
    assert cap < n or n < 9  # padding is exercised
    pk = p.with_(ball=cap) if sized == "capacity" else p

    def run(B: Any, r1: Any, r2: Any, adj: Any, *w: Any) -> Any:
        return reach(B, None if s else r1, r2, adj, w[0] if w else None, b, pk, force_form="ball")

    def define(B: Any, r1: Any, r2: Any, adj: Any, *w: Any) -> Any:
        return definitions.reach_definition(B, None if s else r1, r2, adj, w[0] if w else None, b, p)

    return run, define, [r1, r2, adj] + ([] if w is None else [w])


@pytest.mark.skipif("torch" not in BACKENDS, reason="torch is not installed")
@pytest.mark.parametrize("sized", ["capacity", "data"])
def test_reach_ball_form_equals_the_definition(sized: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The ball form (reach, somewhere; everywhere is its negation) against the definition on torch, on
    every finite-bound problem it applies to: values, and the smooth gradients (rho1, rho2, and the
    edge lengths through d_S under counting).  ``data``: eager torch sizes the ball by the data (its
    200-agent threshold lowered to these teams).  jax: test_reach_ball_form_on_jax."""
    from strelc.lower import spatial

    if sized == "data":
        monkeypatch.setattr(spatial, "BALL_MIN_N", 0)
    B = get_backend("torch")
    ball = next(f for f in REACH_FORMS if f.name == "ball")
    for n in (5, 20):
        for k, (b, hops, p, s) in enumerate(BALL_CASES):
            run, define, arrays = ball_case(n, k, b, hops, p, s, sized)
            pk = p.with_(ball=1) if sized == "capacity" else p
            want = p.semantics == "counting" and not hops
            assert ball.applies(ReachProblem(n, s, hops, b, pk, None, True, 2e-308, want), B)
            check("torch", run, define, arrays, p in GRAD_PARAMS)


@pytest.mark.skipif("jax" not in BACKENDS or "torch" not in BACKENDS, reason="jax or torch is not installed")
def test_reach_ball_form_on_jax() -> None:
    """jax's ball form (the host structure through ``pure_callback``, the route walk in a fori_loop
    under a custom JVP), jitted value and gradient: values equal the definition, gradients torch's
    (which equal the definition's, test_reach_ball_form_equals_the_definition).  Two cases (compile time)."""
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    J, T = get_backend("jax"), get_backend("torch")
    for k, (b, hops, p, s) in ((0, (Bound(0, 0.45), False, Params(semantics="counting", beta=6.0), False)),
                               (1, (Bound(0, 2), True, Params(), True))):
        run, define, arrays = ball_case(9, k, b, hops, p, s, "capacity")
        floats = [i for i, a in enumerate(arrays) if a.dtype != bool]

        def loss(*fs: Any) -> Any:
            xs = [jnp.asarray(a) for a in arrays]
            for i, x in zip(floats, fs, strict=True):
                xs[i] = x
            v = run(J, *xs)
            return jnp.sum(jnp.where(jnp.isfinite(v), v, 0.0)), v

        (_, v), g = jax.jit(jax.value_and_grad(loss, argnums=tuple(range(len(floats))), has_aux=True))(
            *[jnp.asarray(arrays[i]) for i in floats])
        np.testing.assert_allclose(np.asarray(v), define(get_backend("numpy"), *arrays), rtol=0, atol=1e-9)
        for a, want in zip(g, grads("torch", T, run, arrays, floats), strict=True):
            np.testing.assert_allclose(np.asarray(a), want, rtol=0, atol=1e-9)


@pytest.mark.parametrize("backend", [b for b in BACKENDS if b != "numpy"])
def test_reach_ball_capacity_too_small_is_an_error(backend: str) -> None:
    """A ball that needs more slots than ``Params.ball`` gives: an error naming the capacity it needs,
    never a wrong value."""
    B = get_backend(backend)
    r1, r2, adj, dist = graph(20, 7, False)
    from strelc.lower.smooth import BIG
    from strelc.lower.spatial_sparse import np_ball_capacity

    need = np_ball_capacity(np.where(adj, dist, BIG), 0.45)
    p = Params(ball=need - 1)
    with pytest.raises(Exception, match=f"ball capacity {need - 1} is too small.*ball={need} or more"):
        v = reach(B, to(B, backend, r1), to(B, backend, r2), to(B, backend, adj), to(B, backend, dist),
                  Bound(0, 0.45), p, force_form="ball")
        B.to_numpy(v)


@pytest.mark.parametrize("backend", [b for b in BACKENDS if b != "numpy"])
def test_escape_witness_form_equals_the_definition(backend: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The witness form of escape (exact, no upper end; its 200-agent threshold lowered to these
    teams): values equal the definition on undirected graphs (the chain) and directed ones (the
    dense host fallback), and on torch the exact gradient too (rho's, all to the witness; the data
    have no ties).  jax: one jitted call per graph kind (compile time)."""
    from strelc.lower import spatial

    monkeypatch.setattr(spatial, "BALL_MIN_N", 0)
    B = get_backend(backend)
    form = next(f for f in ESCAPE_FORMS if f.name == "witness")
    bounds = [(b, hops) for b, hops in ESCAPE_BOUNDS if not b.finite]
    ran = 0
    for n in (9, 20):
        for k, (b, hops) in enumerate(bounds):
            for directed in (False, True):
                if backend == "jax" and (n, k) != (20, 0):
                    continue
                rho, _, adj, dist = graph(n, 300 + k, False)
                if directed:
                    adj = adj & (np.random.default_rng(k).random(adj.shape) < 0.7)
                w = None if hops else dist
                assert form.applies(EscapeProblem(n, b, Params(), backend != "jax", None), B)

                def run(B: Any, rho: Any, adj: Any, *w: Any) -> Any:
                    return escape(B, rho, adj, w[0] if w else None, b, Params(), force_form="witness")

                def define(B: Any, rho: Any, adj: Any, *w: Any) -> Any:
                    return definitions.escape_definition(B, rho, adj, w[0] if w else None, b, Params())

                check(backend, run, define, [rho, adj] + ([] if w is None else [w]), backend == "torch")
                ran += 1
    assert ran == (2 if backend == "jax" else 4 * len(bounds))
