"""Online monitoring: one time step in, the value it settles out, in constant memory.

>>> live = strelc.compile("examples/manet.strel").online(attributes={"role": roles})
>>> step = live.update(signals_t, adjacency_t, edges_t)   # None while t < live.delay
>>> step.t, step.values, step.team                        # the value at t - delay: (*batch, N), (*batch,)
>>> rest = live.finish()                                  # the last ``delay`` steps, as the offline monitor gives them

Every IR node becomes a stream with its own delay: a bounded future operator ``F[a, b]`` waits
``b`` steps for its window, past operators and the spatial and boolean nodes wait for their
slowest operand.  A node keeps only the samples its readers' windows still need (a bounded
buffer per node, and the inputs of the last ``delay`` steps for the spatial nodes), so memory is
constant per step.  Untimed past operators (``O[a, inf]``, ``H``, ``S``) run as exact running
accumulators; unbounded future ones cannot be known before the trace ends and are refused.
The values are those of :mod:`strelc.lower.evaluate` on the whole trace: the same kernels run on
windows of the same samples, held at the trace's ends in the same way (docs/online.md).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

from strelc.diagnostics import StrelError, TraceError, UnsupportedError
from strelc.lower import ir, kernels
from strelc.lower.definitions import offsets_definition
from strelc.lower.evaluate import Inputs, kernel_params, node_value, prepare
from strelc.lower.smooth import smax, smin
from strelc.traces import array_shape, check_structure, dtype_name

if TYPE_CHECKING:
    from strelc.lower.monitor import Monitor

Array = Any


class OnlineStep(NamedTuple):
    """The settled value of one time step: ``values`` (*batch, N) per agent, ``team`` (*batch,)."""

    t: int
    values: Array
    team: Array


@dataclass(frozen=True)
class Schedule:
    """Static facts of a graph's streams: each node's delay (steps between a sample and the value it
    settles) and how many steps behind its newest value each node must keep for its readers."""

    delay: Mapping[int, int]
    keep: Mapping[int, int]

    @property
    def root_delay(self) -> int:
        return max(self.delay.values(), default=0)


def _unbounded(hi: float) -> bool:
    return math.isinf(hi)


def _name(n: ir.Temporal | ir.Until) -> str:
    if isinstance(n, ir.Until):
        op = "S" if n.past else "U"
    else:
        op = {("max", False): "F", ("min", False): "G", ("max", True): "O", ("min", True): "H"}[(n.reduce, n.past)]
    return f"{op}[{n.lo}, {'inf' if _unbounded(n.hi) else int(n.hi)}]"


def check_online(graph: ir.Graph, beta: float | None) -> None:
    """Refuse what has no online form: unbounded future windows (their value needs the whole rest of
    the trace) and smooth untimed past ones (the offline value counts the held first sample once per
    step left in the trace, so it is not known until the trace ends)."""
    for i in graph.live():
        n = graph[i]
        if isinstance(n, ir.Temporal | ir.Until) and any(v != int(v) for v in (n.lo, n.hi) if not _unbounded(v)):
            raise UnsupportedError(f"error: interval [{n.lo:g}, {n.hi:g}] is in time units; the online monitor "
                                   "reads intervals in steps (monitor a trace with times offline)")
        if isinstance(n, ir.Temporal | ir.Until) and _unbounded(n.hi):
            if not n.past:
                raise UnsupportedError(f"error: {_name(n)} cannot be monitored online: its value at t needs the "
                                       "whole rest of the trace; bound the window, or use the offline monitor")
            if beta is not None:
                raise UnsupportedError(f"error: {_name(n)} with smooth max/min (beta = {beta}) cannot be monitored "
                                       "online: its offline value depends on the trace's length; use exact "
                                       "max/min (beta=None) or a bounded window")


def _reads(n: ir.Node) -> int:
    """The earliest step a node reads relative to the step it settles (0: the same step)."""
    if isinstance(n, ir.Temporal | ir.Until):
        if not n.past:
            return int(n.lo) if isinstance(n, ir.Temporal) else 0
        return -int(n.lo) if _unbounded(n.hi) else -int(n.hi)
    return 0


def schedule(graph: ir.Graph) -> Schedule:
    """Delays and buffer lengths of every live node (:class:`Schedule`)."""
    delay: dict[int, int] = {}
    keep: dict[int, int] = {}
    live = graph.live()
    for i in live:
        n = graph[i]
        d = max((delay[a] for a in ir.operands(n)), default=0)
        if isinstance(n, ir.Temporal | ir.Until) and not n.past:
            d += int(n.hi)
        delay[i] = d
        keep[i] = 0
    for i in live:
        n = graph[i]
        for a in ir.operands(n):
            keep[a] = max(keep[a], delay[i] - delay[a] - _reads(n))
    return Schedule(delay, keep)


class OnlineMonitor:
    """A compiled spec fed one time step at a time (:meth:`update`), then closed (:meth:`finish`)."""

    def __init__(self, monitor: Monitor, attributes: Mapping[str, Any] | None = None) -> None:
        self._m = monitor
        self._B = monitor._B
        self._graph = monitor.ir
        self._kp = kernel_params(monitor.params)
        self._boolean = monitor.params.semantics == "boolean"
        check_online(self._graph, self._kp.beta)
        self._plan = schedule(self._graph)
        self._spatial = self._spatial_value
        if monitor.backend == "jax":
            import jax

            self._spatial = jax.jit(self._spatial_value, static_argnums=0)
        self._attributes = dict(attributes or {})
        missing = [a for a in monitor.requirements.attributes if a not in self._attributes]
        if missing:
            raise TraceError(f"missing attribute/{missing[0]}: pass online(attributes={{'{missing[0]}': labels}})")
        self.reset()

    @property
    def delay(self) -> int:
        """Steps between a sample and the value it settles: update t returns the value at t - delay."""
        return self._plan.delay[self._graph.root]

    @property
    def buffered(self) -> int:
        """How many per-step arrays the monitor holds now (node values and inputs): bounded in t."""
        return sum(len(v) for v in self._vals.values()) + len(self._inputs)

    def reset(self) -> None:
        """Forget the trace: the next update is step 0."""
        self._t = 0
        self._n: int | None = None
        self._batch: tuple[int, ...] | None = None
        self._inputs: dict[int, Inputs] = {}
        self._vals: dict[int, dict[int, Array]] = {i: {} for i in self._graph.live()}
        self._acc: dict[int, tuple[int, Array]] = {}
        self._done = False

    def update(self, signals: Mapping[str, Array], adjacency: Array,
               edges: Mapping[str, Array] | None = None) -> OnlineStep | None:
        """Consume step t (signals (*batch, N), adjacency (*batch, N, N) bool, edges (*batch, N, N));
        returns the value at t - delay, or None while t < delay."""
        if self._done:
            raise StrelError("this online monitor is finished; call reset() to monitor a new trace")
        t = self._t
        self._inputs[t] = self._prepare(signals, adjacency, edges or {})
        self._t = t + 1
        out = self._advance(t, t)
        self._trim(t)
        return out

    def finish(self) -> list[OnlineStep]:
        """Close the trace: the values of its last ``delay`` steps (those not yet returned), the future
        windows held at the last sample as the offline monitor holds them."""
        if self._done:
            raise StrelError("this online monitor is finished; call reset() to monitor a new trace")
        self._done = True
        T = self._t
        out = []
        root_delay = self.delay
        for k in range(1, root_delay + 1):  # each stream moves on by one step per round, like update
            step = self._advance(T - 1 + k, T - 1)
            if step is not None and step.t < T:
                out.append(step)
        return out

    # ---------------------------------------------------------------------------------- internals

    def _advance(self, t: int, last: int) -> OnlineStep | None:
        """Settle every node's value at t - delay (those in [0, last]); ``last`` is the newest sample."""
        g, d = self._graph, self._plan.delay
        for i in g.live():
            s = t - d[i]
            if 0 <= s <= last and s not in self._vals[i]:
                self._vals[i][s] = self._value(i, s, last)
        s = t - d[g.root]
        if not 0 <= s <= last:
            return None
        values = self._vals[g.root][s]
        team = kernels.team(self._B, values, self._kp, -1)
        values, team = values[..., 0, :], team[..., 0]
        if self._boolean:
            return OnlineStep(s, values > 0, team > 0)
        return OnlineStep(s, values, team)

    def _trim(self, t: int) -> None:
        """Drop what no reader's window will look at again (constant memory per step)."""
        d, keep = self._plan.delay, self._plan.keep
        for i, vals in self._vals.items():
            oldest = t - d[i] - keep[i]
            for s in [s for s in vals if s < oldest]:
                del vals[s]
        oldest = t - self._plan.root_delay
        for s in [s for s in self._inputs if s < oldest]:
            del self._inputs[s]

    def _get(self, i: int, s: int, last: int) -> Array:
        """Node i at step s, held at the trace's ends (clipped into [0, last])."""
        return self._vals[i][min(max(s, 0), last)]

    def _window(self, i: int, steps: Sequence[int], last: int) -> Array:
        """Node i (a formula: never a float) at ``steps``, stacked along the time axis."""
        return self._B.concat([self._get(i, s, last) for s in steps], -2)

    def _value(self, i: int, s: int, last: int) -> Array:
        n = self._graph[i]
        B, beta = self._B, self._kp.beta
        if isinstance(n, ir.Temporal | ir.Until) and _unbounded(n.hi):
            return self._accumulate(i, n, s, last)
        if isinstance(n, ir.Temporal):
            lo, hi = offsets_definition(last + 1 if not n.past else max(last + 1, int(n.hi) + 1), int(n.lo), n.hi)
            steps = [s - k if n.past else s + k for k in range(lo, hi + 1)]
            win = self._window(n.x, steps, last)
            red = smax(B, win, -2, beta) if n.reduce == "max" else smin(B, win, -2, beta)
            return B.expand_dims(red, -2)
        if isinstance(n, ir.Until):
            lo, hi = offsets_definition(last + 1 if not n.past else max(last + 1, int(n.hi) + 1), int(n.lo), n.hi)
            steps = list(range(s - hi, s + 1)) if n.past else list(range(s, s + hi + 1))
            x1, x2 = self._window(n.x1, steps, last), self._window(n.x2, steps, last)
            out = kernels.until(B, x1, x2, lo, hi, past=n.past, beta=beta)
            return out[..., hi:, :] if n.past else out[..., :1, :]
        vals = {a: self._get(a, s, last) for a in ir.operands(n)}
        inp = self._inputs[s]
        if isinstance(n, ir.Reach | ir.Escape):
            return self._spatial(i, vals, inp.adjacency, inp.edges, inp.zero)
        return node_value(n, vals, B, self._kp, self._boolean, inp)

    def _spatial_value(self, i: int, vals: dict[int, Array], adjacency: Array, edges: Mapping[str, Array],
                       zero: Array) -> Array:
        """A reach or escape node at one step (jitted on jax, whose eager loops re-trace every call)."""
        return node_value(self._graph[i], vals, self._B, self._kp, self._boolean,
                          Inputs({}, {}, adjacency, edges, zero))

    def _accumulate(self, i: int, n: ir.Temporal | ir.Until, s: int, last: int) -> Array:
        """Untimed past operators, exact: running max/min (O, H), and the since recursion
        S0(u) = max(x2(u), min(x1(u), S0(u-1))), S0(0) = x2(0), with
        x1 S[a, inf] x2 (s) = min(x1 over (s-a, s], S0(s-a)), held at step 0 before s = a."""
        B = self._B
        u = max(s - n.lo, 0)
        if i not in self._acc:
            self._acc[i] = (0, self._get(n.x if isinstance(n, ir.Temporal) else n.x2, 0, last))
        v, acc = self._acc[i]
        while v < u:
            v += 1
            if isinstance(n, ir.Temporal):
                x = self._get(n.x, v, last)
                acc = B.maximum(acc, x) if n.reduce == "max" else B.minimum(acc, x)
            else:
                acc = B.maximum(self._get(n.x2, v, last), B.minimum(self._get(n.x1, v, last), acc))
        self._acc[i] = (v, acc)
        if isinstance(n, ir.Temporal) or n.lo == 0:
            return acc
        prefix = self._window(n.x1, list(range(s - int(n.lo) + 1, s + 1)), last)
        return B.minimum(B.expand_dims(B.min(prefix, -2), -2), acc)

    def _prepare(self, signals: Mapping[str, Array], adjacency: Array, edges: Mapping[str, Array]) -> Inputs:
        """One step's arrays checked (names, shapes (*batch, N[, N]), dtypes, the same N and batch as
        the steps before) and prepared as a trace of one step."""
        B, req, g = self._B, self._m.requirements, self._graph
        n = check_sample(signals, adjacency, edges, req.signals, req.edges, self._n)
        sig = {k: B.expand_dims(signals[k], -2) for k in req.signals}
        edg = {k: B.expand_dims(edges[k], -3) for k in req.edges}
        adj = B.expand_dims(adjacency, -3)
        shape = check_structure(B, sig, self._attributes, adj, edg, req.signals, req.attributes, req.edges)
        if self._batch is not None and shape[:-3] != self._batch:
            raise TraceError(f"step {self._t} has batch dimensions {shape[:-3]}, the steps before {self._batch}")
        self._n, self._batch = n, shape[:-3]
        return prepare(B, shape, g.signals(), g.edge_functions(), g.attributes(), sig, self._attributes, adj, edg)


