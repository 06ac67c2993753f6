"""A NaN in a stored trace is refused by the loader, so the library and `strelc monitor` agree: the
shipped trace mutated as a user did (a NaN in a signal, a NaN weight on a present edge)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import strelc
from strelc.cli import main
from strelc.diagnostics import TraceError
from strelc.traces import load_npz

ROOT = Path(__file__).resolve().parents[1]
TRACE = ROOT / "examples" / "manet_trace.npz"
SPEC = ROOT / "examples" / "manet.strel"


def mutated(tmp_path: Path, key: str, index: tuple[int, ...]) -> Path:
    with np.load(TRACE) as f:
        arrays = {k: f[k] for k in f.files}
    arrays[key] = arrays[key].copy()
    arrays[key][index] = np.nan
    out = tmp_path / "bad.npz"
    np.savez(out, **arrays)
    return out


@pytest.mark.parametrize(("key", "message"), [
    ("signal/x", r"bad\.npz: error: signal/x has a non-finite value \(NaN or inf\) at index \(3, 1\)"),
    ("edge/dist", r"bad\.npz: error: edge/dist is NaN, infinite or negative on a present edge at index \(3, 1, \d\)"),
])
def test_library_and_command_refuse_the_same_nan(tmp_path: Path, capsys: pytest.CaptureFixture[str], key: str,
                                                 message: str) -> None:
    index: tuple[int, ...] = (3, 1)
    if key == "edge/dist":
        with np.load(TRACE) as f:
            j = int(np.flatnonzero(f["adjacency"][3, 1])[0])  # a present edge of agent 1 at step 3
        index = (3, 1, j)
    bad = mutated(tmp_path, key, index)
    with pytest.raises(TraceError, match=message):
        load_npz(bad)  # no declarations given: the values are checked all the same
    assert main(["monitor", str(SPEC), str(bad)]) == 1
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1
    assert TraceError.__name__ not in err and re.search(message, err)


def test_the_shipped_trace_loads_and_a_nan_on_an_absent_edge_is_fine(tmp_path: Path) -> None:
    with np.load(TRACE) as f:
        adj = f["adjacency"]
    i, j = np.argwhere(~adj[0] & ~np.eye(adj.shape[-1], dtype=bool))[0]
    tr = load_npz(mutated(tmp_path, "edge/dist", (0, int(i), int(j))))  # weights on absent edges are ignored
    values = strelc.compile(str(SPEC))(tr).values
    assert np.isfinite(values).all()
    np.testing.assert_array_equal(values, strelc.compile(str(SPEC))(load_npz(TRACE)).values)
