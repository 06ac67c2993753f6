"""The smooth temporal window as one exponential per sample (count-matrix product) equals the dense
window log-sum-exp, and falls back to it where the product would underflow (far-apart values)."""

from __future__ import annotations

import numpy as np
import pytest

from strelc.backends.numpy import NumpyBackend
from strelc.lower.smooth import smax, smin
from strelc.lower.temporal import _index, _window_lse, temporal

B = NumpyBackend()
WINDOWS = [(0, 4, False), (1, 3, False), (0, 9, False), (2, 2, False), (0, 3, True), (2, 6, True), (0, 20, False)]


def dense(x: np.ndarray, lo: int, hi: int, past: bool, reduce: str, beta: float) -> np.ndarray:
    T = x.shape[-2]
    hi = min(hi, max(lo, T - 1))
    win = x[..., _index(T, lo, hi, past), :]
    return smax(B, win, -2, beta) if reduce == "max" else smin(B, win, -2, beta)


@pytest.mark.parametrize("lo,hi,past", WINDOWS)
@pytest.mark.parametrize("reduce", ["max", "min"])
@pytest.mark.parametrize("beta", [0.5, 10.0, 200.0])
def test_product_form_equals_dense(lo: int, hi: int, past: bool, reduce: str, beta: float) -> None:
    x = np.random.default_rng(lo * 7 + hi).normal(size=(3, 8, 5))
    got = temporal(B, x, lo, hi, past=past, reduce=reduce, beta=beta)
    np.testing.assert_allclose(got, dense(x, lo, hi, past, reduce, beta), rtol=1e-12, atol=1e-12)


def test_far_apart_values_fall_back_to_dense() -> None:
    x = np.random.default_rng(0).normal(size=(2, 8, 3))
    x[0, :4, 1] += 1e3  # a spread of 1e3 at beta 10: e^{-1e4} underflows in the product form
    _, ok = _window_lse(B, x, 0, 2, False, "min", 10.0)
    assert not np.all(ok)
    got = temporal(B, x, 0, 2, past=False, reduce="min", beta=10.0)
    np.testing.assert_array_equal(got, dense(x, 0, 2, False, "min", 10.0))
    assert np.all(np.isfinite(got))


def test_non_finite_samples_fall_back_to_dense() -> None:
    x = np.zeros((6, 2))
    x[2, 0] = np.inf
    got = temporal(B, x, 0, 3, past=False, reduce="max", beta=5.0)
    np.testing.assert_array_equal(got, dense(x, 0, 3, False, "max", 5.0))


@pytest.mark.parametrize("spread", [0.0, 1e3])
def test_jax_gradient_equals_dense_gradient(spread: float) -> None:
    """Product form (spread 0) and fallback (spread 1e3) under jit: values and gradients of the dense form."""
    jax = pytest.importorskip("jax")
    from strelc.backends.jax import JaxBackend

    J = JaxBackend()
    jnp = jax.numpy
    x = np.random.default_rng(1).normal(size=(8, 3))
    x[:3, 0] += spread
    idx = _index(8, 0, 3, False)

    def fast(x: object) -> object:
        return jnp.sum(jnp.tanh(temporal(J, x, 0, 3, past=False, reduce="min", beta=10.0) / 100))

    def ref(x: object) -> object:
        return jnp.sum(jnp.tanh(smin(J, x[idx, :], -2, 10.0) / 100))

    (v1, g1), (v2, g2) = (jax.jit(jax.value_and_grad(f))(jnp.asarray(x)) for f in (fast, ref))
    np.testing.assert_allclose(float(v1), float(v2), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(g1), np.asarray(g2), rtol=1e-9, atol=1e-15)
    assert np.all(np.isfinite(np.asarray(g1)))


@pytest.mark.parametrize("lo,hi,past", WINDOWS)
@pytest.mark.parametrize("reduce", ["max", "min"])
def test_torch_sliding_windows_values_and_gradients(lo: int, hi: int, past: bool, reduce: str) -> None:
    """The max_pool1d form against the dense windows: values, and the gradient (one-hot at the
    window's extreme sample; no ties in normal draws) of a weighted sum."""
    torch = pytest.importorskip("torch")
    from strelc.backends import get_backend
    from strelc.lower.definitions import temporal_definition

    T = get_backend("torch")
    x = np.random.default_rng(lo * 5 + hi).normal(size=(2, 3, 11, 4))
    w = np.random.default_rng(1).normal(size=x.shape)
    grads = []
    for fn in (lambda t: temporal(T, t, lo, hi, past=past, reduce=reduce, beta=None, force_form="sliding"),
               lambda t: temporal_definition(T, t, lo, hi, past=past, reduce=reduce, beta=None)):
        t = torch.tensor(x, requires_grad=True)
        v = fn(t)
        (v * torch.tensor(w)).sum().backward()
        grads.append((v.detach().numpy(), t.grad.numpy()))
    np.testing.assert_array_equal(grads[0][0], grads[1][0])
    np.testing.assert_allclose(grads[0][1], grads[1][1], rtol=1e-12, atol=1e-12)
