"""First contact: what a `strelc synth` process costs cold (empty cache), warm (a second process) and
without the cache, per scenario, and where the seconds of each go; and how large the traced
objective is and how long XLA takes to compile it, per scenario size.

    python benchmarks/compile.py [--repeat 3] [--scenarios manet,drones3] [--against DIR]
    python benchmarks/compile.py --programs manet,drones3,H52,H104,ring26,ring46 [--against DIR]

Each run is a fresh process on one core (OMP_NUM_THREADS=1) of the console script's entry point
(``strelc synth SCENARIO --seed 1 --quiet --no-plot``), with bytecode cached as in an installed
package.  ``wall`` is the whole process as the shell sees it, ``CPU`` its user+system seconds
(what it would take alone on an idle core, on a shared machine); the phases come from a second,
instrumented process of the same kind (import strelc+jax, load the scenario, build the
objective, compile it, solve).  Scenarios: the case study (7 agents, H = 13) and a 3-agent,
20-step drone scenario written here.  ``--against DIR`` runs every process of the table with
another checkout of strelc too (e.g. a worktree of an earlier commit), interleaved with this one's,
so both see the same load; ``--against-python PY`` runs that checkout with another interpreter (a virtual
environment with other versions of strelc's dependencies, e.g. the one before a pin).

``--programs``: in one process per scenario, without the cache, the traced objective's size
(jaxpr equations, nested ones counted) and the CPU seconds of tracing and lowering and of XLA's
compile, for the batched value (64 rows) and for value and gradient; ``H52``/``H104`` are the case
study at those horizons (``strelc.agents.layouts.fine``), ``ringN`` the ring layouts.  Prints a
table and writes benchmarks/results/compile.json (or compile_programs.json).
"""

from __future__ import annotations

import argparse
import ast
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

PROGRAM = """
import os, sys, time, tomllib
from pathlib import Path
os.environ["STRELC_NO_CACHE"] = "1"
import jax, jax.extend, numpy as np
from strelc.agents import load_scenario
from strelc.agents.layouts import RING_TEAMS, Ring, fine
from strelc.agents.scenario import scenario_from_dict
from strelc.synth import Problem

name, case, drones, spec = sys.argv[1:5]
if name == "manet":
    s = load_scenario(case)
elif name == "drones3":
    s = load_scenario(drones)
elif name.startswith("H"):
    s = scenario_from_dict(fine(tomllib.loads(open(case).read()), int(name[1:]), spec), case,
                           base=Path(case).parent)
else:
    s = Ring(int(name[4:]), RING_TEAMS[int(name[4:])]).scenario(spec)
p = Problem.from_scenario(s)
o = p.objective

def size(jaxpr):
    n = 0
    for e in jaxpr.eqns:
        n += 1
        for v in e.params.values():
            for sub in (v if isinstance(v, (tuple, list)) else (v,)):
                if isinstance(sub, jax.extend.core.ClosedJaxpr):
                    n += size(sub.jaxpr)
                elif isinstance(sub, jax.extend.core.Jaxpr):
                    n += size(sub)
    return n

out = {"agents": s.n_agents, "horizon": s.horizon, "dim": p.dim}
u = s.zero_controls()
with o._B.float64():
    for kind, f, a in (("batch", o._value, np.zeros((64, *u.shape))), ("grad", jax.value_and_grad(o._value), u)):
        out[kind + "_eqns"] = size(jax.make_jaxpr(f)(a, p.initial).jaxpr)
        t = time.process_time()
        low = jax.jit(f).lower(a, p.initial)
        out[kind + "_trace"] = time.process_time() - t
        t = time.process_time()
        low.compile()
        out[kind + "_xla"] = time.process_time() - t
print(repr(out))
"""
PROGRAM_COLUMNS = ("agents", "horizon", "dim", "batch_eqns", "batch_trace", "batch_xla", "grad_eqns", "grad_trace",
                   "grad_xla")


def _scenarios(work: Path) -> dict[str, Path]:
    work.mkdir(parents=True, exist_ok=True)
    (work / "drones.strel").write_text(DRONES_SPEC)
    (work / "drones.toml").write_text(DRONES)
    return {"manet": ROOT / "examples/manet/scenario.toml", "drones3": work / "drones.toml"}


PYTHONS: dict[Path, str] = {}  # checkout -> the interpreter it runs with (default: this one)


def _python(root: Path) -> str:
    return PYTHONS.get(root, sys.executable)


def _env(cache_dir: Path, root: Path = ROOT) -> dict[str, str]:
    drop = ("STRELC_NO_CACHE", "PYTHONDONTWRITEBYTECODE")  # bytecode cached, as in an installed package
    env = {k: v for k, v in os.environ.items() if k not in drop}
    return env | {"PYTHONPATH": str(root), "OMP_NUM_THREADS": "1", "STRELC_CACHE_DIR": str(cache_dir),
                  "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"}


def _synth(scenario: Path, cache_dir: Path, out: Path, no_cache: bool, root: Path = ROOT) -> dict[str, float]:
    """One `strelc synth` process (the console script's entry point): its wall and CPU time and the compile
    seconds it reports."""
    cmd = [_python(root), "-c", "from strelc.cli import entry; entry()", "synth", str(scenario),
           "--seed", "1", "--quiet", "--no-plot", "--out", str(out), *(["--no-cache"] if no_cache else [])]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(cmd, env=_env(cache_dir, root), check=True, capture_output=True, text=True, cwd=root)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    summary = json.loads((out / "summary.json").read_text())
    return {"wall": wall, "cpu": cpu, "compile": summary["compile_seconds"], "solve": summary["seconds"]}


