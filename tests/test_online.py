"""The online monitor gives the offline monitor's values at every step, in bounded memory.

Each case feeds a trace one step at a time (``update``, then ``finish``) and compares every
settled step with ``Monitor(trace)`` on the whole trace: the case study under every semantics on
NumPy and torch, random formulas of the brute-force reference's strategies (every operator), and
untimed past operators, whose online form is a running accumulator.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import reference as ref
from hypothesis import assume, given, settings

import strelc
from strelc.checker.horizon import unbounded_future
from strelc.checker.model import CheckedSpec
from strelc.diagnostics import TraceError, UnsupportedError
from strelc.lower.online import OnlineMonitor, samples
from strelc.syntax import ast, printer
from strelc.traces import Trace, load_npz

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "examples" / "manet.strel"
FORMULAS, TRACES, _, _ = ref._strategies()
DECLS = "attribute role: {router, endDevice, coordinator}; signal x, y; edge w;\n"


def to_numpy(x: Any) -> np.ndarray:
    return np.asarray(x.detach().numpy() if hasattr(x, "detach") else x, dtype=float)


def on_backend(tr: Trace, backend: str) -> Trace:
    if backend == "numpy":
        return tr
    torch = pytest.importorskip("torch")
    f = lambda a: torch.tensor(np.asarray(a, dtype=np.float64))  # noqa: E731
    return Trace({k: f(v) for k, v in tr.signals.items()}, tr.attributes, torch.tensor(np.asarray(tr.adjacency)),
                 {k: f(v) for k, v in tr.edges.items()})


def run_online(live: OnlineMonitor, tr: Trace) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Values (T, N), team (T,) settled online, and the step at which each became known."""
    got: dict[int, Any] = {}
    known_at: dict[int, int] = {}
    for t, sample in enumerate(samples(tr)):
        step = live.update(*sample)
        if step is not None:
            got[step.t], known_at[step.t] = step, t
    T = len(samples(tr))
    for step in live.finish():
        got[step.t], known_at[step.t] = step, T
    assert sorted(got) == list(range(T))
    return (np.stack([to_numpy(got[t].values) for t in range(T)], -2),
            np.stack([to_numpy(got[t].team) for t in range(T)], -1), [known_at[t] for t in range(T)])


def assert_online_equals_offline(mon: Any, tr: Trace, label: str, atol: float = 1e-12) -> OnlineMonitor:
    live = mon.online(tr.attributes)
    values, team, known_at = run_online(live, tr)
    ref_res = mon(tr)
    np.testing.assert_allclose(values, to_numpy(ref_res.values), rtol=0, atol=atol, err_msg=label)
    np.testing.assert_allclose(team, to_numpy(ref_res.team), rtol=0, atol=atol, err_msg=label)
    T = len(known_at)
    assert known_at == [min(t + live.delay, T) for t in range(T)], label  # t settles at update t + delay
    return live


@pytest.mark.parametrize("backend", ["numpy", "torch"])
@pytest.mark.parametrize("semantics,beta", [("boolean", None), ("robust", None), ("robust", 10.0),
                                            ("counting", None), ("counting", 20.0)])
def test_case_study_online_equals_offline(backend: str, semantics: str, beta: float | None) -> None:
    tr = on_backend(load_npz(ROOT / "examples" / "manet_trace.npz"), backend)
    mon = strelc.compile(CASE, backend=backend, semantics=semantics, beta=beta)
    live = assert_online_equals_offline(mon, tr, f"{backend} {semantics} {beta}")
    assert live.delay == 13  # hrz(phi): the verdict of step 0 is known once step 13 arrives


def test_case_study_batched_and_longer_than_the_horizon() -> None:
    tr = load_npz(ROOT / "examples" / "manet_trace.npz")
    rng = np.random.default_rng(1)
    reps = 3  # 42 steps: the buffers wrap many times
    sig = {k: np.concatenate([v] * reps) + 0.02 * rng.normal(size=(2, reps * 14, 7)) for k, v in tr.signals.items()}
    long = Trace(sig, tr.attributes, np.concatenate([tr.adjacency] * reps),
                 {"dist": np.concatenate([tr.edges["dist"]] * reps)})
    assert_online_equals_offline(strelc.compile(CASE, semantics="counting", beta=10.0), long, "batched")


