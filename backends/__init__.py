"""Backends: one small class of array primitives per library, chosen by name, never by what is installed.

The registry holds the built-in backends (numpy, torch, jax), those registered in-process with
:func:`register`, and those a package declares under the ``strelc.backends`` entry-point group
(``[project.entry-points."strelc.backends"] mylib = "mypkg.backend:MyBackend"``).  What a backend
must provide, and the tests to run on a new one, is in docs/backends.md.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from importlib import metadata
from typing import Any

from strelc.diagnostics import StrelError

#: The entry-point group a package registers its backends under.
ENTRY_POINT_GROUP = "strelc.backends"

_BUILTIN: dict[str, str] = {
    "numpy": "strelc.backends.numpy:NumpyBackend",
    "torch": "strelc.backends.torch:TorchBackend",
    "jax": "strelc.backends.jax:JaxBackend",
}
_REGISTERED: dict[str, Callable[[], Any]] = {}


def register(name: str, factory: Callable[[], Any]) -> None:
    """Make ``get_backend(name)`` return ``factory()``: a backend class, or any callable returning
    a backend object (``strelc compile`` can copy only a class constructed without arguments)."""
    if not name.isidentifier():
        raise StrelError(f"a backend name must be an identifier, got '{name}'")
    if name in _BUILTIN:
        raise StrelError(f"'{name}' is a built-in backend and cannot be replaced")
    _REGISTERED[name] = factory


def unregister(name: str) -> None:
    """Forget a backend registered with :func:`register` (tests)."""
    _REGISTERED.pop(name, None)


def _entry_points() -> dict[str, metadata.EntryPoint]:
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def names() -> tuple[str, ...]:
    """Every known backend name: built-in, registered in-process, then from entry points."""
    return tuple(dict.fromkeys([*_BUILTIN, *_REGISTERED, *_entry_points()]))


def _factory(name: str) -> Callable[[], Any]:
    if name in _BUILTIN:
        module, cls = _BUILTIN[name].split(":")
        try:
            return getattr(importlib.import_module(module), cls)  # type: ignore[no-any-return]
        except ImportError as e:
            raise StrelError(f"backend '{name}' needs {e.name}, which is not installed "
                             f"(pip install 'strelc[{name}]')") from e
    if name in _REGISTERED:
        return _REGISTERED[name]
    eps = _entry_points()
    if name in eps:
        try:
            return eps[name].load()  # type: ignore[no-any-return]
        except ImportError as e:
            raise StrelError(f"backend '{name}' (entry point {eps[name].value}) cannot be imported: {e}") from e
    raise StrelError(f"unknown backend '{name}' (known backends: {', '.join(names())})")


def get_backend(name: Any) -> Any:
    """The backend instance called ``name`` (a backend object is returned as it is); a clear error if
    unknown or not installed."""
    if not isinstance(name, str):
        return name
    return _factory(name)()


def backend_of(x: Any, default: str = "numpy") -> str:
    """The built-in backend whose arrays ``x`` is, read from its type's module (nothing is imported):
    'torch' for a tensor, 'jax' for a jax array or tracer, else ``default`` (NumPy arrays, lists)."""
    root = type(x).__module__.partition(".")[0]
    return {"torch": "torch", "jax": "jax", "jaxlib": "jax"}.get(root, default)


def carries_gradient(x: Any) -> bool:
    """Is ``x`` a torch tensor that requires grad or a jax tracer (an array NumPy cannot read)?"""
    kind = backend_of(x)
    if kind == "torch":
        return bool(getattr(x, "requires_grad", False))
    return kind == "jax" and "Tracer" in type(x).__name__


def backend_class(name: str) -> type | None:
    """The class ``get_backend(name)`` instantiates without arguments, or None when the backend
    was registered with some other factory (what ``strelc compile`` can copy)."""
    factory = _factory(name)
    return factory if isinstance(factory, type) else None
