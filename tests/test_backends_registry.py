"""The backend registry: built-in names, register(), the strelc.backends entry points, clear errors."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pytest
from float32_backend import Float32Backend

from strelc import backends
from strelc.backends import get_backend, names, register, unregister
from strelc.cli import main
from strelc.diagnostics import StrelError
from strelc.lower.monitor import compile_monitor
from strelc.traces import load_npz

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "manet.strel"
TRACE = ROOT / "examples" / "manet_trace.npz"


@pytest.fixture
def entry_point(monkeypatch: pytest.MonkeyPatch) -> str:
    """A package's entry point ``np32ep = float32_backend:Float32Backend`` (importlib.metadata faked)."""
    ep = importlib.metadata.EntryPoint("np32ep", "float32_backend:Float32Backend", backends.ENTRY_POINT_GROUP)
    real = importlib.metadata.entry_points

    def fake(**kw: object) -> object:
        if kw.get("group") == backends.ENTRY_POINT_GROUP:
            return importlib.metadata.EntryPoints([ep])
        return real(**kw)  # type: ignore[arg-type]

    monkeypatch.setattr(importlib.metadata, "entry_points", fake)
    return "np32ep"


def test_names_and_unknown_backend() -> None:
    assert names()[:3] == ("numpy", "torch", "jax") and "numpy32" in names()
    with pytest.raises(StrelError, match=r"unknown backend 'nope' \(known backends: numpy, torch, jax, numpy32"):
        get_backend("nope")
    with pytest.raises(StrelError, match="built-in backend"):
        register("numpy", Float32Backend)
    with pytest.raises(StrelError, match="identifier"):
        register("my backend", Float32Backend)


def test_registered_backend_monitors_in_float32() -> None:
    tr = load_npz(TRACE)
    B = get_backend("numpy32")
    got = compile_monitor(str(SPEC), backend="numpy32").robustness(
        {k: B.asarray(v) for k, v in tr.signals.items()}, tr.attributes, tr.adjacency,
        {k: B.asarray(v) for k, v in tr.edges.items()})
    want = compile_monitor(str(SPEC))(tr)
    assert got.values.dtype == np.float32
    np.testing.assert_allclose(got.values, want.values, atol=1e-5)


def test_entry_point_backend(entry_point: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert entry_point in names()
    assert isinstance(get_backend(entry_point), Float32Backend)
    tr = load_npz(TRACE)
    got = compile_monitor(str(SPEC), backend=entry_point)(tr)
    np.testing.assert_array_equal(got.values, compile_monitor(str(SPEC), backend="numpy32")(tr).values)
    assert main(["monitor", str(SPEC), str(TRACE), "--backend", entry_point]) == 0
    assert "team" in capsys.readouterr().out


def test_cli_unknown_backend(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["monitor", str(SPEC), str(TRACE), "--backend", "nope"]) == 1
    err = capsys.readouterr().err
    assert "unknown backend 'nope' (known backends: numpy, torch, jax" in err and "Traceback" not in err
    assert main(["compile", str(SPEC), "--backend", "nope"]) == 1
    assert "unknown backend 'nope'" in capsys.readouterr().err


def test_register_a_factory() -> None:
    register("numpy32_factory", lambda: Float32Backend())
    try:
        assert isinstance(get_backend("numpy32_factory"), Float32Backend)
        assert backends.backend_class("numpy32_factory") is None
        assert backends.backend_class("numpy32") is Float32Backend
    finally:
        unregister("numpy32_factory")
    assert "numpy32_factory" not in names()
