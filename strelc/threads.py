"""Thread pinning, in one place: small problems run fastest on one thread, and a worker per core
must not spawn a thread pool per library.

* :func:`pin_process` (once per worker process, before jax is imported): XLA, BLAS/OpenMP and
  torch to ``n`` threads for the rest of the process.
* :func:`torch_threads` (a block): torch's intra-op threads set, and restored after.
* :func:`blas_threads` (a block): BLAS (and OpenMP) of the libraries loaded so far limited; the
  library scan threadpoolctl makes (about a millisecond, as much as a whole closed-loop
  trajectory) is made once and redone only when modules were imported since.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager
from typing import Any

_pinned = False
_scan: tuple[int, Any] | None = None  # (len(sys.modules) at the scan, the ThreadpoolController)


def pin_process(n: int | None, torch: bool = False) -> None:
    """XLA, BLAS/OpenMP (and torch, if imported or ``torch``) to ``n`` threads for this process;
    nothing for ``None``, and only the first call counts."""
    global _pinned
    if n is None or _pinned:
        return
    _pinned = True
    if "jax" not in sys.modules:
        flags = os.environ.get("XLA_FLAGS", "")
        os.environ["XLA_FLAGS"] = f"{flags} --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads={n}"
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, str(n))
    if torch or "torch" in sys.modules:
        import torch as _torch

        _torch.set_num_threads(n)


@contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """torch's intra-op threads at ``n`` inside the block (unchanged for ``None`` or 0), restored after."""
    import torch

    before = torch.get_num_threads()
    if n:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def blas_threads(n: int = 1, user_api: str | None = None) -> AbstractContextManager[Any]:
    """BLAS and OpenMP (or only ``user_api``: "blas", "openmp") limited to ``n`` threads inside the block."""
    global _scan
    if _scan is None or _scan[0] != len(sys.modules):
        from threadpoolctl import ThreadpoolController

        controller = ThreadpoolController()
        _scan = (len(sys.modules), controller)
    return _scan[1].limit(limits=n, user_api=user_api)  # type: ignore[no-any-return]
