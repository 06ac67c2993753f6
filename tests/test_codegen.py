"""`strelc compile`: the generated module imports only the backend library and gives exactly the embedding's values."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from generated import load_module

from strelc.cli import main
from strelc.codegen import generate
from strelc.lower.monitor import compile_monitor
from strelc.traces import Trace, load_npz

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "manet.strel"
TRACE = ROOT / "examples" / "manet_trace.npz"
ALLOWED = {"__future__", "numpy", "scipy", "torch", "jax", "math", "dataclasses", "typing", "collections", "contextlib",
           "functools"}
OPS = """attribute role: {router, endDevice}; signal x, y; edge dist;
spec phi = (F[0, 2] x > 0 | H[0, 1] y < 0.5) & (x > 0 U[0, 2] y > 0)
         & (router -> router reach[dist <= 1.5] somewhere[hops <= 1] abs(x) - sqrt(abs(y)) > -1)
         & (escape[hops > 1] x > -1 | everywhere[dist < 1] max(x, y) ^ 2 >= 0.1)
         & (x > 0 surround[hops <= 1] !endDevice <-> y < 0);"""


def top_imports(text: str) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            out.add((node.module or "").split(".")[0])
    return out


def random_trace(seed: int = 0, T: int = 4, N: int = 5) -> Trace:
    rng = np.random.default_rng(seed)
    q = rng.uniform(0, 2, (2, T, N, 2))
    dist = np.linalg.norm(q[..., :, None, :] - q[..., None, :, :], axis=-1)
    adj = (dist < 1.1) & ~np.eye(N, dtype=bool)
    return Trace({"x": rng.normal(size=(2, T, N)), "y": rng.normal(size=(2, T, N))},
                 {"role": rng.choice(["router", "endDevice"], N)}, adj, {"dist": dist})


def as_np(x: object) -> np.ndarray:
    return x.detach().numpy() if hasattr(x, "detach") else np.asarray(x)  # type: ignore[attr-defined]


@pytest.mark.parametrize("semantics", ["boolean", "robust", "counting"])
def test_numpy_module_equals_embedding(tmp_path: Path, semantics: str) -> None:
    spec_file = tmp_path / "ops.strel"
    spec_file.write_text(OPS)
    out = tmp_path / f"mon_{semantics}.py"
    assert main(["compile", str(spec_file), "--backend", "numpy", "--semantics", semantics, "--beta", "7",
                 "-o", str(out)]) == 0
    text = out.read_text()
    assert top_imports(text) <= ALLOWED and "strelc" not in top_imports(text)
    mod = load_module(out)
    assert f"semantics: {semantics}" in mod.__doc__ and "beta=7.0" in mod.__doc__ and "spec phi =" in mod.__doc__
    tr = random_trace()
    want = compile_monitor(OPS, semantics=semantics, beta=7.0)(tr)
    values, team = mod.robustness(tr.signals, tr.attributes, tr.adjacency, tr.edges)
    np.testing.assert_array_equal(values, want.values)
    np.testing.assert_array_equal(team, want.team)


@pytest.mark.parametrize(("semantics", "beta", "route_count"),
                         [("robust", 5.0, "targets"), ("counting", None, "simple"), ("boolean", None, "targets")])
def test_module_on_twelve_agents_equals_embedding(tmp_path: Path, semantics: str, beta: float | None,
                                                  route_count: str) -> None:
    """Twelve agents take the sparse-block forms, simple route counts the exponential counter: the forms
    and branches the module keeps are the ones the embedding takes."""
    from generated import load_source

    m = compile_monitor(OPS, semantics=semantics, beta=beta, route_count=route_count)
    mod = load_source(generate(m), tmp_path / f"twelve_{semantics}.py")
    assert ("def _count_reach(" in generate(m)) == (route_count == "simple")
    tr = random_trace(seed=3, T=3, N=12)
    values, team = mod.robustness(tr.signals, tr.attributes, tr.adjacency, tr.edges)
    want = m(tr)
    np.testing.assert_array_equal(values, want.values)
    np.testing.assert_array_equal(team, want.team)


def on_case_study(mod: Any, m: Any) -> tuple[Any, Any]:
    """(the module's (values, team), the embedding's result) on the case-study trace, in the backend's arrays."""
    tr = load_npz(TRACE)
    B = m._B
    sig = {k: B.asarray(v) for k, v in tr.signals.items()}
    edg = {k: B.asarray(v) for k, v in tr.edges.items()}
    adj = B.asbool(tr.adjacency)
    return mod.robustness(sig, tr.attributes, adj, edg), m.robustness(sig, tr.attributes, adj, edg)


