"""IR -> a standalone, readable Python module (what ``strelc compile`` writes).

The module imports only the backend's array library (and NumPy, which torch and jax
backends use for static index tables).  It carries, copied verbatim with
:func:`inspect.getsource`, the backend class(es), the kernel modules and the input
preparation of :mod:`strelc.lower.evaluate`, then one straight-line function with one
line per IR node — the same calls, in the same order, as the embedding's interpreter, so
``robustness(...)`` gives exactly what :class:`strelc.lower.monitor.Monitor` gives.
"""

from __future__ import annotations

import ast as pyast
import dataclasses
import importlib.util
import inspect
import math
import textwrap
from typing import Any

from strelc.diagnostics import UnsupportedError
from strelc.lower import evaluate, ir
from strelc.lower.config import Params
from strelc.lower.evaluate import hint_operands, hinted_reaches, host_closure, kernel_params

_BACKEND_MODULES = {
    "numpy": ("strelc.backends.numpy",),
    "torch": ("strelc.backends.numpy", "strelc.backends.torch"),
    "jax": ("strelc.backends.numpy", "strelc.backends.jax"),
}
_BACKEND_CLASS = {"numpy": "NumpyBackend", "torch": "TorchBackend", "jax": "JaxBackend"}
_EVALUATE_PARTS = ("Inputs", "input_shape", "prepare", "_arr", "arith", "atom_verdict", "hint", "host_signs",
                   "collect_hints")


def generate(monitor: Any) -> str:
    """The module text for a :class:`strelc.lower.monitor.Monitor`."""
    return generate_module(monitor.ir, monitor.params, monitor.backend, monitor.spec.name,
                           spec_text(monitor.spec.formula))


def generate_module(graph: ir.Graph, params: Params, backend: str, spec_name: str = "phi",
                    spec_text: str = "") -> str:
    kp = kernel_params(params)
    for n in graph:  # a generated module reads intervals in steps: time units need the embedding
        if isinstance(n, ir.Temporal | ir.Until) and any(v != int(v) for v in (n.lo, n.hi) if not math.isinf(v)):
            raise UnsupportedError(f"interval [{n.lo:g}, {n.hi:g}] is in time units; a generated module reads "
                                   "intervals in steps (monitor traces with times through strelc.compile)")
    parts = [_docstring(graph, params, backend, spec_name, spec_text), "from __future__ import annotations\n"]
    seen: dict[str, str] = {}
    imports: list[str] = []
    bodies: list[str] = []
    for mod in _module_order(backend):
        imp, body = _strip(mod, seen)
        imports += [i for i in imp if i not in imports]
        bodies.append(f"# {'-' * 20} from {mod.replace('.', '/')}.py\n\n{body}")
    parts.append("\n".join(imports) + "\n")
    parts.append(_support_classes())
    parts += bodies
    parts.append(f"# {'-' * 20} from strelc/lower/evaluate.py\n\n" +
                 "\n\n".join(textwrap.dedent(inspect.getsource(getattr(evaluate, n))) for n in _EVALUATE_PARTS))
    parts.append(_formula_code(graph, kp, params.semantics == "boolean"))
    parts.append(_hints_code(graph, params.semantics == "boolean"))
    parts.append(_entry_code(graph, kp, params, backend))
    return "\n\n".join(p.rstrip() + "\n" for p in parts)


# -------------------------------------------------------------------- copied source

def _module_order(backend: str) -> list[str]:
    """Backend modules, then the kernel modules in dependency order (kernels.py re-exports)."""
    order: list[str] = []

    def visit(name: str) -> None:
        if name in order:
            return
        for dep in _strelc_imports(name):
            if dep.startswith("strelc.lower.") and dep != "strelc.lower.config":
                visit(dep)
        order.append(name)

    visit("strelc.lower.kernels")
    return list(_BACKEND_MODULES[backend]) + order


def _source(name: str) -> str:
    """A module's source read from its file, without importing it (torch/jax need not be installed)."""
    found = importlib.util.find_spec(name)
    if found is None or not found.origin:
        raise AssertionError(f"codegen: cannot find the source of {name}")
    with open(found.origin, encoding="utf-8") as f:
        return f.read()


