"""A reach whose two operands read only attribute labels and constants runs on host tables
(strelc/lower/reach_const.py): the graph only decides which targets are admissible.  It must give
what the general kernel gives (the same specs with the host form switched off) on every backend,
values and gradients, and fall back where a term would underflow."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from generated import load_source

from strelc.codegen import generate
from strelc.lower import reach_dense, spatial
from strelc.lower.evaluate import hinted_reaches
from strelc.lower.monitor import Monitor, compile_monitor
from strelc.lower.reach_const import const_plan
from strelc.traces import Trace

DECLS = "attribute role: {a, b, c}; signal x; edge w;\n"
SPECS = [
    "a reach[w <= 1] b",
    "(role != b) reach[w <= 1.4] (a | c)",  # smooth or of two labels: values other than +-1
    "!a reach[hops <= 2] F[0, 1] b",  # hops; a temporal operator over a label
    "a -> a reach[w < 2] !a",  # the case study's form, with an open upper end
    "G[0, 2] (c | b reach[w in [0, 1.2]] a) & F[0, 1] x > 0",  # inside temporal operators, next to a signal
]
CONFIGS = [("robust", None), ("robust", 8.0), ("counting", None), ("counting", 8.0), ("boolean", None)]


def random_trace(seed: int, N: int = 6, T: int = 4, batch: int = 3, ties: bool = True) -> Trace:
    """``ties``: lengths on a 1/8 grid (equal-length routes).  The gradient tests use ties=False: at a
    tie any one shortest route is a valid subgradient, and the two kernels may pick different ones."""
    rng = np.random.default_rng(seed)
    adj = rng.uniform(size=(batch, T, N, N)) < 0.45
    adj = adj | np.swapaxes(adj, -1, -2)
    adj[..., range(N), range(N)] = False
    w = rng.uniform(0.1, 1.2, adj.shape)
    if ties:
        w = np.round(w * 8) / 8
    w = np.minimum(w, np.swapaxes(w, -1, -2))
    roles = rng.choice(["a", "b", "c"], N)
    roles[:3] = ["a", "b", "c"]  # every label present
    return Trace({"x": rng.normal(size=(batch, T, N))}, {"role": roles}, adj, {"w": w})


@pytest.fixture
def general(monkeypatch: pytest.MonkeyPatch) -> Any:
    """Run a callable with the host form switched off (the general dense kernel, rho1-hinted)."""

    def run(fn: Any) -> Any:
        with monkeypatch.context() as mp:
            mp.setattr(spatial, "const_plan_of", lambda *a, **k: None)  # dense_const never applies
            mp.setattr(spatial, "groups_fit", lambda *a, **k: False)  # (its test under exact semantics)
            return fn()

    return run


@pytest.fixture
def taken(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Counts the calls of the host form."""
    calls: list[int] = []
    real = reach_dense.const_reach

    def spy(*a: Any, **k: Any) -> Any:
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(reach_dense, "const_reach", spy)
    return calls


def fresh(m: Monitor) -> Monitor:
    return compile_monitor(m.spec, backend=m.backend, semantics=m.params.semantics, beta=m.params.beta)


@pytest.mark.parametrize("spec", SPECS)
def test_both_operands_are_hinted(spec: str) -> None:
    m = compile_monitor(DECLS + f"spec phi = {spec};", semantics="counting")
    (_, _, x2), = hinted_reaches(m.ir)
    tr = random_trace(0)
    (_, (h1, h2)), = m._hints(tr.attributes, 4, 6)
    assert len(h1) == len(h2) == 6 and x2 is not None


@pytest.mark.parametrize("spec", SPECS)
@pytest.mark.parametrize("semantics,beta", CONFIGS)
def test_host_form_equals_general_numpy(spec: str, semantics: str, beta: float | None, general: Any,
                                        taken: list[int]) -> None:
    m = compile_monitor(DECLS + f"spec phi = {spec};", backend="numpy", semantics=semantics, beta=beta)
    for seed in range(5):
        tr = random_trace(seed)
        got = m(tr)
        assert taken, "the host form was not taken"
        before = len(taken)
        want = general(lambda tr=tr: fresh(m)(tr))
        assert len(taken) == before, "the general kernel took the host form"
        np.testing.assert_allclose(np.asarray(got.values), np.asarray(want.values), rtol=0, atol=1e-12,
                                   err_msg=f"seed {seed}")
        np.testing.assert_allclose(np.asarray(got.team), np.asarray(want.team), rtol=0, atol=1e-12)


@pytest.mark.parametrize("spec,moves", [(SPECS[0], True), (SPECS[1], False), (SPECS[3], True), (SPECS[4], True)])
def test_host_form_equals_general_torch_values_and_gradients(spec: str, moves: bool, general: Any,
                                                             taken: list[int]) -> None:
    """``moves``: the edge weights get a gradient (in SPECS[1] every best target is the agent itself,
    rho2 being highest there, so d_S(l, l*) = 0 at every agent)."""
    torch = pytest.importorskip("torch")
    m = compile_monitor(DECLS + f"spec phi = {spec};", backend="torch", semantics="counting", beta=8.0)
    moved = False
    for seed in range(6):
        tr = random_trace(seed, ties=False)

        def run(mon: Monitor, tr: Trace = tr) -> tuple[np.ndarray, ...]:
            x = torch.tensor(tr.signals["x"], requires_grad=True)
            w = torch.tensor(tr.edges["w"], requires_grad=True)
            team = mon.robustness({"x": x}, tr.attributes, torch.tensor(tr.adjacency), {"w": w}).team
            team.sum().backward()
            assert w.grad is not None
            xg = np.zeros(x.shape) if x.grad is None else x.grad.numpy()
            return team.detach().numpy(), xg, w.grad.numpy()

        got = run(m)
        assert taken
        want = general(lambda: run(fresh(m)))
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
        moved = moved or bool(np.any(got[2] != 0))
    assert moved == moves, "route-length gradient on the edge weights"


