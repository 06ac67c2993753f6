"""Rollouts: trace contents, backends agree, robustness equals `strelc monitor` on the saved trace,
and gradients of robustness with respect to the controls pass finite-difference checks."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from strelc.agents import Delaunay, Proximity, heading_controls, load_scenario, trace_of
from strelc.diagnostics import StrelError
from strelc.traces import Trace

ROOT = Path(__file__).resolve().parents[1]
MANET = ROOT / "examples" / "manet" / "scenario.toml"


@pytest.fixture(scope="module")
def manet():  # type: ignore[no-untyped-def]
    return load_scenario(MANET)


def test_trace_contents(manet) -> None:  # type: ignore[no-untyped-def]
    u = np.random.default_rng(0).uniform(-0.3, 0.3, size=(3, 13, 2, 2))
    s = dataclasses.replace(manet, signals=dataclasses.replace(manet.signals, points={"goal_dist": (0.0, 0.0)}))
    r = s.rollout(u)
    assert isinstance(r, Trace)
    assert r.positions.shape == (3, 14, 7, 2) and r.adjacency.shape == (3, 14, 7, 7)
    assert set(r.signals) == {"x", "y", "nearest", "goal_dist"} and set(r.edges) == {"dist"}
    p = r.positions
    np.testing.assert_array_equal(r.signals["x"], p[..., 0])
    np.testing.assert_array_equal(r.signals["y"], p[..., 1])
    np.testing.assert_allclose(r.signals["goal_dist"], np.hypot(p[..., 0], p[..., 1]), atol=1e-15)
    d = np.linalg.norm(p[..., :, None, :] - p[..., None, :, :], axis=-1)
    np.testing.assert_allclose(r.edges["dist"], d, atol=1e-15)
    np.testing.assert_allclose(r.signals["nearest"], np.where(np.eye(7, dtype=bool), np.inf, d).min(-1), atol=1e-15)
    np.testing.assert_allclose(r.controls, np.clip(u, -0.2, 0.2))
    np.testing.assert_array_equal(r.positions[:, 0], np.broadcast_to(manet.initial, (3, 7, 2)))
    assert list(r.attributes["role"]) == list(manet.attributes["role"])
    # per-sample rollouts equal the batched one
    for b in range(3):
        np.testing.assert_array_equal(manet.rollout(u[b]).adjacency, r.adjacency[b])


def test_initial_override_and_errors(manet) -> None:  # type: ignore[no-untyped-def]
    q0 = manet.sample_initial(4)
    r = manet.rollout(manet.zero_controls((4,)), initial=q0)
    np.testing.assert_array_equal(r.positions[:, -1], q0)
    with pytest.raises(StrelError, match=r"\(\*batch, H, 2, 2\)"):
        manet.rollout(np.zeros((13, 3, 2)))
    with pytest.raises(StrelError, match=r"\(\*batch, 7, 2\)"):
        manet.rollout(manet.zero_controls(), initial=np.zeros((6, 2)))


def test_soft_nearest_is_a_close_lower_bound(manet) -> None:  # type: ignore[no-untyped-def]
    soft = dataclasses.replace(manet, signals=dataclasses.replace(manet.signals, nearest_beta=50.0))
    u = manet.zero_controls()
    hard, smooth = manet.rollout(u).signals["nearest"], soft.rollout(u).signals["nearest"]
    assert np.all(smooth <= hard + 1e-12) and np.all(hard - smooth <= np.log(6) / 50 + 1e-12)


def test_other_graph_rules(manet) -> None:  # type: ignore[no-untyped-def]
    u = manet.zero_controls()
    prox = dataclasses.replace(manet, graph=Proximity(2.0)).rollout(u).adjacency
    dela = dataclasses.replace(manet, graph=Delaunay()).rollout(u).adjacency
    both = manet.rollout(u).adjacency
    np.testing.assert_array_equal(both, prox & dela)  # general position: Delaunay == Voronoi


@pytest.mark.parametrize("backend", ["torch", "jax"])
def test_backends_agree(manet, backend: str) -> None:  # type: ignore[no-untyped-def]
    pytest.importorskip(backend)
    from strelc.backends import get_backend

    B = get_backend(backend)
    u = np.random.default_rng(1).uniform(-0.3, 0.3, size=(2, 13, 2, 2))
    ref = manet.rollout(u)
    got = manet.rollout(B.asarray(u), backend=backend)
    for k, v in ref.signals.items():
        np.testing.assert_allclose(B.to_numpy(got.signals[k]), v, rtol=0, atol=1e-14)
    np.testing.assert_allclose(B.to_numpy(got.edges["dist"]), ref.edges["dist"], atol=1e-14)
    np.testing.assert_array_equal(B.to_numpy(got.adjacency), ref.adjacency)


def test_jax_jit_and_scipy_callback(manet) -> None:  # type: ignore[no-untyped-def]
    jax = pytest.importorskip("jax")
    from strelc.agents import Voronoi
    from strelc.backends import get_backend

    B = get_backend("jax")
    u = np.random.default_rng(2).uniform(-0.3, 0.3, size=(2, 13, 2, 2))
    for rule in (Proximity(2.0) & Voronoi("bisector"), Proximity(2.0) & Voronoi("scipy"), Delaunay()):
        s = dataclasses.replace(manet, graph=rule)
        f = jax.jit(lambda v, s=s: s.rollout(v, backend=B).adjacency)
        np.testing.assert_array_equal(np.asarray(f(B.asarray(u))), s.rollout(u).adjacency)


# ----------------------------------------------------------------------------- with the compiler

def _monitor_cli(tmp_path: Path, trace: Trace, semantics: str, beta: float | None, rho_max: float) -> np.ndarray:
    from strelc.cli import main
    from strelc.traces import save_npz

    f, out = tmp_path / "trace.npz", tmp_path / "values.npz"
    save_npz(f, trace)
    argv = ["monitor", str(ROOT / "examples" / "manet.strel"), str(f), "--semantics", semantics, "--spec", "phi",
            "--out", str(out), "--rho-max", str(rho_max)]
    if beta is not None:
        argv += ["--beta", str(beta)]
    assert main(argv) == 0
    with np.load(out) as z:
        return z["values"]


@pytest.mark.parametrize(("semantics", "beta"), [("counting", None), ("counting", 20.0), ("robust", None),
                                                 ("boolean", None)])
def test_rollout_robustness_matches_strelc_monitor(manet, tmp_path: Path, semantics: str, beta: float | None,
                                                   capsys) -> None:  # type: ignore[no-untyped-def]
    u = heading_controls(manet, np.array([[-0.15, 0.15], [0.15, -0.15]]), 11)
    r = manet.rollout(u)
    mine = manet.monitor(semantics=semantics, beta=beta)(r).values
    theirs = _monitor_cli(tmp_path, r.as_trace(), semantics, beta, manet.params.rho_max)
    np.testing.assert_allclose(np.asarray(mine, dtype=float), np.asarray(theirs, dtype=float), atol=1e-12)
    # the same positions through trace_of give the same trace
    again = trace_of(manet, r.positions)
    np.testing.assert_array_equal(again.adjacency, r.adjacency)


def test_hand_controls_satisfy_the_case_study(manet) -> None:  # type: ignore[no-untyped-def]
    u = heading_controls(manet, np.array([[-0.15, 0.15], [0.15, -0.15]]), 11)
    r = manet.rollout(u)
    assert bool(manet.monitor(semantics="boolean", beta=None)(r).team[0])
    assert not bool(manet.monitor(semantics="boolean", beta=None)(manet.rollout(manet.zero_controls())).team[0])
    exact = manet.monitor(beta=None)(r)
    assert 0 < float(exact.team[0]) < 1
    np.testing.assert_allclose(manet.cost(u), 0.01 * (u**2).sum())


def _fd(f, u: np.ndarray, eps: float = 1e-6) -> np.ndarray:  # type: ignore[no-untyped-def]
    g = np.zeros_like(u)
    for idx in np.ndindex(u.shape):
        e = np.zeros_like(u)
        e[idx] = eps
        g[idx] = (f(u + e) - f(u - e)) / (2 * eps)
    return g


def _smooth_point(manet) -> np.ndarray:  # type: ignore[no-untyped-def]
    # inside the bounds (no clip kink) and away from graph switches for this seed
    u = heading_controls(manet, np.array([[-0.15, 0.15], [0.15, -0.15]]), 11)
    return np.clip(u, -0.17, 0.17) + np.random.default_rng(5).uniform(-0.01, 0.01, size=u.shape)


def _objective_np(manet, u: np.ndarray) -> float:  # type: ignore[no-untyped-def]
    return float(manet.monitor()(manet.rollout(u)).team[0] - manet.cost(u))


@pytest.fixture(scope="module")
def fd_gradient(manet):  # type: ignore[no-untyped-def]
    u0 = _smooth_point(manet)
    return u0, _fd(lambda u: _objective_np(manet, u), u0)


def test_gradients_torch_match_finite_differences(manet, fd_gradient) -> None:  # type: ignore[no-untyped-def]
    torch = pytest.importorskip("torch")
    u0, fd = fd_gradient
    assert np.abs(fd).max() > 1e-3  # the objective does depend on the controls
    ut = torch.tensor(u0, requires_grad=True)
    val = manet.monitor("torch")(manet.rollout(ut, backend="torch")).team[0] - manet.cost(ut, backend="torch")
    val.backward()
    np.testing.assert_allclose(ut.grad.numpy(), fd, atol=1e-6)
    np.testing.assert_allclose(val.item(), _objective_np(manet, u0), atol=1e-12)


def test_gradients_jax_match_finite_differences(manet, fd_gradient) -> None:  # type: ignore[no-untyped-def]
    jax = pytest.importorskip("jax")
    from strelc.backends import get_backend

    B = get_backend("jax")
    u0, fd = fd_gradient
    mon = manet.monitor("jax")

    def objective(u):  # type: ignore[no-untyped-def]
        return mon(manet.rollout(u, backend=B)).team[0] - manet.cost(u, backend=B)

    np.testing.assert_allclose(float(objective(B.asarray(u0))), _objective_np(manet, u0), atol=1e-12)
    g = jax.jit(jax.grad(objective))(B.asarray(u0))
    np.testing.assert_allclose(np.asarray(g), fd, atol=1e-6)
    # a second jitted function over the same monitor (nothing traced is cached between them)
    g2 = jax.jit(jax.grad(lambda u: 2.0 * objective(u)))(B.asarray(u0))
    np.testing.assert_allclose(np.asarray(g2), 2.0 * np.asarray(g), atol=1e-12)


def test_rollout_gradients_under_jit(manet) -> None:  # type: ignore[no-untyped-def]
    jax = pytest.importorskip("jax")
    from strelc.backends import get_backend

    B = get_backend("jax")
    u0 = _smooth_point(manet)

    def f(u):  # type: ignore[no-untyped-def]
        r = manet.rollout(u, backend=B)
        return (r.signals["nearest"] ** 2).sum() + (r.edges["dist"] * r.adjacency).sum() + r.signals["x"].sum()

    g = jax.jit(jax.grad(f))(B.asarray(u0))
    fd = _fd(lambda u: float(f(B.asarray(u))), u0)
    np.testing.assert_allclose(np.asarray(g), fd, atol=1e-6)


def test_batched_gradients_torch(manet) -> None:  # type: ignore[no-untyped-def]
    torch = pytest.importorskip("torch")
    u0 = np.stack([_smooth_point(manet), np.clip(_smooth_point(manet)[::-1], -0.17, 0.17)])
    ut = torch.tensor(u0, requires_grad=True)
    team = manet.monitor("torch")(manet.rollout(ut, backend="torch")).team[..., 0]
    team.sum().backward()
    for b in range(2):
        fd = _fd(lambda u: float(manet.monitor()(manet.rollout(u)).team[0]), u0[b])
        np.testing.assert_allclose(ut.grad[b].numpy(), fd, atol=1e-6)
