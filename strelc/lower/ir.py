"""The lowered form: a small DAG of array operations, built once per spec.

A :class:`Graph` is a list of frozen nodes in topological order; operands are *indices*
into that list, so hashing a node is shallow and identical sub-expressions are stored
once (hash-consing): a ``let`` used twice, or ``phi1`` used four times by ``surround``,
is evaluated once.  Derived operators (implies, iff, somewhere, everywhere, surround) do
not exist here: :mod:`strelc.lower.lower` expands them into the core nodes below.

Every formula node evaluates to an array of shape (*batch, T, N); term nodes evaluate to
such an array or, for :class:`Const`, to a Python float.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Literal, TypeAlias

from strelc.lower.bound import Bound

# ------------------------------------------------------------------------- terms


@dataclass(frozen=True, slots=True)
class Signal:
    """The per-agent signal ``name``: trace.signals[name], (*batch, T, N)."""

    name: str


@dataclass(frozen=True, slots=True)
class Const:
    """A real constant inside a term."""

    value: float


ArithOp = Literal["+", "-", "*", "/", "^", "neg", "abs", "sqrt", "min", "max", "exp", "log", "sin", "cos"]


@dataclass(frozen=True, slots=True)
class Arith:
    """Arithmetic on terms; ``min``/``max`` are exact (they are arithmetic, not logic)."""

    op: ArithOp
    args: tuple[int, ...]


# ---------------------------------------------------------------------- formulas


@dataclass(frozen=True, slots=True)
class Truth:
    """``true``/``false``: +-rho_max."""

    value: bool


@dataclass(frozen=True, slots=True)
class Attr:
    """``attribute == label``: +-rho_max per agent."""

    name: str
    label: str


@dataclass(frozen=True, slots=True)
class Cmp:
    """``l > r`` -> l - r (``op='>'``), ``l < r`` -> r - l (``op='<'``); strict or not alike.

    ``strict`` only matters for the boolean verdict of an atom (``>=`` holds at equality).
    """

    op: Literal[">", "<"]
    strict: bool
    left: int
    right: int


@dataclass(frozen=True, slots=True)
class Neg:
    """Negation: -rho."""

    x: int


@dataclass(frozen=True, slots=True)
class NaryMax:
    """Disjunction: (smooth) max over the stacked operands."""

    args: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class NaryMin:
    """Conjunction: (smooth) min over the stacked operands."""

    args: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class Temporal:
    """Windowed max (F, O) or min (G, H) over t+[lo,hi] (future) or t-[lo,hi] (past)."""

    reduce: Literal["max", "min"]
    lo: float  # a whole number of steps, or a time in the trace's units (strelc.lower.sampled)
    hi: float  # the same, or math.inf (to the end of the trace)
    past: bool
    x: int


@dataclass(frozen=True, slots=True)
class Until:
    """x1 U[lo,hi] x2 (``past=False``) or x1 S[lo,hi] x2 (``past=True``)."""

    lo: float  # as Temporal's
    hi: float
    past: bool
    x1: int
    x2: int


@dataclass(frozen=True, slots=True)
class Reach:
    """x1 reach[bound] x2; ``x1=None`` is the unconstrained reach of ``somewhere``.

    ``fn`` is the edge attribute giving edge weights, or None for ``hops``.
    """

    bound: Bound
    fn: str | None
    x1: int | None
    x2: int


@dataclass(frozen=True, slots=True)
class Escape:
    """escape[bound] x with the shortest-path distance under ``fn`` (None = hops)."""

    bound: Bound
    fn: str | None
    x: int


Node: TypeAlias = (
    Signal | Const | Arith | Truth | Attr | Cmp | Neg | NaryMax | NaryMin | Temporal | Until | Reach | Escape
)

TERM_NODES = (Signal, Const, Arith)


def operands(node: Node) -> tuple[int, ...]:
    """Indices this node reads, in order."""
    if isinstance(node, Arith | NaryMax | NaryMin):
        return node.args
    if isinstance(node, Cmp):
        return (node.left, node.right)
    if isinstance(node, Neg | Temporal | Escape):
        return (node.x,)
    if isinstance(node, Until):
        return (node.x1, node.x2)
    if isinstance(node, Reach):
        return (node.x2,) if node.x1 is None else (node.x1, node.x2)
    return ()


@dataclass
class Graph:
    """A hash-consed DAG: ``add`` returns the index of an equal node if one exists.

    ``names`` and ``origins`` are for people (strelc.codegen): the ``let`` or ``const`` name of a
    node, and the spec's formula (AST) a node was lowered from, first one wins."""

    nodes: list[Node] = field(default_factory=list)
    _index: dict[Node, int] = field(default_factory=dict, repr=False)
    root: int = -1
    names: dict[int, str] = field(default_factory=dict, repr=False, compare=False)
    origins: dict[int, object] = field(default_factory=dict, repr=False, compare=False)
    cache: dict[object, object] = field(default_factory=dict, repr=False, compare=False)  # per-graph derived data

    def add(self, node: Node) -> int:
        found = self._index.get(node)
        if found is not None:
            return found
        self.nodes.append(node)
        self._index[node] = len(self.nodes) - 1
        return len(self.nodes) - 1

    def __getitem__(self, i: int) -> Node:
        return self.nodes[i]

    def __len__(self) -> int:
        return len(self.nodes)

    def __iter__(self) -> Iterator[Node]:
        return iter(self.nodes)

    def signals(self) -> tuple[str, ...]:
        return tuple(sorted({n.name for n in self.nodes if isinstance(n, Signal)}))

    def edge_functions(self) -> tuple[str, ...]:
        return tuple(sorted({n.fn for n in self.nodes if isinstance(n, Reach | Escape) and n.fn is not None}))

    def attributes(self) -> tuple[tuple[str, str], ...]:
        return tuple(sorted({(n.name, n.label) for n in self.nodes if isinstance(n, Attr)}))

    def live(self) -> list[int]:
        """Indices reachable from the root, in topological order (dead nodes dropped)."""
        seen: set[int] = set()
        stack = [self.root]
        while stack:
            i = stack.pop()
            if i in seen:
                continue
            seen.add(i)
            stack.extend(operands(self.nodes[i]))
        return sorted(seen)

    def pretty(self) -> str:
        """One line per live node: ``%3 = NaryMin(%1, %2)``; for humans and docstrings."""
        lines = []
        for i in self.live():
            lines.append(f"%{i} = {self.nodes[i]!r}")
        return "\n".join(lines)
