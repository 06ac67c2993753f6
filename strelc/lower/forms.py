"""Forms: the fast implementations of one operator, registered side by side in an explicit table.

An operator's meaning is its definition (:mod:`strelc.lower.definitions`); a *form* is one way
to compute it.  Each operator module keeps a table ``FORMS = (Form(...), ...)``; a call builds a
small frozen *problem* (sizes, bound, parameters, what the backend declares) and
:func:`select` takes the first form whose ``applies(problem, B)`` holds.  ``applies`` reads only
the problem and the backend's declared capabilities (``B.host_arrays``, ``B.concrete(x)``,
``B.may_need_grad(x)``), never a backend's name and never array values.  ``force`` names a form
(tests run every form against the definition this way, tests/test_forms.py); a forced form
must apply.  A tuning threshold lives beside the form it tunes, with the benchmark that set it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Form:
    """One implementation of an operator.

    * ``applies(problem, B)``: can it compute this problem on this backend (and should it, when
      no earlier form did)?
    * ``run``: the implementation; its signature is the operator module's.
    * ``layout``: the layout its arrays are in: ``"batch"`` (*batch, T, N[, N]) or ``"agents"``
      (N[, N], T, K) (:mod:`strelc.lower.layout`); the operator moves its operands there and back.
    """

    name: str
    applies: Callable[[Any, Any], bool]
    run: Callable[..., Any]
    layout: str = "batch"


def select(table: Sequence[Form], problem: Any, B: Any, force: str | None = None) -> Form:
    """The first form of ``table`` that applies, or the form named ``force`` (which must apply)."""
    if force is not None:
        for form in table:
            if form.name == force:
                if not form.applies(problem, B):
                    raise ValueError(f"form '{force}' does not apply to {problem}")
                return form
        raise ValueError(f"no form '{force}' (expected one of: {', '.join(f.name for f in table)})")
    for form in table:
        if form.applies(problem, B):
            return form
    raise AssertionError(f"no form applies to {problem}")  # every table ends with a form that always applies


def always(problem: Any, B: Any) -> bool:
    """``applies`` of a table's last form, the general one."""
    return True
