"""Gradients of smooth robustness: torch and jax against central finite differences and each other.

The adjacency is an input, held fixed: the gradient is with respect to the signals and the
edge weights of the present edges (a state-dependent topology is piecewise constant, so its
derivative is zero almost everywhere; docs/semantics.md says so).
"""

from __future__ import annotations

import numpy as np
import pytest

from strelc.lower.monitor import compile_monitor

torch = pytest.importorskip("torch")
jax = pytest.importorskip("jax")

jnp = jax.numpy

TEXT = """attribute role: {router, endDevice}; signal x, y; edge dist;
spec phi = G[0, 2] (endDevice -> router reach[dist <= 1.5] F[0, 1] x > 0.3)
         & escape[dist > 0.5] y < 1
         & everywhere[hops <= 1] (x^2 + y^2 < 3)
         & (x > 0 reach[dist <= 1.2] !(x > 0 | y > -0.5) | x < 1);"""
# Specs with *no* admissible route at some agents (agent 4 is isolated, see ``case``): the
# kernels give min(-rho_max, operand values at that step), with its gradient, so they are in
# the finite-difference check too.
EMPTY_TEXTS = [
    "signal x, y; edge dist; spec phi = y > -3 & !escape[dist > 1.2] x > 0;",
    "signal x, y; edge dist; spec phi = (x > 0) reach[hops in [1, 2]] (y > 0) | y < -1.5;",
    "signal x, y; edge dist; spec phi = somewhere[hops in [2, 3]] (x + y > 0) & everywhere[hops in [1, 1]] y < 2;",
    "signal x, y; edge dist; spec phi = F[0, 1] escape[hops >= 2] (x > -1);",
]


Case = tuple[dict[str, np.ndarray], dict[str, np.ndarray], np.ndarray, dict[str, np.ndarray]]


def case(seed: int = 0, T: int = 4, N: int = 5, isolate: bool = False) -> Case:
    rng = np.random.default_rng(seed)
    q = rng.uniform(0, 2, (T, N, 2))
    dist = np.linalg.norm(q[:, :, None] - q[:, None, :], axis=-1)
    adj = (dist < 1.1) & ~np.eye(N, dtype=bool)
    if isolate:  # agent N-1 has no neighbour: every reach/escape that needs an edge is empty there
        adj[:, N - 1, :] = adj[:, :, N - 1] = False
    roles = np.array(["router", "endDevice", "router", "endDevice", "endDevice"][:N])
    return {"x": rng.normal(size=(T, N)), "y": rng.normal(size=(T, N))}, {"role": roles}, adj, {"dist": dist}


def objective_np(m: object, sig: dict, attrs: dict, adj: np.ndarray, edges: dict,
                 time: np.ndarray | None = None) -> float:
    r = m.robustness(sig, attrs, adj, edges, time)  # type: ignore[attr-defined]
    return float(np.sum(r.values) + np.sum(r.team))


