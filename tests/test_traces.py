"""Trace validation and the .npz format: round trip, and every rejection names the array."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from strelc.checker.model import Declarations
from strelc.diagnostics import TraceError
from strelc.traces import Trace, load_npz, save_npz, validate

DECLS = Declarations(("x", "y"), {"role": ("router", "endDevice")}, ("dist",), {})
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "manet_trace.npz"


def good(batch: tuple[int, ...] = ()) -> Trace:
    T, N = 3, 4
    rng = np.random.default_rng(1)
    adj = rng.random((*batch, T, N, N)) < 0.5
    dist = np.where(adj, rng.uniform(0.1, 1, adj.shape), np.nan)  # NaN on absent edges is fine
    return Trace({"x": rng.normal(size=(*batch, T, N)), "y": rng.normal(size=(*batch, T, N))},
                 {"role": np.array(["router", "endDevice", "router", "endDevice"])}, adj, {"dist": dist})


@pytest.mark.parametrize("batch", [(), (2,), (2, 3)])
def test_round_trip(tmp_path: Path, batch: tuple[int, ...]) -> None:
    tr = good(batch)
    path = tmp_path / "t.npz"
    save_npz(path, tr)
    back = load_npz(path, DECLS)
    assert set(back.signals) == {"x", "y"} and set(back.edges) == {"dist"}
    np.testing.assert_array_equal(back.adjacency, tr.adjacency)
    np.testing.assert_array_equal(back.signals["x"], tr.signals["x"])
    np.testing.assert_array_equal(back.edges["dist"], tr.edges["dist"])
    assert back.attributes["role"].tolist() == tr.attributes["role"].tolist()
    assert not list(tmp_path.glob(".strelc-*"))  # no temporary left behind


def test_example_trace_is_valid() -> None:
    decls = Declarations(("x", "y", "nearest"), {"role": ("endDevice", "router", "coordinator")}, ("dist",), {})
    tr = load_npz(EXAMPLE, decls)
    assert tr.adjacency.shape == (14, 7, 7)
    assert tr.attributes["role"].tolist() == ["endDevice", "endDevice", "coordinator", "router", "router",
                                              "coordinator", "router"]
    np.testing.assert_array_equal(tr.adjacency, tr.adjacency.transpose(0, 2, 1))
    assert np.all(tr.edges["dist"][tr.adjacency] <= 2.0)


def _replace(tr: Trace, **kw: object) -> Trace:
    fields = {"signals": tr.signals, "attributes": tr.attributes, "adjacency": tr.adjacency, "edges": tr.edges}
    fields.update(kw)  # type: ignore[arg-type]
    return Trace(**fields)  # type: ignore[arg-type]


@pytest.mark.parametrize(("change", "message"), [
    (lambda t: _replace(t, signals={"x": t.signals["x"]}), r"missing signal/y \(expected shape \(\*batch, 3, 4\)\)"),
    (lambda t: _replace(t, signals={**t.signals, "x": t.signals["x"][:, :2]}),
     r"signal/x has shape \(3, 2\), expected \(\*batch, 3, 4\)"),
    (lambda t: _replace(t, signals={**t.signals, "x": t.signals["x"].astype(int)}), "signal/x has dtype int64"),
    (lambda t: _replace(t, signals={**t.signals, "x": np.where(t.signals["x"] > 1, np.nan, t.signals["x"])}),
     "signal/x has a non-finite value"),
    (lambda t: _replace(t, adjacency=t.adjacency.astype(np.int8)), "adjacency has dtype int8, expected bool"),
    (lambda t: _replace(t, adjacency=t.adjacency[..., :3]), r"adjacency has shape \(3, 4, 3\)"),
    (lambda t: _replace(t, edges={}), r"missing edge/dist \(expected shape \(\*batch, 3, 4, 4\)\)"),
    (lambda t: _replace(t, edges={"dist": np.where(t.adjacency, -1.0, 0.0)}), "edge/dist is NaN, infinite or negative"),
    (lambda t: _replace(t, edges={"dist": np.where(t.adjacency, np.nan, 0.0)}), "on a present edge"),
    (lambda t: _replace(t, attributes={"role": np.array(["router", "hub", "router", "router"])}),
     r"attribute/role has unknown label\(s\) hub"),
    (lambda t: _replace(t, attributes={"role": np.array(["router"])}), r"attribute/role has shape \(1,\)"),
    (lambda t: _replace(t, attributes={}), "missing attribute/role"),
    (lambda t: _replace(t, signals={**t.signals, "x": np.zeros((5, 3, 4))}, adjacency=np.zeros((2, 3, 4, 4), bool)),
     "batch dimensions do not agree"),
])
def test_validate_rejects(change: object, message: str) -> None:
    with pytest.raises(TraceError, match=message):
        validate(change(good()), DECLS)  # type: ignore[operator]


def test_load_rejects_unknown_key_and_missing_adjacency(tmp_path: Path) -> None:
    path = tmp_path / "bad.npz"
    np.savez(path, adjacency=np.zeros((1, 2, 2), bool), weights=np.zeros((1, 2, 2)))
    with pytest.raises(TraceError, match=r"bad\.npz: error: unknown key 'weights'"):
        load_npz(path)
    np.savez(path, **{"signal/x": np.zeros((1, 2))})
    with pytest.raises(TraceError, match="missing key 'adjacency'"):
        load_npz(path)
    np.savez(path, adjacency=np.zeros((1, 2, 2), bool), **{"attribute/role": np.array([{}, {}], dtype=object)})
    with pytest.raises(TraceError, match="without pickle"):
        load_npz(path)
    with pytest.raises(TraceError, match="no such file"):
        load_npz(tmp_path / "nope.npz")
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(TraceError, match=r"not a \.npz trace \(a \.npz file is a zip archive"):
        load_npz(tmp_path / "junk.npz")


def test_load_reports_the_file_on_validation_errors(tmp_path: Path) -> None:
    tr = good()
    path = tmp_path / "t.npz"
    save_npz(path, _replace(tr, signals={"x": tr.signals["x"]}))
    with pytest.raises(TraceError, match=r"t.npz: error: missing signal/y"):
        load_npz(path, DECLS)


def test_extra_arrays_are_allowed_and_only_what_is_read_is_required() -> None:
    from strelc.lower.monitor import Requirements

    tr = good()
    extra = _replace(tr, signals={**tr.signals, "z": np.full_like(tr.signals["x"], np.nan)},
                     edges={**tr.edges, "w": np.full_like(tr.edges["dist"], -1.0)},
                     attributes={**tr.attributes, "kind": np.array(list("abcd"))})
    assert validate(extra, DECLS) is extra  # never looked at: not even their values
    reads_x = Requirements(("x",), {}, ())
    only_x = _replace(tr, signals={"x": tr.signals["x"]}, edges={}, attributes={})
    assert validate(only_x, DECLS, reads_x) is only_x
    with pytest.raises(TraceError, match="missing signal/y"):
        validate(only_x, DECLS)
