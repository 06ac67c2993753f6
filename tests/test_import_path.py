"""What a `strelc synth` process imports: a second process (warm cache) is mostly its imports, so a
heavy library on its path costs every run (torch alone is over a second).  And the jax it imports
comes with an ml_dtypes below 0.7, whose extension took 0.5 CPU s of every `import jax`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from scenarios import write_scenario

ROOT = Path(__file__).resolve().parents[1]
SPEC = "signal x, y; spec reach_x = F[0, 3] (x > 0.5);"

#: Not on the synth path of a jax scenario with --quiet --no-plot (each has its own command or option).
NEVER = ("torch", "matplotlib", "cvxpy", "tqdm", "dask", "gymnasium", "strelc.learn", "strelc.explain",
         "strelc.codegen", "strelc.env")

RUN = """
import json, sys
from strelc.cli import main
code = main(sys.argv[2:])
print(json.dumps([code, sorted(sys.modules)]))
"""


def test_strelc_synth_imports_nothing_it_does_not_run(tmp_path: Path) -> None:
    pytest.importorskip("jax")
    f = write_scenario(tmp_path, SPEC, horizon=3, beta=20.0)
    env = os.environ | {"PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), "OMP_NUM_THREADS": "1"}
    run = subprocess.run([sys.executable, "-c", RUN, "-", "synth", str(f), "--method", "pso", "--particles", "4",
                          "--iterations", "2", "--quiet", "--no-plot", "--out", str(tmp_path / "out")], env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    code, modules = json.loads(run.stdout.strip().splitlines()[-1])
    assert code == 0
    assert "jax" in modules and "strelc.synth" in modules  # it did run the synthesis
    assert [m for m in modules if m.split(".")[0] in NEVER or m.startswith(NEVER)] == []


def test_ml_dtypes_is_below_0_7() -> None:
    """pyproject.toml's pin, in the installed environment (0.7.0: 0.5 CPU s more per `import jax`)."""
    ml_dtypes = pytest.importorskip("ml_dtypes")
    major, minor = (int(p) for p in ml_dtypes.__version__.split(".")[:2])
    assert (major, minor) < (0, 7), f"ml_dtypes {ml_dtypes.__version__}: pip install 'ml_dtypes<0.7'"
