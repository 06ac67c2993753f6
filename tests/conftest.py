"""Test-session setup.

* jax runs in float64, strelc's reference precision, so that jax values can be compared with
  NumPy's to 1e-9; set before any test imports jax.  strelc itself never changes the setting:
  tests/test_jax_precision.py checks that in fresh processes, with it off and on, and checks the
  float32 values against NumPy.
* the compile cache in a temporary directory of the run (strelc.cache), unless STRELC_CACHE_DIR is set.
* a backend registered in-process (tests/float32_backend.py, as ``numpy32``), so the
  registry-wide tests run on it too (docs/backends.md).
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

os.environ.setdefault("JAX_ENABLE_X64", "1")
if "STRELC_CACHE_DIR" not in os.environ:  # the compile cache of a test run, not the user's (set it to keep one)
    os.environ["STRELC_CACHE_DIR"] = tempfile.mkdtemp(prefix="strelc-test-cache-")
    atexit.register(shutil.rmtree, os.environ["STRELC_CACHE_DIR"], True)

from float32_backend import Float32Backend

from strelc.backends import register

register("numpy32", Float32Backend)
