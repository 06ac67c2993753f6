"""`strelc monitor`: table, JSON, --out, --at, and user errors as exit 1 without a traceback."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from strelc.cli import main
from strelc.lower.monitor import compile_monitor
from strelc.traces import load_npz

ROOT = Path(__file__).resolve().parents[1]
SPEC = str(ROOT / "examples" / "manet.strel")
TRACE = str(ROOT / "examples" / "manet_trace.npz")


def expected(semantics: str = "robust", **kw: object) -> tuple[np.ndarray, np.ndarray]:
    r = compile_monitor(SPEC, semantics=semantics, **kw)(load_npz(TRACE))
    return np.asarray(r.values), np.asarray(r.team)


@pytest.mark.parametrize("semantics", ["boolean", "robust", "counting"])
def test_json_matches_embedding(capsys: pytest.CaptureFixture[str], semantics: str) -> None:
    assert main(["monitor", SPEC, TRACE, "--semantics", semantics, "--json", "--at", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    values, team = expected(semantics)
    assert out["spec"] == "phi" and out["t"] == 3 and out["semantics"] == semantics
    if semantics == "boolean":
        assert out["values"] == values[3].tolist() and out["team"] == bool(team[3])
    else:
        np.testing.assert_allclose(out["values"], values[3])
        np.testing.assert_allclose(out["team"], team[3])


def test_table_and_out_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "rho.npz"
    assert main(["monitor", SPEC, TRACE, "--beta", "20", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "spec phi (robust, beta=20) at t=0" in text
    assert text.count("endDevice") == 2 and "team" in text
    values, team = expected(beta=20.0)
    with np.load(out) as saved:
        np.testing.assert_allclose(saved["values"], values)
        np.testing.assert_allclose(saved["team"], team)
        assert saved["values"].shape == (14, 7)


@pytest.mark.parametrize(("argv", "message"), [
    (["--at", "14"], "--at 14 is outside the trace (time steps 0..13)"),
    (["--spec", "nope"], "no spec named 'nope'"),
])
def test_user_errors(capsys: pytest.CaptureFixture[str], argv: list[str], message: str) -> None:
    assert main(["monitor", SPEC, TRACE, *argv]) == 1
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_trace_that_does_not_match_the_spec(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.npz"
    with np.load(TRACE) as d:
        arrays = {k: d[k] for k in d.files if k != "signal/nearest"}
    np.savez(bad, **arrays)
    assert main(["monitor", SPEC, str(bad)]) == 1
    assert "bad.npz: error: missing signal/nearest (expected shape (*batch, 14, 7))" in capsys.readouterr().err


def test_semantics_parameters_reach_the_monitor(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["monitor", SPEC, TRACE, "--semantics", "counting", "--json", "--k-d", "4", "--k-R", "0.5",
            "--rho-max", "2", "--route-count", "simple"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    values, team = expected("counting", k_d=4.0, k_R=0.5, rho_max=2.0, route_count="simple")
    default_values, _ = expected("counting")
    np.testing.assert_allclose(out["values"], values[0], rtol=0, atol=1e-12)
    assert out["team"] == pytest.approx(float(team[0]), abs=1e-12)
    assert not np.allclose(values[0], default_values[0])  # the options changed something


def test_bad_semantics_parameter_is_a_user_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["monitor", SPEC, TRACE, "--k-d", "-1"]) == 1
    err = capsys.readouterr().err
    assert "k_d must be positive" in err and "Traceback" not in err


def _broken_traces(tmp: Path) -> dict[str, tuple[Path, str]]:
    """Files that are not a valid .npz trace, and the message each must get."""
    data = (ROOT / "examples" / "manet_trace.npz").read_bytes()
    damaged = bytearray(data)
    damaged[len(data) // 2] ^= 0xFF  # inside the last member's compressed bytes
    files = {
        "random": (np.random.default_rng(0).bytes(300),
                   "not a .npz trace (a .npz file is a zip archive of .npy arrays)"),
        "empty": (b"", "the file is empty, not a .npz trace"),
        "truncated": (data[: len(data) // 2], "truncated or damaged .npz archive (its zip directory is missing)"),
        "damaged": (bytes(damaged), "array 'edge/dist' is damaged (Bad CRC-32 for file 'edge/dist.npy')"),
    }
    out = {}
    for name, (content, message) in files.items():
        path = tmp / f"{name}.npz"
        path.write_bytes(content)
        out[name] = (path, message)
    npy = tmp / "one.npy"
    np.save(npy, np.zeros(3))
    out["npy"] = (npy, "this is a single .npy array, not a .npz trace")
    return out


@pytest.mark.parametrize("kind", ["random", "empty", "truncated", "damaged", "npy"])
def test_a_file_that_is_not_an_npz_is_a_trace_error(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                    kind: str) -> None:
    path, message = _broken_traces(tmp_path)[kind]
    assert main(["monitor", SPEC, str(path)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"{path}: error: {message}") and "Traceback" not in err


TWO = "signal x, y;\nspec first = x > 0;\nspec second = F[0, 1] y < 1;\n"


def _two_spec_files(tmp_path: Path) -> tuple[str, str, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    x, y = rng.normal(size=(3, 2)), rng.normal(size=(3, 2))
    (tmp_path / "two.strel").write_text(TWO)
    np.savez(tmp_path / "t.npz", adjacency=np.zeros((3, 2, 2), bool), **{"signal/x": x, "signal/y": y,
                                                                       "signal/extra": np.full((3, 2), np.nan)})
    return str(tmp_path / "two.strel"), str(tmp_path / "t.npz"), x, y


def test_every_spec_of_the_file_is_monitored(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec, trace, x, y = _two_spec_files(tmp_path)
    out = tmp_path / "rho.npz"
    assert main(["monitor", spec, trace, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "spec first (robust) at t=0" in text and "spec second (robust) at t=0" in text
    assert text.index("spec first") < text.index("spec second")
    with np.load(out) as saved:
        assert sorted(saved.files) == ["first/team", "first/values", "second/team", "second/values"]
        np.testing.assert_allclose(saved["first/values"], x)
        np.testing.assert_allclose(saved["second/values"][0], np.max(1 - y[:2], axis=0))
    assert main(["monitor", spec, trace, "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["spec"] for r in rows] == ["first", "second"]
    np.testing.assert_allclose(rows[0]["values"], x[0])


def test_spec_picks_one_and_only_what_it_reads_is_required(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    spec, _, x, _ = _two_spec_files(tmp_path)
    np.savez(tmp_path / "x_only.npz", adjacency=np.zeros((3, 2, 2), bool), **{"signal/x": x})
    assert main(["monitor", spec, str(tmp_path / "x_only.npz"), "--spec", "first", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["spec"] == "first"
    assert main(["monitor", spec, str(tmp_path / "x_only.npz")]) == 1  # 'second' reads y
    assert "x_only.npz: error: missing signal/y" in capsys.readouterr().err


def test_lets_report_each_conjunct(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import strelc
    from strelc.lets import monitor_lets

    program = strelc.load(SPEC)
    assert [let.name for let in program.lets_of()] == ["collision_free", "connected", "at_goal"]
    results = monitor_lets(program, load_npz(TRACE))
    assert list(results) == ["phi", "collision_free", "connected", "at_goal"]
    parts = np.stack([results[n].values for n in ("collision_free", "connected", "at_goal")])
    np.testing.assert_allclose(results["phi"].values, parts.min(axis=0))  # phi is their conjunction
    out = tmp_path / "rho.npz"
    assert main(["monitor", SPEC, TRACE, "--lets", "--at", "3", "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split() == ["agent", "labels", "phi", "collision_free", "connected", "at_goal"]
    row = lines[2].split()
    assert row[:2] == ["1", "endDevice"]
    np.testing.assert_allclose([float(v) for v in row[2:]], [results[n].values[3, 0] for n in results], rtol=1e-5)
    with np.load(out) as saved:
        np.testing.assert_allclose(saved["let/connected/values"], results["connected"].values)
        np.testing.assert_allclose(saved["let/at_goal/team"], results["at_goal"].team)
    assert main(["monitor", SPEC, TRACE, "--lets", "--json"]) == 0
    row_json = json.loads(capsys.readouterr().out)
    assert list(row_json["lets"]) == ["collision_free", "connected", "at_goal"]
    assert row_json["lets"]["connected"]["team"] == pytest.approx(float(results["connected"].team[0]))


def test_lets_of_follows_lets_through_lets() -> None:
    import strelc

    p = strelc.check("signal x; let a = x > 0; let b = F[0, 2] a; let c = x < 1; spec s = b; spec t = c & a;")
    assert [let.name for let in p.lets_of("s")] == ["a", "b"]
    assert [let.name for let in p.lets_of("t")] == ["a", "c"]
    assert p.lets[1].horizon == 2


def test_json_writes_the_definitions_infinities_as_strings(capsys: pytest.CaptureFixture[str], tmp_path) -> None:
    """An empty escape is -inf (its everywhere dual +inf) under the exact default: strict JSON, as strings."""
    spec = tmp_path / "e.strel"
    spec.write_text("signal x;\nspec phi = escape[hops > 50] (x > 0) | !escape[hops > 50] (x > 0);\n"
                    "spec lo = escape[hops > 50] (x > 0);\n")
    trace = tmp_path / "t.npz"
    np.savez(trace, **{"signal/x": np.array([[1.0, -2.0]]), "adjacency": np.array([[[False, True], [True, False]]])})
    assert main(["monitor", str(spec), str(trace), "--json", "--spec", "lo"]) == 0
    out = capsys.readouterr().out
    assert json.loads(out)["values"] == ["-Infinity", "-Infinity"]
    assert "Infinity" in out and "inf," not in out
    assert main(["monitor", str(spec), str(trace), "--json", "--spec", "phi"]) == 0
    assert json.loads(capsys.readouterr().out)["values"] == ["Infinity", "Infinity"]
    assert main(["monitor", str(spec), str(trace), "--json", "--spec", "lo", "--empty", "finite"]) == 0
    assert json.loads(capsys.readouterr().out)["values"] == [-2.0, -2.0]
