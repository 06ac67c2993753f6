"""The benchmark's fast configuration, jax in float32, on the case study with a batch of PSO
particles: values, team values and gradients agree with float64 (jax and NumPy) to float32
accuracy.  The issue-4 speed target is met in this configuration, so it has to be right."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from strelc.lower.monitor import compile_monitor
from strelc.traces import load_npz

ROOT = Path(__file__).resolve().parents[1]
jax = pytest.importorskip("jax")


def particles(batch: int = 8, seed: int = 0) -> tuple[dict[str, np.ndarray], Any, np.ndarray, np.ndarray]:
    tr = load_npz(ROOT / "examples" / "manet_trace.npz")
    rng = np.random.default_rng(seed)
    sig = {k: v[None] + 0.01 * rng.normal(size=(batch, *v.shape)) for k, v in tr.signals.items()}
    dist = tr.edges["dist"][None] * (1.0 + 0.01 * rng.uniform(size=(batch, *tr.edges["dist"].shape)))
    dist = (dist + np.swapaxes(dist, -1, -2)) / 2
    adj = np.broadcast_to(tr.adjacency, dist.shape).copy()
    return sig, tr.attributes, adj, dist


def test_jax_float32_matches_float64_values_and_gradients() -> None:

    jnp = jax.numpy
    m = compile_monitor(str(ROOT / "examples" / "manet.strel"), backend="jax", semantics="counting", beta=10.0)
    sig, attrs, adj, dist = particles()
    out = {}
    for dtype in ("float32", "float64"):
        s = {k: jnp.asarray(v, dtype=dtype) for k, v in sig.items()}
        d = jnp.asarray(dist, dtype=dtype)

        def total(s: Any, d: Any) -> Any:
            return jnp.sum(m.robustness(s, attrs, jnp.asarray(adj), {"dist": d}).team)

        r = m.robustness(s, attrs, jnp.asarray(adj), {"dist": d})
        _, (gs, gd) = jax.jit(jax.value_and_grad(total, argnums=(0, 1)))(s, d)
        assert r.values.dtype == jnp.dtype(dtype) and gd.dtype == jnp.dtype(dtype)
        out[dtype] = (np.asarray(r.values, np.float64), np.asarray(r.team, np.float64),
                      {k: np.asarray(v, np.float64) for k, v in gs.items()}, np.asarray(gd, np.float64))
    v32, t32, gs32, gd32 = out["float32"]
    v64, t64, gs64, gd64 = out["float64"]
    np.testing.assert_allclose(v32, v64, rtol=0, atol=2e-5)
    np.testing.assert_allclose(t32, t64, rtol=0, atol=2e-5)
    for k in gs64:
        np.testing.assert_allclose(gs32[k], gs64[k], rtol=0, atol=5e-4 * max(1.0, np.abs(gs64[k]).max()))
    np.testing.assert_allclose(gd32, gd64, rtol=0, atol=5e-4 * max(1.0, np.abs(gd64).max()))
    assert np.abs(gd64).max() > 0, "the route lengths carry a gradient"
    numpy_values = compile_monitor(str(ROOT / "examples" / "manet.strel"), semantics="counting", beta=10.0)
    ref = numpy_values.robustness(sig, attrs, adj, {"dist": dist})
    np.testing.assert_allclose(v64, np.asarray(ref.values), rtol=0, atol=1e-9)
