"""A reach whose left operand reads only attribute labels takes its pivot order from the host
(the static sweep, strelc/lower/spatial.py): it must give exactly what the dynamic sorted sweep gives,
values and gradients, on every backend, with groups of equal values in any agent order."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from generated import load_source

from strelc.codegen import generate
from strelc.lower import ir
from strelc.lower.evaluate import hinted_reaches, reach_hints
from strelc.lower.monitor import Monitor, compile_monitor
from strelc.traces import Trace

DECLS = "attribute role: {a, b, c}; signal x; edge w;\n"
SPECS = [
    "(role != b) reach[w <= 1] x > 0",  # two values, the top group not first in agent order
    "(a | c) reach[w <= 1.4] x > 0",  # smooth or of two labels: values other than +-1
    "F[0, 1] b reach[w < 2] (x > 0 | a)",  # a temporal operator over a label: constant in time
    "!a reach[hops <= 2] x > -0.5",
]
CONFIGS = [("robust", None), ("robust", 8.0), ("counting", None), ("counting", 8.0), ("boolean", None)]


def random_trace(seed: int, N: int = 6, T: int = 4, batch: int = 3) -> Trace:
    rng = np.random.default_rng(seed)
    adj = rng.uniform(size=(batch, T, N, N)) < 0.45
    adj = adj | np.swapaxes(adj, -1, -2)
    adj[..., range(N), range(N)] = False
    w = np.round(rng.uniform(0.1, 1.2, adj.shape) * 8) / 8  # repeated lengths: ties in the sweep
    w = np.minimum(w, np.swapaxes(w, -1, -2))
    roles = rng.choice(["a", "b", "c"], N)
    return Trace({"x": rng.normal(size=(batch, T, N))}, {"role": roles}, adj, {"w": w})


def unhinted(m: Monitor) -> Monitor:
    """The same monitor with hints switched off (the dynamic sorted sweep)."""
    m2 = compile_monitor(m.spec, backend=m.backend, semantics=m.params.semantics, beta=m.params.beta)
    m2.__dict__["_hinted"] = False
    return m2


@pytest.mark.parametrize("spec", SPECS)
def test_every_spec_is_hinted(spec: str) -> None:
    m = compile_monitor(DECLS + f"spec phi = {spec};", semantics="counting")
    pairs = hinted_reaches(m.ir)
    assert len(pairs) == 1 and isinstance(m.ir[pairs[0][0]], ir.Reach)
    hints = reach_hints(m.ir, m.params, {"role": np.array(["a", "b", "c", "b"])}, T=3, N=4)
    assert len(hints) == 1 and len(hints[0][1][0]) == 4 and hints[0][1][1] is None  # rho2 reads x


def test_signal_operand_is_not_hinted() -> None:
    m = compile_monitor(DECLS + "spec phi = (x > 0) reach[w <= 1] a;", semantics="counting")
    assert hinted_reaches(m.ir) == ()


@pytest.mark.parametrize("spec", SPECS)
@pytest.mark.parametrize("semantics,beta", CONFIGS)
def test_hinted_equals_dynamic_numpy(spec: str, semantics: str, beta: float | None) -> None:
    m = compile_monitor(DECLS + f"spec phi = {spec};", backend="numpy", semantics=semantics, beta=beta)
    m0 = unhinted(m)
    for seed in range(6):
        tr = random_trace(seed)
        assert m._hints(tr.attributes, 4, 6), "the hinted path was not taken"
        np.testing.assert_array_equal(np.asarray(m(tr).values), np.asarray(m0(tr).values), err_msg=f"seed {seed}")


@pytest.mark.parametrize("spec", SPECS[:3])
def test_hinted_equals_dynamic_torch_values_and_gradients(spec: str) -> None:
    torch = pytest.importorskip("torch")
    m = compile_monitor(DECLS + f"spec phi = {spec};", backend="torch", semantics="counting", beta=8.0)
    m0 = unhinted(m)
    for seed in range(3):
        tr = random_trace(seed)
        outs = []
        for mon in (m, m0):
            x = torch.tensor(tr.signals["x"], requires_grad=True)
            w = torch.tensor(tr.edges["w"], requires_grad=True)
            team = mon.robustness({"x": x}, tr.attributes, torch.tensor(tr.adjacency), {"w": w}).team
            team.sum().backward()
            outs.append((team.detach().numpy(), x.grad.numpy(), w.grad.numpy()))
        for a, b in zip(*outs, strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.parametrize("spec", SPECS[:3])
def test_hinted_equals_dynamic_jax_values_and_gradients(spec: str) -> None:
    jax = pytest.importorskip("jax")

    jnp = jax.numpy
    m = compile_monitor(DECLS + f"spec phi = {spec};", backend="jax", semantics="counting", beta=8.0)
    m0 = unhinted(m)
    for seed in range(3):
        tr = random_trace(seed)
        adj = jnp.asarray(tr.adjacency)
        outs = []
        for mon in (m, m0):
            def total(x: object, w: object, mon: Monitor = mon, tr: Trace = tr, adj: object = adj) -> object:
                return jnp.sum(mon.robustness({"x": x}, tr.attributes, adj, {"w": w}).team)

            val, grads = jax.jit(jax.value_and_grad(total, argnums=(0, 1)))(
                jnp.asarray(tr.signals["x"]), jnp.asarray(tr.edges["w"]))
            outs.append((np.asarray(val), *(np.asarray(g) for g in grads)))
        for a, b in zip(*outs, strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.parametrize("spec", SPECS)
@pytest.mark.parametrize("semantics,beta", [("counting", 8.0), ("boolean", None)])
def test_generated_module_computes_the_same_hints(spec: str, semantics: str, beta: float | None,
                                                  tmp_path: Path) -> None:
    m = compile_monitor(DECLS + f"spec phi = {spec};", backend="numpy", semantics=semantics, beta=beta)
    mod = load_source(generate(m), tmp_path / "monitor_hints.py")
    tr = random_trace(3)
    assert mod._hints(tr.attributes, 4, 6) == m._hints(tr.attributes, 4, 6) != ()
    values, _ = mod.robustness(tr.signals, tr.attributes, tr.adjacency, tr.edges)
    np.testing.assert_array_equal(values, m(tr).values)


def test_constant_operand_without_attributes_is_hinted_and_generated() -> None:
    """`true reach ...` reads no label: the hint still has one value per agent, in both paths."""
    src = "signal x; edge w; spec phi = true reach[w <= 1] x > 0;"
    m = compile_monitor(src, backend="numpy", semantics="counting", beta=8.0)
    tr = random_trace(4)
    tr = Trace(tr.signals, {}, tr.adjacency, tr.edges)
    (reach_node, _, x2), = hinted_reaches(m.ir)
    assert x2 is None  # x > 0 reads a signal
    assert m._hints({}, 4, 6) == ((reach_node, ((1.0,) * 6, None)),)  # rho_max at every agent
    ns: dict[str, object] = {}
    exec(compile(generate(m), "<generated>", "exec"), ns)
    values, _ = ns["robustness"](tr.signals, {}, tr.adjacency, tr.edges)  # type: ignore[operator]
    np.testing.assert_array_equal(values, m(tr).values)
