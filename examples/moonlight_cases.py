"""Traces on which MoonLight 0.3.1 departs from the STREL definition, and strelc's values on them.

    python examples/moonlight_cases.py

prints, for each case, the strelc formula, its MoonLight script form, the signal q (the same at
both agents of the path 0 - 1) and strelc's value at agent 0 for the steps listed, next to what
MoonLight 0.3.1 returns there (docs/semantics.md, "Cross-checks").  tests/test_moonlight_cases.py
checks strelc's values against the brute-force reference; tests/test_moonlight.py checks the
MoonLight column when MoonLight is installed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import strelc
from strelc.traces import Trace


@dataclass(frozen=True)
class Case:
    """A formula, its MoonLight text, q over time, the steps shown, and MoonLight's values there."""

    strel: str
    moonlight: str
    q: tuple[float, ...]
    steps: tuple[int, ...]
    moonlight_values: tuple[float, ...]
    why: str


CASES = (
    Case("(q > 0) reach[hops <= 1] (q > 0)", "(q > 0) reach (hop)[0, 1] (q > 0)", (1, 1, -2), (0, 1, 2),
         (1, -2, -2), "MoonLight reads the spatial operands at the next change point (t = 2) on [1, 2)"),
    Case("O[2, 3] q > 0", "once [2, 3] (q > 0)", (3, -1, 2, -4, 5, 0, 1), (3, 4, 5, 6), (2, 5, 5, 1),
         "MoonLight's once[a, b] acts as once[0, b - a]"),
    Case("H[2, 3] q > 0", "historically [2, 3] (q > 0)", (3, -1, 2, -4, 5, 0, 1), (3, 4, 5, 6), (-4, -4, 0, 0),
         "likewise historically[a, b] as historically[0, b - a]"),
    Case("F[0, 2] q > 0", "eventually [0, 2] (q > 0)", (0, -1, 0, 1), (0, 1), (0, 0),
         "the value 0 repeats (t = 0 and 2): at t = 1 MoonLight misses the 1 at t = 3"),
    Case("G[0, 2] q > 0", "globally [0, 2] (q > 0)", (0, 1, 0, -1), (0, 1), (0, 0),
         "the value 0 repeats (t = 0 and 2): at t = 1 MoonLight misses the -1 at t = 3"),
)


def trace(case: Case) -> Trace:
    """The path 0 - 1 at every step, q the same at both agents."""
    q = np.repeat(np.asarray(case.q, dtype=float)[:, None], 2, axis=1)
    adjacency = np.broadcast_to(np.array([[False, True], [True, False]]), (len(case.q), 2, 2))
    return Trace({"q": q}, {}, adjacency.copy(), {})


def strelc_values(case: Case) -> tuple[float, ...]:
    """strelc's value of the case's formula at agent 0, at the case's steps."""
    values = strelc.compile(f"signal q;\nspec p = {case.strel};")(trace(case)).values
    return tuple(float(values[t, 0]) for t in case.steps)


def main() -> None:
    for c in CASES:
        print(f"{c.strel:34s} q = {c.q}  steps {c.steps}")
        print(f"  strelc     {strelc_values(c)}")
        print(f"  MoonLight  {tuple(float(v) for v in c.moonlight_values)}  {c.moonlight}: {c.why}")


if __name__ == "__main__":
    main()
