"""Synthesis on torch against jax: the objective's batched value and value+gradient, and a whole
PSO+SQP run, per scenario, with the CPU seconds and page faults of each.

    python benchmarks/synth_backends.py [--repeat 20] [--scenarios manet,drones3] [--against DIR]

One process per (checkout, scenario, backend), one thread.  ``batch`` is one call of the loss on 64
rows (a PSO swarm), ``grad`` one loss and gradient (an SQP step), each the median CPU milliseconds of
``--repeat`` calls after two warm-up calls (jax compiled first), with the minor page faults per
call; ``solve`` is ``solve(problem, "pso+sqp", seed=1)`` (its own clock: wall and CPU seconds,
compilation excluded).  ``--against DIR`` runs the same with another checkout, interleaved, so
both see the same load.  Scenarios as in benchmarks/compile.py (the case study; a 3-agent, 20-step
drone scenario).  Prints a table and writes benchmarks/results/synth_backends.json.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compile import ROOT, _bytecode, _env, _scenarios

RUN = """
import resource, statistics, sys, time
import numpy as np
from strelc.agents import load_scenario
from strelc.synth import Problem, solve

path, backend, repeat = sys.argv[1], sys.argv[2], int(sys.argv[3])
s = load_scenario(path)
p = Problem.from_scenario(s, backend=backend)
p.compile(64)
X = np.random.default_rng(0).uniform(*p.search_box, size=(64, p.dim))
out = {}
for kind, f in (("batch", lambda: p.f(X)), ("grad", lambda: p.f_and_grad(X[0]))):
    f(); f()
    times, faults = [], 0
    for _ in range(repeat):
        r0, t0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt, time.process_time()
        f()
        times.append(time.process_time() - t0)
        faults += resource.getrusage(resource.RUSAGE_SELF).ru_minflt - r0
    out[kind + "_ms"] = 1e3 * statistics.median(times)
    out[kind + "_faults"] = faults / repeat
r = solve(Problem.from_scenario(s, backend=backend), "pso+sqp", seed=1)
out |= {"solve_s": r.seconds, "solve_cpu_s": r.info["cpu_seconds"], "robustness": r.robustness}
print(repr(out))
"""
COLUMNS = ("batch_ms", "batch_faults", "grad_ms", "grad_faults", "solve_s", "solve_cpu_s", "robustness")


def _run(scenario: Path, backend: str, repeat: int, root: Path) -> dict[str, float]:
    r = subprocess.run([sys.executable, "-c", RUN, str(scenario), backend, str(repeat)], cwd=root, check=True,
                       env=_env(Path(os.devnull), root) | {"STRELC_NO_CACHE": "1"}, capture_output=True, text=True)
    return dict(ast.literal_eval(r.stdout.strip().splitlines()[-1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--scenarios", default="manet,drones3")
    ap.add_argument("--against", default=None, metavar="DIR", help="another strelc checkout, run interleaved")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/synth_backends.json"))
    args = ap.parse_args()
    roots = {"this": ROOT} | ({"against": Path(args.against).resolve()} if args.against else {})
    for root in roots.values():
        _bytecode(root)
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        paths = _scenarios(Path(tmp))
        for name in args.scenarios.split(","):
            for backend in ("jax", "torch"):
                for label, root in roots.items():
                    row = _run(paths[name], backend, args.repeat, root)
                    results.setdefault(label, {}).setdefault(name, {})[backend] = row
                    print(label, name, backend, row, flush=True)
    lines = ["| checkout | scenario | backend | batch ms (CPU) | faults/call | grad ms (CPU) | faults/call | "
             "solve s (wall) | solve s (CPU) | robustness | torch / jax (batch, grad, solve CPU) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for label, per in results.items():
        for name, rows in per.items():
            for backend, r in rows.items():
                ratio = ""
                if backend == "torch":
                    j = rows["jax"]
                    ratio = (f"{r['batch_ms'] / j['batch_ms']:.1f}, {r['grad_ms'] / j['grad_ms']:.1f}, "
                             f"{r['solve_cpu_s'] / j['solve_cpu_s']:.1f}")
                cells = " | ".join(f"{r[k]:.4g}" for k in COLUMNS)
                lines.append(f"| {label} | {name} | {backend} | {cells} | {ratio} |")
    print("\n".join(lines))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"repeat": args.repeat, "loadavg_1min": load, "results": results}, indent=1) + "\n")
    print(f"wrote {out} (load average {load})")


if __name__ == "__main__":
    main()
