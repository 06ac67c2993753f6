"""Values of a spec's ``let`` formulas beside the spec's own: which conjunct failed, where, when.

>>> results = monitor_lets(strelc.load("examples/manet.strel"), trace)
>>> results["connected"].values[0]      # (N,) the let's value per agent at t = 0

Each let is compiled as a spec of its own (its checked body), with the same backend and
semantics, so its values are exactly what the spec combines.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from strelc.checker.model import CheckedProgram
from strelc.checker.params import bound_lets
from strelc.lower.monitor import Monitor, MonitorResult, compile_monitor
from strelc.traces import Trace


def let_monitors(program: CheckedProgram, spec: str | None = None, backend: str = "numpy",
                 params: Mapping[str, float] | None = None, **semantics: Any) -> dict[str, Monitor]:
    """A monitor for spec ``spec`` (default: the last) and one for each let it uses, spec first;
    ``params``: a parametric spec's values (its lets then include the uses they reach, ``above(0.5)``)."""
    chosen = program.spec(spec, params)
    out = {chosen.name: compile_monitor(program, backend=backend, spec=chosen.name, params=params, **semantics)}
    for let in program.lets_of(chosen.name, bound_lets(program, chosen)):
        out[let.name] = compile_monitor(let, backend=backend, **semantics)
    return out


def monitor_lets(program: CheckedProgram, trace: Trace, spec: str | None = None, backend: str = "numpy",
                 params: Mapping[str, float] | None = None, **semantics: Any) -> dict[str, MonitorResult]:
    """The results of :func:`let_monitors` on ``trace``: the spec's, then each let's, by name."""
    return {name: m(trace) for name, m in let_monitors(program, spec, backend, params, **semantics).items()}
