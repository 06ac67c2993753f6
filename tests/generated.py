"""Import a module that ``strelc compile`` wrote (the tests of generated code share this)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType


def load_module(path: Path) -> ModuleType:
    """Import the file at ``path`` under a unique name (its dataclasses look their module up)."""
    name = f"_gen_{path.stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def load_source(source: str, path: Path) -> ModuleType:
    """Write ``source`` to ``path`` and import it."""
    path.write_text(source, encoding="utf-8")
    return load_module(path)
