"""Run an IR graph on a backend ``B``: one kernel call per live node, no Python loop over data.

Each node is one expression of :func:`node_call` (a function of :data:`FUNCTIONS` or an operator,
its operands); the interpreter (:func:`run`) evaluates it and :mod:`strelc.codegen` writes it out as
one line of straight-line code, so both make the same calls and give bit-identical results.
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from strelc.diagnostics import TraceError
from strelc.lower import ir, kernels
from strelc.lower.config import LINK_EDGE, Params
from strelc.lower.definitions import default_empty
from strelc.lower.layout import to_agents

Array = Any


@dataclass(frozen=True)
class Inputs:
    """The arrays a graph reads, already broadcast to one (*batch, T, N[, N]) shape.

    ``signs[(attribute, label)]`` is a float (N,)-array of +-1 (+1 where the agent has the
    label), in the backend's array type; ``zero`` is a (*batch, T, N) array of zeros that
    fixes dtype, device and shape of every formula value.
    """

    signals: Mapping[str, Array]
    signs: Mapping[tuple[str, str], Array]
    adjacency: Array
    edges: Mapping[str, Array]
    zero: Array
    agents_first: bool = False  # the layout of strelc.lower.layout: (N, T, K) and (N, N, T, K)


def input_shape(B: Any, signals: Mapping[str, Array], adjacency: Array, edges: Mapping[str, Array],
                signal_names: Sequence[str], edge_names: Sequence[str]) -> tuple[int, ...]:
    """The broadcast edge shape (*batch, T, N, N) of the arrays a graph reads."""
    ashape = tuple(B.shape(adjacency))
    batches = [ashape[:-3]]
    batches += [tuple(B.shape(signals[n]))[:-2] for n in signal_names]
    batches += [tuple(B.shape(edges[n]))[:-3] for n in edge_names]
    return (*np.broadcast_shapes(*batches), *ashape[-3:])


def with_array_params(B: Any, signals: Mapping[str, Array], adjacency: Array, arrays: Sequence[str],
                      params: Mapping[str, Array] | None, where: str) -> Mapping[str, Array]:
    """The signals and, for each array parameter, its values broadcast to (*pbatch, T, N): a
    parameter is a signal constant over time and agents (its name cannot be a signal's)."""
    given = dict(params or {})
    if not arrays and not given:
        return signals
    for name in given:
        if name not in arrays:
            theirs = ", ".join(arrays) if arrays else "none"
            raise TraceError(f"{where}: '{name}' is not an array parameter of this monitor (its array "
                             f"parameters: {theirs}; give the others when compiling, params={{...}})")
    T, N = tuple(B.shape(adjacency))[-3], tuple(B.shape(adjacency))[-1]
    out = dict(signals)
    like = next(iter(signals.values()), None)
    for name in arrays:
        if name not in given:
            raise TraceError(f"{where}: missing the values of array parameter '{name}' "
                             f"(params={{'{name}': a number or an array of shape (*batch,)}})")
        try:
            x = B.asarray(given[name], like=like)
        except (TypeError, ValueError) as e:
            raise TraceError(f"{where}: array parameter '{name}' must be a number or an array of numbers "
                             f"({e})") from None
        pshape = tuple(B.shape(x))
        out[name] = B.broadcast_to(B.reshape(x, (*pshape, 1, 1)), (*pshape, T, N))
    return out


def prepare(B: Any, shape: tuple[int, ...], signal_names: Sequence[str], edge_names: Sequence[str],
            attribute_keys: Sequence[tuple[str, str]], signals: Mapping[str, Array], attributes: Mapping[str, Any],
            adjacency: Array, edges: Mapping[str, Array], agents_first: bool = False) -> Inputs:
    """Broadcast the arrays to ``shape`` (*batch, T, N, N) and turn label tests into +-1 arrays;
    ``agents_first``: then move them to the layout of :mod:`strelc.lower.layout` (the jax evaluator's)."""
    node_shape = shape[:-1]

    def bcast(x: Array, to: tuple[int, ...]) -> Array:  # NumPy input to a torch/jax monitor becomes the backend's
        own = B.host_arrays or not isinstance(x, np.ndarray)  # array here (else numpy ops on a mix of the two)
        return x if own and tuple(B.shape(x)) == to else B.broadcast_to(x, to)

    sig = {n: bcast(signals[n], node_shape) for n in signal_names}
    edg = {n: bcast(edges[n], shape) for n in edge_names}
    like = next(iter(sig.values()), None)
    if like is None and edg:
        like = next(iter(edg.values()))[..., 0]
    if like is None:
        like = B.asarray(np.zeros(node_shape))
    zero = B.full_like(bcast(like, node_shape), 0.0)
    signs = {k: B.asarray(s, like=zero) for k, s in host_signs(attributes, attribute_keys).items()}
    adj = bcast(adjacency, shape)
    if not agents_first:
        return Inputs(sig, signs, adj, edg, zero)
    n = shape[-1]
    return Inputs({k: to_agents(B, x, False) for k, x in sig.items()},
                  {k: B.reshape(x, (n, 1, 1)) for k, x in signs.items()}, to_agents(B, adj, True),
                  {k: to_agents(B, x, True) for k, x in edg.items()}, to_agents(B, zero, False), True)


#: IR nodes whose value can be known before a call, when every operand's is (no signals, no graph).
_HOST_KINDS = (ir.Const, ir.Truth, ir.Attr, ir.Neg, ir.NaryMax, ir.NaryMin, ir.Temporal, ir.Until,
               ir.Arith, ir.Cmp)

#: Static per-call facts: ((reach node, (rho1 per agent, rho2 per agent or None)), ...); hashable,
#: so a jit can key on it.
Hints = tuple[tuple[int, tuple[tuple[float, ...], tuple[float, ...] | None]], ...]


def hinted_reaches(graph: ir.Graph) -> tuple[tuple[int, int, int | None], ...]:
    """(reach node, its rho1 node, its rho2 node or None) for the live reaches whose rho1 reads only
    attribute labels and constants; rho2 is named when it does too (else None)."""
    host: set[int] = set()
    out = []
    for i in graph.live():
        n = graph[i]
        if isinstance(n, _HOST_KINDS) and all(a in host for a in ir.operands(n)):
            host.add(i)
        if isinstance(n, ir.Reach) and n.x1 is not None and n.x1 in host:
            out.append((i, n.x1, n.x2 if n.x2 in host else None))
    return tuple(out)


def host_closure(graph: ir.Graph, wanted: Sequence[int]) -> list[int]:
    """The nodes ``wanted`` and everything they read, in topological order."""
    need: set[int] = set()
    stack = list(wanted)
    while stack:
        i = stack.pop()
        if i not in need:
            need.add(i)
            stack.extend(ir.operands(graph[i]))
    return sorted(need)


def host_signs(attributes: Mapping[str, Any], keys: Sequence[tuple[str, str]]) -> dict[tuple[str, str], np.ndarray]:
    """The +-1 label tests as NumPy arrays (N,)."""
    return {(a, lbl): np.where(np.asarray(attributes[a]) == lbl, 1.0, -1.0) for a, lbl in keys}


def host_values(graph: ir.Graph, params: Params, attributes: Mapping[str, Any], T: int, N: int,
                wanted: Sequence[int]) -> dict[int, np.ndarray]:
    """Values (T, N) of the host-known nodes ``wanted`` (and what they read), in NumPy, float64."""
    inp = Inputs({}, host_signs(attributes, graph.attributes()), None, {}, np.zeros((T, N)))
    return run_nodes(graph, host_closure(graph, wanted), _host_backend(), params, inp, wanted)


def reach_hints(graph: ir.Graph, params: Params, attributes: Mapping[str, Any], T: int, N: int) -> Hints:
    """For each hinted reach (:func:`hinted_reaches`) whose rho1 is the same at every step: rho1 per
    agent, and rho2 per agent where it is host-known and the same at every step too."""
    triples = hinted_reaches(graph)
    if not triples:
        return ()
    return collect_hints(triples, host_values(graph, params, attributes, T, N, hint_operands(triples)))


def hint_operands(triples: Sequence[tuple[int, int, int | None]]) -> list[int]:
    """The operand nodes of the hinted reaches whose host values the hints need, each once."""
    return list(dict.fromkeys(x for _, x1, x2 in triples for x in (x1, x2) if x is not None))


def collect_hints(triples: Sequence[tuple[int, int, int | None]], vals: Mapping[int, Any]) -> Hints:
    """The hints of :func:`reach_hints` from host values (T, N) of each reach's operand nodes."""

    def steady(x: int | None) -> tuple[float, ...] | None:
        h = None if x is None else np.asarray(vals[x])  # (T, N): a formula value
        if h is None or not (np.all(h == h[:1]) and np.all(np.isfinite(h))):
            return None
        return tuple(float(v) for v in h[0])

    out = []
    for i, x1, x2 in triples:
        h1 = steady(x1)
        if h1 is not None:
            out.append((i, (h1, steady(x2))))
    return tuple(out)


def _host_backend() -> Any:
    from strelc.backends.numpy import NumpyBackend

    return NumpyBackend()


def links(params: Params) -> bool:
    """Does a reach read the link margins (counting with ``k_link``)?"""
    return params.semantics == "counting" and params.k_link is not None


@functools.lru_cache(maxsize=64)
def kernel_params(params: Params) -> Params:
    """Params the kernels see: boolean semantics runs the exact robust kernels on +-1 atoms."""
    empty = default_empty(params)
    if params.semantics == "boolean":
        return params.with_(semantics="robust", beta=None, rho_max=1.0, empty=empty)
    return params.with_(empty=empty)


#: Sampled-time windows (strelc.lower.sampled): ((temporal node, (i0, i1, early) per step), ...); hashable.
Windows = tuple[tuple[int, tuple[tuple[int, ...], tuple[int, ...], tuple[bool, ...]]], ...]


def evaluate(graph: ir.Graph, B: Any, params: Params, inputs: Inputs, hints: Hints = (),
             windows: Windows = ()) -> Array:
    """The value (*batch, T, N) of ``graph.root`` (robustness; +-1-valued for boolean); ``windows``
    (a trace with sampling times) replace the step windows of the temporal nodes they name."""
    return run_nodes(graph, graph.live(), B, params, inputs, (graph.root,), hints, windows)[graph.root]


def run_nodes(graph: ir.Graph, order: Sequence[int], B: Any, params: Params, inputs: Inputs,
              wanted: Sequence[int], hints: Hints = (), windows: Windows = ()) -> dict[int, Any]:
    """The values of the nodes ``wanted``, running the calls of :func:`node_calls` for ``order``
    (a temporal node that ``windows`` names runs :func:`sampled_call` instead)."""
    env = _env(B, kernel_params(params), inputs, hints)
    vals: dict[int, Any] = {}
    sampled = dict(windows)
    for i, call in node_calls(graph, order, params.semantics == "boolean", links(params)):
        vals[i] = run(sampled_call(graph[i], sampled[i]) if i in sampled else call, vals, env)
    return {i: vals[i] for i in wanted}


def node_value(n: ir.Node, vals: Mapping[int, Any], B: Any, kp: Params, boolean: bool, inputs: Inputs,
               h: tuple[tuple[float, ...], tuple[float, ...] | None] | None = None) -> Any:
    """One node's value from its operands' values ``vals`` (kernel parameters ``kp``, reach hint
    ``h``): the interpreter's step, for callers that run nodes one at a time (the online monitor)."""
    return run(node_call(-1, n, boolean), vals, _env(B, kp, inputs, () if h is None else ((-1, h),)))


def _env(B: Any, kp: Params, inputs: Inputs, hints: Hints) -> dict[str, Any]:
    """The names the expressions of :func:`node_call` read."""
    return {"B": B, "zero": inputs.zero, "adjacency": inputs.adjacency, "PARAMS": kp, "RHO": kp.rho_max,
            "BETA": kp.beta, "AGENTS_FIRST": inputs.agents_first, "hints": hints, "signals": inputs.signals,
            "signs": inputs.signs, "edges": inputs.edges}


def hint(hints: Hints, i: int) -> tuple[tuple[float, ...], tuple[float, ...] | None] | None:
    """The hint recorded for node ``i``, if any."""
    for j, h in hints:
        if j == i:
            return h
    return None


def _arr(x: Any, zero: Array) -> Array:
    return zero + x if isinstance(x, float) else x


# ------------------------------------------------------------------------------------------------
# one call per IR node: the table the interpreter runs and strelc.codegen writes out


@dataclass(frozen=True)
class Val:
    """The value of node ``i``."""

    i: int


@dataclass(frozen=True)
class Env:
    """A name bound for the whole evaluation: B, zero, adjacency, PARAMS (the kernel parameters),
    RHO, BETA, AGENTS_FIRST, hints."""

    name: str


@dataclass(frozen=True)
class Item:
    """``table[key]`` of an input table: signals, signs or edges."""

    table: str
    key: Any


@dataclass(frozen=True)
class Seq:
    """A list argument."""

    items: tuple[Any, ...]


@dataclass(frozen=True)
class Call:
    """``fn(*args, **kwargs)``: ``fn`` a name of :data:`FUNCTIONS`; an argument is a :class:`Val`,
    :class:`Env`, :class:`Item`, :class:`Seq`, a nested :class:`Call` or a Python constant."""

    fn: str
    args: tuple[Any, ...]
    kwargs: tuple[tuple[str, Any], ...] = ()


#: The operators (name -> (function, Python template)); the other names are functions of the module.
OPERATORS: dict[str, tuple[Callable[..., Any], str]] = {
    "add": (operator.add, "{} + {}"),
    "sub": (operator.sub, "{} - {}"),
    "mul": (operator.mul, "{} * {}"),
    "div": (operator.truediv, "{} / {}"),
    "pow": (operator.pow, "{} ** {}"),
    "neg": (operator.neg, "-{}"),
}
_ARITH_OPERATORS = {"+": "add", "-": "sub", "*": "mul", "/": "div", "neg": "neg"}


def node_call(i: int, n: ir.Node, boolean: bool, link: bool = False) -> Any:
    """The expression computing node ``i``: what :func:`run` evaluates and strelc.codegen writes;
    ``link``: a reach also reads the link margins (``Params.k_link``)."""
    zero, B = Env("zero"), Env("B")
    if isinstance(n, ir.Signal):
        return Item("signals", n.name)
    if isinstance(n, ir.Const):
        return n.value
    if isinstance(n, ir.Arith):
        args = tuple(Val(a) for a in n.args)
        if n.op in _ARITH_OPERATORS:
            return Call(_ARITH_OPERATORS[n.op], args)
        if n.op == "^":
            return Call("pow", (Call("_arr", (args[0], zero)), args[1]))
        return Call("arith", (B, n.op, Seq(args), zero))
    if isinstance(n, ir.Truth):
        return Call("add" if n.value else "sub", (zero, Env("RHO")))
    if isinstance(n, ir.Attr):
        return Call("add", (zero, Call("mul", (Env("RHO"), Item("signs", (n.name, n.label))))))
    if isinstance(n, ir.Cmp):
        left, right = Val(n.left), Val(n.right)
        if boolean:
            return Call("atom_verdict", (B, n.op, n.strict, Call("_arr", (left, zero)), right, zero))
        return Call("add", (zero, Call("sub", (left, right) if n.op == ">" else (right, left))))
    if isinstance(n, ir.Neg):
        return Call("neg", (Val(n.x),))
    if isinstance(n, ir.NaryMax | ir.NaryMin):
        fn = "smax_all" if isinstance(n, ir.NaryMax) else "smin_all"
        return Call(fn, (B, Seq(tuple(Val(a) for a in n.args)), Env("BETA")))
    if isinstance(n, ir.Temporal):
        return Call("temporal", (B, Val(n.x), n.lo, n.hi),
                    (("past", n.past), ("reduce", n.reduce), ("beta", Env("BETA"))))
    if isinstance(n, ir.Until):
        return Call("until", (B, Val(n.x1), Val(n.x2), n.lo, n.hi), (("past", n.past), ("beta", Env("BETA"))))
    if isinstance(n, ir.Reach):
        w = None if n.fn is None else Item("edges", n.fn)
        x1 = None if n.x1 is None else Val(n.x1)
        return Call("reach", (B, x1, Val(n.x2), Env("adjacency"), w, n.bound, Env("PARAMS"),
                              Call("hint", (Env("hints"), i)), Env("AGENTS_FIRST")),
                    (("margin", Item("edges", LINK_EDGE)),) if link else ())
    if isinstance(n, ir.Escape):
        w = None if n.fn is None else Item("edges", n.fn)
        return Call("escape", (B, Val(n.x), Env("adjacency"), w, n.bound, Env("PARAMS"), Env("AGENTS_FIRST")))
    raise AssertionError(f"unknown IR node {n!r}")


def sampled_call(n: ir.Node, w: tuple[tuple[int, ...], tuple[int, ...], tuple[bool, ...]]) -> Any:
    """The call of a temporal node on a trace with sampling times, its windows ``w`` = (i0, i1, early)
    per step.  The embedding's only: generated modules read intervals in steps."""
    B, beta = Env("B"), ("beta", Env("BETA"))
    if isinstance(n, ir.Temporal):
        return Call("temporal_sampled", (B, Val(n.x), *w), (("reduce", n.reduce), beta))
    assert isinstance(n, ir.Until)
    return Call("until_sampled", (B, Val(n.x1), Val(n.x2), *w), (("past", n.past), beta))


def node_calls(graph: ir.Graph, order: Sequence[int], boolean: bool, link: bool = False) -> list[tuple[int, Any]]:
    """(node, its expression) for the nodes ``order``, in that order (kept with the graph: a node
    never changes once added)."""
    key = ("node_calls", tuple(order), boolean, link)
    if key not in graph.cache:
        graph.cache[key] = [(i, node_call(i, graph[i], boolean, link)) for i in order]
    return graph.cache[key]  # type: ignore[return-value]


def run(e: Any, vals: Mapping[int, Any], env: Mapping[str, Any]) -> Any:
    """The value of an expression of :func:`node_call`."""
    if isinstance(e, Val):
        return vals[e.i]
    if isinstance(e, Env):
        return env[e.name]
    if isinstance(e, Item):
        return env[e.table][e.key]
    if isinstance(e, Seq):
        return [run(x, vals, env) for x in e.items]
    if isinstance(e, Call):
        args = [run(a, vals, env) for a in e.args]
        kwargs = {k: run(a, vals, env) for k, a in e.kwargs}
        fn = OPERATORS[e.fn][0] if e.fn in OPERATORS else FUNCTIONS[e.fn]
        return fn(*args, **kwargs)
    return e


def called(e: Any) -> set[str]:
    """The function names (not operators) an expression calls."""
    if isinstance(e, Call):
        out = {e.fn} - set(OPERATORS)
        for a in (*e.args, *(a for _, a in e.kwargs)):
            out |= called(a)
        return out
    if isinstance(e, Seq):
        return set().union(*(called(x) for x in e.items))
    return set()


def atom_verdict(B: Any, op: str, strict: bool, left: Array, right: Any, zero: Array) -> Array:
    """+1 where the comparison holds, -1 elsewhere (boolean semantics of an atom)."""
    if op == ">":
        cond = left > right if strict else left >= right
    else:
        cond = left < right if strict else left <= right
    return B.where(cond, zero + 1.0, zero - 1.0)


def arith(B: Any, op: str, args: list[Any], zero: Array) -> Array:
    """Term arithmetic; ``sqrt`` is safe: sqrt(max(x, 0)) with gradient 0 (not inf) at x <= 0."""
    if op == "+":
        return args[0] + args[1]
    if op == "-":
        return args[0] - args[1]
    if op == "*":
        return args[0] * args[1]
    if op == "/":
        return args[0] / args[1]
    if op == "^":
        return _arr(args[0], zero) ** args[1]
    if op == "neg":
        return -args[0]
    xs = [_arr(a, zero) for a in args]
    if op == "abs":
        return B.abs(xs[0])
    if op == "sqrt":
        pos = xs[0] > 0
        return B.where(pos, B.sqrt(B.where(pos, xs[0], zero + 1.0)), zero)
    # the library's own (log: nan below 0, reported by strelc.finite); each named, so that the
    # generated module's copy of the backend keeps the method (strelc.codegen.shake reads attributes)
    if op == "exp":
        return B.exp(xs[0])
    if op == "log":
        return B.log(xs[0])
    if op == "sin":
        return B.sin(xs[0])
    if op == "cos":
        return B.cos(xs[0])
    out = xs[0]
    for x in xs[1:]:
        out = B.maximum(out, x) if op == "max" else B.minimum(out, x)
    return out


#: The functions the node calls name (strelc.codegen copies exactly these, and what they reach).
FUNCTIONS: dict[str, Callable[..., Any]] = {
    "_arr": _arr, "arith": arith, "atom_verdict": atom_verdict, "hint": hint, "smax_all": kernels.smax_all,
    "smin_all": kernels.smin_all, "temporal": kernels.temporal, "until": kernels.until, "reach": kernels.reach,
    "escape": kernels.escape, "temporal_sampled": kernels.temporal_sampled, "until_sampled": kernels.until_sampled,
}
