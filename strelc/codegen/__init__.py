"""IR -> a standalone, readable Python module (what ``strelc compile`` writes).

The module opens with the spec as written, then holds only what its formula calls: the
functions, classes and backend primitives its IR reaches, copied from strelc's own source
(:mod:`strelc.codegen.shake`), with the forms the spec cannot pick and the branches its fixed
parameters never take left out (:mod:`strelc.codegen.forms`, :mod:`strelc.codegen.fold`).
``_formula`` has one line per IR node, written from the very expressions the embedding's
interpreter runs (:func:`strelc.lower.evaluate.node_call`), named after the spec's lets,
signals and constants, so ``robustness(...)`` gives exactly what the embedding gives.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import math
import textwrap
from collections.abc import Mapping, Sequence
from typing import Any

from strelc.codegen import fold, forms, shake
from strelc.diagnostics import StrelError, UnsupportedError
from strelc.lower import ir
from strelc.lower.bound import Bound
from strelc.lower.config import Params
from strelc.lower.evaluate import (
    OPERATORS,
    Call,
    Env,
    Item,
    Seq,
    Val,
    hint_operands,
    hinted_reaches,
    host_closure,
    kernel_params,
    node_calls,
)
from strelc.lower.forms import Form

#: What the input preparation and the entry point call (the formula's own calls come from the IR).
_ENTRY_MODULE = "strelc.lower.evaluate"
_SUPPORT_ERRORS = ("StrelError", "UnsupportedError", "TraceError")
_SUPPORT_IMPORTS = ("from dataclasses import dataclass", "from typing import Any")


def generate(monitor: Any, max_agents: int | None = None) -> str:
    """The module text for a :class:`strelc.lower.monitor.Monitor`."""
    program = getattr(monitor, "program", None)
    doc = spec_document(program, monitor.spec.name) if program is not None else ""
    return generate_module(monitor.ir, monitor.params, monitor.backend, monitor.spec.name,
                           doc or f"spec {monitor.spec.name} = {spec_text(monitor.spec.formula)};", max_agents,
                           tuple(monitor.spec.arrays))


def generate_module(graph: ir.Graph, params: Params, backend: str, spec_name: str = "phi",
                    document: str = "", max_agents: int | None = None, arrays: Sequence[str] = ()) -> str:
    """The module text: ``document`` (the spec as written) heads its docstring.

    ``max_agents``: the module takes teams of at most that many agents and carries only the forms
    those sizes pick (None: any size, every form the spec may pick).  ``arrays``: the spec's array
    parameters, which ``robustness`` takes as the monitor does (``params={name: values}``)."""
    from strelc.backends import backend_class

    if max_agents is not None and (isinstance(max_agents, bool) or not isinstance(max_agents, int)
                                   or max_agents < 1):
        raise StrelError(f"max_agents must be a positive integer, not {max_agents!r}")

    if params.k_link is not None:
        raise UnsupportedError("k_link (the counting reach's link margins) is a semantics option of the embedded "
                               "monitor (strelc.compile); a generated module has no link margins")
    for n in graph:  # a generated module reads intervals in steps: time units need the embedding
        if isinstance(n, ir.Temporal | ir.Until) and any(v != int(v) for v in (n.lo, n.hi) if not math.isinf(v)):
            raise UnsupportedError(f"interval [{n.lo:g}, {n.hi:g}] is in time units; a generated module reads "
                                   "intervals in steps (monitor traces with times through strelc.compile)")

    cls = backend_class(backend)
    if cls is None:
        raise StrelError(f"strelc compile can copy a backend class, but backend '{backend}' was registered "
                         "with another factory (register the class itself: register(name, MyBackend))")
    kp = kernel_params(params)
    boolean = params.semantics == "boolean"
    B = cls()
    host = _host_class()
    chain = [c for c in reversed(cls.__mro__) if c is not object]
    if host not in chain:
        chain = [host, *chain]
    names = _names(graph)
    hints = _hints_code(graph, boolean, kp)
    tail = "\n\n".join([_formula_code(graph, kp, boolean, names, bool(B.agents_first)), hints,
                        _entry_code(graph, params, cls.__name__, bool(B.agents_first), "HB" in hints, max_agents,
                                    tuple(arrays), spec_name)])
    packages = tuple(dict.fromkeys(["strelc", *(c.__module__.split(".")[0] for c in chain)]))
    pool = shake.build_pool([*(c.__module__ for c in chain), _ENTRY_MODULE], packages)
    single = _filter_forms(pool, graph, B, kp, boolean, forms.team_sizes(max_agents))
    instances = {c.__name__: [k.__name__ for k in c.__mro__ if k is not object]
                 for c in ([cls, host] if "HB = " in tail else [cls])}
    kept, used, attrs = _specialise(pool, kp, ast.parse(tail), instances, single)
    clash = shake.conflicts(pool, kept)
    if clash:
        where = "; ".join(f"{k} in {', '.join(u.module for u in us)}" for k, us in clash.items())
        raise AssertionError(f"codegen: copied modules define the same name differently: {where}")
    imports, bodies = _copied(pool, kept, attrs, instances)
    parts = [_docstring(graph, params, backend, spec_name, document, max_agents, tuple(arrays)),
             "from __future__ import annotations",
             "\n".join(dict.fromkeys(["import math", *imports, *_SUPPORT_IMPORTS])),
             _support(used), *bodies, tail]
    return "\n\n".join(p.strip("\n") for p in parts if p.strip()) + "\n"  # one blank line: a compact document


def _host_class() -> type:
    from strelc.backends.numpy import NumpyBackend

    return NumpyBackend


# -------------------------------------------------------------------- copied source

def _form_tables(pool: shake.Pool) -> dict[int, tuple[shake.Unit, tuple[Form, ...]]]:
    """The pool's module-level form tables: id(unit) -> (unit, the table object)."""
    out = {}
    for u in pool.units:
        if isinstance(u.node, ast.Assign | ast.AnnAssign) and len(u.defines) == 1:
            value = getattr(importlib.import_module(u.module), u.defines[0], None)
            if isinstance(value, tuple) and value and all(isinstance(f, Form) for f in value):
                out[id(u)] = (u, value)
    return out


