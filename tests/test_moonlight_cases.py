"""strelc's values on the MoonLight counterexamples of docs/semantics.md (examples/moonlight_cases.py):
the definition's, by the brute-force reference and by hand; runs without MoonLight."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import reference as ref
from generated import load_module

import strelc

CASES = load_module(Path(__file__).resolve().parents[1] / "examples" / "moonlight_cases.py")

BY_HAND = {  # the definition at agent 0, at the case's steps
    "(q > 0) reach[hops <= 1] (q > 0)": (1, 1, -2),
    "O[2, 3] q > 0": (3, 2, 2, 5),
    "H[2, 3] q > 0": (-1, -1, -4, -4),
    "F[0, 2] q > 0": (0, 1),
    "G[0, 2] q > 0": (0, -1),
}


@pytest.mark.parametrize("case", CASES.CASES, ids=lambda c: c.strel)
def test_strelc_gives_the_definition(case: object) -> None:
    c = case
    f = strelc.check(f"signal q;\nspec p = {c.strel};").spec("p").formula  # type: ignore[attr-defined]
    want = ref.evaluate(f, CASES.trace(c))[list(c.steps), 0]  # type: ignore[attr-defined]
    np.testing.assert_array_equal(CASES.strelc_values(c), want)
    assert CASES.strelc_values(c) == BY_HAND[c.strel]  # type: ignore[attr-defined]
    assert CASES.strelc_values(c) != tuple(c.moonlight_values)  # type: ignore[attr-defined]
