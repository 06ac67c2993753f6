"""Hypothesis strategies for random STREL ASTs (shared by the front-end, lowering and backend tests).

* :func:`formulas` draws *checked-style* formulas (what :func:`strelc.check` returns): no
  :class:`ast.Ref`, every :class:`ast.AttrTest` with its attribute, comparisons between
  signal terms and non-negative :class:`ast.Num`, distance bounds as Num with an operator the
  spatial operator accepts.  With ``checked=False`` they also contain bare labels and
  references to ``lets`` (what the parser returns).
* :func:`terms` draws arithmetic terms; :func:`programs` whole programs whose declarations
  match the formulas, so that ``check(program)`` succeeds (with ``parametric``, its spec may
  have parameters, ``spec phi(k0, k1) = ...``, which check once bound to :data:`PARAM_VALUE`).

Numbers are multiples of 1/4 in [0, 4], so they print exactly and re-parse to equal values.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import lru_cache

from hypothesis import strategies as st

from strelc.checker.resolve import BOUND_OPS, WALK_OPS  # the strategies draw exactly what the checker accepts
from strelc.syntax import ast

DEFAULT_SIGNALS: tuple[str, ...] = ("x", "y")
DEFAULT_ATTRIBUTES: Mapping[str, tuple[str, ...]] = {"role": ("coordinator", "router", "endDevice")}
DEFAULT_EDGES: tuple[str, ...] = ("dist",)
#: The value a parametric program's spec parameters are bound to: a whole number, so it is a valid
#: interval end in steps, hop count, distance bound and threshold wherever the strategies put it.
PARAM_VALUE = 2



def numbers(max_value: float = 4.0) -> st.SearchStrategy[ast.Num]:
    """Non-negative literals k/4 (exact in binary, so printing and parsing keep them equal)."""
    return st.integers(0, int(max_value * 4)).map(lambda k: ast.Num(k / 4))


def terms(
    signals: Sequence[str] = DEFAULT_SIGNALS, arithmetic: bool = True, max_leaves: int = 6
) -> st.SearchStrategy[ast.Term]:
    """Real terms over ``signals`` and literals; with ``arithmetic`` also + - * / ^, unary -, calls."""
    leaves: st.SearchStrategy[ast.Term] = numbers()
    if signals:
        leaves = leaves | st.sampled_from([ast.Name(s) for s in signals])
    if not arithmetic:
        return leaves

    def extend(inner: st.SearchStrategy[ast.Term]) -> st.SearchStrategy[ast.Term]:
        return st.one_of(
            inner.map(ast.Neg),
            st.builds(ast.BinOp, st.sampled_from(["+", "-", "*", "/", "^"]), inner, inner),
            st.builds(lambda f, a: ast.Call(f, (a,)), st.sampled_from(["abs", "sqrt", "exp", "log", "sin", "cos"]),
                      inner),
            st.builds(lambda a, b: ast.Call("pow", (a, b)), inner, inner),
            st.builds(lambda f, a: ast.Call(f, tuple(a)), st.sampled_from(["min", "max"]),
                      st.lists(inner, min_size=2, max_size=3)),
        )

    return st.recursive(leaves, extend, max_leaves=max_leaves)


def intervals(max_step: int = 4, unbounded: bool = False) -> st.SearchStrategy[ast.Interval]:
    """``[a, b]`` with whole steps; with ``unbounded`` also ``[a, inf]`` and the untimed ``[0, inf]``
    as the parser writes them (the end ``"inf"``)."""
    bounded = st.tuples(st.integers(0, max_step), st.integers(0, max_step)).map(
        lambda ab: ast.Interval(min(ab), max(ab))
    )
    if not unbounded:
        return bounded
    return bounded | st.integers(0, max_step).map(lambda a: ast.Interval(a, "inf")) | st.just(ast.Interval(0, "inf"))


def param_intervals(params: Sequence[str]) -> st.SearchStrategy[ast.Interval]:
    """``[a, k]`` and ``[k, b]`` with a parameter end, non-empty once it is :data:`PARAM_VALUE`."""
    names = st.sampled_from(list(params))
    return (st.builds(ast.Interval, st.integers(0, PARAM_VALUE), names)
            | st.builds(ast.Interval, names, st.integers(PARAM_VALUE, 2 * PARAM_VALUE)))


def bounds(op: str, edges: Sequence[str] = DEFAULT_EDGES,
           params: Sequence[str] = ()) -> st.SearchStrategy[ast.DistBound]:
    """A distance bound ``spatial operator op`` accepts, over hops or one of ``edges`` (with
    ``params``, also ``f op k`` for a parameter ``k``)."""
    functions = st.sampled_from(["hops", *edges])

    def make(fn: str, bop: str, a: ast.Num, b: ast.Num) -> ast.DistBound:
        if bop == "in":
            lo, hi = sorted([a, b], key=lambda n: n.value)
            if op in WALK_OPS and fn != "hops":  # a lower bound > 0 needs hop lengths there
                lo = ast.Num(0.0)
            return ast.DistBound(fn, "in", hi, lo)
        return ast.DistBound(fn, bop, b)  # type: ignore[arg-type]

    made = st.builds(make, functions, st.sampled_from(BOUND_OPS[op]), numbers(), numbers())
    if not params:
        return made
    ops = [o for o in BOUND_OPS[op] if o != "in"]
    return made | st.builds(ast.DistBound, functions, st.sampled_from(ops),
                            st.sampled_from([ast.Name(k) for k in params]))


def formulas(
    signals: Sequence[str] = DEFAULT_SIGNALS,
    attributes: Mapping[str, Sequence[str]] = DEFAULT_ATTRIBUTES,
    edges: Sequence[str] = DEFAULT_EDGES,
    max_leaves: int = 8,
    *,
    arithmetic: bool = False,
    temporal: bool = True,
    past: bool = True,
    spatial: bool = True,
    max_step: int = 4,
    checked: bool = True,
    lets: Sequence[str] = (),
    params: Sequence[str] = (),
) -> st.SearchStrategy[ast.Formula]:
    """Random formulas; see the module docstring for what ``checked`` means.

    ``arithmetic=False`` keeps comparisons to ``signal op number``; turn families of operators
    off with ``temporal``, ``past`` and ``spatial``.  ``params``: a spec's parameters, which
    then also stand as thresholds, interval ends and distance bounds (as the parser writes them).
    """
    atoms: list[st.SearchStrategy[ast.Formula]] = [st.builds(ast.BoolConst, st.booleans())]
    if signals:
        left = terms(signals, arithmetic) if arithmetic else st.sampled_from([ast.Name(s) for s in signals])
        right = terms((*signals, *params), arithmetic) if arithmetic else numbers()
        if params and not arithmetic:
            right = right | st.sampled_from([ast.Name(k) for k in params])
        atoms.append(st.builds(ast.Compare, st.sampled_from(["<", "<=", ">", ">="]), left, right))
    tests = [(a, lab) for a, labs in attributes.items() for lab in labs]
    if tests:
        atoms.append(st.sampled_from([ast.AttrTest(a, lab) for a, lab in tests]))
        if not checked:
            atoms.append(st.sampled_from([ast.AttrTest(None, lab) for _, lab in tests]))
    if not checked and lets:
        atoms.append(st.sampled_from([ast.Ref(n) for n in lets]))
    leaves = st.one_of(atoms)

    def extend(inner: st.SearchStrategy[ast.Formula]) -> st.SearchStrategy[ast.Formula]:
        options = [
            inner.map(ast.Not),
            st.builds(ast.And, inner, inner),
            st.builds(ast.Or, inner, inner),
            st.builds(ast.Implies, inner, inner),
            st.builds(ast.Iff, inner, inner),
        ]
        ops = (["F", "G"] if temporal else []) + (["O", "H"] if past else [])
        spans = intervals(max_step, not checked) | param_intervals(params) if params else \
            intervals(max_step, not checked)
        if ops:
            options.append(st.builds(ast.Temporal, st.sampled_from(ops), spans, inner))
        bops = (["U"] if temporal else []) + (["S"] if past else [])
        if bops:
            options.append(st.builds(ast.TemporalBinary, st.sampled_from(bops), spans, inner, inner))
        if spatial:
            options += [
                st.builds(ast.Reach, bounds("reach", edges, params), inner, inner),
                st.builds(ast.Surround, bounds("surround", edges, params), inner, inner),
                st.builds(ast.Escape, bounds("escape", edges, params), inner),
                st.builds(ast.Spatial, st.just("somewhere"), bounds("somewhere", edges, params), inner),
                st.builds(ast.Spatial, st.just("everywhere"), bounds("everywhere", edges, params), inner),
            ]
        return st.one_of(options)

    return st.recursive(leaves, extend, max_leaves=max_leaves)


def declarations(
    signals: Sequence[str] = DEFAULT_SIGNALS,
    attributes: Mapping[str, Sequence[str]] = DEFAULT_ATTRIBUTES,
    edges: Sequence[str] = DEFAULT_EDGES,
) -> tuple[ast.Decl, ...]:
    """The declarations that make formulas over these names check."""
    decls: list[ast.Decl] = [ast.AttributeDecl(a, tuple(labs)) for a, labs in attributes.items()]
    if signals:
        decls.append(ast.SignalDecl(tuple(signals)))
    if edges:
        decls.append(ast.EdgeDecl(tuple(edges)))
    return tuple(decls)


@lru_cache(maxsize=64)
def _program_formulas(checked: bool, arithmetic: bool, max_leaves: int, lets: tuple[str, ...],
                      params: tuple[str, ...] = ()) -> st.SearchStrategy:
    """Building a recursive strategy is slow, so :func:`programs` reuses one per argument set."""
    return formulas(DEFAULT_SIGNALS, DEFAULT_ATTRIBUTES, DEFAULT_EDGES, max_leaves, arithmetic=arithmetic,
                    checked=checked, lets=lets, params=params)


@st.composite
def programs(draw: st.DrawFn, checked: bool = False, max_leaves: int = 6, arithmetic: bool = False,
             parametric: bool = False) -> ast.Program:
    """A program: declarations, a constant, up to two lets, and a spec (names may refer to lets).

    With ``arithmetic=False`` every program passes :func:`strelc.check`; with it, terms may
    divide by zero, which only the parser tolerates.  With ``parametric``, the spec has up to two
    parameters ``k0, k1`` (:func:`formulas`' ``params``).
    """
    n_lets = draw(st.integers(0, 2))
    lets = tuple(f"q{i}" for i in range(n_lets))
    decls = list(declarations(DEFAULT_SIGNALS, DEFAULT_ATTRIBUTES, DEFAULT_EDGES))
    decls.append(ast.ConstDecl("c", draw(_const_terms(arithmetic))))
    for i, name in enumerate(lets):
        # a let may refer to the lets before it only, so the program has no cycle
        decls.append(ast.LetDecl(name, draw(_program_formulas(checked, arithmetic, max_leaves, lets[:i]))))
    params = tuple(f"k{i}" for i in range(draw(st.integers(0, 2)))) if parametric else ()
    decls.append(ast.SpecDecl("phi", draw(_program_formulas(checked, arithmetic, max_leaves, lets, params)), params))
    return ast.Program(tuple(decls))


@lru_cache(maxsize=2)
def _const_terms(arithmetic: bool) -> st.SearchStrategy[ast.Term]:
    return terms((), arithmetic=arithmetic, max_leaves=3)
