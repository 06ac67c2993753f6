"""The STREL abstract syntax tree: frozen dataclasses with structural equality.

Every node carries a ``span`` that is excluded from equality and hashing, so that a
parse -> print -> parse round trip compares equal.  Nodes are grouped in three families:

* terms (:data:`Term`): real-valued arithmetic over signals and constants;
* formulas (:data:`Formula`): boolean / temporal / spatial STREL formulas;
* declarations (:data:`Decl`) and the whole :class:`Program`.

A *checked* formula (what :func:`strelc.check` hands to the lowering) is normalised:
it contains no :class:`Ref` (``let`` bodies are inlined, with their arguments, and so are earlier
specs used by name), no :class:`Name` that refers to a ``const`` (constants are folded into
:class:`Num`), no ``pow(a, b)`` (it is ``a ^ b``), every :class:`AttrTest` has its
``attribute`` filled in, every :class:`DistBound` bound is a :class:`Num`, and every
:class:`Compare` is one of ``< <= > >=`` (``a == b`` becomes ``a >= b & a <= b``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, TypeAlias

from strelc.source import Span

NOSPAN = Span(0, 0, 0, 0)


# --------------------------------------------------------------------------- terms

ArithOp = Literal["+", "-", "*", "/", "^"]
FuncName = Literal["abs", "sqrt", "min", "max", "exp", "log", "pow", "sin", "cos"]


@dataclass(frozen=True, slots=True)
class Num:
    """A real literal."""

    value: float
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Name:
    """A reference to a signal or a constant inside an arithmetic term."""

    name: str
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Neg:
    """Unary minus."""

    operand: Term
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class BinOp:
    """``left op right`` with op in ``+ - * / ^``."""

    op: ArithOp
    left: Term
    right: Term
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Call:
    """``abs(t)``, ``sqrt(t)``, ``exp(t)``, ``log(t)``, ``sin(t)``, ``cos(t)``, ``pow(a, b)`` (checked:
    ``a ^ b``), ``min(t1, ..., tn)``, ``max(t1, ..., tn)``."""

    func: FuncName
    args: tuple[Term, ...]
    span: Span = field(default=NOSPAN, compare=False, repr=False)


Term: TypeAlias = Num | Name | Neg | BinOp | Call

# ------------------------------------------------------------------------ formulas

#: ``==`` / ``!=`` between terms are parsed as written and normalised by the checker into
#: ``a >= b & a <= b`` (robustness -|a - b| with exact min) and its negation (|a - b|).
CompareOp = Literal["<", "<=", ">", ">=", "==", "!="]


@dataclass(frozen=True, slots=True)
class BoolConst:
    """``true`` / ``false``."""

    value: bool
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class AttrTest:
    """``role == router``; a bare label ``router`` parses with ``attribute=None``."""

    attribute: str | None
    label: str
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Compare:
    """``left op right`` between real terms; robustness ``g - r`` or ``r - g`` (``==``: -|g - r|)."""

    op: CompareOp
    left: Term
    right: Term
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Ref:
    """A use of a ``let`` (only in unchecked ASTs): ``near``, or ``near(0.3)`` with arguments."""

    name: str
    args: tuple[Term, ...] = ()
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Not:
    operand: Formula
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class And:
    left: Formula
    right: Formula
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Or:
    left: Formula
    right: Formula
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Implies:
    left: Formula
    right: Formula
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Iff:
    left: Formula
    right: Formula
    span: Span = field(default=NOSPAN, compare=False, repr=False)


#: An interval end as written: a number (whole: steps; any: time units, for a trace with sampling
#: times), a constant's name, or ``inf`` (math.inf once checked; the parser keeps the name ``"inf"``).
Step: TypeAlias = int | float | str


@dataclass(frozen=True, slots=True)
class Interval:
    """A time interval ``[lo, hi]`` with ``0 <= lo <= hi``: steps, or the units of a trace's times.

    Checked intervals hold ints where whole (floats where not: time units only), and ``hi`` may be
    ``math.inf`` (to the end of the trace);
    before checking an end may be a name (a constant, or ``inf``).
    """

    lo: Step
    hi: Step
    span: Span = field(default=NOSPAN, compare=False, repr=False)


TemporalOp = Literal["F", "G", "O", "H"]  # eventually, always, once, historically
BinaryTemporalOp = Literal["U", "S"]  # until, since


@dataclass(frozen=True, slots=True)
class Temporal:
    """Unary temporal operator: ``F``/``G`` look into the future, ``O``/``H`` into the past."""

    op: TemporalOp
    interval: Interval
    operand: Formula
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class TemporalBinary:
    """``left U[a,b] right`` (future) or ``left S[a,b] right`` (past)."""

    op: BinaryTemporalOp
    interval: Interval
    left: Formula
    right: Formula
    span: Span = field(default=NOSPAN, compare=False, repr=False)


BoundOp = Literal["<=", "<", ">", ">=", "in"]


@dataclass(frozen=True, slots=True)
class DistBound:
    """A distance constraint ``f op d`` or ``f in [lo, hi]``.

    ``function`` is ``hops`` or a declared edge attribute.  For ``op == "in"`` both
    ``lo`` and ``hi`` are set; otherwise only ``hi`` holds the bound ``d`` and ``lo`` is
    None.  Bounds are terms (a literal or a constant name); checking folds them to Num.
    """

    function: str
    op: BoundOp
    hi: Term
    lo: Term | None = None
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Reach:
    """``left reach[bound] right``."""

    bound: DistBound
    left: Formula
    right: Formula
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Escape:
    """``escape[bound] operand``."""

    bound: DistBound
    operand: Formula
    span: Span = field(default=NOSPAN, compare=False, repr=False)


SpatialOp = Literal["somewhere", "everywhere"]


@dataclass(frozen=True, slots=True)
class Spatial:
    """``somewhere[bound] phi`` / ``everywhere[bound] phi`` (derived from reach)."""

    op: SpatialOp
    bound: DistBound
    operand: Formula
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Surround:
    """``left surround[bound] right``, the paper's definition (with its extra reach term)."""

    bound: DistBound
    left: Formula
    right: Formula
    span: Span = field(default=NOSPAN, compare=False, repr=False)


