"""The finite-terms check of a trace, shared by ``strelc monitor`` and its ``--explain``."""

from __future__ import annotations

import sys
from typing import Any


def check_terms(program: Any, spec: Any, trace: Any) -> None:
    """A term that is inf or NaN somewhere on the trace is an error at its position; a clearly
    negative sqrt argument (taken as 0) is a warning."""
    from strelc import finite

    bad, sqrt_arg = finite.check_terms(spec.formula, trace.signals)
    if sqrt_arg is not None:
        print(finite.sqrt_warning(program.source, sqrt_arg), file=sys.stderr)
    if bad is not None:
        raise finite.non_finite_error(program.source, bad)