@pytest.mark.parametrize("backend", ["torch", "jax"])
def test_torch_and_jax_modules_equal_embedding(tmp_path: Path, backend: str) -> None:
    pytest.importorskip(backend)
    out = tmp_path / f"manet_{backend}.py"
    assert main(["compile", str(SPEC), "--backend", backend, "--semantics", "counting", "--beta", "10",
                 "-o", str(out)]) == 0
    assert top_imports(out.read_text()) <= ALLOWED
    mod = load_module(out)
    m = compile_monitor(str(SPEC), backend=backend, semantics="counting", beta=10.0)
    (values, team), want = on_case_study(mod, m)
    tr = load_npz(TRACE)
    np.testing.assert_allclose(as_np(values), as_np(want.values), rtol=0, atol=1e-12)
    np.testing.assert_allclose(as_np(team), as_np(want.team), rtol=0, atol=1e-12)
    ref = compile_monitor(str(SPEC), semantics="counting", beta=10.0)(tr)
    np.testing.assert_allclose(as_np(values), ref.values, atol=1e-9)


def test_embedding_source_is_the_same_text() -> None:
    m = compile_monitor(str(SPEC), semantics="robust")
    src = generate(m)
    assert "def robustness(signals, attributes, adjacency, edges=None):" in src
    call = ("v7 = reach(B, v4, v6, adjacency, edges['dist'], Bound(0.0, 2.0, lo_open=False, hi_open=False), PARAMS, "
            "hint(hints, 7), False)")
    assert call in src
    assert "    connected = temporal(B, v8, 3, 13, past=False, reduce='min', beta=None)\n" in src
    assert "    # G[3, 13] (role == endDevice -> (role == endDevice) reach[dist <= 2] (role == router))\n" in src
    assert src.startswith('"""const safe = 0.15;\nconst range = 2;\n')
    assert "spec phi = collision_free & connected & at_goal;" in src.split("\n\n")[0]
    compile(src, "<generated>", "exec")


def defs_unreachable(text: str, root: str = "robustness") -> set[str]:
    """The functions, classes and methods of a module that no path of names and attribute reads from
    ``root`` (and from the module's top-level statements) reaches."""
    tree = ast.parse(text)
    defs: dict[str, list[ast.AST]] = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.ClassDef):
            defs.setdefault(node.name, []).append(node)
            if isinstance(node, ast.ClassDef):
                for m in node.body:
                    if isinstance(m, ast.FunctionDef) and not m.name.startswith("__"):
                        defs.setdefault("." + m.name, []).append(m)
    statements = [n for n in tree.body if not isinstance(n, ast.FunctionDef | ast.ClassDef)]
    seen: set[str] = set()
    todo = [root]
    for st in statements:  # module-level code runs: what it names is used (B = TorchBackend(), _run = B.jit(...))
        todo += [n.id for n in ast.walk(st) if isinstance(n, ast.Name)]
        todo += ["." + n.attr for n in ast.walk(st) if isinstance(n, ast.Attribute)]
    while todo:
        name = todo.pop()
        if name in seen or name not in defs:
            continue
        seen.add(name)
        for node in defs[name]:
            parts = [node] if not isinstance(node, ast.ClassDef) else [
                *node.bases, *node.decorator_list,
                *(m for m in node.body if not isinstance(m, ast.FunctionDef) or m.name.startswith("__"))]
            for part in parts:
                todo += [n.id for n in ast.walk(part) if isinstance(n, ast.Name)]
                todo += ["." + n.attr for n in ast.walk(part) if isinstance(n, ast.Attribute)]
    return {k.lstrip(".") for k in defs} - {k.lstrip(".") for k in seen}


#: Line limits of the case study's module for a team of any size.  jax meets the 800 target; NumPy
#: and torch also carry the forms of teams above 8 agents (NumPy's exact-size blocks and, from 200
#: agents, the ball sweep; torch's padded blocks and, from 200 agents, the ball form with the NumPy
#: ball sweep it runs on the host), which ``--max-agents 8`` leaves out (below 830).
ANY_TEAM = {"numpy": 1100, "numpy32": 1100, "torch": 1300, "jax": 800}