def gradients(text: str, semantics: str, beta: float, c: Case, jit: bool = False,
              time: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Torch and jax gradients of sum(values) + sum(team) w.r.t. x, y, dist: equal, finite; the torch ones
    (``time``: the trace's sampling times, intervals in its units)."""
    sig, attrs, adj, edges = c
    m_t = compile_monitor(text, backend="torch", semantics=semantics, beta=beta)
    m_j = compile_monitor(text, backend="jax", semantics=semantics, beta=beta)
    xt = {k: torch.tensor(v, requires_grad=True) for k, v in sig.items()}
    dt = torch.tensor(edges["dist"], requires_grad=True)
    r = m_t.robustness(xt, attrs, torch.tensor(adj), {"dist": dt}, time)
    (r.values.sum() + r.team.sum()).backward()
    g_torch = {k: np.zeros_like(v.detach().numpy()) if v.grad is None else v.grad.numpy()
               for k, v in (("x", xt["x"]), ("y", xt["y"]), ("dist", dt))}  # None: an input the spec ignores

    def f(x: object, y: object, d: object) -> object:
        rr = m_j.robustness({"x": x, "y": y}, attrs, jnp.asarray(adj), {"dist": d}, time)
        return jnp.sum(rr.values) + jnp.sum(rr.team)

    grad = jax.grad(f, argnums=(0, 1, 2))
    gx, gy, gd = (jax.jit(grad) if jit else grad)(jnp.asarray(sig["x"]), jnp.asarray(sig["y"]),
                                                   jnp.asarray(edges["dist"]))
    g_jax = {"x": np.asarray(gx), "y": np.asarray(gy), "dist": np.asarray(gd)}
    for k in g_torch:
        assert np.isfinite(g_torch[k]).all() and np.isfinite(g_jax[k]).all(), k
        np.testing.assert_allclose(g_torch[k], g_jax[k], atol=1e-9, err_msg=k)
    np.testing.assert_array_equal(g_torch["dist"][~adj], 0.0)  # absent edges do not matter
    return g_torch


def check_finite_differences(text: str, semantics: str, beta: float, c: Case, g: dict[str, np.ndarray],
                             k: int = 5, seed: int = 1, time: np.ndarray | None = None) -> None:
    """Central differences of the numpy monitor at k random entries of x, y and (present) dist."""
    sig, attrs, adj, edges = c
    m_np = compile_monitor(text, semantics=semantics, beta=beta)
    eps = 1e-6
    rng = np.random.default_rng(seed)
    base = {"x": sig["x"], "y": sig["y"], "dist": edges["dist"]}
    for name in ("x", "y", "dist"):
        arr = base[name]
        cand = np.argwhere(adj) if name == "dist" else np.argwhere(np.ones_like(arr, bool))
        for idx in map(tuple, cand[rng.choice(len(cand), min(k, len(cand)), replace=False)]):
            def at(delta: float, name: str = name, idx: tuple = idx) -> float:
                vals = {k: v.copy() for k, v in base.items()}
                vals[name][idx] += delta
                if name == "dist":  # keep the graph symmetric as the trace is
                    vals[name][idx[0], idx[2], idx[1]] += delta
                return objective_np(m_np, {"x": vals["x"], "y": vals["y"]}, attrs, adj, {"dist": vals["dist"]}, time)

            fd = (at(eps) - at(-eps)) / (2 * eps)
            gi = g[name][idx]
            if name == "dist":
                gi = gi + g[name][idx[0], idx[2], idx[1]]
            assert abs(fd - gi) <= 1e-5 * max(1.0, abs(fd)), (name, idx, fd, gi)


@pytest.mark.parametrize("semantics", [pytest.param("robust", marks=pytest.mark.slow), "counting"])
def test_torch_jax_and_finite_differences(semantics: str) -> None:
    c = case()
    adj = c[2]
    g = gradients(TEXT, semantics, 8.0, c)
    assert np.abs(g["x"]).sum() > 0
    # robust: weights only decide which routes are admissible (piecewise constant);
    # counting: sigma_dist makes the value depend smoothly on the route length
    assert (np.abs(g["dist"][adj]).sum() > 0) == (semantics == "counting")
    check_finite_differences(TEXT, semantics, 8.0, c, g)


@pytest.mark.parametrize("text", EMPTY_TEXTS)
@pytest.mark.parametrize("semantics", ["robust", "counting"])
def test_empty_routes_gradients(text: str, semantics: str) -> None:
    """No admissible route at the isolated agent: torch == jax (also under jit) == finite differences.

    The isolated agent's value is the empty-set value min(-rho_max, operand values at that
    step); its gradient reaches the lowest operand (the brute force checks it wherever an
    entry of the gradient is probed).
    """
    c = case(3, isolate=True)
    g = gradients(text, semantics, 8.0, c, jit=True)
    check_finite_differences(text, semantics, 8.0, c, g, k=20)
    probe = compile_monitor(text, semantics="robust", empty="finite")
    sig, attrs, adj, edges = c
    assert not adj[:, -1].any()
    r = probe.robustness(sig, attrs, adj, edges)
    assert np.isfinite(r.values).all()
    # the exact default takes the definition's value there instead (tests/test_empty_sets.py)
    d = compile_monitor(text, semantics="robust").robustness(sig, attrs, adj, edges).values
    assert (d[..., -1] != np.asarray(r.values)[..., -1]).any()


def test_surround_torch_equals_jax() -> None:
    text = "signal x, y; edge dist; spec phi = x > 0 surround[dist <= 1.2] y > -0.5;"
    sig, _, adj, edges = case(2)
    m_t = compile_monitor(text, backend="torch", semantics="counting", beta=8.0)
    m_j = compile_monitor(text, backend="jax", semantics="counting", beta=8.0)
    xt = torch.tensor(sig["x"], requires_grad=True)
    dt = torch.tensor(edges["dist"], requires_grad=True)
    r = m_t.robustness({"x": xt, "y": torch.tensor(sig["y"])}, {}, torch.tensor(adj), {"dist": dt})
    (r.values.sum() + r.team.sum()).backward()

    def f(x: object, d: object) -> object:
        rr = m_j.robustness({"x": x, "y": jnp.asarray(sig["y"])}, {}, jnp.asarray(adj), {"dist": d})
        return jnp.sum(rr.values) + jnp.sum(rr.team)

    gx, gd = jax.grad(f, argnums=(0, 1))(jnp.asarray(sig["x"]), jnp.asarray(edges["dist"]))
    np.testing.assert_allclose(xt.grad.numpy(), np.asarray(gx), atol=1e-9)
    np.testing.assert_allclose(dt.grad.numpy(), np.asarray(gd), atol=1e-9)
    assert np.isfinite(xt.grad.numpy()).all() and np.abs(xt.grad.numpy()).sum() > 0