@settings(max_examples=60, deadline=None)
@given(FORMULAS, TRACES(max_t=7))
def test_random_formulas_online_equal_offline(f: ast.Formula, tr: Trace) -> None:
    assume(unbounded_future(f) is None)  # refused online (tests below): it needs the rest of the trace
    spec = CheckedSpec("phi", f, 0, 0, ast.NOSPAN)
    for semantics in ("robust", "counting", "boolean"):
        try:
            mon = strelc.compile(spec, semantics=semantics)
        except UnsupportedError:
            return
        assert_online_equals_offline(mon, tr, f"{semantics}: {printer.format_formula(f)}")


UNTIMED_PAST = ["O[0, inf] x > 0.5", "H[2, inf] (y < 1)", "(x > 0) S[0, inf] (y > 0.5)",
                "(x > -1) S[2, inf] (y > 0.5)", "G[0, 2] (O[1, inf] somewhere[hops <= 1] x > 0.5)",
                "H[0, inf] ((x > 0) S[1, inf] F[0, 1] y > 0)"]


@pytest.mark.parametrize("formula", UNTIMED_PAST)
@pytest.mark.parametrize("semantics", ["robust", "boolean", "counting"])
def test_untimed_past_runs_as_accumulators(formula: str, semantics: str) -> None:
    tr = ref.random_trace(np.random.default_rng(len(formula)), 4, 12)
    mon = strelc.compile(DECLS + f"spec phi = {formula};", semantics=semantics)
    assert_online_equals_offline(mon, tr, formula)


def test_memory_is_constant_per_step() -> None:
    mon = strelc.compile(DECLS + "spec phi = G[0, 3] ((x > 0) S[1, 4] H[0, inf] (y > -1)) | F[1, 2] x > 1;")
    tr = ref.random_trace(np.random.default_rng(0), 4, 60)
    live = mon.online(tr.attributes)
    held = []
    for sample in samples(tr):
        live.update(*sample)
        held.append(live.buffered)
    assert held[20] == held[40] == held[-1] > 0


@pytest.mark.parametrize("formula,message", [
    ("F[2, inf] x > 0", "F[2, inf] cannot be monitored online"),
    ("(x > 0) U[0, inf] (y > 0)", "U[0, inf] cannot be monitored online"),
])
def test_unbounded_future_is_refused(formula: str, message: str) -> None:
    mon = strelc.compile(DECLS + f"spec phi = {formula};")
    with pytest.raises(UnsupportedError, match=message.replace("[", r"\[").replace("]", r"\]")):
        mon.online()


def test_smooth_untimed_past_is_refused() -> None:
    mon = strelc.compile(DECLS + "spec phi = O[0, inf] x > 0;", beta=5.0)
    with pytest.raises(UnsupportedError, match="depends on the trace's length"):
        mon.online()


def test_sample_errors_name_the_array_and_its_shape() -> None:
    mon = strelc.compile(CASE)
    tr = load_npz(ROOT / "examples" / "manet_trace.npz")
    sig, adj, edges = samples(tr)[0]
    live = mon.online(tr.attributes)
    with pytest.raises(TraceError, match=r"signal/x has shape \(6,\), expected \(\*batch, 7\)"):
        live.update({**sig, "x": sig["x"][:6]}, adj, edges)
    with pytest.raises(TraceError, match=r"adjacency has shape \(7, 6\), expected \(\*batch, N, N\) bool"):
        live.update(sig, adj[:, :6], edges)
    with pytest.raises(TraceError, match=r"missing edge/dist \(expected shape \(\*batch, 7, 7\)\)"):
        live.update(sig, adj, {})
    with pytest.raises(TraceError, match="missing attribute/role"):
        mon.online()
    live.update(sig, adj, edges)
    with pytest.raises(TraceError, match=r"adjacency has shape \(5, 5\), expected \(\*batch, 7, 7\) bool"):
        live.update(sig, adj[:5, :5], edges)
    with pytest.raises(TraceError, match=r"batch dimensions \(2,\), the steps before \(\)"):
        live.update({k: np.stack([v, v]) for k, v in sig.items()}, adj, edges)
    live.finish()
    with pytest.raises(strelc.StrelError, match="finished"):
        live.update(sig, adj, edges)


def test_jax_online_equals_offline() -> None:
    jax = pytest.importorskip("jax")
    jnp = jax.numpy
    tr = ref.random_trace(np.random.default_rng(3), 4, 8)
    jt = Trace({k: jnp.asarray(v) for k, v in tr.signals.items()}, tr.attributes, jnp.asarray(tr.adjacency),
               {k: jnp.asarray(v) for k, v in tr.edges.items()})
    mon = strelc.compile(DECLS + "spec phi = G[0, 2] (x > 0 | O[0, 1] somewhere[hops <= 1] y > 0.5);",
                         backend="jax")
    assert_online_equals_offline(mon, jt, "jax")