def _filter_forms(pool: shake.Pool, graph: ir.Graph, B: Any, kp: Params, boolean: bool,
                  agents: Sequence[int]) -> dict[str, dict[str, Any]]:
    """Drop from each form table the forms no node of the spec can pick (on B, or on the host
    backend for the host-side hint arithmetic); the tables left with one form that always applies
    -> its fields (``select`` on them is decided at compile time)."""
    single: dict[str, dict[str, Any]] = {}
    triples = hinted_reaches(graph)
    calls = node_calls(graph, graph.live(), boolean)
    hints = {i: _reach_hints(graph, x1, x2, kp) for i, x1, x2 in triples}
    possible = forms.tables_for(calls, B, kp, hints, agents)
    if triples:
        host_calls = node_calls(graph, host_closure(graph, hint_operands(triples)), boolean)
        for k, v in forms.tables_for(host_calls, _host_class()(), kp, {}, agents).items():
            forms.merge(possible, k, v)
    for u, table in _form_tables(pool).values():
        if id(table) not in possible:
            continue
        assert isinstance(u.node, ast.Assign | ast.AnnAssign)
        value = u.node.value
        assert isinstance(value, ast.Tuple), f"codegen: form table {u.defines[0]} is not a tuple literal"
        keep = possible[id(table)]
        if any(e.lineno == value.lineno for e in value.elts):
            raise AssertionError(f"codegen: write the forms of {u.defines[0]} one per line")
        kept = [(e, f) for e, f in zip(value.elts, table, strict=True) if f.name in keep]
        last, form = kept[-1]
        if keep[form.name] and isinstance(last, ast.Call) and len(last.args) > 1:
            last.args[1] = ast.Name("always", ast.Load())  # it applies wherever select asks it
        lines = u.text.split("\n")
        for e, f in reversed(list(zip(value.elts, table, strict=True))):
            span = slice(e.lineno - 1 - u.start, (e.end_lineno or e.lineno) - u.start)
            if f.name not in keep:
                lines[span] = []
            elif e is last and keep[f.name]:
                lines[span] = [" " * e.col_offset + ast.unparse(e) + ","]
        value.elts = [e for e, _ in kept]
        u.text = "\n".join(lines)
        if len(kept) == 1 and keep[form.name]:
            single[u.defines[0]] = {"name": form.name, "layout": form.layout}
    return single


