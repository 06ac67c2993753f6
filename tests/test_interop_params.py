"""What ``strelc import`` takes from MoonLight's own scripts: parametric formulas, real time bounds,
names that are strelc keywords, the default distance, integer-coded attributes; and the export of
parametric specs back (no MoonLight needed; tests/test_moonlight_scripts.py runs MoonLight)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import strelc
from strelc.cli import main
from strelc.diagnostics import StrelError
from strelc.interop import export_mls, import_mls
from strelc.interop.mls_import import convert_mls
from strelc.syntax import ast
from strelc.syntax.printer import format_program
from strelc.traces import Trace

ROOT = Path(__file__).resolve().parents[1]
TEMPORAL = "signal { real x; real y; }\ndomain minmax;\n"
SPATIAL = "signal { real A; }\nspace { edges { int hop; } }\ndomain minmax;\n"


def test_parametric_formulas_become_parametric_specs_and_lets() -> None:
    prog = import_mls(TEMPORAL + "formula phi1(real LB, real UB) = globally [LB, UB] (x >= y);\n"
                      "formula near(real d) = (x < d);\nformula both(int k) = eventually [0, k] near(2);\n")
    assert format_program(prog) == ("signal x, y;\nspec phi1(LB, UB) = G[LB, UB] (x >= y);\nlet near(d) = x < d;\n"
                                    "spec both(k) = F[0, k] near(2);\n")
    rng = np.random.default_rng(3)
    tr = Trace({"x": rng.normal(size=(8, 1)), "y": rng.normal(size=(8, 1))}, {}, np.zeros((8, 1, 1), bool), {})
    got = strelc.compile(strelc.check(prog), spec="both", params={"k": 3})(tr).values
    want = strelc.compile("signal x, y;\nspec w = F[0, 3] (x < 2);")(tr).values
    np.testing.assert_array_equal(got, want)


def test_real_time_bounds_are_time_units_with_a_note() -> None:
    imp = convert_mls(TEMPORAL + "formula future = globally [0, 0.2] (x > y);\n", "m.mls")
    assert format_program(imp.program) == "signal x, y;\nspec future = G[0, 0.2] (x > y);\n"
    (note,) = imp.notes
    assert note.render().splitlines()[0] == (
        "m.mls:3:31: note: time bound 0.2 is read in the trace's time units: monitor on a trace with sampling times "
        "('time' or 'dt', docs/traces.md), as MoonLight's signals are in continuous time")
    # with dt = 0.1, [0, 0.2] is three samples: the min of x - y over them
    x, y = np.array([[3.0], [1.0], [2.0], [5.0], [4.0]]), np.zeros((5, 1))
    tr = Trace({"x": x, "y": y}, {}, np.zeros((5, 1, 1), bool), {}, time=np.arange(5) * 0.1)
    assert np.asarray(strelc.compile(strelc.check(imp.program))(tr).values)[:, 0].tolist() == [1.0, 1.0, 2.0, 4.0, 4.0]


def test_a_keyword_name_is_renamed_with_a_note(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mls = tmp_path / "pattern.mls"
    mls.write_text(SPATIAL + "formula low = (A <= 0.5);\nformula surround = low & (low reach[0, 3] (A > 0.5));\n"
                   "formula F = !surround;\n")
    out = tmp_path / "pattern.strel"
    assert main(["import", str(mls), "-o", str(out)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == [f"{mls}:5:1: note: 'surround' is a strelc keyword: renamed 'surround_'",
                   f"{mls}:6:1: note: 'F' is a strelc keyword: renamed 'F_'",
                   f"{mls}:5:36: note: 'reach' names no distance: MoonLight's default, 1 per edge, is strelc's 'hops'"]
    text = out.read_text()
    assert text == (f"# imported from {mls} by strelc import (MoonLight domain minmax: monitor with --semantics "
                    "robust)\n"
                    "# note (5:1 of the script): 'surround' is a strelc keyword: renamed 'surround_'\n"
                    "# note (6:1 of the script): 'F' is a strelc keyword: renamed 'F_'\n"
                    "# note (5:36 of the script): 'reach' names no distance: MoonLight's default, 1 per edge, is "
                    "strelc's 'hops'\n"
                    "signal A;\nlet low = A <= 0.5;\nlet surround_ = low & low reach[hops <= 3] (A > 0.5);\n"
                    "spec F_ = !surround_;\n")
    assert main(["check", str(out)]) == 0


def test_integer_coded_attribute_comment() -> None:
    head = "/* strelc attribute kind: relay = 1, sensor = 2 */\nsignal { int kind; real b; }\ndomain minmax;\n"
    prog = import_mls(head + "formula p = (kind == 2) | (1 == kind);\n")
    assert prog.decls[0] == ast.AttributeDecl("kind", ("relay", "sensor"))
    assert prog.decls[2] == ast.SpecDecl("p", ast.Or(ast.AttrTest("kind", "sensor"), ast.AttrTest("kind", "relay")))
    for bad, col in (("(kind > 1)", 14), ("(kind == 3)", 14)):
        with pytest.raises(StrelError, match="'kind' is an integer-coded attribute") as e:
            import_mls(head + f"formula p = {bad};\n")
        assert (e.value.line, e.value.column) == (4, col)
    with pytest.raises(StrelError, match="distinct whole-number codes") as e:
        import_mls(head.replace("sensor = 2", "sensor = 1") + "formula p = (b > 0);\n")
    assert (e.value.line, e.value.column) == (1, 1)


def test_documented_sensor_example(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """docs/moonlight.md: ``strelc import examples/moonlight/sensor.mls -o examples/moonlight/sensor.strel``."""
    out = tmp_path / "sensor.strel"
    assert main(["import", "examples/moonlight/sensor.mls", "-o", str(out)]) == 0
    assert out.read_text() == (ROOT / "examples" / "moonlight" / "sensor.strel").read_text()
    doc = (ROOT / "docs" / "moonlight.md").read_text()
    block = doc.split("imports as (`strelc import examples/moonlight/sensor.mls`):\n\n```strel\n")[1].split("```")[0]
    assert block == out.read_text()
    # relay at agent 2 (router); agent 1 (endDevice) reaches it in one hop: served holds at agent 1
    prog = strelc.load(str(out))
    tr = Trace({"battery": np.full((11, 3), 0.8), "temperature": np.full((11, 3), 20.0)},
               {"nodeType": np.array(["endDevice", "router", "coordinator"])},
               np.broadcast_to(np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], bool), (11, 3, 3)),
               {"dist": np.full((11, 3, 3), 100.0)})
    served = next(let for let in prog.lets if let.name == "served")
    np.testing.assert_array_equal(np.asarray(strelc.compile(served)(tr).values)[0], [1.0, 1.0, 1.0])
    np.testing.assert_allclose(np.asarray(strelc.compile(prog, spec="network")(tr).values)[0], [0.3, 0.3, 0.3])


def test_export_of_parametric_specs_round_trips() -> None:
    text = ("signal x, y;\nedge dist;\nlet near(d) = x < d;\nspec phi(LB, UB) = G[LB, UB] (x >= y);\n"
            "spec p2(th, k) = near(th) & (x > 0) reach[hops <= k] (y > th) & F[0, 0.5] (x > 1);\n")
    script = export_mls(strelc.check(text))
    assert "formula phi(real LB, real UB) = (globally [LB, UB] (x >= y));" in script
    assert "formula p2(real th, real k) = ((near(th) & ((x > 0) reach (hop)[0, k] (y > th))) & " \
           "(eventually [0, 0.5] (x > 1)));" in script
    assert import_mls(script) == strelc.parse(text)


def test_every_kind_of_name_is_renamed_at_its_uses() -> None:
    mls = ("const let = 2;\nsignal { real in; real G; }\nspace { edges { real spec; } }\ndomain minmax;\n"
           "formula U(real S) = (in > S) reach (spec)[0, let] (G > 0);\n"
           "formula p = U(1) & somewhere (spec) [0, 1] (in > 0);\n")
    imp = convert_mls(mls, "kw.mls")
    assert format_program(imp.program) == (
        "signal in_, G_;\nedge spec_;\nconst let_ = 2;\nlet U_(S_) = (in_ > S_) reach[spec_ <= let_] (G_ > 0);\n"
        "spec p = U_(1) & somewhere[spec_ <= 1] (in_ > 0);\n")
    assert dict(imp.renamed) == {"in": "in_", "G": "G_", "spec": "spec_", "let": "let_", "U": "U_", "S": "S_"}
    assert [n.message for n in imp.notes][:2] == ["'in' is a strelc keyword: renamed 'in_'",
                                                  "'G' is a strelc keyword: renamed 'G_'"]
    strelc.check(imp.program)
