"""Fold the branches a generated module can never take: its semantics parameters are fixed.

Every kernel receives the one parameter object of the module (``PARAMS``; the kernels never
derive another), so ``params.semantics`` or ``p.params.route_count`` is a constant there.  This
pass replaces such reads by their values, folds comparisons, ``not``, ``and``/``or`` prefixes,
conditional expressions and ``if`` statements with a constant test, drops statements after a
``return``, and replaces calls of functions that became ``return <constant>`` by that constant,
until nothing changes.  A function that changed is written back with :func:`ast.unparse`.
"""

from __future__ import annotations

import ast
import copy
import operator
from collections.abc import Callable, Iterable, Mapping
from typing import Any

_COMPARE: dict[type[ast.cmpop], Callable[[Any, Any], bool]] = {
    ast.Eq: operator.eq, ast.NotEq: operator.ne, ast.Is: operator.is_, ast.IsNot: operator.is_not,
    ast.In: lambda a, b: a in b, ast.NotIn: lambda a, b: a not in b,
    ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
}
_NO_VALUE = object()


def constant(node: ast.AST) -> Any:
    """The value of a constant expression (a literal or a tuple of literals), else ``_NO_VALUE``."""
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.Tuple):
        vals = [constant(e) for e in node.elts]
        return _NO_VALUE if any(v is _NO_VALUE for v in vals) else tuple(vals)
    return _NO_VALUE


def _boolean(node: ast.AST) -> bool:
    """Is its value a bool whenever it is evaluated (a comparison, a ``not``, an and/or of those)?  A
    plain name counts too: the kernels' flags (``want_lengths``, ``track``) are bools."""
    if isinstance(node, ast.BoolOp):
        return all(_boolean(v) for v in node.values)
    return isinstance(node, ast.Compare | ast.Name) or (isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not))


def _pure(node: ast.AST) -> bool:
    """Reading it has no effect (names, attributes, constants, subscripts of those)."""
    return all(isinstance(n, ast.Name | ast.Attribute | ast.Constant | ast.Load | ast.Tuple | ast.Subscript)
               for n in ast.walk(node))