@pytest.mark.parametrize("spec,dtype", [(SPECS[0], "float64"), (SPECS[1], "float32"), (SPECS[3], "float64"),
                                        (SPECS[3], "float32"), (SPECS[4], "float64")])
def test_host_form_equals_general_jax_values_and_gradients(spec: str, dtype: str, general: Any,
                                                           taken: list[int]) -> None:
    jax = pytest.importorskip("jax")

    jnp = jax.numpy
    m = compile_monitor(DECLS + f"spec phi = {spec};", backend="jax", semantics="counting", beta=8.0)
    tol = 1e-12 if dtype == "float64" else 2e-5
    traces = [random_trace(seed, ties=False) for seed in range(3)]
    roles = traces[0].attributes  # one labelling: each monitor compiles once for the three graphs

    def run(mon: Monitor) -> list[list[np.ndarray]]:
        def total(x: Any, w: Any, adj: Any) -> Any:
            return jnp.sum(mon.robustness({"x": x}, roles, adj, {"w": w}).team)

        vg = jax.jit(jax.value_and_grad(total, argnums=(0, 1)))
        value = jax.jit(total)
        out = []
        for tr in traces:
            args = (jnp.asarray(tr.signals["x"], dtype=dtype), jnp.asarray(tr.edges["w"], dtype=dtype),
                    jnp.asarray(tr.adjacency))
            val, grads = vg(*args)
            out.append([np.asarray(val), np.asarray(value(*args)), *(np.asarray(g) for g in grads)])
        return out

    got = run(m)
    assert taken
    want = general(lambda: run(fresh(m)))
    for g, w in zip(got, want, strict=True):
        for a, b in zip(g, w, strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=tol)
        np.testing.assert_allclose(g[0], g[1], rtol=0, atol=tol)  # value under grad == value alone


def test_route_length_gradient_against_finite_differences() -> None:
    """d team / d w through d_S(l, l*) only (the operands are constants): central differences."""
    m = compile_monitor(DECLS + "spec phi = a reach[w <= 1.4] b;", backend="torch", semantics="counting",
                        beta=8.0)
    torch = pytest.importorskip("torch")
    tr = random_trace(2, ties=False)
    w = torch.tensor(tr.edges["w"], requires_grad=True)
    adj = torch.tensor(tr.adjacency)

    def f(w: Any) -> Any:
        return m.robustness({"x": torch.tensor(tr.signals["x"])}, tr.attributes, adj, {"w": w}).values.sum()

    f(w).backward()
    assert w.grad is not None
    g = w.grad.numpy()
    rng = np.random.default_rng(0)
    checked = 0
    for idx in zip(*np.nonzero(tr.adjacency & (np.abs(g) > 0)), strict=True):
        if checked >= 12 or rng.uniform() < 0.5:
            continue
        h = 1e-6
        wp, wm = w.detach().clone(), w.detach().clone()
        wp[idx] += h
        wm[idx] -= h
        fd = (f(wp) - f(wm)).item() / (2 * h)
        assert abs(fd - g[idx]) < 1e-5, (idx, fd, g[idx])
        checked += 1
    assert checked > 0


def test_underflow_falls_back_to_the_general_kernel(general: Any, taken: list[int]) -> None:
    """beta = 500 with values +-1: a term e^{-1000} is below float64's normal range, so no plan."""
    assert const_plan((1.0, -1.0), (1.0, -1.0), 500.0, True, float(np.finfo(np.float64).tiny)) is None
    assert const_plan((1.0, -1.0), (1.0, -1.0), 8.0, True, float(np.finfo(np.float64).tiny)) is not None
    assert const_plan((1.0, -1.0), (1.0, -1.0), 50.0, True, float(np.finfo(np.float32).tiny)) is None  # float32
    m = compile_monitor(DECLS + "spec phi = a reach[w <= 1] b;", backend="numpy", semantics="counting",
                        beta=500.0)
    tr = random_trace(1)
    got = m(tr)
    assert not taken
    want = general(lambda: fresh(m)(tr))
    assert not taken
    np.testing.assert_array_equal(np.asarray(got.values), np.asarray(want.values))


def test_too_many_groups_fall_back() -> None:
    h1 = tuple(float(i) for i in range(12))
    assert const_plan(h1, h1, 8.0, True, float(np.finfo(np.float64).tiny)) is None


@pytest.mark.parametrize("semantics,beta", [("counting", 8.0), ("robust", None)])
def test_generated_module_takes_the_host_form_too(semantics: str, beta: float | None, tmp_path: Path,
                                                   taken: list[int]) -> None:
    m = compile_monitor(DECLS + f"spec phi = {SPECS[3]};", backend="numpy", semantics=semantics, beta=beta)
    mod = load_source(generate(m), tmp_path / "monitor_const.py")
    tr = random_trace(3)
    assert mod._hints(tr.attributes, 4, 6) == m._hints(tr.attributes, 4, 6)
    assert all(h2 is not None for _, (_, h2) in m._hints(tr.attributes, 4, 6))
    values, _ = mod.robustness(tr.signals, tr.attributes, tr.adjacency, tr.edges)
    np.testing.assert_array_equal(values, m(tr).values)
