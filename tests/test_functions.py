"""Functions in terms: exp, log, pow, sin, cos (with abs, sqrt): values on every backend and in
generated modules, constant folding and its errors, gradients, and non-finite values reported."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import reference as ref
from generated import load_source
from test_gradients import case, check_finite_differences, gradients

import strelc
from strelc.cli import main
from strelc.codegen import generate
from strelc.lower.config import Params
from strelc.traces import Trace, save_npz

HEAD = "attribute role: {a, b, c};\nsignal x, y;\nedge w;\n"
TERM = "exp(x) - log(y^2 + 1) + pow(abs(x), 1.5) + 2 * sin(x) * cos(y) - sqrt(x^2 + y^2)"


def _numpy_term(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.exp(x) - np.log(y**2 + 1) + np.abs(x) ** 1.5 + 2 * np.sin(x) * np.cos(y) - np.sqrt(x**2 + y**2)


@pytest.mark.parametrize("backend", ["numpy", "torch", "jax"])
def test_values_on_every_backend_and_in_generated_modules(backend: str, tmp_path: Path) -> None:
    pytest.importorskip(backend)
    tr = ref.random_trace(np.random.default_rng(2), 4, 5)
    text = HEAD + f"spec p = {TERM} > 0.5;"
    want = _numpy_term(tr.signals["x"], tr.signals["y"]) - 0.5
    m = strelc.compile(text, backend=backend)
    B = m._B
    args = ({k: B.asarray(v) for k, v in tr.signals.items()}, tr.attributes, B.asbool(tr.adjacency),
            {k: B.asarray(v) for k, v in tr.edges.items()})
    np.testing.assert_allclose(np.asarray(B.to_numpy(m.robustness(*args).values)), want, rtol=1e-12, atol=1e-12)
    mod = load_source(generate(m), tmp_path / f"functions_{backend}.py")
    np.testing.assert_allclose(np.asarray(B.to_numpy(mod.robustness(*args)[0])), want, rtol=1e-12, atol=1e-12)


def test_against_the_reference_under_every_semantics() -> None:
    text = HEAD + f"spec p = G[0, 2] ({TERM} > 0) | (x > 0) reach[hops <= 1] (sin(y) < cos(x));"
    f = strelc.check(text).spec("p").formula
    for semantics in ("robust", "counting"):
        m = strelc.compile(text, semantics=semantics)
        for seed in range(3):
            tr = ref.random_trace(np.random.default_rng(seed), 4, 4)
            np.testing.assert_allclose(m(tr).values, ref.evaluate(f, tr, Params(semantics=semantics)), atol=1e-12)


@pytest.mark.parametrize(("const", "value"), [
    ("exp(1)", np.e), ("log(exp(2))", 2.0), ("pow(2, 10)", 1024.0), ("sin(0) + cos(0)", 1.0), ("pow(4, 0.5)", 2.0),
])
def test_constants_fold(const: str, value: float) -> None:
    c = strelc.check(f"signal x;\nconst c = {const};\nspec p = x > c;")
    assert c.decls.constants["c"] == pytest.approx(value, rel=1e-15)
    assert strelc.check(f"signal x;\nspec p = x > {const};").spec("p").formula.right.value == pytest.approx(value)


@pytest.mark.parametrize(("snippet", "column", "message"), [
    ("spec p = x > log(0);", 14, "logarithm of a number <= 0 (0)"),
    ("spec p = x > log(1 - 3);", 14, "logarithm of a number <= 0 (-2)"),
    ("spec p = x > exp(1000);", 14, "'exp' has no real value here (math range error)"),
    ("spec p = x > pow(-8, 1 / 3);", 14, "'^' has no real value here (math domain error)"),
    ("spec p = exp(x, 1) > 0;", 10, "exp() takes exactly 1 argument, got 2"),
    ("spec p = pow(x) > 0;", 10, "pow() takes exactly 2 arguments, got 1"),
    ("spec p = lg(x) > 0;", 10, "unknown function 'lg'; did you mean 'log'? "
     "(known: abs, sqrt, min, max, exp, log, pow, sin, cos)"),
    ("let sin(d) = x > d;\nspec p = x > 0;", 5, "'sin' is a built-in function and cannot name a let"),
])
def test_errors(snippet: str, column: int, message: str) -> None:
    with pytest.raises(strelc.StrelError) as e:
        strelc.check("signal x;\n" + snippet)
    d = e.value.diagnostics[0]
    assert (d.line, d.column, d.message) == (snippet.count("\n") + 2 - ("let" in snippet), column, message)


@pytest.mark.parametrize("semantics", ["robust", "counting"])
def test_gradients_torch_jax_and_finite_differences(semantics: str) -> None:
    text = ("attribute role: {router, endDevice}; signal x, y; edge dist;\n"
            "spec phi = G[0, 2] (exp(x) - log(y^2 + 1) > 0.5) & somewhere[dist <= 1.5] (sin(x) + pow(cos(y), 3) > 0)"
            " | F[0, 1] (sqrt(x^2 + y^2) < 1.2);")
    c = case(6)
    g = gradients(text, semantics, 8.0, c)
    assert np.abs(g["x"]).sum() > 0 and np.abs(g["y"]).sum() > 0
    check_finite_differences(text, semantics, 8.0, c, g)


@pytest.mark.parametrize(("term", "why", "value"), [
    ("log(x)", "the logarithm of a number <= 0", "nan"),
    ("log(x + 2)", "the logarithm of a number <= 0", "-inf"),
    ("exp(1000 * y)", "overflow", "inf"),
    ("pow(x, 0.5)", "no real value (a negative base to a fractional power) or overflow", "nan"),
])
def test_non_finite_values_are_reported_at_the_term(term: str, why: str, value: str, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    x, y = np.ones((3, 2)), np.ones((3, 2))
    x[1, 1] = -2.0
    (tmp_path / "s.strel").write_text(f"signal x, y;\nspec p = F[0, 2] ({term} > 0);\n")
    save_npz(tmp_path / "t.npz", Trace({"x": x, "y": y}, {}, np.zeros((3, 2, 2), bool), {}))
    assert main(["monitor", str(tmp_path / "s.strel"), str(tmp_path / "t.npz")]) == 1
    err = capsys.readouterr().err
    at = "t=0, agent 1" if "y" in term else "t=1, agent 2"
    assert err.splitlines()[0] == (f"{tmp_path / 's.strel'}:2:19: error: term '{term}' is {value} at {at} ({why}); "
                                   "the monitor would return inf or NaN")