class _Fold(ast.NodeTransformer):
    """``choices``: names (parameters never rebound) -> the constants they can hold; a test an
    ``if`` has passed, ``if name == c: return ...``, takes ``c`` out for the statements after it."""

    def __init__(self, params: Mapping[str, Any], const_functions: Mapping[str, Any],
                 choices: Mapping[str, frozenset[Any]] | None = None) -> None:
        self.params = params
        self.const_functions = const_functions
        self.choices = dict(choices or {})

    def visit_Attribute(self, node: ast.Attribute) -> ast.AST:
        self.generic_visit(node)
        base = node.value
        is_params = (isinstance(base, ast.Name) and base.id == "params") or (
            isinstance(base, ast.Attribute) and base.attr == "params")
        if is_params and isinstance(node.ctx, ast.Load) and node.attr in self.params:
            return ast.copy_location(ast.Constant(self.params[node.attr]), node)
        return node

    def visit_Call(self, node: ast.Call) -> ast.AST:
        self.generic_visit(node)
        f = node.func
        if (isinstance(f, ast.Name) and f.id in self.const_functions
                and all(_pure(a) for a in node.args) and all(_pure(k.value) for k in node.keywords)):
            return ast.copy_location(ast.Constant(self.const_functions[f.id]), node)
        return node

    def visit_Compare(self, node: ast.Compare) -> ast.AST:
        self.generic_visit(node)
        if len(node.ops) != 1:
            return node
        op = _COMPARE[type(node.ops[0])]
        a, b = constant(node.left), constant(node.comparators[0])
        if a is not _NO_VALUE and b is not _NO_VALUE:
            return ast.copy_location(ast.Constant(op(a, b)), node)
        left = self._choices(node.left)
        right = self._choices(node.comparators[0])
        if left is not None and b is not _NO_VALUE:
            results = {op(v, b) for v in left}
        elif right is not None and a is not _NO_VALUE:
            results = {op(a, v) for v in right}
        else:
            return node
        return ast.copy_location(ast.Constant(results.pop()), node) if len(results) == 1 else node

    def _choices(self, node: ast.AST) -> frozenset[Any] | None:
        return self.choices.get(node.id) if isinstance(node, ast.Name) else None

    def visit_UnaryOp(self, node: ast.UnaryOp) -> ast.AST:
        self.generic_visit(node)
        v = constant(node.operand)
        if isinstance(node.op, ast.Not) and v is not _NO_VALUE:
            return ast.copy_location(ast.Constant(not v), node)
        return node

    def visit_BoolOp(self, node: ast.BoolOp) -> ast.AST:
        self.generic_visit(node)
        is_and = isinstance(node.op, ast.And)
        values: list[ast.expr] = []
        for k, x in enumerate(node.values):
            v = constant(x)
            if v is _NO_VALUE:
                values.append(x)
            elif bool(v) != is_and:  # False in an and, True in an or: what follows never runs
                if not values or all(_boolean(y) for y in values):
                    return x if not values else ast.copy_location(ast.Constant(bool(v)), node)
                values.append(x)
                break
            elif k == len(node.values) - 1 and values and not all(_boolean(y) for y in values):
                values.append(x)  # ``a and True`` is True, not ``a``, where ``a`` is a truthy non-bool
        if not values:
            return node.values[-1]
        if len(values) == 1:
            return values[0]
        node.values = values
        return node

    def visit_IfExp(self, node: ast.IfExp) -> ast.AST:
        self.generic_visit(node)
        v = constant(node.test)
        if v is _NO_VALUE:
            return node
        return node.body if v else node.orelse

    def _block(self, stmts: list[ast.stmt]) -> list[ast.stmt]:
        out: list[ast.stmt] = []
        saved = dict(self.choices)
        try:
            for s in stmts:
                new = self.visit(s)
                items = new if isinstance(new, list) else [new] if new is not None else []
                for item in items:
                    out.append(item)
                    if isinstance(item, ast.Return | ast.Raise):
                        return out
                    self._passed(item)
            return out
        finally:
            self.choices = saved

    def _passed(self, stmt: ast.stmt) -> None:
        """After ``if name == c: ... return``, ``name`` is not ``c``."""
        if not (isinstance(stmt, ast.If) and not stmt.orelse and isinstance(stmt.body[-1], ast.Return | ast.Raise)):
            return
        t = stmt.test
        if (isinstance(t, ast.Compare) and len(t.ops) == 1 and isinstance(t.ops[0], ast.Eq)
                and isinstance(t.left, ast.Name) and t.left.id in self.choices):
            c = constant(t.comparators[0])
            if c is not _NO_VALUE:
                self.choices[t.left.id] = self.choices[t.left.id] - {c}

    def generic_visit(self, node: ast.AST) -> ast.AST:
        for name in ("body", "orelse", "finalbody"):
            stmts = getattr(node, name, None)
            if isinstance(stmts, list) and stmts and isinstance(stmts[0], ast.stmt):
                setattr(node, name, self._block(stmts))
        for name, value in ast.iter_fields(node):
            if name in ("body", "orelse", "finalbody") and isinstance(value, list):
                continue
            if isinstance(value, ast.AST):
                setattr(node, name, self.visit(value))
            elif isinstance(value, list):
                new: list[Any] = []
                for v in value:
                    if not isinstance(v, ast.AST):
                        new.append(v)  # e.g. the None of a keyword-only argument without default
                        continue
                    r = self.visit(v)
                    if isinstance(r, list):
                        new.extend(r)
                    elif r is not None:
                        new.append(r)
                setattr(node, name, new)
        return node

    def visit_If(self, node: ast.If) -> Any:
        node.test = self.visit(node.test)
        v = constant(node.test)
        if v is _NO_VALUE:
            node.body = self._block(node.body) or [ast.Pass()]
            node.orelse = self._block(node.orelse)
            return node
        chosen = self._block(node.body if v else node.orelse)
        return chosen or None


def _const_return(fn: ast.FunctionDef) -> Any:
    """The constant a function returns whatever its arguments, else ``_NO_VALUE``."""
    body = [s for s in fn.body if not (isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant))]
    if len(body) == 1 and isinstance(body[0], ast.Return) and body[0].value is not None:
        return constant(body[0].value)
    return _NO_VALUE


