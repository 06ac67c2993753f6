"""JAX runs in the user's precision: strelc never flips ``jax_enable_x64``.

Importing strelc, compiling and running a jax monitor, importing a generated jax module and
synthesising (which asks for float64 inside its own calls) leave the setting as it was, in a
fresh process with it off (jax's default) and on; with it off the monitor computes in float32
and agrees with NumPy to float32 accuracy.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from strelc.lower.monitor import compile_monitor
from strelc.traces import load_npz

jax = pytest.importorskip("jax")
ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "manet.strel"
TRACE = ROOT / "examples" / "manet_trace.npz"

SCRIPT = """
import json, sys
import jax
seen = [jax.config.jax_enable_x64]
import strelc
from strelc.cli import main
from strelc.traces import load_npz
seen.append(jax.config.jax_enable_x64)
m = strelc.compile("{spec}", backend="jax", semantics="counting", beta=20.0)
res = m(load_npz("{trace}"))
seen.append(jax.config.jax_enable_x64)
assert main(["compile", "{spec}", "--backend", "jax", "-o", "{out}"]) == 0
sys.path.insert(0, "{tmp}")
import manet_jax
gen = manet_jax.robustness(*[getattr(load_npz("{trace}"), k) for k in ("signals", "attributes", "adjacency",
                                                                      "edges")])
seen.append(jax.config.jax_enable_x64)
grad_dtype = None
if {synth}:
    from strelc.agents import load_scenario
    from strelc.synth import Problem
    p = Problem.from_scenario(load_scenario("{scenario}"))
    v, g = p.loss_and_grad(p.vector(p.scenario.zero_controls()))
    grad_dtype = str(g.dtype)
    seen.append(jax.config.jax_enable_x64)
print(json.dumps({{"seen": seen, "values": str(res.values.dtype), "generated": str(gen[0].dtype),
                  "grad": grad_dtype}}))
"""


@pytest.mark.parametrize("x64,synth", [(False, True), (True, False)])
def test_strelc_leaves_jax_x64_as_it_was(tmp_path: Path, x64: bool, synth: bool) -> None:
    code = SCRIPT.format(spec=SPEC, trace=TRACE, out=tmp_path / "manet_jax.py", tmp=tmp_path, synth=synth,
                         scenario=ROOT / "examples" / "manet" / "scenario.toml")
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    if x64:
        env["JAX_ENABLE_X64"] = "1"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path,
                         timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["seen"] == [x64] * len(out["seen"])
    want = "float64" if x64 else "float32"
    assert (out["values"], out["generated"]) == (want, want)
    if synth:
        assert out["grad"] == "float64"  # synthesis asks for float64 inside its own calls


@pytest.mark.parametrize("semantics,beta", [("robust", None), ("counting", 20.0), ("boolean", None)])
def test_float32_when_x64_is_off_agrees_with_numpy(semantics: str, beta: float | None) -> None:
    tr = load_npz(TRACE)  # NumPy float64 arrays, as a user passes them
    ref = compile_monitor(SPEC, semantics=semantics, beta=beta)(tr)
    mon = compile_monitor(SPEC, backend="jax", semantics=semantics, beta=beta)
    with jax.enable_x64(False):
        res = mon(tr)
        assert res.values.dtype == (np.bool_ if semantics == "boolean" else np.float32)
        values, team = np.asarray(res.values), np.asarray(res.team)
    if semantics == "boolean":
        np.testing.assert_array_equal(values, ref.values)
        np.testing.assert_array_equal(team, ref.team)
    else:
        np.testing.assert_allclose(values, ref.values, rtol=0, atol=2e-6)
        np.testing.assert_allclose(team, ref.team, rtol=0, atol=2e-6)
    assert jax.config.jax_enable_x64  # the test session's setting (tests/conftest.py) is back