Formula: TypeAlias = (
    BoolConst
    | AttrTest
    | Compare
    | Ref
    | Not
    | And
    | Or
    | Implies
    | Iff
    | Temporal
    | TemporalBinary
    | Reach
    | Escape
    | Spatial
    | Surround
)

# -------------------------------------------------------------------- declarations


@dataclass(frozen=True, slots=True)
class SignalDecl:
    """``signal x, y;`` — per-agent real signals."""

    names: tuple[str, ...]
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class AttributeDecl:
    """``attribute role: {coordinator, router, endDevice};`` — an enumerated agent attribute."""

    name: str
    labels: tuple[str, ...]
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class EdgeDecl:
    """``edge dist;`` — real edge attributes usable as distance functions."""

    names: tuple[str, ...]
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class ConstDecl:
    """``const r = 0.4;`` — a named real constant (its value is a constant term)."""

    name: str
    value: Term
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class LetDecl:
    """``let name = formula;`` or, with parameters, ``let near(d) = nearest < d;``.

    A parameter stands for a constant: it may appear wherever a constant may (terms, interval
    ends, distance bounds); each use ``near(0.3)`` is the body with the arguments' values.
    """

    name: str
    body: Formula
    params: tuple[str, ...] = ()
    span: Span = field(default=NOSPAN, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class SpecDecl:
    """``spec name = formula;`` or, with parameters, ``spec phi(lo, d) = G[lo, 5] (x < d);``.

    A spec's parameter stands for a constant, as a let's does, but its value is given when the spec
    is compiled or monitored (or, for a threshold, as an array argument of the compiled monitor).
    """

    name: str
    body: Formula
    params: tuple[str, ...] = ()
    span: Span = field(default=NOSPAN, compare=False, repr=False)


Decl: TypeAlias = SignalDecl | AttributeDecl | EdgeDecl | ConstDecl | LetDecl | SpecDecl


@dataclass(frozen=True, slots=True)
class Program:
    """A whole ``.strel`` file: declarations in source order."""

    decls: tuple[Decl, ...]
    span: Span = field(default=NOSPAN, compare=False, repr=False)
