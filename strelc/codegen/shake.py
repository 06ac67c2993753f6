"""Copy only what a generated module calls: the definitions of strelc's modules that its code reaches.

A *pool* holds the top-level statements of the modules the module's code may need (the backend
classes, the kernels, the input preparation), read from their files, never imported.  Starting
from the names the generated code uses, :func:`reachable` follows every name a kept definition
reads (type annotations excepted: the module uses postponed annotations) and every attribute it
reads: a class keeps only the methods whose names some kept code reads as an attribute, so a
backend class keeps only the primitives the kernels it reaches call.  Form tables are filtered
to the forms the spec can pick (:mod:`strelc.codegen.forms`) before that walk, and branches on
the fixed parameters are folded away (:mod:`strelc.codegen.fold`).
"""

from __future__ import annotations

import ast
import importlib.util
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field

#: strelc modules the generated module writes itself (the Params fields, the error classes).
SUPPORT_MODULES = ("strelc.lower.config", "strelc.diagnostics")


@dataclass
class Unit:
    """One top-level statement of a copied module: what it defines, its text, its parsed form."""

    module: str
    node: ast.stmt
    defines: tuple[str, ...]
    text: str
    start: int = 0  # the line (0-based) of the module the text starts at
    effect: bool = False  # a statement run for its effect (``jax.config.update(...)``): kept with its module


@dataclass
class Pool:
    """The top-level statements of the modules a generated module may copy, in dependency order."""

    modules: list[str] = field(default_factory=list)
    units: list[Unit] = field(default_factory=list)

    def defining(self) -> dict[str, list[Unit]]:
        out: dict[str, list[Unit]] = {}
        for u in self.units:
            for name in u.defines:
                out.setdefault(name, []).append(u)
        return out


def source(module: str) -> str:
    """A module's source, read from its file without importing it."""
    found = importlib.util.find_spec(module)
    if found is None or not found.origin or not found.origin.endswith(".py"):
        raise AssertionError(f"codegen: cannot find the source of {module}")
    with open(found.origin, encoding="utf-8") as f:
        return f.read()


def strelc_imports(tree: ast.AST, package: str = "strelc") -> list[str]:
    """The modules of ``package`` a module imports, at the top or lazily inside functions."""
    found = []
    for n in ast.walk(tree):
        if isinstance(n, ast.ImportFrom) and n.module and (n.module == package or n.module.startswith(package + ".")):
            found.append(n.module)
            found += [f"{n.module}.{a.name}" for a in n.names]  # ``from strelc.lower import kernels``: a module
    out = []
    for m in dict.fromkeys(found):
        try:
            if importlib.util.find_spec(m) is not None:
                out.append(m)
        except ModuleNotFoundError:
            pass
    return out


def build_pool(roots: Iterable[str], packages: Iterable[str] = ("strelc",)) -> Pool:
    """The pool of ``roots`` and every module of ``packages`` they import (support modules aside),
    dependencies first."""
    pool = Pool()
    trees: dict[str, ast.Module] = {}

    def visit(name: str) -> None:
        if name in pool.modules or name in SUPPORT_MODULES or name in trees:
            return
        trees[name] = ast.parse(source(name))
        for pkg in packages:
            for dep in strelc_imports(trees[name], pkg):
                visit(dep)
        pool.modules.append(name)

    for r in roots:
        visit(r)
    for name in pool.modules:
        pool.units += _units(name, source(name), trees[name], tuple(packages))
    return pool


def _is_local(module: str | None, packages: tuple[str, ...]) -> bool:
    return bool(module) and any(module == p or (module or "").startswith(p + ".") for p in packages)


