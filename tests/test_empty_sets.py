"""Empty sets take the definition's value under the exact semantics (issue 13, item 1).

A reach, escape, somewhere or everywhere with no admissible route is a max over the empty set:
-inf (+inf for the min of everywhere).  Under exact boolean and robust semantics (beta unset)
every backend returns that value, also where it enters |, &, temporal windows and other spatial
operators, and equals the brute-force reference of the definition (tests/reference.py); the
gradients stay finite.  ``empty="finite"`` keeps the finite E.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import reference as ref

import strelc
from strelc.lower.config import Params

DECLS = "signal x, y;\nattribute role: {a, b, c};\nedge w;\n"
FORMULAS = [
    "((x < 0.3) & (y < -0.1) & escape[w > 2.4] (x < 0.2)) | G[2, 4] (y < -0.05)",  # the issue's shape
    "(x > 0) | escape[hops > 2] (y > 0)",
    "!escape[hops > 2] (x > 0) & (y > -1)",
    "F[0, 2] escape[hops > 1] (x > 0)",
    "G[1, 3] everywhere[hops in [2, 3]] (y > 0)",
    "somewhere[hops <= 1] escape[hops > 1] (x > 0)",
    "(x > -1) reach[hops <= 1] somewhere[hops in [2, 2]] (y > 0)",
    "(x > 0) U[0, 2] escape[w > 1.5] (y > 0)",
    "escape[hops > 1] !somewhere[hops in [3, 4]] (x > 0)",
]
BACKENDS = [b for b in ("numpy", "torch", "jax") if b == "numpy" or importlib.util.find_spec(b) is not None]


def trace(seed: int) -> ref.Trace:
    return ref.random_trace(np.random.default_rng(seed), 4, 5, p=0.3)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("text", FORMULAS)
def test_exact_semantics_equal_the_definition_with_infinities(text: str, backend: str) -> None:
    m = strelc.compile(DECLS + f"spec phi = {text};\n", backend=backend)
    f = strelc.check(DECLS + f"spec phi = {text};\n").spec().formula
    for seed in range(2):
        tr = trace(seed)
        want = ref.evaluate(f, tr, Params())  # the literal definition: +-inf over no endpoint
        r = m(tr)
        got = np.asarray(m._B.to_numpy(r.values))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9, err_msg=text)
        np.testing.assert_allclose(np.asarray(m._B.to_numpy(r.team)), ref.team(want), rtol=0, atol=1e-9)
        if backend == "numpy":
            verdict = strelc.compile(DECLS + f"spec phi = {text};\n", semantics="boolean")(tr)
            np.testing.assert_array_equal(np.asarray(verdict.values), want > 0)


def test_the_traces_hold_empty_sets() -> None:
    m = strelc.compile(DECLS + "spec e = escape[hops > 2] (y > 0);\n")
    assert all(np.isneginf(np.asarray(m(trace(seed)).values)).any() for seed in range(4))


def test_the_issue_example_takes_the_g_branch() -> None:
    """The escape side is -inf, so the | takes G[2,4]; with the finite E it took E = -1."""
    text = DECLS + "spec phi = (((x < 0.292) & (y < -0.115)) & escape[w > 2.431] (x < 0.182)) | G[2,4] (y < -0.046);\n"
    tr = trace(7)
    f = strelc.check(text).spec().formula
    got = np.asarray(strelc.compile(text)(tr).values)
    np.testing.assert_allclose(got, ref.evaluate(f, tr, Params()), atol=1e-12)
    g = np.asarray(strelc.compile(DECLS + "spec g = G[2,4] (y < -0.046);\n")(tr).values)
    finite = np.asarray(strelc.compile(text, empty="finite")(tr).values)
    np.testing.assert_allclose(finite, ref.evaluate(f, tr, Params(), empty="strelc"), atol=1e-12)
    lonely = ~np.asarray(tr.adjacency).any(-1)  # no route at all: the escape is empty
    assert lonely.any()
    np.testing.assert_array_equal(got[lonely], np.maximum(g[lonely], -np.inf))


@pytest.mark.parametrize("backend", [b for b in BACKENDS if b != "numpy"])
def test_gradients_stay_finite_where_a_branch_is_infinite(backend: str) -> None:
    text = DECLS + "spec phi = ((x > 0) | escape[hops > 2] (y > 0)) & F[0, 2] somewhere[hops in [2, 2]] (x > y);\n"
    m = strelc.compile(text, backend=backend)
    tr = trace(2)
    x, y = tr.signals["x"], tr.signals["y"]
    adj, w = np.asarray(tr.adjacency), tr.edges["w"]
    if backend == "torch":
        import torch

        xt, yt = torch.tensor(x, requires_grad=True), torch.tensor(y, requires_grad=True)
        v = m.robustness({"x": xt, "y": yt}, {"role": tr.attributes["role"]}, torch.tensor(adj),
                         {"w": torch.tensor(w)}).values
        assert not torch.isfinite(v).all()
        torch.where(torch.isfinite(v), v, torch.zeros_like(v)).sum().backward()
        gx, gy = xt.grad.numpy(), yt.grad.numpy()
    else:
        import jax
        import jax.numpy as jnp

        def loss(a: object, b: object) -> object:
            v = m.robustness({"x": a, "y": b}, {"role": tr.attributes["role"]}, jnp.asarray(adj),
                             {"w": jnp.asarray(w)}).values
            return jnp.sum(jnp.where(jnp.isfinite(v), v, 0.0))

        gx, gy = (np.asarray(g) for g in jax.grad(loss, argnums=(0, 1))(jnp.asarray(x), jnp.asarray(y)))
    assert np.isfinite(gx).all() and np.isfinite(gy).all()
    assert np.abs(gx).sum() + np.abs(gy).sum() > 0