def _phases(scenario: Path, cache_dir: Path, root: Path = ROOT) -> dict[str, float]:
    r = subprocess.run([_python(root), "-c", PHASES, str(scenario)], env=_env(cache_dir, root), check=True, cwd=root,
                       capture_output=True, text=True)
    return dict(zip(PHASE_NAMES, map(float, r.stdout.split()), strict=True))


def _program(name: str, drones: Path, root: Path) -> dict[str, float]:
    """The traced objective of scenario ``name`` with checkout ``root``: size and compile seconds."""
    args = [str(root / "examples/manet/scenario.toml"), str(drones), str(root / "examples/ring/scaled.strel")]
    r = subprocess.run([_python(root), "-c", PROGRAM, name, *args], env=_env(Path(os.devnull), root), check=True,
                       cwd=root, capture_output=True, text=True)
    return dict(ast.literal_eval(r.stdout.strip().splitlines()[-1]))


def _bytecode(root: Path) -> None:
    """Write the checkout's bytecode first, so that no measured process compiles strelc's sources."""
    subprocess.run([_python(root), "-m", "compileall", "-q", str(root / "strelc")], env=_env(Path(os.devnull), root),
                   check=False, capture_output=True)


def programs(names: list[str], roots: dict[str, Path], out: Path) -> None:
    work = Path(tempfile.mkdtemp())
    drones = _scenarios(work)["drones3"]
    results: dict[str, dict[str, dict[str, float]]] = {}
    for name in names:
        for label, root in roots.items():  # interleaved: both checkouts see the same load
            results.setdefault(label, {})[name] = _program(name, drones, root)
            print(label, name, results[label][name], flush=True)
    head = ("| checkout | scenario | agents | H | dim | value eqns | trace s | XLA s | value+grad eqns | trace s "
            "| XLA s |")
    lines = [head, "|---" * (head.count("|") - 1) + "|"]
    for label, rows in results.items():
        for name, r in rows.items():
            cells = " | ".join(f"{r[k]:.2f}" if isinstance(r[k], float) else str(r[k]) for k in PROGRAM_COLUMNS)
            lines.append(f"| {label} | {name} | {cells} |")
    print("\n".join(lines))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"loadavg_1min": load, "results": results}, indent=1) + "\n")
    print(f"wrote {out} (load average {load})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="cold/warm pairs per scenario (medians reported)")
    ap.add_argument("--scenarios", default="manet,drones3")
    ap.add_argument("--programs", default=None, metavar="NAMES",
                    help="instead: the traced objective's size and compile seconds (manet, drones3, H52, ring46, ...)")
    ap.add_argument("--against", default=None, metavar="DIR", help="another strelc checkout, run interleaved")
    ap.add_argument("--against-python", default=None, metavar="PY", help="the interpreter of --against's checkout")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    roots = {"this": ROOT} | ({"against": Path(args.against).resolve()} if args.against else {})
    if args.against and args.against_python:
        PYTHONS[roots["against"]] = args.against_python
    for root in roots.values():
        _bytecode(root)
    if args.programs:
        programs(args.programs.split(","), roots, Path(args.out or ROOT / "benchmarks/results/compile_programs.json"))
        return
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        paths = _scenarios(work)
        for name in args.scenarios.split(","):
            runs: dict[str, dict[str, list[dict[str, float]]]] = {}
            phases: dict[str, dict[str, list[dict[str, float]]]] = {}
            for i in range(args.repeat):
                for label, root in roots.items():  # interleaved: every checkout sees the same load
                    run = runs.setdefault(label, {"cold": [], "warm": [], "no-cache": []})
                    phase = phases.setdefault(label, {"cold": [], "warm": []})
                    c = work / f"cache-{label}-{name}-{i}"
                    run["cold"].append(_synth(paths[name], c, work / "out", no_cache=False, root=root))
                    run["warm"].append(_synth(paths[name], c, work / "out", no_cache=False, root=root))
                    run["no-cache"].append(_synth(paths[name], work / "never", work / "out", no_cache=True, root=root))
                    phase["cold"].append(_phases(paths[name], work / f"phases-{label}-{name}-{i}", root))
                    phase["warm"].append(_phases(paths[name], work / f"phases-{label}-{name}-{i}", root))
            assert not (work / "never").exists(), "--no-cache wrote to the cache directory"
            for label in roots:
                results.setdefault(label, {})[name] = {
                    kind: {k: statistics.median(r[k] for r in rs) for k in rs[0]} for kind, rs in runs[label].items()
                } | {f"phases_{kind}": {k: statistics.median(r[k] for r in rs) for k in PHASE_NAMES}
                     for kind, rs in phases[label].items()}
    lines = ["| checkout | scenario | process | wall s | CPU s | compile s (reported) | solve s | import | load | "
             "objective | compile | solve (phases, s) |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in args.scenarios.split(","):
        for label in roots:
            r = results[label][name]
            for kind in ("no-cache", "cold", "warm"):
                ph = r.get(f"phases_{kind}")
                cells = " | ".join(f"{ph[k]:.2f}" for k in PHASE_NAMES) if ph else " | ".join("" for _ in PHASE_NAMES)
                row = r[kind]
                lines.append(f"| {label} | {name} | {kind} | {row['wall']:.2f} | {row['cpu']:.2f} | "
                             f"{row['compile']:.2f} | {row['solve']:.3f} | {cells} |")
    print("\n".join(lines))
    out = Path(args.out or ROOT / "benchmarks/results/compile.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    out.write_text(json.dumps({"repeat": args.repeat, "loadavg_1min": load, "checkouts": {k: str(v) for k, v in
                                                                                          roots.items()},
                               "pythons": {k: _python(v) for k, v in roots.items()}, "results": results},
                              indent=1) + "\n")
    print(f"wrote {out} (load average {load})")


if __name__ == "__main__":
    main()
