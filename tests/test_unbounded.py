"""``inf`` as an interval or distance-range end, and named constants as interval ends."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from generated import load_source

import strelc
from strelc.cli import main
from strelc.codegen import generate
from strelc.traces import Trace

T, N = 6, 4
HEAD = "attribute role: {a, b};\nsignal x, y;\nedge dist;\nconst h = 3;\n"

# each unbounded (or named) form, and the bounded form it must equal on a T-step trace
PAIRS = [
    ("F[2, inf] x > 0", "F[2, 5] x > 0"),
    ("G[0, inf] y < 0.5", "G[0, 5] y < 0.5"),
    ("O[1, inf] x > 0", "O[1, 5] x > 0"),
    ("H[0, inf] y > -1", "H[0, 5] y > -1"),
    ("x > 0 U[0, inf] y > 0", "x > 0 U[0, 5] y > 0"),
    ("x > 0 S[1, inf] y > 0", "x > 0 S[1, 5] y > 0"),
    ("F[0, h] x > 0", "F[0, 3] x > 0"),
    ("G[h, h] x > 0", "G[3, 3] x > 0"),
    ("escape[hops in [2, inf]] x > 0", "escape[hops >= 2] x > 0"),
    ("a reach[hops in [1, inf]] y > 0", "a reach[hops in [1, 3]] y > 0"),  # 4 agents: 3 hops reach all
    ("somewhere[dist <= inf] x > 0", "somewhere[dist <= 1000] x > 0"),
    ("everywhere[dist < inf] x > 0", "everywhere[dist <= 1000] x > 0"),
]


def _trace() -> Trace:
    rng = np.random.default_rng(7)
    adj = rng.random((T, N, N)) < 0.5
    adj = (adj | np.swapaxes(adj, -1, -2)) & ~np.eye(N, dtype=bool)
    return Trace({"x": rng.normal(size=(T, N)), "y": rng.normal(size=(T, N))}, {"role": np.array(list("abab"))},
                 adj, {"dist": rng.uniform(0.1, 1.0, (T, N, N))})


@pytest.mark.parametrize(("written", "bounded"), PAIRS)
@pytest.mark.parametrize("semantics", ["robust", "counting"])
def test_unbounded_equals_the_window_to_the_end(written: str, bounded: str, semantics: str) -> None:
    if semantics == "counting" and "dist" in written:
        pytest.skip("counting scales by the distance bound itself (sigma_dist), so <= 1000 is not <= inf there")
    tr = _trace()
    got = strelc.compile(HEAD + f"spec p = {written};", semantics=semantics)(tr)
    want = strelc.compile(HEAD + f"spec p = {bounded};", semantics=semantics)(tr)
    np.testing.assert_allclose(got.values, want.values, rtol=0, atol=1e-12)


@pytest.mark.parametrize("backend", ["torch", "jax"])
def test_unbounded_windows_on_torch_and_jax(backend: str) -> None:
    pytest.importorskip(backend)
    tr = _trace()
    m = strelc.compile(HEAD + "spec p = F[2, inf] x > 0 & x > 0 U[0, inf] y > 0;", backend=backend)
    B = m._B
    args = ({k: B.asarray(v) for k, v in tr.signals.items()}, tr.attributes, B.asbool(tr.adjacency),
            {k: B.asarray(v) for k, v in tr.edges.items()})
    want = strelc.compile(HEAD + "spec p = F[2, 5] x > 0 & x > 0 U[0, 5] y > 0;")(tr)
    np.testing.assert_allclose(np.asarray(B.to_numpy(m.robustness(*args).values)), want.values, atol=1e-12)


def test_generated_module_reads_inf(tmp_path: Path) -> None:
    tr = _trace()
    m = strelc.compile(HEAD + "spec p = G[1, inf] (x > 0 U[0, inf] y > 0);")
    mod = load_source(generate(m), tmp_path / "unbounded.py")
    values, _ = mod.robustness(tr.signals, tr.attributes, tr.adjacency, tr.edges)
    np.testing.assert_array_equal(values, m(tr).values)


def test_round_trip_and_horizons(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    text = HEAD + "spec p = F[1, inf] (x > 0) & G[0, h] (y > 0);\nspec q = O (x > 0);\n"
    assert strelc.format(text) == text
    assert strelc.format(text.replace("O (", "O[0, inf] (")) == text  # [0, inf] is written untimed
    c = strelc.check(text)
    assert c.spec("p").horizon == float("inf") and c.spec("q").past_horizon == float("inf")
    (tmp_path / "u.strel").write_text(text)
    assert main(["check", str(tmp_path / "u.strel")]) == 0
    assert capsys.readouterr().out == "p: horizon unbounded\nq: horizon 0, past horizon unbounded\n"


@pytest.mark.parametrize(("snippet", "column", "message"), [
    ("spec p = F[inf, 3] x > 0;", 12, "the lower end of an interval of 'F' cannot be inf"),
    ("spec p = F[0, x] x > 0;", 15,
     "interval ends of 'F' are numbers, constants or inf; 'x' is a signal"),
    ("const wait = 2;\nspec p = F[0, wiat] x > 0;", 15,
     "interval ends of 'F' are numbers, constants or inf; unknown name 'wiat'; did you mean 'wait'?"),
    ("const k = -1.5;\nspec p = G[0, k] x > 0;", 11, "interval bounds of 'G' must be non-negative, found [0, k]"),
    ("spec p = F[4, h] x > 0;", 11, "interval [4, h] of 'F' is empty: its lower bound exceeds its upper"),
    ("spec p = escape[hops > inf] x > 0;", 24, "'hops > inf' admits no route; the bound of 'escape' must be finite"),
    ("spec p = escape[hops in [inf, 3]] x > 0;", 26, "the lower end of a distance range of 'escape' cannot be inf"),
    ("spec p = x < inf;", 14, "'inf' is only an interval or distance-range end (e.g. 'F[2, inf]', "
     "'hops in [1, inf]'), not a number in a term"),
    ("signal inf;", 8, "'inf' is the built-in unbounded end of intervals and ranges and cannot be declared"),
])
def test_errors(snippet: str, column: int, message: str) -> None:
    with pytest.raises(strelc.StrelError) as e:
        strelc.check(HEAD + snippet)
    d = e.value.diagnostics[0]
    assert (d.line, d.column, d.message) == (HEAD.count("\n") + snippet.count("\n") + 1, column, message)


def test_counting_with_an_infinite_distance_bound_is_finite() -> None:
    res = strelc.compile(HEAD + "spec p = somewhere[dist <= inf] x > 0 & everywhere[dist < inf] y < 1;",
                         semantics="counting")(_trace())
    assert np.all(np.isfinite(res.values))
