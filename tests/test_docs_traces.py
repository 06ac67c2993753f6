"""docs/traces.md runs as written: its Python blocks, its spec and the table it shows."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from strelc.cli import main

DOC = Path(__file__).resolve().parents[1] / "docs" / "traces.md"


def _blocks(kind: str) -> list[str]:
    """The fenced blocks of the page whose info string is ``kind`` ('' for plain fences)."""
    return [body for info, body in re.findall(r"^```(\w*)\n(.*?)^```$", DOC.read_text(), re.S | re.M)
            if info == kind]


def test_the_trace_page_runs_as_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "team.strel").write_text(_blocks("strel")[0])
    build, helper, python = _blocks("python")
    ns: dict[str, object] = {}
    exec(build, ns)  # the documentation's own example
    assert main(["monitor", "team.strel", "team.npz"]) == 0
    out = capsys.readouterr().out
    shown = _blocks("")[0].splitlines()
    table = out[out.index("spec apart"):].splitlines()
    assert table[:4] == shown[:4] and table[-1] == shown[-1]
    with np.load("team.npz") as by_hand:
        arrays = {k: by_hand[k] for k in by_hand.files}
    exec(helper, ns)  # rewrites team.npz through trace_from_positions
    assert str(ns["trace"]).startswith("Rollout(signals={x: float64 (20, 5), ")
    with np.load("team.npz") as helped:
        assert sorted(helped.files) == sorted(arrays)
        for k in arrays:
            np.testing.assert_array_equal(helped[k], arrays[k], err_msg=k)
    exec(python, ns)
    assert repr(ns["res"]) == "MonitorResult(values=float64 (20, 5), team=float64 (20,))"


def test_the_lets_table_of_the_page_is_the_case_study_output(capsys: pytest.CaptureFixture[str]) -> None:
    root = DOC.parents[1]
    shown = _blocks("")[1].splitlines()
    assert shown[0] == "$ strelc monitor examples/manet.strel examples/manet_trace.npz --lets"
    assert main(["monitor", str(root / "examples" / "manet.strel"), str(root / "examples" / "manet_trace.npz"),
                 "--lets"]) == 0
    assert capsys.readouterr().out.splitlines()[:4] == shown[1:5]