@pytest.mark.parametrize("backend", ["numpy", "torch", "jax", "numpy32"])
def test_module_holds_only_what_it_calls(tmp_path: Path, backend: str) -> None:
    """Every def of the module is reachable from robustness; the case study and a one-operator spec
    stay small (the kernels and forms the spec cannot reach are left out)."""
    if backend in ("torch", "jax"):
        pytest.importorskip(backend)
    simple = tmp_path / "f.strel"
    simple.write_text("signal x; spec phi = F[0,2] x > 0;")
    sizes = {}
    for spec, flags, limit in ((SPEC, [], ANY_TEAM[backend]), (SPEC, ["--max-agents", "8"], 830), (simple, [], 300)):
        out = tmp_path / f"{spec.stem}_{backend}_{len(flags)}.py"
        assert main(["compile", str(spec), "--backend", backend, *flags, "-o", str(out)]) == 0
        text = out.read_text()
        assert defs_unreachable(text) == set(), spec
        sizes[spec.stem, len(flags)] = len(text.splitlines())
        assert sizes[spec.stem, len(flags)] < limit, (spec, flags, sizes)
        for absent in ("def escape(", "def until(", "def _simple_reach_counts(", "def _count_reach("):
            assert absent not in text, (spec, absent)
    simple_text = (tmp_path / f"f_{backend}_0.py").read_text()
    assert "def reach(" not in simple_text and "class Bound" not in simple_text
    small = (tmp_path / f"manet_{backend}_2.py").read_text()
    for large in ("def np_ball(", "def np_sweep_blocks(", "def _sweep_blocks(", "def _static_sweep(",
                  "def _sorted_sweep("):
        assert large not in small, large


@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_module_for_a_team_size_equals_embedding_and_refuses_larger_teams(tmp_path: Path, backend: str) -> None:
    """``--max-agents 7`` keeps only the forms teams of up to 7 agents take: the case study's values
    are the embedding's bit for bit, and a larger team is a one-line error, not a wrong value."""
    pytest.importorskip(backend)
    out = tmp_path / f"manet7_{backend}.py"
    assert main(["compile", str(SPEC), "--backend", backend, "--max-agents", "7", "-o", str(out)]) == 0
    mod = load_module(out)
    assert "teams: at most 7 agents" in mod.__doc__
    m = compile_monitor(str(SPEC), backend=backend)
    B = m._B
    (values, team), want = on_case_study(mod, m)
    np.testing.assert_array_equal(as_np(values), as_np(want.values))
    np.testing.assert_array_equal(as_np(team), as_np(want.team))
    big = random_trace(seed=1, T=3, N=9)
    labels = {"role": np.array(["router", "endDevice", "coordinator"] * 3)}
    signals = {"x": big.signals["x"], "y": big.signals["y"], "nearest": big.signals["x"]}
    with pytest.raises(mod.TraceError, match=r"at most 7 agents \(strelc compile --max-agents\); the arrays have 9"):
        mod.robustness({k: B.asarray(v) for k, v in signals.items()}, labels, B.asbool(big.adjacency),
                       {"dist": B.asarray(big.edges["dist"])})
    assert issubclass(mod.TraceError, mod.StrelError)


def test_max_agents_must_be_positive(capsys: pytest.CaptureFixture[str]) -> None:
    from strelc.codegen import generate
    from strelc.diagnostics import StrelError

    assert main(["compile", str(SPEC), "--max-agents", "0"]) == 2
    assert "expected a positive number of agents, got '0'" in capsys.readouterr().err

    with pytest.raises(StrelError, match="max_agents must be a positive integer"):
        generate(compile_monitor(str(SPEC)), max_agents=0)


