"""Every registered backend gives NumPy's values for every operator and semantics (float64: 1e-9).

The backends are the registry's (strelc.backends.names()): a backend registered in-process or
through the ``strelc.backends`` entry points is tested by being registered (docs/backends.md).
"""

from __future__ import annotations

import numpy as np
import pytest

from strelc.backends import get_backend, names
from strelc.diagnostics import StrelError
from strelc.lower.monitor import compile_monitor
from strelc.traces import Trace

torch = pytest.importorskip("torch")
jax = pytest.importorskip("jax")

jnp = jax.numpy

DECLS = "attribute role: {router, endDevice, coordinator}; signal x, y; edge dist;\n"
FORMULAS = [
    "x > 0.1 & (y <= x | !router)",
    "(x > 0 -> y > 0) & (router <-> x < y)",
    "abs(x - y) ^ 2 + sqrt(abs(y)) / 2 > max(x, y, 0.2) - min(x, 1)",
    "F[0, 2] x > 0 | G[1, 3] y > 0",
    "O[0, 2] x > 0 & H[1, 2] y < 0.5",
    "x > 0 U[1, 3] y > 0",
    "x > 0 S[0, 2] y > 0",
    "router reach[hops <= 2] x > 0",
    "endDevice reach[dist <= 1.1] (x > 0 | coordinator)",
    "x > -0.5 reach[hops in [1, 3]] y > 0",
    "x > -1 reach[dist < 1.3] y > 0",
    "escape[hops > 1] x > -0.5",
    "escape[dist >= 0.9] y < 1",
    "somewhere[dist <= 1] x > 0 & everywhere[hops < 2] y > -1",
    "coordinator surround[hops <= 1] endDevice",
    "x > 0 surround[dist <= 1.2] y > 0",
    "G[0, 2] (endDevice -> router reach[dist <= 1.5] F[0, 1] somewhere[hops <= 1] x > 0.3)",
]
CONFIGS = [("boolean", None), ("robust", None), ("robust", 5.0), ("counting", None), ("counting", 5.0)]


def random_trace(seed: int, batch: tuple[int, ...] = (3,), T: int = 5, N: int = 5) -> Trace:
    rng = np.random.default_rng(seed)
    q = rng.uniform(0, 2, (*batch, T, N, 2))
    dist = np.linalg.norm(q[..., :, None, :] - q[..., None, :, :], axis=-1)
    adj = (dist < 1.0) & ~np.eye(N, dtype=bool)
    roles = rng.choice(["router", "endDevice", "coordinator"], N)
    return Trace({"x": rng.normal(size=(*batch, T, N)), "y": rng.normal(size=(*batch, T, N))}, {"role": roles},
                 adj, {"dist": dist})


def installed(name: str) -> bool:
    try:
        get_backend(name)
    except StrelError:
        return False
    return True


#: Every registered backend but the reference, NumPy.
OTHERS = [b for b in names() if b != "numpy" and installed(b)]


def convert(tr: Trace, backend: str) -> Trace:
    """The trace in the backend's arrays (its own asarray / asbool)."""
    B = get_backend(backend)
    return Trace({k: B.asarray(v) for k, v in tr.signals.items()}, tr.attributes, B.asbool(tr.adjacency),
                 {k: B.asarray(v) for k, v in tr.edges.items()})


def as_np(x: object) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().numpy()
    return np.asarray(x)


def tolerance(x: np.ndarray) -> float:
    """1e-9 in float64; a float32 backend agrees to float32 rounding."""
    return 1e-9 if x.dtype == np.float64 else 2e-4


@pytest.mark.parametrize("formula", FORMULAS)
def test_backends_agree(formula: str) -> None:
    assert "numpy32" in OTHERS  # the suite's own registered backend (tests/conftest.py)
    text = DECLS + f"spec phi = {formula};"
    traces = [random_trace(sum(map(ord, formula)))]
    for semantics, beta in CONFIGS:
        ref = [compile_monitor(text, semantics=semantics, beta=beta)(t) for t in traces]
        for backend in OTHERS:
            m = compile_monitor(text, backend=backend, semantics=semantics, beta=beta)
            for tr, want in zip(traces, ref, strict=True):
                # op-by-op jax (compiled ops are cached across specs): a jit per spec and config
                # would cost seconds each; test_jax_jit_and_vmap_match_eager covers jit
                with jax.disable_jit(backend == "jax"):
                    got = m(convert(tr, backend))
                tag = f"{backend} {semantics} beta={beta}"
                if semantics == "boolean":
                    np.testing.assert_array_equal(as_np(got.values), want.values, err_msg=tag)
                    np.testing.assert_array_equal(as_np(got.team), want.team, err_msg=tag)
                else:
                    values, team = as_np(got.values), as_np(got.team)
                    assert values.dtype == as_np(get_backend(backend).asarray(0.0)).dtype, tag  # the backend's own
                    tol = tolerance(values)
                    np.testing.assert_allclose(values, want.values, atol=tol, rtol=tol, err_msg=tag)
                    np.testing.assert_allclose(team, want.team, atol=tol, rtol=tol, err_msg=tag)


def test_jax_jit_and_vmap_match_numpy() -> None:
    text = DECLS + "spec phi = G[0, 1] (endDevice -> router reach[dist <= 1.5] x > 0.3);"
    m = compile_monitor(text, backend="jax", semantics="counting", beta=10.0)
    ref = compile_monitor(text, semantics="counting", beta=10.0)
    tr = random_trace(3, batch=(4,))
    y0 = tr.signals["y"][0]

    def f(x: object, adj: object, dist: object) -> object:
        return m.robustness({"x": x, "y": jnp.asarray(y0)}, tr.attributes, adj, {"dist": dist}).values

    jt = convert(tr, "jax")
    got = jax.jit(jax.vmap(f))(jt.signals["x"], jt.adjacency, jt.edges["dist"])
    want = ref.robustness({"x": tr.signals["x"], "y": y0}, tr.attributes, tr.adjacency, tr.edges).values
    np.testing.assert_allclose(np.asarray(got), want, atol=1e-9)
