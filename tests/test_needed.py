"""A monitor asked for t = 0..at reads only the samples that reach it, and its values are those of the
whole trace (every backend, every semantics); the cut is the spec's horizon read on the lowered graph."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import strelc
from strelc.diagnostics import TraceError
from strelc.lower import ir
from strelc.lower.needed import longest_window, lookahead, samples_needed
from strelc.traces import load_npz

ROOT = Path(__file__).resolve().parents[1]
SPECS = [
    "G[0, 10] (x > 0)",
    "F[0, 5] (x > 0) & G[0, 10] (y < 1)",
    "F[2, 4] G[1, 3] (x > y)",
    "(x > 0) U[1, 6] (y > 0.5)",
    "O[0, 3] F[0, 4] (x > 0) | H[1, 2] (y < 0)",
    "(x > 0) S[0, 3] F[1, 2] (y > 0)",
    "F[0, 3] (somewhere[hops <= 2] (x > 0.5)) & G[1, 2] ((x > 0) reach[hops <= 1] (y > 0))",
    "G[0, 4] (escape[hops >= 1] (x > -1))",
    "F (x > 2)",
]


def _trace(T: int, N: int, seed: int) -> dict[str, object]:
    rng = np.random.default_rng(seed)
    adj = rng.random((2, T, N, N)) < 0.4
    adj = adj | adj.swapaxes(-1, -2)
    return {"signals": {"x": rng.normal(size=(2, T, N)), "y": rng.normal(size=(2, T, N))},
            "attributes": {}, "adjacency": adj, "edges": {}}


@pytest.mark.parametrize("body", SPECS)
@pytest.mark.parametrize("backend,semantics,beta", [("numpy", "robust", None), ("numpy", "counting", 4.0),
                                                    ("numpy", "boolean", None), ("torch", "robust", None),
                                                    ("jax", "counting", 4.0)])
def test_values_at_the_first_steps_equal_the_whole_trace(body: str, backend: str, semantics: str,
                                                         beta: float | None) -> None:
    pytest.importorskip(backend)
    m = strelc.compile(f"signal x, y; spec s = {body};", backend=backend, semantics=semantics, beta=beta)
    tr = _trace(30, 4, SPECS.index(body))
    if backend == "torch":  # the library's own arrays, as a torch user passes them
        import torch

        tr = {k: {n: torch.as_tensor(a) for n, a in v.items()} if isinstance(v, dict) and k != "attributes"
              else torch.as_tensor(v) if k == "adjacency" else v for k, v in tr.items()}
    full = m.robustness(**tr)  # type: ignore[arg-type]
    for at in (0, 3):
        part = m.robustness(**tr, at=at)  # type: ignore[arg-type]
        v, t = np.asarray(part.values, dtype=float), np.asarray(part.team, dtype=float)
        assert v.shape == (2, at + 1, 4) and t.shape == (2, at + 1)
        np.testing.assert_allclose(v, np.asarray(full.values, dtype=float)[:, : at + 1], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(t, np.asarray(full.team, dtype=float)[:, : at + 1], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("body", SPECS)
def test_the_cut_is_the_horizon(body: str) -> None:
    """Read on the graph, it agrees with the checker's hrz where no past operator shrinks it."""
    text = f"signal x, y; spec s = {body};"
    m = strelc.compile(text)
    spec = m.spec
    ahead = lookahead(m.ir)
    if any(isinstance(n, ir.Temporal | ir.Until) and n.past for n in m.ir):
        assert ahead >= spec.horizon
    else:
        assert ahead == spec.horizon
    assert samples_needed(m.ir, 0, 1000) == (1000 if math.isinf(ahead) else 1 + max(ahead, longest_window(m.ir)))


def test_g_over_a_thousand_samples_reads_eleven() -> None:
    m = strelc.compile("signal x; spec s = G[0, 10] (x > 0);")
    seen: list[int] = []
    run = m._run
    m._run = lambda signals, *a, **k: (seen.append(signals["x"].shape[-2]), run(signals, *a, **k))[1]
    x = np.random.default_rng(0).normal(size=(1000, 1))
    r = m.robustness({"x": x}, {}, np.ones((1000, 1, 1), bool), at=0)
    assert seen == [11] and float(r.team[0]) == pytest.approx(float(x[:11].min()))


def test_the_case_study_at_zero_and_bad_steps() -> None:
    tr = load_npz(ROOT / "examples" / "manet_trace.npz")
    m = strelc.compile(ROOT / "examples" / "manet.strel", semantics="counting", beta=20.0, rho_max=4.0)
    assert float(m(tr, at=0).team[0]) == pytest.approx(float(m(tr).team[0]), abs=1e-12)
    T = tr.adjacency.shape[-3]
    for bad in (-1, T, 1.5):
        with pytest.raises(TraceError, match=r"is not a time step of the trace"):
            m(tr, at=bad)  # type: ignore[arg-type]
    with pytest.raises(TraceError, match=r"signal/x has shape"):
        m.robustness({**tr.signals, "x": tr.signals["x"][:-1]}, tr.attributes, tr.adjacency, tr.edges, at=0)
