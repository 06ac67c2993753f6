"""strelc.memory: after keep_freed_memory, a loop of multi-MB temporaries stops page-faulting."""

from __future__ import annotations

import platform
import resource
import sys

import numpy as np
import pytest

from strelc.memory import keep_freed_memory

glibc = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"


@pytest.mark.skipif(not glibc, reason="glibc's malloc only")
def test_freed_temporaries_stay_in_the_process() -> None:
    assert keep_freed_memory() is True

    def round_() -> float:
        parts = [np.ones(1 << 19) for _ in range(6)]  # six 4 MB arrays alive at once, then freed
        return float(sum(p[-1] for p in parts))

    round_()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(10):
        assert round_() == 6.0
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
    assert faults < 200  # 10 rounds x 6 x 1024 pages each if the heap were given back every round


def test_the_environment_can_leave_the_thresholds_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    import strelc.memory as memory

    monkeypatch.setattr(memory, "_done", [])
    monkeypatch.setenv(memory.ENV, "0")
    assert memory.keep_freed_memory() is False
    assert memory._done == [False]  # decided once per process, like the setting itself