def _foldable(fn: ast.FunctionDef, params: Mapping[str, Any], consts: Mapping[str, Any],
              choices: Mapping[str, Any]) -> bool:
    """Could :class:`_Fold` change ``fn``?  (A cheap test: most functions read no parameter.)"""
    if choices:
        return True
    for n in ast.walk(fn):
        if (isinstance(n, ast.Assign) and len(n.targets) == 1 and isinstance(n.targets[0], ast.Name)
                and constant(n.value) is not _NO_VALUE):
            return True
        if isinstance(n, ast.Attribute) and n.attr in params and (
                (isinstance(n.value, ast.Name) and n.value.id == "params")
                or (isinstance(n.value, ast.Attribute) and n.value.attr == "params")):
            return True
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id in consts:
            return True
        if isinstance(n, ast.If | ast.IfExp | ast.BoolOp | ast.UnaryOp) and any(
                isinstance(c, ast.Constant) for c in ast.iter_child_nodes(n)):
            return True
        if isinstance(n, ast.Compare) and all(isinstance(c, ast.Constant) for c in (n.left, *n.comparators)):
            return True
    return False


def fold_functions(functions: Mapping[str, ast.FunctionDef], params: Mapping[str, Any],
                   choices: Mapping[str, Mapping[str, frozenset[Any]]] | None = None,
                   forms: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, ast.FunctionDef]:
    """The functions of ``functions`` (top-level, by name) that folding changes, folded; ``choices[f]``:
    the constants each parameter of ``f`` can hold (see :class:`_Fold`); ``forms[table]``: the fields
    (``name``, ``layout``) of the one form ``select(table, ...)`` can return."""
    choices = choices or {}
    forms = forms or {}
    current = dict(functions)
    changed: set[str] = set()
    consts: dict[str, Any] = {}
    todo = set(current)
    while todo:
        for k in todo:
            f = current[k]
            sets = _unbound_choices(f, choices.get(k, {}))
            if not _foldable(f, params, consts, sets) and not _selects(f, forms):
                continue
            before = ast.dump(f)
            new = _Fold(params, consts, sets).visit(_local_constants(_known_form(copy.deepcopy(f), forms)))
            while _bound_constants(new):  # folding bound a local to a constant (``mapped = False``)
                new = _Fold(params, consts, sets).visit(_local_constants(new))
            assert isinstance(new, ast.FunctionDef)
            if not new.body:
                new.body = [ast.Pass()]
            if ast.dump(new) != before:
                current[k] = ast.fix_missing_locations(new)
                changed.add(k)
        now = {k: v for k, f in current.items() if (v := _const_return(f)) is not _NO_VALUE}
        todo = set(current) if now != consts else set()  # a function became a constant: fold its callers
        consts = now
    return {k: current[k] for k in changed}


def _stores(fn: ast.AST) -> dict[str, int]:
    """How often each name is bound inside ``fn`` (its parameters, nested scopes' ones included)."""
    out: dict[str, int] = {}
    for n in ast.walk(fn):
        names: list[str] = []
        if isinstance(n, ast.arg):
            names = [n.arg]
        elif isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store | ast.Del):
            names = [n.id]
        elif isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef) and n is not fn:
            names = [n.name]
        elif isinstance(n, ast.Global | ast.Nonlocal):
            names = [*n.names, *n.names]  # never folded
        elif isinstance(n, ast.Import | ast.ImportFrom):
            names = [(a.asname or a.name).split(".")[0] for a in n.names]
        for name in names:
            out[name] = out.get(name, 0) + 1
    return out


def _unbound_choices(fn: ast.FunctionDef, choices: Mapping[str, frozenset[Any]]) -> dict[str, frozenset[Any]]:
    """The ``choices`` of parameters ``fn`` never rebinds."""
    stores = _stores(fn)
    return {k: v for k, v in choices.items() if stores.get(k, 0) == 1}


def _selects(fn: ast.FunctionDef, forms: Mapping[str, Any]) -> bool:
    return bool(forms) and any(isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "select"
                               and n.args and isinstance(n.args[0], ast.Name) and n.args[0].id in forms
                               for n in ast.walk(fn))