def _reach_hints(graph: ir.Graph, x1: int, x2: int | None, kp: Params) -> forms.ReachHints:
    """What is known of a hinted reach's hint.  Under exact semantics an operand that is surely
    steady (label tests, truth values, their negations, minima and maxima) takes only the values
    +-rho_max: the host-table form's test (at most ``MAX_GROUPS`` values, all finite) then holds
    for every team, and the forms after it are left out."""
    steady = _steady(graph, x1) and (x2 is None or _steady(graph, x2))
    values = (kp.rho_max, -kp.rho_max) if steady and kp.beta is None else None
    return forms.ReachHints(not _steady(graph, x1), x2 is not None, values)


def _steady(graph: ir.Graph, i: int) -> bool:
    """Is host-known node ``i`` surely the same finite value at every step (so its reach always gets
    a hint)?  Label tests, truth values and their negations, minima and maxima are."""
    return all(isinstance(graph[j], ir.Attr | ir.Truth | ir.Neg | ir.NaryMax | ir.NaryMin)
               for j in host_closure(graph, [i]))


def _specialise(pool: shake.Pool, kp: Params, tail: ast.Module, instances: Mapping[str, Sequence[str]],
                single: Mapping[str, Mapping[str, Any]]) -> tuple[set[int], set[str], set[str]]:
    """Fold each top-level function on the module's fixed parameters (``PARAMS``), on the
    arguments every kept call gives it the same constant and on the few constants others can
    take (``variant``), without the parameters it no longer reads, until nothing changes; then
    what the generated code reaches (:func:`strelc.codegen.shake.reachable`)."""
    units = {u.defines[0]: u for u in pool.units if isinstance(u.node, ast.FunctionDef)}
    original: dict[str, tuple[ast.FunctionDef, str]] = {
        k: (u.node, u.text) for k, u in units.items() if isinstance(u.node, ast.FunctionDef)}
    values = {f.name: getattr(kp, f.name) for f in dataclasses.fields(Params)}
    applied: dict[str, dict[str, Any]] = {}
    choices: dict[str, dict[str, frozenset[Any]]] = {}
    dead: dict[str, set[str]] = {}
    written = {k: v[0] for k, v in original.items()}
    kept, used, attrs = shake.reachable(pool, *shake.references(tail), instances)
    first = set(kept)  # what the code reaches before folding: each pass folds all of it again
    for _ in range(50):  # folding only removes calls: each pass folds what the previous one kept
        live = [k for k, u in units.items() if id(u) in first and k in original]
        nodes = {k: fold.substitute(original[k][0], applied[k]) if k in applied else original[k][0] for k in live}
        nodes = {k: fold.drop_parameters(fn, dead, written) for k, fn in nodes.items()}
        folded = fold.fold_functions(nodes, values, choices, single)
        for k in live:
            u, fn = units[k], folded.get(k, nodes[k])
            if fn is original[k][0]:
                u.node, u.text = original[k]
                continue
            u.node = fn
            text = original[k][1]
            lead = [line for line in text.split("\n")[: fn.lineno - 1 - len(fn.decorator_list) - u.start]
                    if line.lstrip().startswith("#")]
            u.text = "\n".join([*lead, ast.unparse(fn)])
        kept, used, attrs = shake.reachable(pool, *shake.references(tail), instances)
        calls = {k: folded.get(k, nodes[k]) for k in live if id(units[k]) in kept}
        code: list[ast.AST] = [u.node for u in pool.units if id(u) in kept]
        runs = {e.args[2].id for u in pool.units if id(u) in kept and isinstance(u.node, ast.Assign | ast.AnnAssign)
                for e in ast.walk(u.node) if isinstance(e, ast.Call) and isinstance(e.func, ast.Name)
                and e.func.id == "Form" and len(e.args) > 2 and isinstance(e.args[2], ast.Name)}
        consts, sets = fold.split_choices(fold.argument_choices(calls, [*code, tail], choices, runs))
        grown = {k: applied.get(k, {}) | v for k, v in consts.items()}
        unread = {k: dead.get(k, set()) | v for k, v in fold.dead_parameters(calls, [*code, tail]).items()}
        if (all(applied.get(k) == v for k, v in grown.items()) and sets == choices
                and all(dead.get(k) == v for k, v in unread.items())):
            return kept, used, attrs
        applied.update(grown)
        choices = sets
        dead.update(unread)
    raise AssertionError("codegen: folding did not settle")


