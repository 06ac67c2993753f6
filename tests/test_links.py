# ruff: noqa: B023  (the form and definition closures run inside the loop that binds them)
"""The counting reach's link-margin term (``Params.k_link``, docs/semantics.md "Link margins").

* the link term against a brute force over every simple route of the complete graph (small teams);
* every reach form with ``k_link`` against the definition (values; torch and jax gradients);
* the lift keeps signs and satisfied values, and ``k_link`` unset is the paper's value;
* the rules' margins: > 0 exactly on the rule's edges, proximity r - d, a conjunction the min;
* a lost link: the counting value is flat in the positions without ``k_link``, has a gradient with
  it, and torch's gradient equals finite differences; the scenario key reaches rollouts and monitors.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
from typing import Any

import numpy as np
import pytest
from test_forms import BACKENDS, check, graph, reach_problem

from strelc.agents.graphs import AllOf, Proximity, Voronoi, distances
from strelc.backends import get_backend
from strelc.diagnostics import StrelError
from strelc.lower import definitions
from strelc.lower.bound import Bound
from strelc.lower.config import Params
from strelc.lower.smooth import BIG
from strelc.lower.spatial import REACH_FORMS, reach

INF = math.inf
NP = get_backend("numpy")
LINK_BOUNDS = [(Bound(0, 0.9), False), (Bound(0, 0.9, lo_open=True), False), (Bound(0, INF), False),
               (Bound(0, 2), True), (Bound(0, 1), True)]


def brute_link(r1: np.ndarray, r2: np.ndarray, w: np.ndarray, m: np.ndarray, bound: Bound, k: float) -> np.ndarray:
    """link(l) straight from its equation, one step: every route of at most N edges over the complete
    graph (a cycle back to l included, for the bounds that refuse the empty route), the upper end
    soft (k (hi - d) in the min), -BIG for none."""
    n = len(r1)
    out = np.full(n, -BIG)
    for l in range(n):
        if bound.zero_ok:
            out[l] = max(out[l], r2[l])
        for length in range(1, n + 1):
            for rest in itertools.product(range(n), repeat=length):
                tau = (l, *rest)
                if any(a == b for a, b in itertools.pairwise(tau)):
                    continue  # no self pairs
                if len(set(tau[:-1])) < len(tau) - 1:
                    continue  # repeated interior node: never better than the shorter route
                d = sum(w[a, b] for a, b in itertools.pairwise(tau))
                if not bound.admits_lower(d):
                    continue
                soft = [k * (bound.hi - d)] if bound.finite else []
                v = min([r2[tau[-1]], *(r1[x] for x in tau[:-1]), *(k * m[a, b] for a, b in itertools.pairwise(tau)),
                         *soft])
                out[l] = max(out[l], v)
    return out


def instance(n: int, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    pos = rng.random((n, 2))
    w = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    m = rng.normal(size=(n, n))
    m = np.minimum(m, m.T)
    return rng.normal(size=n), rng.normal(size=n), w, m


@pytest.mark.parametrize("bound,hops", LINK_BOUNDS)
def test_link_term_equals_brute_force(bound: Bound, hops: bool) -> None:
    for seed in range(6):
        n = 4 + seed % 2
        r1, r2, w, m = instance(n, seed)
        if hops:
            w = np.ones_like(w)
        for somewhere in (False, True):
            a1 = np.full(n, BIG) if somewhere else r1
            got = definitions.link_definition(NP, a1, r2, w, m, bound, 1.5, hops)
            np.testing.assert_allclose(got, brute_link(a1, r2, w, m, bound, 1.5), rtol=0, atol=1e-12)


def test_link_term_worked_example() -> None:
    """Path e - c - r with r two units from e: e reaches r only through the missing link e-r
    (margin -0.3, k_link 2: -0.6) or through c (rho1(c) = -1 bars the interior)."""
    r1 = np.array([1.0, -1.0, 1.0])  # e, c, r: only endDevices may be interior
    r2 = np.array([-1.0, -1.0, 1.0])
    w = np.array([[0, 1, 2], [1, 0, 1], [2, 1, 0]], dtype=float)
    m = np.array([[0, 0.5, -0.3], [0.5, 0, 0.4], [-0.3, 0.4, 0]])
    got = definitions.link_definition(NP, r1, r2, w, m, Bound(0, 2), 2.0, False)
    np.testing.assert_allclose(got, [-0.6, -1.0, 1.0])  # c starts every route: rho1(c) = -1; r: the empty route
    # a link that exists but is too long for the bound (2.2 > 2): graded by the soft end, 2 x (2 - 2.2)
    w[0, 2] = w[2, 0] = 2.2
    m[0, 2] = m[2, 0] = 0.5
    got = definitions.link_definition(NP, r1, r2, w, m, Bound(0, 2), 2.0, False)
    np.testing.assert_allclose(got, [-0.4, -1.0, 1.0])


def link_cases() -> list[tuple[Bound, bool, Params, bool]]:
    params = [Params(semantics="counting", k_link=2.0), Params(semantics="counting", beta=6.0, k_link=2.0)]
    return [(b, hops, p, s) for b, hops in LINK_BOUNDS for p in params for s in (False, True)]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("form", [f for f in REACH_FORMS if f.name != "walks"], ids=lambda f: f.name)
def test_reach_forms_with_links_equal_the_definition(form: Any, backend: str) -> None:
    if backend == "jax" and form.name != "dense":
        pytest.skip("jax: the dense form (the one jit takes without hints) stands for the rest (compile time)")
    B = get_backend(backend)
    ran = 0
    for n in (5, 9):
        for k, (b, hops, p, s) in enumerate(link_cases()):
            r1, r2, adj, dist = graph(n, 200 + k, False)
            margin = np.random.default_rng(k).normal(size=adj.shape)
            margin = np.where(adj, np.abs(margin), -np.abs(margin))
            concrete = backend != "jax"
            if not form.applies(reach_problem(n, b, hops, p, s, None, concrete), B):
                continue
            if backend == "jax" and (ran >= 1 or p.beta is None):
                continue  # compile time: one smooth sample (its gradients checked) suffices
            w = np.ones_like(dist) if hops else dist

            def run(B: Any, r1: Any, r2: Any, adj: Any, w: Any, m: Any) -> Any:
                return reach(B, None if s else r1, r2, adj, None if hops else w, b, p, force_form=form.name, margin=m)

            def define(B: Any, r1: Any, r2: Any, adj: Any, w: Any, m: Any) -> Any:
                return definitions.reach_definition(B, None if s else r1, r2, adj, None if hops else w, b, p, m)

            check(backend, run, define, [r1, r2, adj, w, margin], p.beta is not None and n == 5)
            ran += 1
    if not ran:
        pytest.skip(f"form {form.name} applies to no link problem on {backend}")


def test_lift_keeps_signs_and_satisfied_values() -> None:
    for k, (b, hops, p, s) in enumerate(link_cases()):
        r1, r2, adj, dist = graph(7, 300 + k, False)
        margin = np.where(adj, 0.5, -np.random.default_rng(k).random(adj.shape))
        w = None if hops else dist
        on = reach(NP, None if s else r1, r2, adj, w, b, p, margin=margin)
        off = reach(NP, None if s else r1, r2, adj, w, b, p.with_(k_link=None))
        assert ((on > 0) == (off > 0)).all()
        np.testing.assert_array_equal(on[off > 0], off[off > 0])
        assert (on >= off - 1e-12).all()


def test_rule_margins_sign_is_the_adjacency() -> None:
    rng = np.random.default_rng(5)
    pos = rng.normal(size=(4, 3, 7, 2))
    d = distances(NP, pos)
    eye = np.eye(7, dtype=bool)
    for rule in (Proximity(1.2), Voronoi(), Voronoi("scipy"), Proximity(1.5) & Voronoi()):
        m, adj = rule.margin(NP, pos), rule.adjacency(NP, pos)
        assert ((m > 0) == adj)[..., ~eye].all(), rule
        np.testing.assert_array_equal(m, np.swapaxes(m, -1, -2))
    np.testing.assert_allclose(Proximity(1.2).margin(NP, pos)[..., ~eye], (1.2 - d)[..., ~eye])
    both = AllOf((Proximity(1.5), Voronoi()))
    np.testing.assert_array_equal(both.margin(NP, pos), np.minimum(Proximity(1.5).margin(NP, pos),
                                                                   Voronoi().margin(NP, pos)))


def test_voronoi_margin_by_hand() -> None:
    """Agents 0 = (0, 0) and 1 = (2, 0), bisector x = 1; (1, y) is closer to 0 than to (1, h) iff
    1 + y^2 < (y - h)^2, i.e. y < (h^2 - 1) / 2h.  With two more agents at (1, +-2) the shared
    segment is y in (-0.75, 0.75): margin 1.5; at (1, +-0.5) the interval is (0.75, -0.75): -1.5."""
    for h, want in ((2.0, 1.5), (0.5, -1.5)):
        p = np.array([[[0.0, 0.0], [2.0, 0.0], [1.0, h], [1.0, -h]]])
        m = Voronoi().margin(NP, p)[0]
        np.testing.assert_allclose([m[0, 1], m[1, 0]], [want, want], atol=1e-12)
        assert bool(Voronoi().adjacency(NP, p)[0, 0, 1]) == (want > 0)


SPEC = """attribute role: {endDevice, router, coordinator};
edge dist;
spec phi = endDevice -> endDevice reach[dist <= 2] router;
"""


def _lost_link_positions() -> np.ndarray:
    """An endDevice at (0, 0), a router at (1.6, 0) within range, and two coordinators at (0.8, +-0.3)
    whose Voronoi cells cut the pair apart: a lost link by Voronoi, margin < 0."""
    return np.array([[[0.0, 0.0], [1.6, 0.0], [0.8, 0.7], [0.8, -0.7]]])


def _value(backend: str, params: dict[str, Any], pos: Any) -> Any:
    import strelc
    from strelc.agents.rollout import trace_from_positions

    rule = Proximity(2.0) & Voronoi()
    roles = {"role": np.array(["endDevice", "router", "coordinator", "coordinator"])}
    edges = ("dist", "margin") if "k_link" in params else ("dist",)
    mon = strelc.compile(SPEC, backend=backend, semantics="counting", **params)
    tr = trace_from_positions(pos, rule, roles, signals=(), edges=edges, backend=backend)
    return mon(tr).values[..., 0, 0]


def test_lost_link_gradient_matches_finite_differences() -> None:
    torch = pytest.importorskip("torch")
    pos = _lost_link_positions()
    off = float(_value("numpy", {}, pos))
    on = float(_value("numpy", {"k_link": 2.0}, pos))
    assert off < on < 0  # lifted, still violated
    for params, nonzero in (({}, False), ({"k_link": 2.0}, True)):
        x = torch.tensor(pos, dtype=torch.float64, requires_grad=True)
        _value("torch", params, x).backward()
        g = x.grad.numpy()
        assert (np.abs(g).max() > 1e-6) == nonzero
        fd = np.zeros_like(pos)
        for idx in itertools.product(*(range(s) for s in pos.shape)):
            e = np.zeros_like(pos)
            e[idx] = 1e-6
            fd[idx] = (float(_value("numpy", params, pos + e)) - float(_value("numpy", params, pos - e))) / 2e-6
        np.testing.assert_allclose(g, fd, atol=1e-6)


@pytest.mark.slow  # about 20 s of jax compilation; the forms test above checks jax gradients by default
def test_jax_gradient_under_jit_is_finite_and_equals_torch() -> None:
    jax = pytest.importorskip("jax")
    torch = pytest.importorskip("torch")
    jax.config.update("jax_enable_x64", True)
    pos = _lost_link_positions()
    x = torch.tensor(pos, dtype=torch.float64, requires_grad=True)
    _value("torch", {"k_link": 2.0}, x).backward()
    g = jax.grad(lambda p: _value("jax", {"k_link": 2.0}, p))(jax.numpy.asarray(pos))
    np.testing.assert_allclose(np.asarray(g), x.grad.numpy(), atol=1e-9)


def test_params_refuse_bad_k_link() -> None:
    with pytest.raises(StrelError, match="k_link must be a positive"):
        Params(semantics="counting", k_link=0.0)
    with pytest.raises(StrelError, match="option of the counting semantics"):
        Params(semantics="robust", k_link=1.0)


def test_missing_margins_are_a_one_line_error() -> None:
    import strelc
    from strelc.agents.rollout import trace_from_positions

    mon = strelc.compile(SPEC, semantics="counting", k_link=1.0)
    roles = {"role": np.array(["endDevice", "router", "coordinator", "coordinator"])}
    tr = trace_from_positions(_lost_link_positions(), Proximity(2.0), roles, signals=(), edges=("dist",))
    with pytest.raises(StrelError, match="margin"):
        mon(tr)


def test_scenario_key_reaches_rollouts_and_monitors(tmp_path: Any) -> None:
    from strelc.agents.scenario import load_scenario

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = os.path.join(root, "examples", "manet.strel")
    text = open(os.path.join(root, "examples", "manet", "hard.toml")).read().replace(
        'file = "../manet.strel"', f'file = "{spec}"')
    (tmp_path / "on.toml").write_text(text.replace("k_ag = 1.0", "k_ag = 1.0\nk_link = 2.0"))
    (tmp_path / "bad.toml").write_text(text.replace("k_ag = 1.0", "k_ag = 1.0\nk_link = -1"))
    sc = load_scenario(tmp_path / "on.toml")
    assert sc.params.k_link == 2.0 and sc.monitor().params.k_link == 2.0
    assert sc.monitor(semantics="boolean", beta=None).params.k_link is None
    off = dataclasses.replace(sc, params=sc.params.with_(k_link=None), _monitors={})
    q0 = sc.sample_initial(8, seed=3)
    u = np.zeros((8, sc.horizon, 2, 2))
    r_on, r_off = sc.rollout(u, "numpy", q0), off.rollout(u, "numpy", q0)
    assert "margin" in r_on.edges and "margin" not in r_off.edges
    v_on = sc.monitor(beta=None)(r_on).team[..., 0]
    v_off = off.monitor(beta=None)(r_off).team[..., 0]
    assert ((v_on > 0) == (v_off > 0)).all() and (v_on >= v_off - 1e-12).all()
    with pytest.raises(StrelError, match=r"semantics\.k_link"):
        load_scenario(tmp_path / "bad.toml")


def test_generated_module_and_online_monitor_refuse_k_link() -> None:
    import strelc

    mon = strelc.compile(SPEC, semantics="counting", k_link=1.0)
    with pytest.raises(StrelError, match="k_link"):
        mon.online({"role": np.array(["endDevice", "router", "coordinator", "coordinator"])})
    from strelc.codegen import generate_module

    with pytest.raises(StrelError, match="k_link"):
        generate_module(mon.ir, mon.params, "numpy")


def test_synthesis_objective_reads_the_scenario_k_link(tmp_path: Any) -> None:
    """Problem.from_scenario takes k_link from [semantics]: on start 5's straight-line plan (the
    Table I baseline), which loses a link on the way, the torch loss is lower (a lifted violation),
    with a finite gradient that differs from the one without."""
    from strelc.agents import heading_controls
    from strelc.agents.scenario import load_scenario
    from strelc.synth import Problem

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    text = open(os.path.join(root, "examples", "manet", "hard.toml")).read().replace(
        'file = "../manet.strel"', f'file = "{os.path.join(root, "examples", "manet.strel")}"')
    (tmp_path / "off.toml").write_text(text)
    (tmp_path / "on.toml").write_text(text.replace("k_ag = 1.0", "k_ag = 1.0\nk_link = 1.0"))
    off, on = (Problem.from_scenario(load_scenario(tmp_path / f"{k}.toml"), seed=5, backend="torch")
               for k in ("off", "on"))
    q0 = off.scenario.sample_initial(1, seed=5)[0]
    c = q0[list(off.scenario.controlled)]
    x = np.asarray(heading_controls(off.scenario, 0.2 * c / np.linalg.norm(c, axis=1, keepdims=True), 12,
                                    initial=q0)).reshape(-1)
    (f_off, g_off), (f_on, g_on) = off.f_and_grad(x), on.f_and_grad(x)
    assert f_on < f_off - 1e-3  # f is the minimised loss: the lost link scores less badly (0.127 -> 0.112)
    assert np.isfinite(g_on).all() and np.abs(g_on - g_off).max() > 1e-6