def _known_form(fn: ast.FunctionDef, forms: Mapping[str, Mapping[str, Any]]) -> ast.FunctionDef:
    """``fn`` with the fields of ``form = select(TABLE, ...)`` read as constants where ``TABLE``
    holds one form that always applies (``forms``: the table name -> its fields)."""
    stores = _stores(fn)
    fields: dict[str, Mapping[str, Any]] = {}
    for s in fn.body:
        if (isinstance(s, ast.Assign) and len(s.targets) == 1 and isinstance(s.targets[0], ast.Name)
                and stores.get(s.targets[0].id) == 1 and isinstance(s.value, ast.Call)
                and isinstance(s.value.func, ast.Name) and s.value.func.id == "select" and s.value.args
                and isinstance(s.value.args[0], ast.Name) and s.value.args[0].id in forms):
            fields[s.targets[0].id] = forms[s.value.args[0].id]
    if not fields:
        return fn

    class Read(ast.NodeTransformer):
        def visit_Attribute(self, node: ast.Attribute) -> ast.AST:
            self.generic_visit(node)
            if (isinstance(node.value, ast.Name) and node.value.id in fields and isinstance(node.ctx, ast.Load)
                    and node.attr in fields[node.value.id]):
                return ast.copy_location(ast.Constant(fields[node.value.id][node.attr]), node)
            return node

    fn.body = [Read().visit(s) for s in fn.body]
    return ast.fix_missing_locations(fn)


def _bound_constants(fn: ast.AST) -> dict[str, ast.stmt]:
    """The statements of ``fn``'s body ``name = <constant>`` whose name it binds nowhere else."""
    if not isinstance(fn, ast.FunctionDef):
        return {}
    stores = _stores(fn)
    return {s.targets[0].id: s for s in fn.body
            if isinstance(s, ast.Assign) and len(s.targets) == 1 and isinstance(s.targets[0], ast.Name)
            and constant(s.value) is not _NO_VALUE and stores.get(s.targets[0].id) == 1}


def _local_constants(fn: ast.FunctionDef) -> ast.FunctionDef:
    """``fn`` with each local bound once, by a statement of its body ``name = <constant>``, read as
    that constant (and the assignment dropped)."""
    found = _bound_constants(fn)
    values = {name: constant(s.value) for name, s in found.items() if isinstance(s, ast.Assign)}
    drop = list(found.values())
    if not values:
        return fn
    fn.body = [_Substitute(values).visit(s) for s in fn.body if s not in drop] or [ast.Pass()]
    return ast.fix_missing_locations(fn)


# ------------------------------------------------------------------ constant arguments

def _params_of(fn: ast.FunctionDef) -> tuple[list[str], dict[str, Any], list[str]]:
    """(positional parameter names, the constant defaults, keyword-only names)."""
    a = fn.args
    positional = [x.arg for x in (*a.posonlyargs, *a.args)]
    defaults: dict[str, Any] = {}
    for name, d in zip(positional[len(positional) - len(a.defaults):], a.defaults, strict=True):
        defaults[name] = constant(d)
    kwonly = [x.arg for x in a.kwonlyargs]
    for name, kd in zip(kwonly, a.kw_defaults, strict=True):
        defaults[name] = _NO_VALUE if kd is None else constant(kd)
    return positional, defaults, kwonly


