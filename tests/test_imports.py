"""The import graph: no cycles inside the control half's packages (function-level imports count:
they hold a circle apart at import time but not in design), no cycle between the compiler's
stages, and no private name imported from another module."""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "strelc"


def _module(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(name: str) -> bool:
    base = ROOT.parent.joinpath(*name.split("."))
    return base.with_suffix(".py").exists() or (base / "__init__.py").exists()


def _type_only(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def imports(path: Path) -> list[tuple[str, tuple[str, ...]]]:
    """(module, names) of every import in ``path`` that runs (at module or function level; not the
    ``if TYPE_CHECKING:`` ones, which never do)."""
    here = _module(path)
    return imports_in(path.read_text(encoding="utf-8"), here if path.name == "__init__.py" else here.rpartition(".")[0])


def imports_in(text: str, package: str) -> list[tuple[str, tuple[str, ...]]]:
    out: list[tuple[str, tuple[str, ...]]] = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if _type_only(child):
                assert isinstance(child, ast.If)
                visit(ast.Module(body=child.orelse, type_ignores=[]))
                continue
            if isinstance(child, ast.Import):
                out.extend((a.name, ()) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    up = package.split(".")[: len(package.split(".")) - child.level + 1]
                    base = ".".join([*up, base] if base else up)
                out.append((base, tuple(a.name for a in child.names)))
            visit(child)

    visit(ast.parse(text))
    return out


@functools.cache
def graph() -> dict[str, set[str]]:
    """Module -> the strelc modules it imports (``from pkg import mod`` counts as importing mod)."""
    g: dict[str, set[str]] = {}
    for path in ROOT.rglob("*.py"):
        edges: set[str] = set()
        for mod, names in imports(path):
            if not mod.startswith("strelc"):
                continue
            edges.add(mod)
            edges.update(f"{mod}.{n}" for n in names if _is_module(f"{mod}.{n}"))
        me = _module(path)
        g[me] = {e for e in edges if e != me}
    return g


def cycles(g: dict[str, set[str]], within: str) -> list[list[str]]:
    """The strongly connected components of more than one module among the modules under ``within``
    (Tarjan)."""
    nodes = {n for n in g if n == within or n.startswith(within + ".")}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(g[v] & nodes):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(nodes):
        if v not in index:
            connect(v)
    return out


def packages(g: dict[str, set[str]], names: tuple[str, ...]) -> dict[str, set[str]]:
    """The graph between the top-level parts ``names`` of strelc (a module of one counts as the part)."""
    def part(m: str) -> str | None:
        return next((n for n in names if m == f"strelc.{n}" or m.startswith(f"strelc.{n}.")), None)

    out: dict[str, set[str]] = {f"strelc.parts.{n}": set() for n in names}
    for m, edges in g.items():
        a = part(m)
        if a is None:
            continue
        for e in edges:
            b = part(e)
            if b is not None and b != a:
                out[f"strelc.parts.{a}"].add(f"strelc.parts.{b}")
    return out


def test_the_walker_sees_function_level_imports_and_skips_type_only_ones() -> None:
    code = ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from strelc.a import A\nelse:\n    import os\n"
            "def f():\n    from strelc.b import c\n    import strelc.d\n    from . import e\n    from ..f import g\n")
    assert imports_in(code, "strelc.learn") == [("typing", ("TYPE_CHECKING",)), ("os", ()), ("strelc.b", ("c",)),
                                                ("strelc.d", ()), ("strelc.learn", ("e",)), ("strelc.f", ("g",))]
    g = {"strelc.x.a": {"strelc.x.b"}, "strelc.x.b": {"strelc.x.c"}, "strelc.x.c": {"strelc.x.a"},
         "strelc.x.d": {"strelc.x.a"}, "strelc.y": {"strelc.x.d"}}
    assert cycles(g, "strelc.x") == [["strelc.x.a", "strelc.x.b", "strelc.x.c"]]
    assert cycles(g, "strelc.y") == []


@pytest.mark.parametrize("package", ["strelc.learn", "strelc.synth", "strelc.cli", "strelc.explain", "strelc.codegen",
                                     "strelc.lower"])
def test_no_import_cycle_inside(package: str) -> None:
    assert cycles(graph(), package) == []


def test_the_compiler_stages_import_only_the_stages_before_them() -> None:
    """The monitor (lower) is what explanations and generated code read; it imports neither."""
    stages = packages(graph(), ("lower", "explain", "codegen", "backends", "checker", "syntax"))
    assert cycles(stages, "strelc.parts") == []
    assert stages["strelc.parts.lower"].isdisjoint({"strelc.parts.explain", "strelc.parts.codegen"})


@pytest.mark.parametrize("package", ["learn", "synth", "lower", "cli", "explain", "codegen", "agents", "env"])
def test_no_private_name_imported_from_another_module(package: str) -> None:
    bad = []
    for path in (ROOT / package).rglob("*.py"):
        for mod, names in imports(path):
            if mod.startswith("strelc") and mod != _module(path):
                bad += [f"{_module(path)}: {mod}.{n}" for n in names if n.startswith("_") and not n.startswith("__")
                        and not _is_module(f"{mod}.{n}")]
    assert bad == []
