"""The embedding: ``compile_monitor(...)`` parses, checks and lowers once; calls only evaluate.

>>> m = compile_monitor("signal x; spec phi = F[0,2] x > 0;", backend="numpy")
>>> r = m(trace)                  # MonitorResult(values (*batch, T, N), team (*batch, T))

A Monitor is a plain callable, so it works inside ``jax.jit`` / ``jax.grad`` / ``jax.vmap``
and under ``torch.autograd``: nothing on the call path re-parses, re-checks or converts to
NumPy (attribute labels are static strings: their +-1 arrays are built outside ``jit``).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, NamedTuple

from strelc.checker.model import CheckedProgram, CheckedSpec, Declarations
from strelc.diagnostics import StrelError, TraceError
from strelc.lower import ir
from strelc.lower.config import LINK_EDGE, Params
from strelc.lower.evaluate import (
    Hints,
    Inputs,
    Windows,
    evaluate,
    hinted_reaches,
    links,
    prepare,
    reach_hints,
    with_array_params,
)
from strelc.lower.layout import restore
from strelc.lower.lower import lower_spec
from strelc.lower.sampled import sample_windows
from strelc.syntax import ast
from strelc.traces import Trace, check_no_nan, check_structure, check_time

if TYPE_CHECKING:
    from strelc.lower.online import OnlineMonitor

Array = Any


class MonitorResult(NamedTuple):
    """What a monitor returns, in the trace's array library.

    ``values``: (*batch, T, N), the spec's value at every step t and agent (robustness, or
    bool verdicts under the boolean semantics); ``values[..., 0, :]`` is the verdict of the
    trace.  ``team``: (*batch, T), the team's value (min over agents, times sigma_ag for
    counting).  A tuple, so ``values, team = monitor(trace)`` works.
    """

    values: Array
    team: Array

    def __repr__(self) -> str:
        from strelc.traces import describe_arrays

        return f"MonitorResult(values={describe_arrays(self.values)}, team={describe_arrays(self.team)})"


@dataclass(frozen=True)
class Requirements:
    """What a trace must provide for one spec (declared names, or the names the spec uses)."""

    signals: tuple[str, ...]
    attributes: Mapping[str, tuple[str, ...] | None]  # None: labels unknown (spec given alone)
    edges: tuple[str, ...]


@dataclass
class Monitor:
    """A compiled spec for one backend and one set of semantics parameters."""

    spec: CheckedSpec
    params: Params
    backend: str
    ir: ir.Graph
    requirements: Requirements
    decls: Declarations | None = None
    program: CheckedProgram | None = field(default=None, repr=False)  # the spec's file (generated code's document)
    _B: Any = field(default=None, repr=False)
    _run: Any = field(default=None, repr=False)
    _hint_cache: dict[Any, Hints] = field(default_factory=dict, repr=False)
    _window_cache: dict[bytes, Windows] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if self._B is None:
            from strelc.backends import get_backend

            self._B = get_backend(self.backend)
        self._run = self._B.jit(self._core, static_argnames=("hints", "windows"))

    def _core(self, signals: Mapping[str, Array], signs: Mapping[tuple[str, str], Array], adjacency: Array,
              edges: Mapping[str, Array], zero: Array, hints: Hints = (), windows: Windows = ()) -> tuple[Array, Array]:
        from strelc.lower import kernels
        from strelc.lower.evaluate import kernel_params

        af = self._agents_first
        values = evaluate(self.ir, self._B, self.params, Inputs(signals, signs, adjacency, edges, zero, af), hints,
                          windows)
        return values, kernels.team(self._B, values, kernel_params(self.params), 0 if af else -1)

    @property
    def _agents_first(self) -> bool:
        """The evaluation layout (:mod:`strelc.lower.layout`) the backend declares: jax runs agents first."""
        return bool(self._B.agents_first)

    def __call__(self, trace: Trace, params: Mapping[str, Array] | None = None, at: int | None = None) -> MonitorResult:
        """The spec's values on ``trace``; ``params``: the values of its array parameters, ``at``: only
        t = 0..at wanted (see :meth:`robustness`)."""
        return self.robustness(trace.signals, trace.attributes, trace.adjacency, trace.edges, trace.time, params, at)

    def online(self, attributes: Mapping[str, Any] | None = None) -> OnlineMonitor:
        """This spec fed one time step at a time, in constant memory (:mod:`strelc.lower.online`)."""
        from strelc.lower.online import OnlineMonitor

        if links(self.params):
            raise StrelError(f"spec '{self.spec.shown}': the online monitor has no link margins (k_link); compile "
                             "it without k_link")
        if self.spec.arrays:
            raise StrelError(f"spec '{self.spec.shown}': the online monitor takes no array parameters; compile it "
                             f"with their values (params={{'{self.spec.arrays[0]}': ...}})")
        return OnlineMonitor(self, attributes)

    def robustness(self, signals: Mapping[str, Array], attributes: Mapping[str, Any], adjacency: Array,
                   edges: Mapping[str, Array] | None = None, time: Any = None,
                   params: Mapping[str, Array] | None = None, at: int | None = None,
                   allow_nan: bool = False) -> MonitorResult:
        """Values (*batch, T, N) and team value (*batch, T) of the spec on these arrays; with
        ``time`` (T,) sampling times, intervals are read in its units (docs/semantics.md).

        ``params``: for a spec compiled with ``array_params``, each such parameter's values, a number
        or an array of shape (*pbatch,) that broadcasts against the trace's batch (one compilation
        serves a sweep; jax and torch differentiate through it).

        ``at``: only the values at t = 0..at are wanted (synthesis asks for t = 0): the trace is read
        up to the last sample they depend on (:mod:`strelc.lower.needed`), and values and team come
        back with ``at + 1`` steps, equal to those of the whole trace.

        A NaN in a NumPy signal the spec reads is an error (the values would be NaN unsaid), unless
        ``allow_nan`` (``strelc.explain``, which shows where a NaN came from)."""
        if self._B.host_arrays:
            self._refuse_gradients(signals, adjacency, edges or {})
        if not allow_nan:
            check_no_nan(signals, self.requirements.signals)
        if at is not None:
            signals, adjacency, edges, time = self._cut(at, signals, adjacency, edges or {}, time)
        signals = self._with_params(signals, adjacency, params)
        shape, inp = self._inputs(signals, attributes, adjacency, edges or {})
        hints = self._hints(attributes, shape[-3], shape[-1])
        windows = self._windows(time, shape[-3])
        values, team = self._run(dict(inp.signals), dict(inp.signs), inp.adjacency, dict(inp.edges), inp.zero,
                                 hints=hints, windows=windows)
        if inp.agents_first:
            values, team = restore(self._B, values, team, shape[:-3])
        if at is not None:
            values, team = values[..., : at + 1, :], team[..., : at + 1]
        if self.params.semantics == "boolean":
            return MonitorResult(values > 0, team > 0)
        return MonitorResult(values, team)

    def _cut(self, at: int, signals: Mapping[str, Array], adjacency: Array, edges: Mapping[str, Array],
             time: Any) -> tuple[Mapping[str, Array], Array, Mapping[str, Array], Any]:
        """The arrays up to the last sample the values at t <= at read (all of them for a trace with
        sampling times, whose windows are in its units)."""
        from strelc.lower.needed import samples_needed

        req = self.requirements  # the shapes are checked whole: a cut would hide a wrong length
        T = check_structure(self._B, signals, {}, adjacency, edges,
                            req.signals, {}, req.edges)[-3]
        if not isinstance(at, int) or isinstance(at, bool) or not 0 <= at < T:
            raise TraceError(f"spec '{self.spec.shown}': at={at!r} is not a time step of the trace (0..{T - 1})")
        L = T if time is not None else samples_needed(self.ir, at, T)
        if L == T:
            return signals, adjacency, edges, time
        return ({k: v[..., :L, :] for k, v in signals.items()}, adjacency[..., :L, :, :],
                {k: v[..., :L, :, :] for k, v in edges.items()}, time)

    def _refuse_gradients(self, signals: Mapping[str, Array], adjacency: Array, edges: Mapping[str, Array]) -> None:
        """A host-array monitor cannot read a torch tensor that requires grad or a jax tracer: say which
        monitor can (rather than the library's own error from the conversion)."""
        from strelc.backends import backend_of, carries_gradient

        for name, x in (*signals.items(), ("adjacency", adjacency), *edges.items()):
            if carries_gradient(x):
                theirs = backend_of(x)
                raise TraceError(f"spec '{self.spec.shown}': this monitor computes with {self.backend}, but "
                                 f"'{name}' is a {theirs} array that carries a gradient; use a {theirs} monitor "
                                 f"(strelc.compile(..., backend='{theirs}'), scenario.monitor('{theirs}'))")

    def _with_params(self, signals: Mapping[str, Array], adjacency: Array,
                     params: Mapping[str, Array] | None) -> Mapping[str, Array]:
        return with_array_params(self._B, signals, adjacency, self.spec.arrays, params, f"spec '{self.spec.shown}'")

    def _hints(self, attributes: Mapping[str, Any], T: int, N: int) -> Hints:
        """Host-known reach operands (pivot orders), computed before the call; cached per labels and T."""
        if not self._hinted:
            return ()
        key = (T, N, tuple((a, tuple(str(x) for x in attributes[a])) for a, _ in self.ir.attributes()))
        if key not in self._hint_cache:
            self._hint_cache[key] = reach_hints(self.ir, self.params, attributes, T, N)
        return self._hint_cache[key]

    def _windows(self, time: Any, T: int) -> Windows:
        """The sampled-time windows of every temporal node (none for steps, the default), cached per
        time array; without times, an interval end that is not a whole number is an error."""
        if time is None:
            if self._fractional is not None:
                f = self._fractional
                where = f" (line {f.span.line}, column {f.span.column})" if f.span.line else ""
                ends = {v for v in (f.interval.lo, f.interval.hi) if isinstance(v, float) and v != int(v)}
                given = [f"parameter '{p}' = {_end(v)}" for p, v in self.spec.args if v in ends]
                what = f" ({', '.join(given)})" if given else ""
                raise TraceError(f"spec '{self.spec.shown}': interval [{_end(f.interval.lo)}, {_end(f.interval.hi)}] "
                                 f"of '{f.op}'{where}{what} is not a whole number of steps, and the trace has no "
                                 "sampling times to read it in (Trace(time=...), or the .npz key 'time' or 'dt')")
            return ()
        t = check_time(time, T)
        key = t.tobytes()
        if key not in self._window_cache:
            out = []
            for i in self.ir.live():
                n = self.ir[i]
                if isinstance(n, ir.Temporal | ir.Until):
                    i0, i1, early = sample_windows(t, n.lo, n.hi, n.past)
                    out.append((i, (tuple(int(v) for v in i0), tuple(int(v) for v in i1),
                                    tuple(bool(v) for v in early))))
            self._window_cache[key] = tuple(out)
        return self._window_cache[key]

    @cached_property
    def _fractional(self) -> ast.Temporal | ast.TemporalBinary | None:
        """A temporal operator of the spec whose interval is not whole steps (it needs times), or None."""
        stack: list[Any] = [self.spec.formula]
        while stack:
            f = stack.pop()
            if isinstance(f, ast.Temporal | ast.TemporalBinary) and any(
                    v != int(v) for v in (f.interval.lo, f.interval.hi) if v != float("inf")):
                return f
            stack.extend(getattr(f, k) for k in getattr(f, "__dataclass_fields__", {})
                         if isinstance(getattr(f, k), ast.Formula))  # type: ignore[arg-type, misc]
        return None

    @cached_property
    def _hinted(self) -> bool:
        return bool(hinted_reaches(self.ir))

    def _inputs(self, signals: Mapping[str, Array], attributes: Mapping[str, Any], adjacency: Array,
                edges: Mapping[str, Array]) -> tuple[tuple[int, ...], Inputs]:
        """The broadcast shape (*batch, T, N, N) and the prepared inputs (jax: agents-first layout)."""
        req, g = self.requirements, self.ir
        shape = check_structure(self._B, signals, attributes, adjacency, edges, (*req.signals, *self.spec.arrays),
                                req.attributes, req.edges)
        return shape, prepare(self._B, shape, g.signals(), req.edges, g.attributes(), signals, attributes,
                              adjacency, edges, self._agents_first)


def _end(v: ast.Step) -> str:
    from strelc.syntax.printer import format_number

    return "inf" if v in (float("inf"), "inf") else format_number(float(v))


def compile_monitor(source_or_spec: Any, backend: str = "numpy", semantics: str = "robust",
                    beta: float | None = None, spec: str | None = None, params: Mapping[str, float] | None = None,
                    array_params: Sequence[str] = (), **options: Any) -> Monitor:
    """Compile STREL text, a ``.strel`` path, a CheckedProgram or a CheckedSpec into a Monitor.

    ``params``: the values of a parametric spec's parameters (``spec phi(LB, UB) = ...``);
    ``array_params``: the threshold parameters left as array arguments of the monitor instead
    (``monitor(trace, params={"th": values})``).  ``options`` are further
    :class:`strelc.lower.config.Params` fields (rho_max, k_d, k_R, k_ag, route_count).  Parsing,
    checking and lowering happen here, once.
    """
    p = Params(semantics=semantics, beta=beta, **options)  # type: ignore[arg-type]
    checked_spec, program = _resolve(source_or_spec, spec, params, array_params)
    decls = None if program is None else program.decls
    graph = lower_spec(checked_spec, decls, () if program is None else program.lets)
    req = requirements(graph, decls, p)
    req = Requirements(tuple(s for s in req.signals if s not in checked_spec.arrays), req.attributes, req.edges)
    return Monitor(checked_spec, p, backend, graph, req, decls, program)


def _resolve(obj: Any, name: str | None, params: Mapping[str, float] | None = None,
             arrays: Sequence[str] = ()) -> tuple[CheckedSpec, CheckedProgram | None]:
    if isinstance(obj, CheckedSpec):
        if params or arrays or obj.unbound:
            raise StrelError(f"spec '{obj.shown}': a spec with parameters is bound by its program; compile the "
                             "CheckedProgram (or the text or file) with params={...}")
        return obj, None
    if isinstance(obj, CheckedProgram):
        return obj.spec(name, params, arrays), obj
    if isinstance(obj, os.PathLike) or (isinstance(obj, str) and obj.endswith(".strel") and "\n" not in obj
                                         and ";" not in obj):
        from strelc.checker import load

        prog = load(os.fspath(obj))
        return prog.spec(name, params, arrays), prog
    if isinstance(obj, str):
        from strelc.checker import check

        prog = check(obj)
        return prog.spec(name, params, arrays), prog
    raise StrelError(f"cannot compile a {type(obj).__name__}; pass STREL text, a .strel path, "
                     "a CheckedProgram or a CheckedSpec")


def requirements(graph: ir.Graph, decls: Declarations | None, params: Params | None = None) -> Requirements:
    """The monitor asks only for what the spec reads (labels checked when declared); with
    ``params.k_link`` a spec with a reach reads the link margins too (edge attribute LINK_EDGE)."""
    attrs: dict[str, tuple[str, ...] | None] = {}
    for name, _ in graph.attributes():
        attrs[name] = tuple(decls.attributes[name]) if decls is not None and name in decls.attributes else None
    edges = graph.edge_functions()
    if params is not None and links(params) and any(isinstance(n, ir.Reach) for n in graph.nodes):
        edges = tuple(sorted({*edges, LINK_EDGE}))
    return Requirements(graph.signals(), attrs, edges)


def exact_robust_note(p: Params) -> str:
    """What an explanation says when the monitor's semantics is not the exact robust one it explains."""
    if p.semantics == "robust" and p.beta is None:
        return ""
    what = p.semantics + ("" if p.beta is None else f", beta={p.beta:g}")
    return f"explains the exact robust value (beta unset), not the {what} value"