def argument_choices(functions: Mapping[str, ast.FunctionDef], code: list[ast.AST],
                     known: Mapping[str, Mapping[str, frozenset[Any]]] | None = None,
                     runs: Iterable[str] = ()) -> dict[str, dict[str, frozenset[Any]]]:
    """For each function of ``functions`` only called (never passed as a value) in ``code``: the
    parameters that every call gives a constant (or leaves at a constant default), with the set of
    those constants.  ``known[g][p]``: the constants parameter ``p`` of the top-level function ``g``
    can hold; a call inside ``g`` that passes ``p`` on gives those (``_dense(variant)``'s ``run``).
    ``runs``: functions that are also the ``run`` of a form (``Form(name, applies, run)``): every
    ``x.run(...)`` call that fits their signature counts as a call of each."""
    known = known or {}
    runs = set(runs) & set(functions)
    calls: dict[str, list[tuple[ast.Call, Mapping[str, frozenset[Any]]]]] = {k: [] for k in functions}
    as_value: set[str] = set()
    for tree in code:
        inherited: Mapping[str, frozenset[Any]] = {}
        if isinstance(tree, ast.FunctionDef) and tree.name in known:
            inherited = _unbound_choices(tree, known[tree.name])
        called_names: set[int] = set()
        for n in ast.walk(tree):
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id in calls:
                calls[n.func.id].append((n, inherited))
                called_names.add(id(n.func))
            elif isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute) and n.func.attr == "run":
                for r in runs:
                    if _binds(functions[r], n):
                        calls[r].append((n, inherited))
            if (isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "Form"
                    and len(n.args) > 2 and isinstance(n.args[2], ast.Name) and n.args[2].id in runs):
                called_names.add(id(n.args[2]))  # a form's run: its calls are the ``.run(...)`` above
        for n in ast.walk(tree):
            if isinstance(n, ast.Name) and n.id in calls and id(n) not in called_names and isinstance(n.ctx, ast.Load):
                as_value.add(n.id)
    out: dict[str, dict[str, frozenset[Any]]] = {}
    for name, fn in functions.items():
        if name in as_value or not calls[name] or fn.args.vararg or fn.args.kwarg:
            continue
        positional, defaults, kwonly = _params_of(fn)
        values: dict[str, frozenset[Any]] = {}
        for param in [*positional, *kwonly]:
            seen: set[Any] = set()
            for c, inherited in calls[name]:
                if any(isinstance(a, ast.Starred) for a in c.args) or any(k.arg is None for k in c.keywords):
                    seen.add(_NO_VALUE)
                    break
                given = [k.value for k in c.keywords if k.arg == param]
                if param in positional and positional.index(param) < len(c.args):
                    given.append(c.args[positional.index(param)])
                if given and isinstance(given[0], ast.Name) and given[0].id in inherited:
                    seen |= inherited[given[0].id]
                    continue
                v = constant(given[0]) if given else defaults.get(param, _NO_VALUE)
                try:
                    seen.add(v)
                except TypeError:
                    seen.add(_NO_VALUE)
            if seen and _NO_VALUE not in seen:
                values[param] = frozenset(seen)
        if values:
            out[name] = values
    return out


def _binds(fn: ast.FunctionDef, call: ast.Call) -> bool:
    """Can ``call``'s arguments bind to ``fn``'s parameters (plain positional and keyword ones)?"""
    a = fn.args
    if a.vararg or a.kwarg or any(isinstance(x, ast.Starred) for x in call.args) or any(
            k.arg is None for k in call.keywords):
        return False
    positional = [x.arg for x in (*a.posonlyargs, *a.args)]
    if len(call.args) > len(positional):
        return False
    given = set(positional[:len(call.args)]) | {k.arg for k in call.keywords}
    names = set(positional) | {x.arg for x in a.kwonlyargs}
    required = set(positional[:len(positional) - len(a.defaults)]) | {
        x.arg for x, d in zip(a.kwonlyargs, a.kw_defaults, strict=True) if d is None}
    return given <= names and required <= given


def constant_arguments(functions: Mapping[str, ast.FunctionDef], code: list[ast.AST]) -> dict[str, dict[str, Any]]:
    """For each function of ``functions`` only called (never passed as a value) in ``code``: the
    parameters that every call gives the same constant (or leaves at a constant default)."""
    return split_choices(argument_choices(functions, code))[0]


def split_choices(found: Mapping[str, Mapping[str, frozenset[Any]]]
                  ) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, frozenset[Any]]]]:
    """(the parameters with one constant -> it, those with several -> the set) per function."""
    consts = {k: {p: next(iter(v)) for p, v in ps.items() if len(v) == 1} for k, ps in found.items()}
    sets = {k: {p: v for p, v in ps.items() if len(v) > 1} for k, ps in found.items()}
    return {k: v for k, v in consts.items() if v}, {k: v for k, v in sets.items() if v}


