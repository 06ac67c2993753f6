"""Which forms of an operator a generated module can pick, decided before any data is seen.

A form table is searched first match wins (:mod:`strelc.lower.forms`).  At code-generation time
part of each problem is known (the bound, the parameters, the backend's declared capabilities,
whether the node has reach hints) and part is not (the number of agents, the dtype, the hint
values).  Each form's ``applies`` is run on a problem whose unknown fields are :data:`UNKNOWN`,
a value whose every use is again unknown and whose truth cannot be read: a form that surely
applies ends the search, a form that may apply is kept and the search goes on, a form that
surely does not is dropped.  The module's table keeps the forms kept for any of its nodes, so
its ``select`` picks the same form as the embedding's on every input.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Iterable, Sequence
from typing import Any, NamedTuple

from strelc.lower import spatial, temporal
from strelc.lower.evaluate import Call
from strelc.lower.forms import Form


class ReachHints(NamedTuple):
    """What is known at compile time of a reach node's hint (:func:`strelc.lower.evaluate.reach_hints`)."""

    none_ok: bool = True  # the call may get no hint (rho1 is not surely the same at every step)
    with_rho2: bool = False  # the hint may hold rho2
    #: Every value the hint's operands can take (both surely steady, exact semantics: +-rho_max);
    #: a form's verdict on a hint that holds each of them is its verdict on every hint.
    values: tuple[float, ...] | None = None


class Undecided(Exception):
    """The truth of an unknown value was asked."""


class _Unknown:
    """A value known only at run time: arithmetic, comparisons, items are unknown too."""

    def __bool__(self) -> bool:
        raise Undecided

    def __len__(self) -> int:
        raise Undecided

    def __iter__(self) -> Any:
        raise Undecided

    def __index__(self) -> int:
        raise Undecided

    def __float__(self) -> float:
        raise Undecided

    def __getattr__(self, name: str) -> Any:
        return self

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self

    def __getitem__(self, key: Any) -> Any:
        return self

    def _op(self, *other: Any) -> Any:
        return self

    __eq__ = __ne__ = __lt__ = __le__ = __gt__ = __ge__ = _op  # type: ignore[assignment]
    __add__ = __radd__ = __sub__ = __rsub__ = __mul__ = __rmul__ = __truediv__ = __rtruediv__ = _op
    __neg__ = __abs__ = __pow__ = __rpow__ = __floordiv__ = __rfloordiv__ = _op
    __hash__ = object.__hash__


UNKNOWN: Any = _Unknown()


def _verdict(form: Form, problem: Any, B: Any) -> bool | None:
    """True / False: the form surely applies / surely does not; None: it depends on the data."""
    try:
        r = form.applies(problem, B)
        return None if isinstance(r, _Unknown) else bool(r)
    except Exception:  # Undecided, or a computation on unknown values that failed: it may apply
        return None


def possible(table: Sequence[Form], problems: Iterable[Any], B: Any) -> dict[str, bool]:
    """The names of the forms of ``table`` that ``select`` may pick for some of ``problems`` -> whether
    the form surely applied wherever ``select`` asked it (so it may stand without its test)."""
    out: dict[str, bool] = {}
    asked: set[str] = set()
    for problem in problems:
        for form in table:
            v = _verdict(form, problem, B)
            if v is not True:
                asked.add(form.name)
            if v is False:
                continue
            out[form.name] = True
            if v is True:
                break
    return {name: name not in asked for name in out}


def _problems(cls: type, known: dict[str, Any], choices: dict[str, Sequence[Any]]) -> list[Any]:
    """Instances of the problem dataclass ``cls``: ``known`` fields, each combination of ``choices``,
    the other fields unknown."""
    base = {f.name: UNKNOWN for f in dataclasses.fields(cls)} | known
    keys = list(choices)
    return [cls(**(base | dict(zip(keys, combo, strict=True))))
            for combo in itertools.product(*(choices[k] for k in keys))] if keys else [cls(**base)]


def _concrete(B: Any) -> Any:
    try:
        return bool(B.concrete(UNKNOWN))
    except Exception:
        return UNKNOWN


def merge(out: dict[int, dict[str, bool]], key: int, names: dict[str, bool]) -> None:
    """Add the forms ``names`` of one table: a form stands without its test only where every use says so."""
    have = out.setdefault(key, {})
    for name, sure in names.items():
        have[name] = have.get(name, True) and sure


#: The team sizes tried: the forms compare the number of agents with thresholds, so sizes on
#: both sides of every threshold below a million are tried.
AGENTS = (*range(1, 65), 100, 128, 256, 512, 1000, 4096, 10**6)


def team_sizes(max_agents: int | None) -> tuple[int, ...]:
    """The team sizes tried for a module built for teams of at most ``max_agents`` (None: any size)."""
    if max_agents is None:
        return AGENTS
    return tuple(sorted({n for n in AGENTS if n <= max_agents} | {max_agents}))


def tables_for(calls: Iterable[tuple[int, Any]], B: Any, kp: Any, hints: dict[int, ReachHints],
               agents: Sequence[int] = AGENTS) -> dict[int, dict[str, bool]]:
    """For each form table (by ``id``) the calls in ``calls`` use, the forms they may pick on ``B``
    with kernel parameters ``kp`` and ``agents`` in a team; ``hints[i]``: what is known of the hint
    of reach node ``i``; each table's forms as :func:`possible` gives them."""
    out: dict[int, dict[str, bool]] = {}

    def add(table: Sequence[Form], names: dict[str, bool]) -> None:
        merge(out, id(table), names)

    for i, e in calls:
        if not isinstance(e, Call):
            continue
        if e.fn == "reach":
            none_ok, with_rho2, values = hints.get(i, ReachHints())
            known = {"somewhere": e.args[1] is None, "hops": e.args[4] is None, "bound": e.args[5],
                     "params": kp, "concrete": _concrete(B)}
            problems = []
            for n in agents:
                h = (UNKNOWN,) * n if values is None else tuple(values[k % len(values)] for k in range(n))
                options: list[Any] = ([None] if none_ok else []) + ([(h, h)] if with_rho2 else [(h, None)])
                if i not in hints:
                    options = [None]
                problems += _problems(spatial.ReachProblem, known | {"n": n}, {"hint": options})
            add(spatial.REACH_FORMS, possible(spatial.REACH_FORMS, problems, B))
        elif e.fn == "escape":
            known = {"bound": e.args[4], "params": kp, "concrete": _concrete(B)}
            add(spatial.ESCAPE_FORMS, possible(spatial.ESCAPE_FORMS, _problems(spatial.EscapeProblem, known,
                                                                                {"n": agents}), B))
        elif e.fn in ("temporal", "until"):
            table = temporal.TEMPORAL_FORMS if e.fn == "temporal" else temporal.UNTIL_FORMS
            add(table, possible(table, _problems(temporal.WindowProblem, {"beta": kp.beta}, {}), B))
    return out
