"""What the type checker hands on: declarations and normalised, horizon-annotated specs."""

from __future__ import annotations

from collections.abc import Mapping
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
    """

    name: str
    formula: ast.Formula
    horizon: float  # a whole number of steps, or math.inf (an interval to inf)
    past_horizon: float
    span: Span


@dataclass(frozen=True)
class CheckedProgram:
    """A checked file: its declarations, its specs and (as specs of their own) its ``let`` formulas,
    one per use with its arguments (``near(0.3)``) for a let with parameters."""

    source: Source
    program: ast.Program
    decls: Declarations
    specs: tuple[CheckedSpec, ...]
    lets: tuple[CheckedSpec, ...] = ()

    def lets_of(self, name: str | None = None) -> tuple[CheckedSpec, ...]:
        """The lets spec ``name`` uses, directly or through other lets and specs, in the order the
        checker resolved them."""
        spec = self.spec(name)
        bodies = {d.name: d.body for d in self.program.decls if isinstance(d, ast.LetDecl | ast.SpecDecl)}
        used: set[str] = set()
        todo = [bodies[spec.name]] if spec.name in bodies else []
        while todo:
            for ref in _names(todo.pop()):
                if ref in bodies and ref not in used:  # a let, or an earlier spec used by name
                    used.add(ref)
                    todo.append(bodies[ref])
        return tuple(let for let in self.lets if let.name.split("(")[0] in used)  # near(0.3): let 'near'

    def spec(self, name: str | None = None) -> CheckedSpec:
        """The spec called ``name``; with None, the only (or the last) spec of the file."""
        if not self.specs:
            raise StrelError(f"{self.source.name}: error: the file declares no spec")
        if name is None:
            return self.specs[-1]
        for s in self.specs:
            if s.name == name:
                return s
        known = ", ".join(s.name for s in self.specs)
        raise StrelError(f"{self.source.name}: error: no spec named '{name}' (the file has: {known})")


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