def test_registered_backend_module_equals_embedding(tmp_path: Path) -> None:
    """A backend registered by the test suite (tests/float32_backend.py) is copied like the built-in ones."""
    out = tmp_path / "mon32.py"
    assert main(["compile", str(SPEC), "--backend", "numpy32", "--semantics", "counting", "--beta", "10",
                 "-o", str(out)]) == 0
    text = out.read_text()
    assert "class Float32Backend(NumpyBackend):" in text and top_imports(text) <= ALLOWED
    mod = load_module(out)
    m = compile_monitor(str(SPEC), backend="numpy32", semantics="counting", beta=10.0)
    tr = load_npz(TRACE)
    sig = {k: m._B.asarray(v) for k, v in tr.signals.items()}
    edg = {k: m._B.asarray(v) for k, v in tr.edges.items()}
    want = m.robustness(sig, tr.attributes, tr.adjacency, edg)
    values, team = mod.robustness(sig, tr.attributes, tr.adjacency, edg)
    assert values.dtype == np.float32
    np.testing.assert_array_equal(values, want.values)
    np.testing.assert_array_equal(team, want.team)


def test_a_backend_registered_by_factory_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    from float32_backend import Float32Backend

    from strelc.backends import register, unregister

    register("numpy32_made", lambda: Float32Backend())
    try:
        assert main(["compile", str(SPEC), "--backend", "numpy32_made"]) == 1
        assert "register the class itself" in capsys.readouterr().err
    finally:
        unregister("numpy32_made")


def test_compile_to_stdout_and_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["compile", str(SPEC)]) == 0
    out = capsys.readouterr().out
    assert out.startswith('"""const safe = 0.15;') and "generated by strelc (numpy backend)" in out
    assert main(["compile", str(SPEC), "--spec", "nope"]) == 1
    assert "no spec named 'nope'" in capsys.readouterr().err
    assert main(["compile", str(SPEC), "--beta", "-1"]) == 1
    assert "beta must be a positive number" in capsys.readouterr().err


def test_compile_names_the_spec_it_picks_among_several(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "two.strel"
    f.write_text("signal x;\nspec a = x > 0;\nspec b = F[0, 1] x > 0;\n")
    assert main(["compile", str(f)]) == 0
    captured = capsys.readouterr()
    assert f"note: {f} has specs a, b; compiling 'b' (choose with --spec)" in captured.err
    assert main(["compile", str(f), "--spec", "a"]) == 0
    assert "note:" not in capsys.readouterr().err


SWEEP = """attribute role: {router, endDevice}; signal x, y; edge dist;
let above(c) = x > c;
spec sweep(th, d) = F[0, 2] above(th) & (router reach[dist <= d] y < 2 * th);"""


@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_module_takes_array_parameters_as_the_monitor_does(tmp_path: Path, backend: str) -> None:
    """A threshold left as an array argument: ``robustness(..., params={"th": ...})`` on a batched
    trace and a (3, 1) sweep gives the embedding's (3, 2, T, N) values; the errors are the monitor's."""
    from generated import load_source

    from strelc.diagnostics import TraceError

    m = compile_monitor(SWEEP, backend=backend, beta=4.0, params={"d": 1.5}, array_params=["th"])
    mod = load_source(generate(m), tmp_path / f"sweep_{backend}.py")
    assert "array parameters: th" in mod.__doc__ and "signals x, y;" in mod.__doc__
    tr = random_trace()
    if backend == "torch":
        import torch

        conv: Any = torch.as_tensor
        tr = Trace({k: conv(v) for k, v in tr.signals.items()}, tr.attributes, conv(tr.adjacency),
                   {k: conv(v) for k, v in tr.edges.items()})
    else:
        conv = np.asarray
    ths = conv(np.array([[-0.5], [0.2], [1.1]]))
    want = m(tr, params={"th": ths})
    values, team = mod.robustness(tr.signals, tr.attributes, tr.adjacency, tr.edges, params={"th": ths})
    assert tuple(values.shape) == (3, 2, 4, 5)
    np.testing.assert_array_equal(as_np(values), as_np(want.values))
    np.testing.assert_array_equal(as_np(team), as_np(want.team))
    one = compile_monitor(SWEEP, backend=backend, beta=4.0, params={"d": 1.5, "th": 1.1})(tr)
    np.testing.assert_allclose(as_np(values[2]), as_np(one.values), rtol=0, atol=1e-12)
    with pytest.raises(TraceError, match="missing the values of array parameter 'th'"):
        m(tr)
    with pytest.raises(mod.TraceError, match="spec 'sweep': missing the values of array parameter 'th'"):
        mod.robustness(tr.signals, tr.attributes, tr.adjacency, tr.edges)
