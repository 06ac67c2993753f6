"""Keep freed memory in the process instead of handing it back to the system at every free, and
collect reference cycles less often while a command runs.

glibc's malloc serves blocks above its mmap threshold (128 kB, adapting upwards) from fresh pages and
trims the heap once more than twice that is free at its top: a batched objective on an eager backend
(torch, NumPy), whose temporaries are a few MB each and freed at every call, then takes every page of
them back from the kernel at the next call, zeroed.  On the case study's 64-particle torch objective
that was 9,900 page faults and more system time than arithmetic per call (48 -> 22 ms CPU, loaded
machine; ``python benchmarks/synth_backends.py``).  Raising both thresholds keeps those pages: the
process holds its peak heap (blocks over 32 MB still go back at once).  Process-wide, so it is done
by the compute entry points (the command line, a synthesis objective), never at import.

Python's cycle collector, at its default thresholds (700, 10, 10), ran 440 collections in a warm
``strelc synth`` (most of them while jax and SciPy import: 0.26 of its 2.5 CPU s); the command
line raises the first threshold to 10,000 (30 collections, 0.10 s; the same peak memory).
"""

from __future__ import annotations

import ctypes
import gc
import os
import platform
import sys

MMAP_THRESHOLD = 32 << 20  # glibc's largest (64-bit): blocks up to this come from the heap
TRIM_THRESHOLD = 512 << 20  # free memory kept at the heap's top before it is given back

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt's parameter numbers (malloc.h)
_done: list[bool] = []


#: Set to 0 to leave glibc's thresholds alone (an embedding process that must give memory back).
ENV = "STRELC_KEEP_FREED_MEMORY"


def keep_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds once per process; False where there is no glibc malloc
    or ``$STRELC_KEEP_FREED_MEMORY`` is 0."""
    if _done:
        return _done[0]
    ok = False
    if os.environ.get(ENV, "1").strip() in ("0", "false", "no", "off"):
        pass
    elif sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc":
        try:
            libc = ctypes.CDLL(None)
            ok = bool(libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
                libc.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
        except (OSError, AttributeError):
            ok = False
    _done.append(ok)
    return ok


DEFAULT_GC = (700, 10, 10)  # CPython's
COMMAND_GC = (10_000, 10, 10)


def fewer_collections() -> None:
    """The command line's cycle-collector thresholds (:data:`COMMAND_GC`), unless someone set their own."""
    if gc.get_threshold() == DEFAULT_GC:
        gc.set_threshold(*COMMAND_GC)