def _strelc_imports(name: str) -> list[str]:
    """strelc modules ``name`` imports, at the top or lazily inside functions (those that exist)."""
    tree = pyast.parse(_source(name))
    found = [n.module for n in pyast.walk(tree) if isinstance(n, pyast.ImportFrom) and n.module
             and n.module.startswith("strelc")]
    return [m for m in dict.fromkeys(found) if importlib.util.find_spec(m) is not None]


def _strip(name: str, seen: dict[str, str]) -> tuple[list[str], str]:
    """(imports of third-party modules, body without docstring, __future__, strelc imports, __all__)."""
    src = _source(name)
    tree = pyast.parse(src)
    lines = src.splitlines()
    drop: set[int] = set()
    imports: list[str] = []
    for i, node in enumerate(tree.body):
        span = range(node.lineno - 1, (node.end_lineno or node.lineno))
        if i == 0 and isinstance(node, pyast.Expr) and isinstance(node.value, pyast.Constant):
            drop.update(span)  # module docstring
        elif isinstance(node, pyast.ImportFrom) and (node.module == "__future__" or
                                                     (node.module or "").startswith("strelc")):
            drop.update(span)
        elif isinstance(node, pyast.Import | pyast.ImportFrom):
            imports.append("\n".join(lines[j] for j in span).split("  #")[0])
            drop.update(span)
        elif isinstance(node, pyast.Assign) and any(isinstance(t, pyast.Name) and t.id == "__all__"
                                                    for t in node.targets):
            drop.update(span)
        elif isinstance(node, pyast.FunctionDef) and node.name.endswith("_definition"):
            drop.update(range(node.lineno - 1 - len(node.decorator_list), node.end_lineno or node.lineno))
            # the readable definitions (strelc/lower/definitions.py) are for the tests, not the module
        else:
            for name in _defined(node):
                text = pyast.get_source_segment(src, node) or ""
                if name in seen and seen[name] != text and name != "Array":
                    raise AssertionError(f"codegen: two inlined modules define '{name}' differently")
                seen[name] = text
    for node in pyast.walk(tree):  # lazy imports inside functions: the names are module globals here
        if (isinstance(node, pyast.ImportFrom) and (node.module or "").startswith("strelc")
                and node.col_offset > 0):
            lines[node.lineno - 1] = " " * node.col_offset + "pass  # (strelc import: inlined in this module)"
            for j in range(node.lineno, node.end_lineno or node.lineno):
                drop.add(j)
    body = "\n".join(line for j, line in enumerate(lines) if j not in drop).strip("\n")
    return imports, body


def _defined(node: pyast.stmt) -> list[str]:
    if isinstance(node, pyast.FunctionDef | pyast.ClassDef):
        return [node.name]
    if isinstance(node, pyast.Assign):
        return [t.id for t in node.targets if isinstance(t, pyast.Name)]
    return []


def _support_classes() -> str:
    """Params (fields only, no validation) and the error classes the kernels may raise."""
    fields = "\n".join(f"    {f.name}: Any = {f.default!r}" for f in dataclasses.fields(Params))
    return (f"# {'-' * 20} support\n\nfrom dataclasses import dataclass as _dataclass\n"
            "from typing import Any\n\n\n"
            "class StrelError(Exception):\n    \"\"\"A user error (the spec or the arrays).\"\"\"\n\n\n"
            "class UnsupportedError(StrelError):\n    pass\n\n\n"
            "class TraceError(StrelError):\n    pass\n\n\n"
            "@_dataclass(frozen=True)\nclass Params:\n"
            "    \"\"\"Semantics parameters (see the module docstring).\"\"\"\n\n"
            f"{fields}\n")


# ---------------------------------------------------------------- generated code

def _end(hi: float) -> str:
    """An interval's upper end as source: ``math.inf`` for ``[a, inf]``."""
    return "math.inf" if math.isinf(hi) else str(int(hi))


def _bound(b: Any) -> str:
    def num(v: float) -> str:
        return "math.inf" if v == math.inf else repr(float(v))

    return f"Bound({num(b.lo)}, {num(b.hi)}, lo_open={b.lo_open}, hi_open={b.hi_open})"