def _copied(pool: shake.Pool, kept: set[int], attrs: set[str],
            instances: Mapping[str, Sequence[str]]) -> tuple[list[str], list[str]]:
    """(the import lines, one text block per module) of the kept units."""
    imports: list[str] = []
    seen: set[str] = set()
    blocks = []
    for module in pool.modules:
        texts = []
        for u in pool.units:
            if u.module != module or id(u) not in kept:
                continue
            if isinstance(u.node, ast.Import | ast.ImportFrom):
                if u.text not in imports:
                    imports.append(u.text)
                continue
            text = shake.class_text(u, attrs, instances, pool) if isinstance(u.node, ast.ClassDef) else u.text
            key = text if u.defines else f"{module}:{text}"
            if key in seen:
                continue
            seen.add(key)
            texts.append(shake.short_docstrings(text.strip("\n")))
        if texts:
            path = module.replace(".", "/") + ".py"
            blocks.append(f"# {'-' * 20} from {path}\n" + "\n\n".join(texts))  # one blank line: a compact copy
    return imports, blocks


def _support(used: set[str]) -> str:
    """Params (fields only, no validation) and the error classes kept code raises."""
    fields = "\n".join(f"    {f.name}: Any = {f.default!r}" for f in dataclasses.fields(Params))
    parts = [f"# {'-' * 20} support"]
    errors = [e for e in _SUPPORT_ERRORS if e in used]
    if errors:
        parts.append('class StrelError(Exception):\n    """A user error (the spec or the arrays)."""')
        parts += [f"class {e}(StrelError):\n    pass" for e in errors if e != "StrelError"]
    parts.append('@dataclass(frozen=True)\nclass Params:\n    """Semantics parameters (see the module docstring)."""'
                 f"\n{fields}")
    return parts[0] + "\n" + "\n\n".join(parts[1:])


# ---------------------------------------------------------------- generated code

_RESERVED = {"B", "HB", "zero", "signals", "signs", "adjacency", "edges", "hints", "PARAMS", "RHO", "BETA",
             "AGENTS_FIRST", "math", "np"}


def _names(graph: ir.Graph) -> dict[int, str]:
    """A Python name per live node: its let, signal or constant name where it has one, else ``v<i>``;
    unnamed constants are written as literals."""
    import builtins
    import keyword

    taken = set(_RESERVED)
    out: dict[int, str] = {}
    for i in graph.live():
        n = graph[i]
        want = graph.names.get(i) or (n.name if isinstance(n, ir.Signal) else None)
        if isinstance(n, ir.Const) and want is None:
            out[i] = _literal(n.value)
            continue
        name = want if want and want.isidentifier() else f"v{i}"
        if keyword.iskeyword(name) or hasattr(builtins, name) or name in taken:
            name = f"{name}_{i}"
        taken.add(name)
        out[i] = name
    return out


def _literal(v: Any) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "math.nan"
        if math.isinf(v):
            return "math.inf" if v > 0 else "-math.inf"
        return repr(v)
    if isinstance(v, Bound):
        return (f"Bound({_literal(float(v.lo))}, {_literal(float(v.hi))}, lo_open={v.lo_open}, "
                f"hi_open={v.hi_open})")
    return repr(v)


def render(e: Any, names: Mapping[int, str], env: Mapping[str, str] | None = None) -> str:
    """Python source of an expression of :func:`strelc.lower.evaluate.node_call`."""
    env = env or {}

    def r(x: Any, operand: bool = False) -> str:
        if isinstance(x, Val):
            text = names[x.i]
            return f"({text})" if operand and text.startswith("-") else text
        if isinstance(x, Env):
            return env.get(x.name, x.name)
        if isinstance(x, Item):
            return f"{x.table}[{x.key!r}]"
        if isinstance(x, Seq):
            return "[" + ", ".join(r(a) for a in x.items) + "]"
        if isinstance(x, Call):
            if x.fn in OPERATORS:
                text = OPERATORS[x.fn][1].format(*(r(a, True) for a in x.args))
                return f"({text})" if operand else text
            args = [r(a) for a in x.args] + [f"{k}={r(a)}" for k, a in x.kwargs]
            return f"{x.fn}({', '.join(args)})"
        text = _literal(x)
        return f"({text})" if operand and text.startswith("-") else text

    return r(e)


def _comment(graph: ir.Graph, i: int) -> str:
    f = graph.origins.get(i)
    text = spec_text(f) if f is not None else ""
    return textwrap.shorten(text, 100, placeholder=" ...") if text else ""


