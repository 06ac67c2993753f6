"""The test session runs jax in float64, strelc's reference precision, so that jax values can be
compared with NumPy's to 1e-9; set before any test imports jax.  strelc itself never changes the
setting: tests/test_jax_precision.py checks that in fresh processes, with it off and on, and
checks the float32 values against NumPy."""

from __future__ import annotations

import os

os.environ.setdefault("JAX_ENABLE_X64", "1")