def _line(i: int, n: ir.Node, boolean: bool, B: str = "B", pre: str = "v") -> str:
    """The statement computing node ``i``: backend variable ``B``, values named ``{pre}{index}``."""
    def V(j: int) -> str:
        return f"{pre}{j}"

    v = V(i)
    if isinstance(n, ir.Signal):
        return f"{v} = signals[{n.name!r}]"
    if isinstance(n, ir.Const):
        return f"{v} = {n.value!r}" if math.isfinite(n.value) else f"{v} = float({str(n.value)!r})"
    if isinstance(n, ir.Arith):
        args = [V(a) for a in n.args]
        if n.op in ("+", "-", "*", "/"):
            return f"{v} = {args[0]} {n.op} {args[1]}"
        if n.op == "neg":
            return f"{v} = -{args[0]}"
        if n.op == "^":
            return f"{v} = _arr({args[0]}, zero) ** {args[1]}"
        return f"{v} = arith({B}, {n.op!r}, [{', '.join(args)}], zero)"
    if isinstance(n, ir.Truth):
        return f"{v} = zero + {'RHO' if n.value else '-RHO'}"
    if isinstance(n, ir.Attr):
        return f"{v} = zero + RHO * signs[({n.name!r}, {n.label!r})]"
    if isinstance(n, ir.Cmp):
        le, ri = V(n.left), V(n.right)
        if boolean:
            return f"{v} = atom_verdict({B}, {n.op!r}, {n.strict}, _arr({le}, zero), {ri}, zero)"
        return f"{v} = zero + ({le} - {ri})" if n.op == ">" else f"{v} = zero + ({ri} - {le})"
    if isinstance(n, ir.Neg):
        return f"{v} = -{V(n.x)}"
    if isinstance(n, ir.NaryMax | ir.NaryMin):
        fn = "smax_all" if isinstance(n, ir.NaryMax) else "smin_all"
        return f"{v} = {fn}({B}, [{', '.join(V(a) for a in n.args)}], BETA)"
    if isinstance(n, ir.Temporal):
        return f"{v} = temporal({B}, {V(n.x)}, {n.lo}, {_end(n.hi)}, past={n.past}, reduce={n.reduce!r}, beta=BETA)"
    if isinstance(n, ir.Until):
        return f"{v} = until({B}, {V(n.x1)}, {V(n.x2)}, {n.lo}, {_end(n.hi)}, past={n.past}, beta=BETA)"
    if isinstance(n, ir.Reach):
        w = "None" if n.fn is None else f"edges[{n.fn!r}]"
        x1 = "None" if n.x1 is None else V(n.x1)
        return (f"{v} = reach({B}, {x1}, {V(n.x2)}, adjacency, {w}, {_bound(n.bound)}, PARAMS, hint(hints, {i}), "
                "AGENTS_FIRST)")
    if isinstance(n, ir.Escape):
        w = "None" if n.fn is None else f"edges[{n.fn!r}]"
        return f"{v} = escape({B}, {V(n.x)}, adjacency, {w}, {_bound(n.bound)}, PARAMS, AGENTS_FIRST)"
    raise AssertionError(f"unknown IR node {n!r}")


def _hints_code(graph: ir.Graph, boolean: bool) -> str:
    """``_hints(attributes, T, N)``: the host-known reach operands (the embedding's ``reach_hints``)."""
    triples = hinted_reaches(graph)
    head = (f"HINTED = {triples!r}  # (reach node, rho1 node, rho2 node): operands that read only labels\n\n\n"
            "def _hints(attributes, T, N):\n"
            "    \"\"\"rho1 (and rho2) per agent of each hinted reach, computed with NumPy before the call.\"\"\"\n")
    if not triples:
        return head + "    return ()\n"
    keys = graph.attributes()
    wanted = hint_operands(triples)
    lines = [f"signs = host_signs(attributes, {keys!r})",
             "zero = np.zeros((T, N))"]
    lines += [_line(i, graph[i], boolean, B="HB", pre="h") for i in host_closure(graph, wanted)]
    vals = ", ".join(f"{x}: h{x}" for x in wanted)
    lines.append(f"return collect_hints(HINTED, {{{vals}}})")
    return head + "\n".join(f"    {ln}" for ln in lines) + "\n"