def _formula_code(graph: ir.Graph, kp: Params, boolean: bool, names: Mapping[int, str], agents_first: bool) -> str:
    lines = []
    consts = [i for i in graph.live() if isinstance(graph[i], ir.Const) and i in graph.names]
    for i in consts:
        lines.append(f"{names[i]} = {_literal(graph[i].value)}  # const")  # type: ignore[union-attr]
    for i, e in node_calls(graph, graph.live(), boolean):
        if isinstance(graph[i], ir.Const):
            continue
        note = _comment(graph, i)
        if note and not isinstance(graph[i], ir.Signal):
            lines.append(f"# {note}")
        lines.append(f"{names[i]} = {render(e, names, {'BETA': repr(kp.beta), 'AGENTS_FIRST': repr(agents_first)})}")
    body = "\n".join(f"    {ln}" for ln in lines)
    return (f"# {'-' * 20} the formula, one line per IR node\n"
            f"PARAMS = {_params_repr(kp)}\nRHO = PARAMS.rho_max\n\n\n"
            "def _formula(signals, signs, adjacency, edges, zero, hints=()):\n"
            f"    \"\"\"The spec's value (*batch, T, N).\"\"\"\n{body}\n    return {names[graph.root]}")


def _hints_code(graph: ir.Graph, boolean: bool, kp: Params) -> str:
    """``_hints(attributes, T, N)``: the host-known reach operands (the embedding's ``reach_hints``)."""
    triples = hinted_reaches(graph)
    if not triples:
        return ""
    keys = graph.attributes()
    wanted = hint_operands(triples)
    order = host_closure(graph, wanted)
    names = {i: (_literal(graph[i].value) if isinstance(graph[i], ir.Const) else f"h{i}") for i in order}  # type: ignore[union-attr]
    lines = [f"signs = host_signs(attributes, {keys!r})", "zero = np.zeros((T, N))"]
    lines += [f"{names[i]} = {render(e, names, {'B': 'HB', 'BETA': repr(kp.beta)})}"
              for i, e in node_calls(graph, order, boolean)
              if not isinstance(graph[i], ir.Const)]
    vals = ", ".join(f"{x}: h{x}" for x in wanted)
    lines.append(f"return collect_hints(HINTED, {{{vals}}})")
    body = "\n".join(f"    {ln}" for ln in lines)
    return (f"HINTED = {triples!r}  # (reach node, rho1 node, rho2 node): operands that read only labels\n\n\n"
            "def _hints(attributes, T, N):\n"
            "    \"\"\"rho1 (and rho2) per agent of each hinted reach, computed with NumPy before the call.\"\"\"\n"
            f"{body}")


def _params_repr(p: Params) -> str:
    args = ", ".join(f"{f.name}={getattr(p, f.name)!r}" for f in dataclasses.fields(Params))
    return f"Params({args})"


