"""The one error type of synthesis (imported by every module of strelc.synth, importing none)."""

from __future__ import annotations

from strelc.diagnostics import StrelError


class SynthError(StrelError):
    """A synthesis problem that cannot be posed or solved (bad scenario, non-finite objective)."""


def non_finite(method: str, iteration: int, what: str) -> SynthError:
    return SynthError(f"{method}: non-finite {what} at iteration {iteration} "
                      "(check the spec's terms and the scenario's signals for divisions or roots of negatives)")