def check_sample(signals: Mapping[str, Array], adjacency: Array, edges: Mapping[str, Array],
                 need_signals: Sequence[str], need_edges: Sequence[str], n: int | None) -> int:
    """The team size of one step's arrays; errors name the array and the shape it should have."""

    def want(*tail: int | str) -> str:
        return "(*batch, " + ", ".join(str(x) for x in tail) + ")"

    a = array_shape(adjacency)
    if len(a) < 2 or a[-1] != a[-2] or (n is not None and a[-1] != n):
        size = "N" if n is None else n
        raise TraceError(f"adjacency has shape {a}, expected {want(size, size)} bool")
    if dtype_name(adjacency) != "bool":
        raise TraceError(f"adjacency has dtype {dtype_name(adjacency)}, expected bool")
    n = a[-1]
    for kind, names, arrays, tail in (("signal", need_signals, signals, (n,)), ("edge", need_edges, edges, (n, n))):
        for name in names:
            if name not in arrays:
                raise TraceError(f"missing {kind}/{name} (expected shape {want(*tail)})")
            s = array_shape(arrays[name])
            if len(s) < len(tail) or s[len(s) - len(tail):] != tail:
                raise TraceError(f"{kind}/{name} has shape {s}, expected {want(*tail)}")
    return n


def samples(trace: Any) -> list[tuple[dict[str, Array], Array, dict[str, Array]]]:
    """A recorded :class:`strelc.traces.Trace` as the per-step arguments of :meth:`OnlineMonitor.update`."""
    T = array_shape(trace.adjacency)[-3]
    return [({k: v[..., t, :] for k, v in trace.signals.items()}, trace.adjacency[..., t, :, :],
             {k: v[..., t, :, :] for k, v in trace.edges.items()}) for t in range(T)]