def _entry_code(graph: ir.Graph, params: Params, cls_name: str, agents_first: bool, uses_host: bool,
                max_agents: int | None, arrays: tuple[str, ...] = (), spec_name: str = "phi") -> str:
    hinted = bool(hinted_reaches(graph))
    verdict = "values > 0, team > 0" if params.semantics == "boolean" else "values, team"
    host = "HB = NumpyBackend()  # host-side label arithmetic (_hints)\n" if uses_host else ""
    hints = "_hints(attributes, shape[-3], shape[-1])" if hinted else "()"
    restore = ("    values, team = restore(B, values, team, shape[:-3])  # back from the agents-first layout\n"
               if agents_first else "")  # (the backend's layout, strelc/lower/layout.py)
    team_check = ("    if shape[-1] > MAX_AGENTS:  # the forms of larger teams were left out\n"
                  "        raise TraceError(f\"compiled for teams of at most {MAX_AGENTS} agents (strelc compile \"\n"
                  "                         f\"--max-agents); the arrays have {shape[-1]}\")\n"
                  if max_agents is not None else "")
    limit = f"MAX_AGENTS = {max_agents}\n" if max_agents is not None else ""
    if arrays:  # the array parameters: signals constant over time and agents, given per call
        limit += f"ARRAYS = {arrays!r}\n"
    signature = ", params=None" if arrays else ""
    where = f"spec '{spec_name}'"
    with_params = (f"    signals = with_array_params(B, signals, adjacency, ARRAYS, params, {where!r})\n"
                   if arrays else "")
    given = "\n    params[name]: a number or (*pbatch,) array per array parameter (ARRAYS)." if arrays else ""
    return f'''# {'-' * 20} entry point
B = {cls_name}()
{host}SIGNALS = {graph.signals()!r}
EDGES = {graph.edge_functions()!r}
ATTRIBUTES = {graph.attributes()!r}
{limit}

def _core(signals, signs, adjacency, edges, zero, hints=()):
    values = _formula(signals, signs, adjacency, edges, zero, hints)
    return values, team(B, values, PARAMS, {0 if agents_first else -1})


_run = B.jit(_core, static_argnames=("hints",))


def robustness(signals, attributes, adjacency, edges=None{signature}):
    """(values (*batch, T, N), team (*batch, T)) of the spec; arrays of the backend's type.

    signals[name]: (*batch, T, N) float; attributes[name]: (N,) label strings;
    adjacency: (*batch, T, N, N) bool; edges[name]: (*batch, T, N, N) float.{given}
    """
    edges = edges or {{}}
{with_params}    shape = input_shape(B, signals, adjacency, edges, SIGNALS, EDGES)
{team_check}    inp = prepare(B, shape, signal_names=SIGNALS, edge_names=EDGES, attribute_keys=ATTRIBUTES,
                  signals=signals, attributes=attributes, adjacency=adjacency, edges=edges,
                  agents_first={agents_first!r})
    values, team = _run(dict(inp.signals), dict(inp.signs), inp.adjacency, dict(inp.edges), inp.zero,
                        hints={hints})
{restore}    return {verdict}'''


def spec_text(formula: Any) -> str:
    """A formula as STREL text ('' when the printer cannot print it)."""
    try:
        from strelc.syntax.printer import format_formula

        return str(format_formula(formula))
    except (ImportError, AttributeError, TypeError, AssertionError):
        return ""


def spec_document(program: Any, spec_name: str) -> str:
    """The declarations spec ``spec_name`` reads, as written: its constants, its lets, itself."""
    from strelc.syntax import ast as sast
    from strelc.syntax.printer import format_decl

    spec = program.find_spec(spec_name)  # as written: a parametric spec's document shows its parameters
    lets = {let.name for let in program.lets_of(spec.name)}
    decls: Sequence[Any] = program.program.decls
    used = {spec.name} | lets
    consts = {d.name for d in decls if isinstance(d, sast.ConstDecl)}
    text = [format_decl(d) for d in decls if isinstance(d, sast.LetDecl | sast.SpecDecl) and d.name in used]
    mentioned = {c for c in consts if any(_mentions(t, c) for t in text)}
    return "\n".join([*(format_decl(d) for d in decls if isinstance(d, sast.ConstDecl) and d.name in mentioned),
                      *text])


def _mentions(text: str, name: str) -> bool:
    import re

    return re.search(rf"\b{re.escape(name)}\b", text) is not None


def _docstring(graph: ir.Graph, params: Params, backend: str, name: str, document: str,
               max_agents: int | None, arrays: tuple[str, ...] = ()) -> str:
    p = ", ".join(f"{f.name}={getattr(params, f.name)!r}" for f in dataclasses.fields(Params))
    team = f"\nteams: at most {max_agents} agents (strelc compile --max-agents)" if max_agents is not None else ""
    signals = [s for s in graph.signals() if s not in arrays]
    call = "robustness(signals, attributes, adjacency, edges, params)" if arrays else \
        "robustness(signals, attributes, adjacency, edges)"
    if arrays:
        team += f"\narray parameters: {', '.join(arrays)} (params={{name: a number or a (*pbatch,) array}})"
    doc = "\n".join(textwrap.fill(line, 96, subsequent_indent="    ", break_on_hyphens=False)
                    for line in (document or f"spec {name}").splitlines())
    return f'''"""{doc}

STREL monitor of spec {name}, generated by strelc ({backend} backend); regenerate with `strelc compile`.

semantics: {params.semantics}
parameters: {p}
inputs: signals {', '.join(signals) or '-'}; edge attributes {', '.join(graph.edge_functions()) or '-'};
        attributes {', '.join(sorted({a for a, _ in graph.attributes()})) or '-'}{team}

Call ``{call}`` -> (values (*batch, T, N), team (*batch, T)).
``_formula`` computes the spec, one line per node of its lowered formula; above it is what that
code calls, copied from strelc.
"""'''