def _units(module: str, src: str, tree: ast.Module, packages: tuple[str, ...]) -> list[Unit]:
    lines = src.splitlines()
    out = []
    for i, node in enumerate(tree.body):
        if i == 0 and isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            continue  # the module docstring
        if isinstance(node, ast.ImportFrom) and (node.module == "__future__" or _is_local(node.module, packages)):
            continue  # inlined: the names are module globals here
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        if isinstance(node, ast.Assign | ast.AnnAssign) and "__all__" in _targets(node):
            continue
        start = node.lineno - 1 - len(getattr(node, "decorator_list", ()))
        while start > 0 and lines[start - 1].lstrip().startswith("#:"):  # the definition's own comment
            start -= 1
        if isinstance(node, ast.ImportFrom):  # one unit per name: the module imports each once
            for a in node.names:
                alias = f" as {a.asname}" if a.asname else ""
                out.append(Unit(module, node, (a.asname or a.name,), f"from {node.module} import {a.name}{alias}"))
            continue
        if isinstance(node, ast.Import):
            out += [Unit(module, node, ((a.asname or a.name).split(".")[0],),
                         f"import {a.name}" + (f" as {a.asname}" if a.asname else "")) for a in node.names]
            continue
        text = _inline_lazy_imports(lines[start:node.end_lineno], node, start, packages)
        defines = tuple(_defined(node))
        out.append(Unit(module, node, defines, text, start, effect=not defines))
    return out


def _inline_lazy_imports(lines: list[str], node: ast.stmt, start: int, packages: tuple[str, ...]) -> str:
    """The text with imports of strelc modules inside functions replaced by ``pass`` (their names are
    module globals here); the same in the parsed node."""
    out = list(lines)
    for n in ast.walk(node):
        for field_name in ("body", "orelse", "finalbody"):
            stmts = getattr(n, field_name, None)
            if not isinstance(stmts, list):
                continue
            for k, s in enumerate(stmts):
                if isinstance(s, ast.ImportFrom) and _is_local(s.module, packages):
                    first = s.lineno - 1 - start
                    out[first] = " " * s.col_offset + "pass  # (imported from strelc: defined in this module)"
                    for j in range(first + 1, (s.end_lineno or s.lineno) - start):
                        out[j] = ""  # the line count stays: line numbers of the node still index the text
                    stmts[k] = ast.copy_location(ast.Pass(), s)
    return "\n".join(out)


def _targets(node: ast.Assign | ast.AnnAssign) -> list[str]:
    targets = node.targets if isinstance(node, ast.Assign) else [node.target]
    return [n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)]


def _defined(node: ast.stmt) -> list[str]:
    if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
        return [node.name]
    if isinstance(node, ast.Assign | ast.AnnAssign):
        return _targets(node)
    if isinstance(node, ast.Import | ast.ImportFrom):
        return [(a.asname or a.name).split(".")[0] for a in node.names]
    return []


# ------------------------------------------------------------------------------ references

#: Attribute reads on these are the library's, not methods of a copied class (``np.where``,
#: ``self.xp.exp``): they keep no method alive.
LIBRARY_NAMES = {"np", "numpy", "math", "torch", "jax", "jnp", "lax", "scipy", "xp", "functools", "itertools"}


def references(node: ast.AST) -> tuple[set[str], set[str]]:
    """(global names read, attribute names read) by ``node``, outside type annotations.

    A name a function binds anywhere inside it (an argument, an assignment, a nested def) counts
    as local to it, so ``def run(): ...; return run`` inside a function reads no global ``run``."""
    names: set[str] = set()
    attrs: set[str] = set()
    for n in _walk(node):
        if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load):
            names.add(n.id)
        elif isinstance(n, ast.Attribute) and not _library(n.value):
            attrs.add(n.attr)
    if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
        names -= _bound(node)
    return names, attrs


def _library(base: ast.expr) -> bool:
    return ((isinstance(base, ast.Name) and base.id in LIBRARY_NAMES)
            or (isinstance(base, ast.Attribute) and base.attr in LIBRARY_NAMES))


def _bound(fn: ast.AST) -> set[str]:
    """Names bound inside a function (its own and its nested scopes'), less those declared global."""
    out: set[str] = set()
    glob: set[str] = set()
    for n in _walk(fn):
        if isinstance(n, ast.arg):
            out.add(n.arg)
        elif isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store | ast.Del):
            out.add(n.id)
        elif isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef) and n is not fn:
            out.add(n.name)
        elif isinstance(n, ast.Import | ast.ImportFrom):
            out.update((a.asname or a.name).split(".")[0] for a in n.names)
        elif isinstance(n, ast.Global):
            glob.update(n.names)
    return out - glob


def _walk(node: ast.AST) -> Iterator[ast.AST]:
    """``ast.walk`` without annotations (postponed: never evaluated)."""
    stack = [node]
    while stack:
        n = stack.pop()
        yield n
        for name, value in ast.iter_fields(n):
            if name in ("annotation", "returns"):
                continue
            if isinstance(value, ast.AST):
                stack.append(value)
            elif isinstance(value, list):
                stack.extend(v for v in value if isinstance(v, ast.AST))