def _formula_code(graph: ir.Graph, kp: Params, boolean: bool) -> str:
    lines = [_line(i, graph[i], boolean) for i in graph.live()]
    body = "\n".join(f"    {ln}" for ln in lines)
    return (f"# {'-' * 20} the formula, one line per IR node\n\n"
            f"PARAMS = {_params_repr(kp)}\nRHO = PARAMS.rho_max\nBETA = PARAMS.beta\n\n\n"
            "def _formula(signals, signs, adjacency, edges, zero, hints=()):\n"
            f"    \"\"\"Robustness (*batch, T, N) of the spec.\"\"\"\n{body}\n    return v{graph.root}\n")


def _params_repr(p: Params) -> str:
    args = ", ".join(f"{f.name}={getattr(p, f.name)!r}" for f in dataclasses.fields(Params))
    return f"Params({args})"


def _entry_code(graph: ir.Graph, kp: Params, params: Params, backend: str) -> str:
    jit = 'jax.jit(_core, static_argnames=("hints",))' if backend == "jax" else "_core"
    verdict = ("    return values > 0, team > 0\n" if params.semantics == "boolean"
               else "    return values, team\n")
    return f'''# {'-' * 20} entry point

B = {_BACKEND_CLASS[backend]}()
HB = NumpyBackend()  # host-side label arithmetic (_hints)
SIGNALS = {graph.signals()!r}
EDGES = {graph.edge_functions()!r}
ATTRIBUTES = {graph.attributes()!r}
SEMANTICS = {params.semantics!r}
AGENTS_FIRST = {backend == "jax"!r}  # the evaluation layout (strelc/lower/layout.py): jax runs agents first


def _core(signals, signs, adjacency, edges, zero, hints=()):
    values = _formula(signals, signs, adjacency, edges, zero, hints)
    return values, team(B, values, PARAMS, 0 if AGENTS_FIRST else -1)


_run = {jit}


def robustness(signals, attributes, adjacency, edges=None):
    """(values (*batch, T, N), team (*batch, T)) of the spec; arrays of the backend's type.

    signals[name]: (*batch, T, N) float; attributes[name]: (N,) label strings;
    adjacency: (*batch, T, N, N) bool; edges[name]: (*batch, T, N, N) float.
    """
    edges = edges or {{}}
    shape = input_shape(B, signals, adjacency, edges, SIGNALS, EDGES)
    inp = prepare(B, shape, SIGNALS, EDGES, ATTRIBUTES, signals, attributes, adjacency, edges, AGENTS_FIRST)
    hints = _hints(attributes, shape[-3], shape[-1])
    values, team = _run(dict(inp.signals), dict(inp.signs), inp.adjacency, dict(inp.edges), inp.zero,
                        hints=hints)
    if AGENTS_FIRST:
        values, team = restore(B, values, team, shape[:-3])
{verdict}'''


def spec_text(formula: Any) -> str:
    try:
        from strelc.syntax.printer import format_formula  # type: ignore[attr-defined]

        return str(format_formula(formula))
    except (ImportError, AttributeError, TypeError):
        return ""


def _docstring(graph: ir.Graph, params: Params, backend: str, name: str, text: str) -> str:
    p = ", ".join(f"{f.name}={getattr(params, f.name)!r}" for f in dataclasses.fields(Params))
    spec = textwrap.fill(f"spec {name} = {text};" if text else f"spec {name}", 96, subsequent_indent="    ",
                         break_on_hyphens=False)
    ir_text = textwrap.indent(graph.pretty(), "    ")
    return f'''"""STREL monitor generated by strelc ({backend} backend).  Do not edit; regenerate with `strelc compile`.

{spec}

semantics: {params.semantics}
parameters: {p}
inputs: signals {', '.join(graph.signals()) or '-'}; edge attributes {', '.join(graph.edge_functions()) or '-'};
        attributes {', '.join(sorted({a for a, _ in graph.attributes()})) or '-'}

Call ``robustness(signals, attributes, adjacency, edges)`` -> (values (*batch, T, N), team (*batch, T)).
The code below is the backend, the kernels and the input preparation copied from strelc,
then one line per node of the lowered formula:

{ir_text}
"""'''
