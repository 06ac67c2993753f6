"""A backend registered by the test suite: NumPy in float32 under another name (docs/backends.md).

tests/conftest.py registers it as ``numpy32``; every test parametrised over the registry
(tests/test_backends_agree.py, tests/test_codegen.py) then runs on it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from strelc.backends.numpy import NumpyBackend


class Float32Backend(NumpyBackend):
    """NumPy arrays in float32: the primitives that make arrays say so; the others follow their inputs."""

    name = "numpy32"

    def asarray(self, x: Any, like: Any = None) -> Any:
        return np.asarray(x, dtype=np.float32)

    def full_like(self, x: Any, value: float) -> Any:
        return np.full_like(x, value, dtype=np.float32)
