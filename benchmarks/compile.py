"""First contact: what a `strelc synth` process costs cold (empty cache), warm (a second process) and
without the cache, per scenario, and where the seconds of each go.

    python benchmarks/compile.py [--repeat 3] [--scenarios manet,drones3]

Each run is a fresh process on one core (OMP_NUM_THREADS=1).  ``wall`` is the whole
``strelc synth SCENARIO --quiet --no-plot`` process as the shell sees it, ``CPU`` its user+system
seconds (what it would take alone on an idle core, on a shared machine); the phases come from a
second, instrumented process of the same kind (import strelc+jax, load the scenario, build the
objective, compile it, solve).  Scenarios: the case study (7 agents, H = 13) and a 3-agent,
20-step drone scenario written here.  Prints a table and writes benchmarks/results/compile.json.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

DRONES_SPEC = """signal x, y, nearest;
edge dist;
let apart = G[0, 20] (nearest > 0.2);
let arrive = F[15, 20] (sqrt((x - 1)^2 + y^2) <= 0.4);
let flock = G[0, 20] (everywhere[dist <= 3] (nearest < 1.5));
spec mission = apart & arrive & flock;
"""
DRONES = """name = "drones3"
horizon = 20
[spec]
file = "drones.strel"
name = "mission"
[semantics]
name = "robust"
beta = 20.0
[agents]
controlled = [1, 2, 3]
[initial]
positions = [[-1.0, 0.5], [-1.2, -0.4], [-0.6, 0.0]]
[initial.random]
seed = 0
bounds = [[-1.5, -0.5], [-1.0, 1.0]]
min_separation = 0.3
agents = "controlled"
[dynamics]
model = "single_integrator"
bounds = [-0.2, 0.2]
[graph]
rules = [{ kind = "proximity", radius = 2.0 }]
edges = ["dist"]
[signals]
builtin = ["x", "y", "nearest"]
[cost]
gamma = 0.01
"""

PHASES = """
import time, sys
t0 = time.perf_counter()
import jax, strelc
from strelc.agents import load_scenario
from strelc.synth import Problem, get_method
t1 = time.perf_counter()
s = load_scenario(sys.argv[1])
t2 = time.perf_counter()
p = Problem.from_scenario(s, seed=1)
t3 = time.perf_counter()
p.compile(batch=64)
t4 = time.perf_counter()
p.begin()
get_method("pso+sqp").minimize(p, seed=1)
t5 = time.perf_counter()
print(f"{t1 - t0} {t2 - t1} {t3 - t2} {t4 - t3} {t5 - t4}")
"""
PHASE_NAMES = ("import", "load", "objective", "compile", "solve")


def _scenarios(work: Path) -> dict[str, Path]:
    work.mkdir(parents=True, exist_ok=True)
    (work / "drones.strel").write_text(DRONES_SPEC)
    (work / "drones.toml").write_text(DRONES)
    return {"manet": ROOT / "examples/manet/scenario.toml", "drones3": work / "drones.toml"}


def _env(cache_dir: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "STRELC_NO_CACHE"}
    return env | {"PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "STRELC_CACHE_DIR": str(cache_dir),
                  "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"}


def _synth(scenario: Path, cache_dir: Path, out: Path, no_cache: bool) -> dict[str, float]:
    """One `strelc synth` process: its wall time and the compile seconds it reports."""
    cmd = [sys.executable, "-c", "import sys; from strelc.cli import main; sys.exit(main())", "synth", str(scenario),
           "--seed", "1", "--quiet", "--no-plot", "--out", str(out), *(["--no-cache"] if no_cache else [])]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(cmd, env=_env(cache_dir), check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    summary = json.loads((out / "summary.json").read_text())
    return {"wall": wall, "cpu": cpu, "compile": summary["compile_seconds"], "solve": summary["seconds"]}


def _phases(scenario: Path, cache_dir: Path) -> dict[str, float]:
    r = subprocess.run([sys.executable, "-c", PHASES, str(scenario)], env=_env(cache_dir), check=True,
                       capture_output=True, text=True)
    return dict(zip(PHASE_NAMES, map(float, r.stdout.split()), strict=True))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="cold/warm pairs per scenario (medians reported)")
    ap.add_argument("--scenarios", default="manet,drones3")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/compile.json"))
    args = ap.parse_args()
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        paths = _scenarios(work)
        for name in args.scenarios.split(","):
            runs: dict[str, list[dict[str, float]]] = {"cold": [], "warm": [], "no-cache": []}
            phases: dict[str, list[dict[str, float]]] = {"cold": [], "warm": []}
            for i in range(args.repeat):
                c = work / f"cache-{name}-{i}"
                runs["cold"].append(_synth(paths[name], c, work / "out", no_cache=False))
                runs["warm"].append(_synth(paths[name], c, work / "out", no_cache=False))
                runs["no-cache"].append(_synth(paths[name], work / "never", work / "out", no_cache=True))
                phases["cold"].append(_phases(paths[name], work / f"phases-{name}-{i}"))
                phases["warm"].append(_phases(paths[name], work / f"phases-{name}-{i}"))
            assert not (work / "never").exists(), "--no-cache wrote to the cache directory"
            results[name] = {
                kind: {k: statistics.median(r[k] for r in rs) for k in rs[0]} for kind, rs in runs.items()
            } | {f"phases_{kind}": {k: statistics.median(r[k] for r in rs) for k in PHASE_NAMES}
                 for kind, rs in phases.items()}
    lines = ["| scenario | process | wall s | CPU s | compile s (reported) | solve s | import | load | objective | "
             "compile | solve (phases, s) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        for kind in ("no-cache", "cold", "warm"):
            ph = r.get(f"phases_{kind}")
            cells = " | ".join(f"{ph[k]:.2f}" for k in PHASE_NAMES) if ph else " | ".join("" for _ in PHASE_NAMES)
            row = r[kind]
            lines.append(f"| {name} | {kind} | {row['wall']:.2f} | {row['cpu']:.2f} | {row['compile']:.2f} | "
                         f"{row['solve']:.3f} | {cells} |")
    print("\n".join(lines))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    out.write_text(json.dumps({"repeat": args.repeat, "loadavg_1min": load, "results": results}, indent=1) + "\n")
    print(f"wrote {out} (load average {load})")


if __name__ == "__main__":
    main()