def methods(cls: ast.ClassDef) -> list[ast.FunctionDef | ast.AsyncFunctionDef]:
    return [s for s in cls.body if isinstance(s, ast.FunctionDef | ast.AsyncFunctionDef)]


def reachable(pool: Pool, roots: Iterable[str], root_attrs: Iterable[str] = (),
              instances: Mapping[str, Sequence[str]] | None = None) -> tuple[set[int], set[str], set[str]]:
    """(ids of the kept units, the names and the attribute names kept code reads) from the names
    ``roots`` and the attribute names ``root_attrs`` that the generated code reads.

    ``instances``: the classes the module instantiates -> their method resolution order (names);
    a method of a class on such an order is kept only where it is the one those instances resolve
    to (a base's method that every instance overrides is left out)."""
    live = _resolved(pool, instances or {})
    defining = pool.defining()
    kept: set[int] = set()
    names: set[str] = set()
    attrs: set[str] = set(root_attrs)
    todo = list(roots)
    seen_methods: set[int] = set()
    classes: list[Unit] = []
    while True:
        while todo:
            name = todo.pop()
            if name in names:
                continue
            names.add(name)
            for u in defining.get(name, ()):
                if id(u) in kept:
                    continue
                kept.add(id(u))
                if isinstance(u.node, ast.ClassDef):
                    classes.append(u)
                    body = [s for s in u.node.body if not isinstance(s, ast.FunctionDef | ast.AsyncFunctionDef)]
                    parts: list[ast.AST] = [*u.node.bases, *u.node.decorator_list, *u.node.keywords, *body]
                else:
                    parts = [u.node]
                for part in parts:
                    n, a = references(part)
                    todo += n - names
                    attrs |= a
        grew = False
        for u in classes:  # methods read as attributes by kept code (dunders always)
            assert isinstance(u.node, ast.ClassDef)
            for m in methods(u.node):
                if id(m) not in seen_methods and _method_live(u, m, attrs, live):
                    seen_methods.add(id(m))
                    n, a = references(m)
                    todo += n - names
                    attrs |= a
                    grew = True
        modules = {u.module for u in pool.units if id(u) in kept}
        for u in pool.units:  # effects run with their module
            if u.effect and u.module in modules and id(u) not in kept:
                kept.add(id(u))
                n, a = references(u.node)
                todo += n - names
                attrs |= a
                grew = True
        if not grew and not todo:
            return kept, names, attrs


def drop_lines(u: Unit, spans: Iterable[tuple[int, int]], blank_after: bool = True) -> str:
    """The unit's text without the module lines [first, last) of ``spans`` (and the blank lines after
    each, with ``blank_after``)."""
    lines = u.text.split("\n")
    drop: set[int] = set()
    for first, last in spans:
        end = last
        while blank_after and end - u.start < len(lines) and not lines[end - u.start].strip():
            end += 1
        drop.update(range(first - u.start, end - u.start))
    return "\n".join(line for j, line in enumerate(lines) if j not in drop).rstrip()


def _resolved(pool: Pool, instances: Mapping[str, Sequence[str]]) -> dict[str, set[str]]:
    """Class name -> the methods instances resolve to it, for the classes on the orders of ``instances``."""
    defined = {u.defines[0]: {m.name for m in methods(u.node)} for u in pool.units if isinstance(u.node, ast.ClassDef)}
    out: dict[str, set[str]] = {c: set() for order in instances.values() for c in order}
    for order in instances.values():
        names = set().union(*(defined.get(c, set()) for c in order))
        for name in names:
            owner = next(c for c in order if name in defined.get(c, set()))
            out[owner].add(name)
    return out


def _method_live(u: Unit, m: ast.FunctionDef | ast.AsyncFunctionDef, attrs: set[str],
                 live: Mapping[str, set[str]]) -> bool:
    if not (m.name in attrs or m.name.startswith("__")):
        return False
    cls = u.defines[0]
    return cls not in live or m.name in live[cls]


