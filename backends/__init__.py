"""Backends: one small class of array primitives per library, chosen by name, never by what is installed."""

from __future__ import annotations

import importlib
from typing import Any

from strelc.diagnostics import StrelError

BACKENDS: dict[str, tuple[str, str]] = {
    "numpy": ("strelc.backends.numpy", "NumpyBackend"),
    "torch": ("strelc.backends.torch", "TorchBackend"),
    "jax": ("strelc.backends.jax", "JaxBackend"),
}


def get_backend(name: Any) -> Any:
    """The backend instance called ``name`` (a backend object is returned as it is); a clear error if
    unknown or not installed."""
    if not isinstance(name, str):
        return name
    if name not in BACKENDS:
        raise StrelError(f"unknown backend '{name}' (expected one of: {', '.join(BACKENDS)})")
    module, cls = BACKENDS[name]
    try:
        mod = importlib.import_module(module)
    except ImportError as e:
        raise StrelError(f"backend '{name}' needs {e.name}, which is not installed "
                         f"(pip install 'strelc[{name}]')") from e
    return getattr(mod, cls)()
