"""Untimed temporal operators (``F phi``, ``phi U psi``, ...): [0, inf], read to the end of the trace.

Values by hand, against the brute-force reference (tests/reference.py) on every backend and in
generated modules, gradients (torch == jax == finite differences), round trips, and the
synthesis error for a spec with no bounded horizon.
"""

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
from strelc.syntax.parser import parse_formula
from strelc.syntax.printer import format_formula
from strelc.traces import Trace

HEAD = "attribute role: {a, b, c};\nsignal x, y;\nedge w;\n"
UNTIMED = ["F x > 0", "G y < 0.5", "O x > 0", "H y > -1", "x > 0 U y > 0", "x > 0 S y > 0",
           "F G (x > 0 | y > 0)", "G (x > 0 -> F y > 0)", "O (x > 0 U y > 0) & H F x > -1"]

# x = (1, -2, 3, -1), y = (-1, -1, 2, -3) at one agent; each operator's value at t = 0..3, by hand:
# F: max over [t, 3]; G: min over it; O, H: over [0, t]; U, S: the best witness, phi1 before it.
HAND = [
    ("F x > 0", [3, 3, 3, -1]),
    ("G x > 0", [-2, -2, -1, -1]),
    ("O x > 0", [1, 1, 3, 3]),
    ("H x > 0", [1, -2, -2, -2]),
    ("x > 0 U y > 0", [-1, -1, 2, -3]),
    ("x > 0 S y > 0", [-1, -1, 2, -1]),
]


def _line() -> Trace:
    x = np.array([[1.0], [-2.0], [3.0], [-1.0]])
    y = np.array([[-1.0], [-1.0], [2.0], [-3.0]])
    return Trace({"x": x, "y": y}, {"role": np.array(["a"])}, np.zeros((4, 1, 1), bool), {"w": np.zeros((4, 1, 1))})


@pytest.mark.parametrize(("text", "want"), HAND)
def test_hand_worked_values(text: str, want: list[float]) -> None:
    got = strelc.compile(HEAD + f"spec p = {text};")(_line()).values[:, 0]
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("text", UNTIMED)
def test_untimed_is_zero_to_inf_and_round_trips(text: str) -> None:
    f = parse_formula(text)
    bounded = text.replace("F ", "F[0, inf] ").replace("G ", "G[0, inf] ").replace("O ", "O[0, inf] ")
    bounded = bounded.replace("H ", "H[0, inf] ").replace(" U ", " U[0, inf] ").replace(" S ", " S[0, inf] ")
    assert parse_formula(bounded) == f
    printed = format_formula(f)
    assert "[" not in printed and parse_formula(printed) == f


@pytest.mark.parametrize("text", UNTIMED)
@pytest.mark.parametrize("semantics", ["boolean", "robust", "counting"])
def test_untimed_equals_the_reference(text: str, semantics: str) -> None:
    checked = strelc.check(HEAD + f"spec p = {text};").spec("p")
    m = strelc.compile(HEAD + f"spec p = {text};", semantics=semantics)
    for seed in range(4):
        tr = ref.random_trace(np.random.default_rng(seed), 3, 2 + 2 * seed)
        want = ref.evaluate(checked.formula, tr, Params(semantics=semantics))
        got = m(tr).values
        if semantics == "boolean":
            np.testing.assert_array_equal(got, want > 0)
        else:
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("backend", ["torch", "jax"])
def test_untimed_on_torch_jax_and_in_generated_modules(backend: str, tmp_path: Path) -> None:
    pytest.importorskip(backend)
    text = HEAD + "spec p = G (x > 0 -> F y > 0) & x > -1 U y > 0 | O H x > 0.5;"
    tr = ref.random_trace(np.random.default_rng(5), 4, 7)
    want = strelc.compile(text)(tr).values
    m = strelc.compile(text, backend=backend)
    B = m._B
    args = ({k: B.asarray(v) for k, v in tr.signals.items()}, tr.attributes, B.asbool(tr.adjacency),
            {k: B.asarray(v) for k, v in tr.edges.items()})
    np.testing.assert_allclose(np.asarray(B.to_numpy(m.robustness(*args).values)), want, atol=1e-12)
    mod = load_source(generate(m), tmp_path / f"untimed_{backend}.py")
    values, _ = mod.robustness(*args)
    np.testing.assert_allclose(np.asarray(B.to_numpy(values)), want, atol=1e-12)


@pytest.mark.parametrize("semantics", ["robust", "counting"])
def test_untimed_gradients(semantics: str) -> None:
    text = ("attribute role: {router, endDevice}; signal x, y; edge dist;\n"
            "spec phi = G (endDevice -> F x > 0.3) & (x > -1 U y > 0) & H somewhere[dist <= 1.5] y < 1;")
    c = case(4)
    g = gradients(text, semantics, 8.0, c, jit=True)
    assert np.abs(g["x"]).sum() > 0 and np.abs(g["y"]).sum() > 0
    check_finite_differences(text, semantics, 8.0, c, g)


def test_check_prints_unbounded_and_synthesis_refuses(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "u.strel"
    spec.write_text(Path("examples/manet.strel").read_text().replace("F[12, 13]", "F"))
    assert main(["check", str(spec)]) == 0
    assert capsys.readouterr().out == "phi: horizon unbounded\n"
    toml = tmp_path / "s.toml"
    toml.write_text(Path("examples/manet/scenario.toml").read_text().replace("manet.strel", str(spec))
                    .replace("../", ""))
    code = main(["synth", str(toml), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 1
    assert "error: spec 'phi' needs a bounded horizon: an interval to inf ('F' at line 21, column" in err
    assert not (tmp_path / "out").exists()