def class_text(u: Unit, attrs: set[str], instances: Mapping[str, Sequence[str]] | None = None,
               pool: Pool | None = None) -> str:
    """A kept class without the methods no kept code reads (with their decorators and comments)."""
    assert isinstance(u.node, ast.ClassDef)
    live = _resolved(pool, instances) if pool is not None and instances else {}
    src_lines = [""] * u.start + u.text.split("\n")
    spans = []
    for m in methods(u.node):
        if _method_live(u, m, attrs, live):
            continue
        start = m.lineno - 1 - len(m.decorator_list)
        while start > u.start and src_lines[start - 1].lstrip().startswith("#"):
            start -= 1
        spans.append((start, m.end_lineno or m.lineno))
    for k, line in enumerate(src_lines[u.start:], u.start):  # the section rules of the full class
        if line.lstrip().startswith("# --") and line.startswith(" "):
            spans.append((k, k + 1))
    return drop_lines(u, spans)


def conflicts(pool: Pool, kept: set[int]) -> Mapping[str, list[Unit]]:
    """Names that two kept units define differently (the flattened module would be wrong)."""
    seen: dict[str, list[Unit]] = {}
    for u in pool.units:
        if id(u) in kept:
            for name in u.defines:
                seen.setdefault(name, []).append(u)
    return {k: us for k, us in seen.items() if len({u.text for u in us}) > 1 and not u_imports(us)}


def u_imports(us: list[Unit]) -> bool:
    return all(isinstance(u.node, ast.Import | ast.ImportFrom) for u in us)


# ------------------------------------------------------------------------------ docstrings

#: The project's line length: a shortened docstring or comment fits in it where it can.
WIDTH = 120


def short_docstrings(text: str) -> str:
    """``text`` (top-level statements) with every docstring of several lines, and the ``#:`` comment
    block above a definition, cut to its first sentence (its first clause where that is too long).

    The module is a document of one spec: the runtime's longer explanations (its other forms, its
    measurements) stay in strelc's source; a docstring that holds a backslash or quotes is kept."""
    tree = ast.parse(text)
    lines = text.split("\n")
    spans = []
    for n in ast.walk(tree):
        if not isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef) or not n.body:
            continue
        d = n.body[0]
        if not (isinstance(d, ast.Expr) and isinstance(d.value, ast.Constant) and isinstance(d.value.value, str)):
            continue
        if d.end_lineno is None or d.end_lineno == d.lineno:
            continue
        raw = "\n".join(lines[d.lineno - 1:d.end_lineno])
        if "\\" in raw or raw.count('"""') != 2:
            continue
        pad = " " * d.col_offset
        body = summary(d.value.value, WIDTH - d.col_offset - 6)
        new = [f'{pad}"""{body[0]}', *(pad + b for b in body[1:])]
        new[-1] += '"""'
        end = d.end_lineno
        if isinstance(n, ast.ClassDef) and len(n.body) > 1 and end < len(lines) and not lines[end].strip():
            end += 1  # the blank line between a class's docstring and its fields
        spans.append((d.lineno - 1, end, new))
    lead = 0
    while lead < len(lines) and lines[lead].startswith("#:"):
        lead += 1
    if lead > 1:
        spans.append((0, lead, [f"#: {b}" for b in summary(" ".join(x[2:] for x in lines[:lead]), WIDTH - 3)]))
    for first, last, new in sorted(spans, reverse=True):
        lines[first:last] = new
    return "\n".join(lines)


def summary(doc: str, width: int) -> list[str]:
    """The first sentence of ``doc``'s first paragraph on one line of at most ``width`` characters,
    cut at a clause (``;`` or ``:`` outside brackets) to fit; wrapped where no clause fits."""
    import inspect
    import re
    import textwrap

    para = " ".join(inspect.cleandoc(doc).split("\n\n")[0].split())
    m = re.search(r"[.!?](?=\s+[A-Z(`*:])", para)
    text = para[: m.end()] if m else para
    if len(text) <= width:
        return [text]
    depth, cuts = 0, {";": 0, ":": 0}
    for k, ch in enumerate(text):
        depth += ch in "([{"
        depth -= ch in ")]}"
        if k + 1 >= width:
            break
        if depth == 0 and ch in cuts and text[k + 1:k + 2] == " " and k > 20:
            cuts[ch] = k
    cut = cuts[";"] or cuts[":"]  # the last clause that fits; a list after a colon only where no ";" is
    if cut:
        return [text[:cut] + "."]
    return textwrap.wrap(text, width, break_on_hyphens=False, break_long_words=False) or [text]