class _Substitute(ast.NodeTransformer):
    def __init__(self, values: Mapping[str, Any]) -> None:
        self.values = values

    def visit_Call(self, node: ast.Call) -> ast.AST:
        if isinstance(node.func, ast.Name):  # a callable stays a name (``admits(x)``, never ``None(x)``)
            node.args = [self.visit(a) for a in node.args]
            node.keywords = [self.visit(k) for k in node.keywords]
            return node
        return self.generic_visit(node)

    def visit_Name(self, node: ast.Name) -> ast.AST:
        if isinstance(node.ctx, ast.Load) and node.id in self.values:
            return ast.copy_location(ast.Constant(self.values[node.id]), node)
        return node


def substitute(fn: ast.FunctionDef, values: Mapping[str, Any]) -> ast.FunctionDef:
    """``fn`` with the parameters ``values`` read as those constants (those it never rebinds)."""
    rebound = {n.id for n in ast.walk(fn) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store | ast.Del)}
    rebound |= {a.arg for sub in ast.walk(fn) if isinstance(sub, ast.Lambda | ast.FunctionDef) and sub is not fn
                for a in (*sub.args.args, *sub.args.kwonlyargs, *sub.args.posonlyargs)}
    usable = {k: v for k, v in values.items() if k not in rebound}
    new = copy.deepcopy(fn)
    new.body = [_Substitute(usable).visit(s) for s in new.body]
    return ast.fix_missing_locations(new)


# ------------------------------------------------------------------ dead parameters

def dead_parameters(functions: Mapping[str, ast.FunctionDef], code: list[ast.AST]) -> dict[str, set[str]]:
    """For each function of ``functions`` that only the bodies of ``functions`` call (never passed as a
    value, never called from other code of ``code``): the parameters its body never reads."""
    own = {id(f) for f in functions.values()}
    ok = dict.fromkeys(functions, True)
    for tree in code:
        inside = id(tree) in own
        called: set[int] = set()
        for n in ast.walk(tree):
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id in ok:
                called.add(id(n.func))
                if not inside or any(isinstance(a, ast.Starred) for a in n.args) or any(
                        k.arg is None for k in n.keywords):
                    ok[n.func.id] = False
        for n in ast.walk(tree):
            if isinstance(n, ast.Name) and n.id in ok and isinstance(n.ctx, ast.Load) and id(n) not in called:
                ok[n.id] = False
    out: dict[str, set[str]] = {}
    for k, f in functions.items():
        if not ok[k] or f.args.vararg or f.args.kwarg or f.decorator_list:
            continue
        read = {n.id for n in ast.walk(f) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load)}
        dead = {a.arg for a in (*f.args.posonlyargs, *f.args.args, *f.args.kwonlyargs)} - read
        if dead:
            out[k] = dead
    return out


def drop_parameters(fn: ast.FunctionDef, dead: Mapping[str, set[str]],
                    signatures: Mapping[str, ast.FunctionDef]) -> ast.FunctionDef:
    """``fn`` without its own parameters ``dead[fn.name]`` and without the arguments its calls give
    the dead parameters of others (``signatures``: the callees' definitions as written)."""
    mine = dead.get(fn.name, set())
    calls = [n for n in ast.walk(fn) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
             and n.func.id in dead and n.func.id in signatures]
    if not mine and not calls:
        return fn
    new = copy.deepcopy(fn)
    for n in ast.walk(new):
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id in dead and n.func.id in signatures:
            gone = dead[n.func.id]
            positional = [a.arg for a in (*signatures[n.func.id].args.posonlyargs, *signatures[n.func.id].args.args)]
            n.args = [a for i, a in enumerate(n.args) if i >= len(positional) or positional[i] not in gone]
            n.keywords = [k for k in n.keywords if k.arg not in gone]
    a = new.args
    if mine:
        both = [*a.posonlyargs, *a.args]
        defaults = dict(zip([x.arg for x in both[len(both) - len(a.defaults):]], a.defaults, strict=True))
        a.posonlyargs = [x for x in a.posonlyargs if x.arg not in mine]
        a.args = [x for x in a.args if x.arg not in mine]
        kept = [*a.posonlyargs, *a.args]
        a.defaults = [defaults[x.arg] for x in kept if x.arg in defaults]
        kw = [(x, d) for x, d in zip(a.kwonlyargs, a.kw_defaults, strict=True) if x.arg not in mine]
        a.kwonlyargs, a.kw_defaults = [x for x, _ in kw], [d for _, d in kw]
    return ast.fix_missing_locations(new)
