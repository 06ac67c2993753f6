"""Intervals in time units, for a trace that carries its sampling times (``time`` or ``dt``).

The brute force below works in time, literally: sample j is in effect on [time[j], time[j+1])
(the last for ever after, the first also before it); a window holds the samples in effect at some
instant of it; until's phi1 must hold at every sample in effect between t and the witness's first
instant in the window; since's at every sample after the witness, up to t.  It shares no code with
strelc.lower.sampled (which computes index ranges with searchsorted).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_gradients import check_finite_differences, gradients

import strelc
from strelc.cli import main
from strelc.syntax import ast
from strelc.traces import Trace, load_npz, save_npz

INF = math.inf


def _effect(time: np.ndarray, j: int) -> tuple[float, float]:
    T = len(time)
    return (-INF if j == 0 else time[j]), (INF if j == T - 1 else time[j + 1])


def _window(time: np.ndarray, t: int, a: float, b: float, past: bool) -> list[int]:
    lo, hi = (time[t] - b, time[t] - a) if past else (time[t] + a, time[t] + b)
    return [j for j in range(len(time)) if _effect(time, j)[0] <= hi and _effect(time, j)[1] > lo]


def _smax(v: list[float], beta: float | None) -> float:
    if beta is None:
        return max(v)
    m = max(v)
    return m + math.log(sum(math.exp(beta * (x - m)) for x in v)) / beta


def _smin(v: list[float], beta: float | None) -> float:
    return -_smax([-x for x in v], beta)


def brute(op: str, a: float, b: float, time: np.ndarray, x1: np.ndarray, x2: np.ndarray | None = None,
          beta: float | None = None) -> np.ndarray:
    """(T, N) values of ``op`` in F G O H U S over [a, b] in the units of ``time``."""
    T, N = x1.shape
    out = np.empty((T, N))
    past = op in ("O", "H", "S")
    for t in range(T):
        win = _window(time, t, a, b, past)
        for n in range(N):
            if op in ("F", "O"):
                out[t, n] = _smax([x1[j, n] for j in win], beta)
            elif op in ("G", "H"):
                out[t, n] = _smin([x1[j, n] for j in win], beta)
            else:
                assert x2 is not None
                cands = []
                for s in win:
                    if op == "U":
                        first = max(_effect(time, s)[0], time[t] + a)  # s's first instant in the window
                        prefix = [j for j in range(T)  # in effect at some instant of [time[t], first)
                                  if max(_effect(time, j)[0], time[t]) < min(_effect(time, j)[1], first)]
                    else:
                        prefix = [j for j in range(T) if time[s] < time[j] <= time[t]]
                    cands.append(_smin([x2[s, n], *(x1[j, n] for j in prefix)], beta))
                out[t, n] = _smax(cands, beta)
    return out


def _times(rng: np.random.Generator, T: int) -> np.ndarray:
    """Irregular times on a 0.25 grid (exact in binary, so ties with interval ends are exact)."""
    return np.cumsum(rng.integers(1, 6, size=T) / 4.0) + rng.integers(0, 4) / 4.0


def _trace(x1: np.ndarray, x2: np.ndarray, time: np.ndarray | None) -> Trace:
    T, N = x1.shape
    return Trace({"x": x1, "y": x2}, {}, np.zeros((T, N, N), bool), {}, time)


def _ends(rng: np.random.Generator) -> tuple[float, float]:
    a = float(rng.integers(0, 8)) / 4.0
    b = INF if rng.random() < 0.2 else a + float(rng.integers(0, 10)) / 4.0
    return a, b


def _text(op: str, a: float, b: float) -> str:
    iv = f"[{a}, {'inf' if b == INF else b}]"
    return f"x > 0 {op}{iv} y > 0" if op in ("U", "S") else f"{op}{iv} x > 0"


@pytest.mark.parametrize("op", ["F", "G", "O", "H", "U", "S"])
@pytest.mark.parametrize("beta", [None, 3.0])
def test_every_operator_equals_the_brute_force_in_time(op: str, beta: float | None) -> None:
    rng = np.random.default_rng(hash((op, beta)) % 2**32)
    for _ in range(12):
        T = int(rng.integers(1, 9))
        time = _times(rng, T)
        x, y = rng.integers(-4, 5, (T, 3)) / 2.0, rng.integers(-4, 5, (T, 3)) / 2.0
        a, b = _ends(rng)
        got = strelc.compile(f"signal x, y;\nspec p = {_text(op, a, b)};", beta=beta)(_trace(x, y, time)).values
        want = brute(op, a, b, time, x, y if op in ("U", "S") else None, beta)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12, err_msg=f"{_text(op, a, b)} at times {time}")


@pytest.mark.parametrize("backend", ["torch", "jax"])
def test_torch_and_jax_agree_with_numpy(backend: str) -> None:
    pytest.importorskip(backend)
    rng = np.random.default_rng(3)
    time = _times(rng, 7)
    x, y = rng.normal(size=(7, 4)), rng.normal(size=(7, 4))
    text = "signal x, y;\nspec p = G[0.5, 2.25] (x > 0 U[0.25, 1] y > 0) | H[1, inf] F (x < 0.2);"
    want = strelc.compile(text)(_trace(x, y, time)).values
    m = strelc.compile(text, backend=backend)
    B = m._B
    r = m.robustness({"x": B.asarray(x), "y": B.asarray(y)}, {}, B.asbool(np.zeros((7, 4, 4), bool)), {}, time)
    np.testing.assert_allclose(np.asarray(B.to_numpy(r.values)), want, atol=1e-12)


def test_regular_times_are_steps_scaled() -> None:
    """time = 0.1 k reads [0.2, 0.5] as steps [2, 5] (times within 1e-9 are one instant)."""
    rng = np.random.default_rng(4)
    x, y = rng.normal(size=(12, 3)), rng.normal(size=(12, 3))
    for timed, steps in [("F[0.2, 0.5]", "F[2, 5]"), ("H[0.3, 0.3]", "H[3, 3]"), ("x > 0 U[0.1, 0.4]", "x > 0 U[1, 4]"),
                         ("x > 0 S[0, 0.7]", "x > 0 S[0, 7]"), ("G[0.5, inf]", "G[5, inf]")]:
        tail = " y > 0" if "U" in timed or "S" in timed else " (x > 0)"
        got = strelc.compile(f"signal x, y;\nspec p = {timed}{tail};")(_trace(x, y, 0.1 * np.arange(12))).values
        want = strelc.compile(f"signal x, y;\nspec p = {steps}{tail};")(_trace(x, y, None)).values
        np.testing.assert_array_equal(got, want, err_msg=timed)


def test_nested_under_spatial_operators() -> None:
    rng = np.random.default_rng(5)
    T, N = 6, 4
    time = _times(rng, T)
    adj = rng.random((T, N, N)) < 0.5
    adj = (adj | adj.transpose(0, 2, 1)) & ~np.eye(N, dtype=bool)
    x = rng.normal(size=(T, N))
    tr = Trace({"x": x}, {}, adj, {}, time)
    inner = strelc.compile("signal x;\nspec p = somewhere[hops <= 1] x > 0;")(tr).values
    got = strelc.compile("signal x;\nspec p = F[0.5, 1.75] somewhere[hops <= 1] x > 0;")(tr).values
    np.testing.assert_allclose(got, brute("F", 0.5, 1.75, time, inner), atol=1e-12)


def test_gradients_through_sampled_windows() -> None:
    from test_gradients import case

    sig, attrs, adj, edges = case(7, T=5)
    time = np.array([0.0, 0.3, 0.5, 1.25, 2.0])
    text = ("attribute role: {router, endDevice}; signal x, y; edge dist;\n"
            "spec phi = G[0, 0.75] (x > -1 U[0.2, 1] y > 0) & O[0.25, inf] somewhere[dist <= 1.5] x > 0.1;")
    g = gradients(text, "robust", 8.0, (sig, attrs, adj, edges), time=time)
    assert np.abs(g["x"]).sum() > 0 and np.abs(g["y"]).sum() > 0
    check_finite_differences(text, "robust", 8.0, (sig, attrs, adj, edges), g, time=time)


def test_npz_keys_time_and_dt(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    x = np.array([[1.0], [-2.0], [3.0], [-1.0]])
    tr = _trace(x, x, np.array([0.0, 0.5, 1.0, 1.5]))
    save_npz(tmp_path / "t.npz", tr)
    np.testing.assert_array_equal(load_npz(tmp_path / "t.npz").time, tr.time)
    np.savez(tmp_path / "dt.npz", **{"signal/x": x, "adjacency": np.zeros((4, 1, 1), bool), "dt": np.float64(0.5)})
    np.testing.assert_array_equal(load_npz(tmp_path / "dt.npz").time, tr.time)
    (tmp_path / "s.strel").write_text("signal x;\nspec p = F[0, 0.5] x > 0;\n")
    assert main(["check", str(tmp_path / "s.strel")]) == 0
    assert capsys.readouterr().out == "p: horizon 0.5\n"
    assert main(["monitor", str(tmp_path / "s.strel"), str(tmp_path / "dt.npz"), "--json", "--at", "1"]) == 0
    assert '"values": [3.0]' in capsys.readouterr().out  # samples at 0.5 and 1.0: max(-2, 3)


@pytest.mark.parametrize(("arrays", "message"), [
    ({"time": np.array([0.0, 1.0, 1.0])}, "time must be strictly increasing: time[1] = 1, time[2] = 1"),
    ({"time": np.array([0.0, 1.0])}, "time has shape (2,), expected (3,) (one time per step)"),
    ({"time": np.array([0.0, np.nan, 2.0])}, "time has a non-finite value at index 1"),
    ({"dt": np.float64(-1.0)}, "dt must be one positive number (shape ()), got shape (): array(-1.)"),
    ({"dt": np.float64(1.0), "time": np.arange(3.0)}, "both 'time' and 'dt' are given; keep one"),
])
def test_bad_times_are_one_line_errors(arrays: dict[str, np.ndarray], message: str, tmp_path: Path) -> None:
    np.savez(tmp_path / "bad.npz", **{"signal/x": np.zeros((3, 1)), "adjacency": np.zeros((3, 1, 1), bool)}, **arrays)
    with pytest.raises(strelc.StrelError) as e:
        load_npz(tmp_path / "bad.npz")
    assert str(e.value).startswith(f"{tmp_path / 'bad.npz'}: error: {message}")


def test_a_fractional_interval_needs_times() -> None:
    m = strelc.compile("signal x;\nspec p = x > 0 & G[0, 2.5] x > -1;")
    with pytest.raises(strelc.StrelError) as e:
        m(_trace(np.zeros((3, 1)), np.zeros((3, 1)), None))
    assert str(e.value) == ("error: spec 'p': interval [0, 2.5] of 'G' (line 2, column 18) is not a whole number of "
                            "steps, and the trace has no sampling times to read it in (Trace(time=...), or the .npz "
                            "key 'time' or 'dt')")
    f = strelc.check("signal x;\nconst w = 2.5;\nspec p = G[0, w] x > 0;").spec("p").formula
    assert isinstance(f, ast.Temporal) and f.interval.hi == 2.5
    text = "signal x;\nspec p = F[1e-3, 0.25] x > 0;\n"
    assert strelc.format(text) == "signal x;\nspec p = F[0.001, 0.25] (x > 0);\n"


def test_compile_refuses_time_units(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "s.strel").write_text("signal x;\nspec p = F[0, 0.5] x > 0;\n")
    assert main(["compile", str(tmp_path / "s.strel"), "--backend", "numpy", "-o", str(tmp_path / "m.py")]) == 1
    assert "a generated module reads intervals in steps" in capsys.readouterr().err
    assert not (tmp_path / "m.py").exists()


def test_online_refuses_time_units() -> None:
    with pytest.raises(strelc.StrelError, match="the online monitor reads intervals in steps"):
        strelc.compile("signal x;\nspec p = F[0, 0.5] x > 0;").online()
