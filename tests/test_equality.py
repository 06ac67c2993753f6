"""``==`` / ``!=`` between terms: robustness -|a - b| / |a - b| (MoonLight's), verdicts a == b / a != b."""

from __future__ import annotations

import numpy as np
import pytest

import strelc
from strelc.traces import Trace

HEAD = "attribute role: {a, b};\nsignal state, x, y;\nconst infected = 2;\n"
STATE = np.array([[0.0, 2.0, 1.0], [2.0, 2.0, 3.0]])  # a categorical signal (S = 0, E = 1, I = 2, R = 3)
X = np.array([[0.5, 1.0, -1.0], [0.0, 2.5, 1.0]])
Y = np.array([[0.5, 0.0, 1.0], [0.25, 2.5, -1.0]])


def _run(spec: str, semantics: str = "robust") -> np.ndarray:
    tr = Trace({"state": STATE, "x": X, "y": Y}, {"role": np.array(["a", "b", "a"])}, np.zeros((2, 3, 3), bool), {})
    return np.asarray(strelc.compile(HEAD + f"spec p = {spec};", semantics=semantics)(tr).values)


@pytest.mark.parametrize(("spec", "robust", "verdict"), [
    ("state == infected", -np.abs(STATE - 2), STATE == 2),
    ("state != infected", np.abs(STATE - 2), STATE != 2),
    ("x == y", -np.abs(X - Y), X == Y),
    ("x + 1 != 2 * y", np.abs(X + 1 - 2 * Y), X + 1 != 2 * Y),
])
def test_values_and_verdicts(spec: str, robust: np.ndarray, verdict: np.ndarray) -> None:
    np.testing.assert_array_equal(np.abs(_run(spec)), np.abs(robust))  # -0.0 and 0.0 alike
    np.testing.assert_array_equal(_run(spec), robust + 0.0)
    np.testing.assert_array_equal(_run(spec, "boolean"), verdict)


def test_inside_temporal_operators_and_with_labels() -> None:
    r = -np.abs(STATE - 2)
    eventually = np.stack([r.max(axis=0), r[1]])  # F[0, 1] on two steps: the last one holds
    want = np.minimum(eventually, np.array([1.0, -1.0, 1.0]))  # & role == a (rho_max = 1)
    np.testing.assert_array_equal(_run("F[0, 1] (state == infected) & role == a"), want + 0.0)


def test_printed_as_written_and_checked_into_two_comparisons() -> None:
    text = HEAD + "spec p = state == infected & x != y;\n"
    assert strelc.format(text) == text
    f = strelc.check(text).spec().formula
    assert f.left == strelc.check(HEAD + "spec p = state >= 2 & state <= 2;").spec().formula  # type: ignore[attr-defined]
