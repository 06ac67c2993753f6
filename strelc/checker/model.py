"""What the type checker hands on: declarations and normalised, horizon-annotated specs."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from strelc.diagnostics import StrelError
from strelc.source import Source, Span
from strelc.syntax import ast


@dataclass(frozen=True)
class Declarations:
    """The names a program declares (built-in edge function ``hops`` is not listed)."""

    signals: tuple[str, ...]
    attributes: Mapping[str, tuple[str, ...]]  # attribute name -> its labels
    edges: tuple[str, ...]
    constants: Mapping[str, float]


@dataclass(frozen=True)
class CheckedSpec:
    """One ``spec``: its normalised formula (see :mod:`strelc.syntax.ast`) and horizons.

    ``horizon`` is hrz(phi), the number of future steps beyond t needed to evaluate phi
    at t; ``past_horizon`` is the number of past steps before t it reads.

    A spec with parameters is listed by the checker unbound: ``params`` names them, its formula
    is only its own check's (not for evaluation) and its horizons are NaN.  ``CheckedProgram.spec``
    binds it (``args``: the values given; ``arrays``: the parameters left as array arguments of
    the monitor, which stay :class:`ast.Name` terms in the formula).
    """

    name: str
    formula: ast.Formula
    horizon: float  # a whole number of steps, or math.inf (an interval to inf)
    past_horizon: float
    span: Span
    params: tuple[str, ...] = ()
    args: tuple[tuple[str, float], ...] = ()
    arrays: tuple[str, ...] = ()

    @property
    def unbound(self) -> bool:
        """A parametric spec whose values are not given yet (its formula cannot be evaluated)."""
        return bool(self.params) and not self.args and not self.arrays

    @property
    def shown(self) -> str:
        """``phi``, ``phi(LB, UB)`` unbound, ``phi(LB=0, UB=2)`` bound (``th`` an array: ``th=[]``)."""
        if not self.params:
            return self.name
        if self.unbound:
            return f"{self.name}({', '.join(self.params)})"
        from strelc.syntax.printer import format_number

        vals = dict(self.args)
        return f"{self.name}(" + ", ".join(f"{p}={format_number(vals[p])}" if p in vals else f"{p}=[]"
                                           for p in self.params) + ")"


@dataclass(frozen=True)
class CheckedProgram:
    """A checked file: its declarations, its specs and (as specs of their own) its ``let`` formulas,
    one per use with its arguments (``near(0.3)``) for a let with parameters."""

    source: Source
    program: ast.Program
    decls: Declarations
    specs: tuple[CheckedSpec, ...]
    lets: tuple[CheckedSpec, ...] = ()

    def lets_of(self, name: str | None = None, lets: Sequence[CheckedSpec] | None = None) -> tuple[CheckedSpec, ...]:
        """The lets spec ``name`` uses, directly or through other lets and specs, in the order the
        checker resolved them; ``lets``: the let uses to pick from (default: the program's; a bound
        parametric spec's, :func:`strelc.checker.params.bound_lets`)."""
        spec = self.find_spec(name)
        bodies = {d.name: d.body for d in self.program.decls if isinstance(d, ast.LetDecl | ast.SpecDecl)}
        used: set[str] = set()
        todo = [bodies[spec.name]] if spec.name in bodies else []
        while todo:
            for ref in _names(todo.pop()):
                if ref in bodies and ref not in used:  # a let, or an earlier spec used by name
                    used.add(ref)
                    todo.append(bodies[ref])
        return tuple(let for let in (self.lets if lets is None else lets)
                     if let.name.split("(")[0] in used)  # near(0.3): let 'near'

    def spec(self, name: str | None = None, params: Mapping[str, object] | None = None,
             arrays: Sequence[str] = ()) -> CheckedSpec:
        """The spec called ``name``; with None, the only (or the last) spec of the file.  A spec with
        parameters is bound to ``params`` (name -> number), ``arrays`` naming the threshold parameters
        left as array arguments of the monitor (:func:`strelc.checker.params.bind`)."""
        found = self.find_spec(name)
        if found.params or params or arrays:
            from strelc.checker.params import bind

            return bind(self, found, params or {}, arrays)
        return found


    def find_spec(self, name: str | None) -> CheckedSpec:
        """The spec called ``name`` as checked (a parametric one unbound); None: the last."""
        if not self.specs:
            raise StrelError(f"{self.source.name}: error: the file declares no spec")
        found = self.specs[-1] if name is None else next((s for s in self.specs if s.name == name), None)
        if found is None:
            known = ", ".join(s.name for s in self.specs)
            raise StrelError(f"{self.source.name}: error: no spec named '{name}' (the file has: {known})")
        return found


def _names(f: object) -> set[str]:
    """Every bare name a parsed formula mentions (``let`` references and labels)."""
    out: set[str] = set()
    stack = [f]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Ref):
            out.add(node.name)
        elif isinstance(node, ast.AttrTest) and node.attribute is None:
            out.add(node.label)
        for name in getattr(node, "__dataclass_fields__", {}):
            child = getattr(node, name)
            if hasattr(child, "__dataclass_fields__"):
                stack.append(child)
    return out
