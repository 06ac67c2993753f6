"""Terms that go non-finite on a trace are reported with their position and first sample."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import strelc
from strelc.cli import main
from strelc.finite import check_terms
from strelc.traces import Trace, load_npz, save_npz

ROOT = Path(__file__).resolve().parents[1]
SPEC = "signal x, y;\nlet ratio = x / y > 1;\nspec phi = G[0, 2] ratio | sqrt(x - 1) > 0;\n"


def _trace(batch: tuple[int, ...] = ()) -> Trace:
    T, N = 4, 3
    x, y = np.ones((*batch, T, N)), np.ones((*batch, T, N))
    y[..., 2, 1] = 0.0  # x / y is inf at t=2, agent 2 (1-based)
    x[..., 1, 0] = 0.5  # sqrt(x - 1) has argument -0.5 at t=1, agent 1
    return Trace({"x": x, "y": y}, {}, np.zeros((*batch, T, N, N), bool), {})


def _run(tmp_path: Path, spec: str, trace: Trace, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    (tmp_path / "s.strel").write_text(spec)
    save_npz(tmp_path / "t.npz", trace)
    rc = main(["monitor", str(tmp_path / "s.strel"), str(tmp_path / "t.npz")])
    return rc, capsys.readouterr().err


def test_division_by_a_zero_signal_is_an_error_at_the_term(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    rc, err = _run(tmp_path, SPEC, _trace(), capsys)
    assert rc == 1 and "Traceback" not in err
    lines = err.splitlines()
    i = next(k for k, ln in enumerate(lines) if ": error: " in ln)
    assert lines[i] == (f"{tmp_path / 's.strel'}:2:13: error: term 'x / y' is inf at t=2, agent 2 (division by zero); "
                        "the monitor would return inf or NaN")
    assert lines[i + 1:i + 3] == ["    let ratio = x / y > 1;", "                ^~~~~"]


def test_negative_sqrt_argument_is_a_warning(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, err = _run(tmp_path, "signal x, y;\nspec phi = sqrt(x - 1) > 0;\n", _trace(), capsys)
    assert rc == 0
    assert err.splitlines()[0] == (f"{tmp_path / 's.strel'}:2:12: warning: 'sqrt(x - 1)' has argument -0.5 at t=1, "
                                   "agent 1; sqrt is taken as 0 below 0")


def test_nan_from_a_power_and_batch_index() -> None:
    tr = _trace((2,))
    tr.signals["x"][1, 3, 2] = -2.0
    spec = strelc.check("signal x, y;\nspec phi = F[0, 1] (x + 1) ^ 0.5 > y;").spec()
    bad, _ = check_terms(spec.formula, tr.signals)
    assert bad is not None and bad.index == (1, 3, 2) and np.isnan(bad.value)
    assert bad.where() == "batch (1,), t=3, agent 3"
    assert bad.why == "no real value (a negative base to a fractional power) or overflow"


def test_the_innermost_term_is_named() -> None:
    spec = strelc.check("signal x, y;\nspec phi = abs(2 * (x / y)) + 1 > 0;").spec()
    bad, _ = check_terms(spec.formula, _trace().signals)
    assert bad is not None and bad.term.op == "/"  # type: ignore[union-attr]
    assert (bad.term.span.line, bad.term.span.column) == (2, 21)


def test_example_trace_has_only_finite_terms() -> None:
    prog = strelc.load(str(ROOT / "examples" / "manet.strel"))
    assert check_terms(prog.spec().formula, load_npz(ROOT / "examples" / "manet_trace.npz").signals) == (None, None)
