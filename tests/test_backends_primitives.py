"""The primitives the kernels rely on behave the same on every backend (numpy semantics)."""

from __future__ import annotations

import numpy as np
import pytest

from strelc.backends import get_backend

NAMES = ["numpy", "torch", "jax"]


def _backend(name):
    if name != "numpy":
        pytest.importorskip(name)
    return get_backend(name)


@pytest.mark.parametrize("name", NAMES)
def test_primitives_match_numpy(name):
    X = _backend(name)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(2, 3, 4))
    a = X.asarray(x)
    n = X.to_numpy
    np.testing.assert_allclose(n(X.take(a, np.array([[0, 2], [1, 1]]), 1)), np.take(x, [[0, 2], [1, 1]], axis=1))
    idx = np.argsort(-x, axis=-1, kind="stable")
    np.testing.assert_array_equal(n(X.argsort(a, -1, descending=True)), idx)
    np.testing.assert_allclose(n(X.take_along_axis(a, X.argsort(a, -1, descending=True), -1)),
                               np.take_along_axis(x, idx, -1))
    np.testing.assert_allclose(n(X.logsumexp(a, -1)), np.log(np.exp(x).sum(-1)))
    np.testing.assert_array_equal(n(X.clip(X.arange(5) - 2, 0, 3)), [0, 0, 0, 1, 2])
    np.testing.assert_array_equal(n(X.argmax(X.asbool(x > 0), -1)), np.argmax(x > 0, -1))
    flat = X.reshape(a, (24,))
    np.testing.assert_allclose(n(X.set_at(flat, (np.array([0, 5]),), X.asarray([9.0, 8.0])))[[0, 5]], [9, 8])
    assert X.asarray(x).dtype == X.asarray(np.float64(1.0), like=a).dtype
    assert X.dynamic_size(X.asarray([1.0, 3.0]), -1) in (3, -1)
    total = X.loop(4, lambda i, c: c + i, 0)
    assert int(total) == 6
    # scan along axis -2 of (2, 3, 4): carries c_k = 2 c_{k-1} + x[:, k, :], stacked on that axis
    want = np.stack([x[:, 0], 2 * x[:, 0] + x[:, 1], 2 * (2 * x[:, 0] + x[:, 1]) + x[:, 2]], axis=1)
    np.testing.assert_allclose(n(X.scan(lambda c, xk: 2 * c + xk, X.asarray(np.zeros((2, 4))), a, axis=-2)), want)


def test_torch_follows_dtype():
    torch = pytest.importorskip("torch")
    X = get_backend("torch")
    like = torch.zeros(2, dtype=torch.float32)
    assert X.asarray(np.ones(3, bool), like=like).dtype == torch.float32
    assert X.asarray([1.0]).dtype == torch.float64
    assert X.where(torch.tensor([True, False]), like + 1, 0.0).dtype == torch.float32
