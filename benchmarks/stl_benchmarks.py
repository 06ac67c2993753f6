"""stlpy's four benchmark problems: strelc's methods beside stlpy's ScipyGradientSolver, in one run.

    python benchmarks/stl_benchmarks.py                     # 5 optimiser seeds per strelc method
    python benchmarks/stl_benchmarks.py --seeds 2 --no-peers
    python benchmarks/stl_benchmarks.py --min-robustness 0.05   # every problem with [synth] min_robustness
    python benchmarks/stl_benchmarks.py --variants 3 --seeds 3 --methods pso+sqp,sqp,scp --no-peers

The problems are the scenario files of examples/stl/ (reach-avoid, either-or, narrow passage,
multi-target: one 2-D double integrator, dt = 1, unbounded controls, stlpy's examples' running
cost), each written in TOML alone.  Every solver's controls are scored the same way, on the true
double-integrator model: strelc's rollout of the controls and the exact robustness of the spec
(``robust`` semantics, beta unset), which equals stlpy's ``spec.robustness`` of the true
trajectory.  stlpy 0.3.0's own ``forward_rollout`` copies step T-2 into the last output sample,
so the robustness stlpy reports never scores the final state; it is shown beside (``stlpy rho``).

* strict success: the exact robustness is > 0 (the boolean semantics holds);
* s/solve: optimisation time per solve, compilation apart, wall clock and CPU time of the process
  (on a shared machine the CPU time is what a solve costs alone on one core; the speed ratio
  to stlpy is taken on it); with compile: the first solve of a fresh process, compilation
  included (strelc compiles one objective per problem; jax's persistent cache, when warm, makes
  that shorter);
* baseline: the straight line towards the first goal region the spec states (``--start
  heading``'s controls), not optimised.

``--variants K``: instances of the same families not tuned on: for k = 1..K every rectangle of a
problem's spec is shifted by U(-0.5, 0.5) per axis and the start by U(-0.3, 0.3) (NumPy seed
1000 k + the length of the problem's name), written to a temporary directory; strelc's methods
only (an instance may be infeasible: compare the methods on it, not with 100%).

stlpy's solver starts from ``np.random.seed(0)`` controls inside ``Solve``, so it has one run per
problem.  Without stlpy (``pip install 'strelc[peers]'``) its rows are skipped with a note.
Writes benchmarks/results/stl_benchmarks.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from strelc.agents import load_scenario  # noqa: E402
from strelc.synth import Problem, solve  # noqa: E402
from strelc.synth.result import team_values  # noqa: E402
from strelc.synth.starts import start_point  # noqa: E402

BENCHMARKS = ("reach_avoid", "either_or", "narrow_passage", "multitarget")
METHODS = ("pso+sqp", "sqp", "scp", "pso+scp", "lbfgs")


def stlpy_problem(name: str) -> tuple[Any, Any, np.ndarray, int, np.ndarray, np.ndarray]:
    """stlpy's own (spec, system, x0, T, Q, R) of a benchmark, as its examples/ set it up."""
    from stlpy.benchmarks import EitherOr, NarrowPassage, RandomMultitarget, ReachAvoid

    q = 1e-1 * np.diag([0, 0, 1, 1])
    if name == "reach_avoid":
        b, x0, R = ReachAvoid((7, 8, 8, 9), (3, 5, 4, 6), 10), (1.0, 2.0), 1e-1 * np.eye(2)
    elif name == "either_or":
        b, x0, R = EitherOr((7, 8, 8, 9), (1, 2, 6, 7), (7, 8, 4.5, 5.5), (3, 5, 4, 6), 20, 5), (2.0, 2.0), np.eye(2)
    elif name == "narrow_passage":
        b, x0, R = NarrowPassage(25), (3.0, 3.6), 1e-1 * np.eye(2)
    else:
        b, x0, R = RandomMultitarget(1, 5, 2, 25, seed=0), (5.0, 2.0), 1e-3 * np.eye(2)
        q = 1e-2 * q
    return b.GetSpecification(), b.GetSystem(), np.array([*x0, 0.0, 0.0]), b.T, q, R


RECT = re.compile(r"inside\(([-\d.]+), ([-\d.]+), ([-\d.]+), ([-\d.]+)\)")


def variant(name: str, k: int, where: Path) -> Path:
    """Instance k of a problem's family (see the module doc): its scenario file, written under ``where``."""
    rng = np.random.default_rng(1000 * k + len(name))

    def shift(m: re.Match[str]) -> str:
        a, b, c, d = map(float, m.groups())
        dx, dy = rng.uniform(-0.5, 0.5, 2)
        return f"inside({a + dx:.3f}, {b + dx:.3f}, {c + dy:.3f}, {d + dy:.3f})"

    spec = RECT.sub(shift, (ROOT / "examples" / "stl" / f"{name}.strel").read_text())
    toml = (ROOT / "examples" / "stl" / f"{name}.toml").read_text()
    m = re.search(r"positions = \[\[([-\d.]+), ([-\d.]+)\]\]", toml)
    assert m is not None
    x, y = float(m.group(1)) + rng.uniform(-0.3, 0.3), float(m.group(2)) + rng.uniform(-0.3, 0.3)
    toml = toml.replace(m.group(0), f"positions = [[{x:.3f}, {y:.3f}]]")
    toml = toml.replace(f'file = "{name}.strel"', f'file = "{name}_v{k}.strel"')
    where.mkdir(parents=True, exist_ok=True)
    (where / f"{name}_v{k}.strel").write_text(spec)
    (where / f"{name}_v{k}.toml").write_text(toml)
    return where / f"{name}_v{k}.toml"


def score(scenario: Any, controls: np.ndarray) -> tuple[float, bool]:
    """Exact robustness and verdict of controls (H, 1, 2) on strelc's (true) double-integrator rollout."""
    _, exact, verdict = team_values(scenario, scenario.rollout(controls))
    return exact, verdict


def run_strelc(name: str, scenario: Any, method: str, seeds: int) -> dict[str, Any]:
    rows = []
    for seed in range(seeds):
        r = solve(Problem.from_scenario(scenario), method, seed=seed)
        exact, verdict = score(scenario, r.controls)
        rows.append({"seed": seed, "exact": exact, "satisfied": verdict, "seconds": r.seconds,
                     "cpu_seconds": r.info["cpu_seconds"], "compile": r.compile_seconds})
    return {"benchmark": name, "solver": f"strelc {method}", "runs": len(rows),
            "success": sum(r["satisfied"] for r in rows), "exact_mean": statistics.fmean(r["exact"] for r in rows),
            "seconds": statistics.fmean(r["seconds"] for r in rows),
            "cpu_seconds": statistics.fmean(r["cpu_seconds"] for r in rows), "rows": rows}


def run_stlpy(name: str, scenario: Any) -> dict[str, Any]:
    from stlpy.solvers import ScipyGradientSolver

    spec, sys_, x0, T, Q, R = stlpy_problem(name)
    solver = ScipyGradientSolver(spec, sys_, x0, T, verbose=False)
    solver.AddQuadraticCost(Q, R)
    t0, c0 = time.perf_counter(), time.process_time()
    _, u, rho, _ = solver.Solve()
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    if u is None:  # scipy reported failure: stlpy returns nothing to score
        exact, verdict = float("-inf"), False
    else:
        exact, verdict = score(scenario, np.asarray(u)[:, :T].T[:, None, :])
    return {"benchmark": name, "solver": "stlpy ScipyGradientSolver", "runs": 1, "success": int(verdict),
            "exact_mean": exact, "seconds": seconds, "cpu_seconds": cpu, "stlpy_rho": float(rho)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=5, help="optimiser seeds per strelc method (default 5)")
    ap.add_argument("--methods", default=",".join(METHODS), help="strelc methods, comma-separated")
    ap.add_argument("--only", default=",".join(BENCHMARKS), help="benchmarks, comma-separated")
    ap.add_argument("--no-peers", action="store_true", help="skip stlpy's solver")
    ap.add_argument("--min-robustness", type=float, default=None,
                    help="solve every problem with [synth] min_robustness = this (strelc's methods only)")
    ap.add_argument("--variants", type=int, default=0,
                    help="instead of the problems, K shifted instances of each (strelc's methods only)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/stl_benchmarks.json"))
    args = ap.parse_args()
    if args.variants:
        return variants(args)
    peers = not args.no_peers
    if peers:
        try:
            import stlpy  # noqa: F401
        except ImportError:
            print("note: stlpy is not installed (pip install 'strelc[peers]'): its solver's rows are skipped")
            peers = False
    results: list[dict[str, Any]] = []
    for name in args.only.split(","):
        s = load_scenario(ROOT / "examples" / "stl" / f"{name}.toml")
        if args.min_robustness is not None:
            s = dataclasses.replace(s, min_robustness=args.min_robustness)
        p = Problem.from_scenario(s)
        t0 = time.perf_counter()
        p.compile()
        compile_s = time.perf_counter() - t0
        base = p.controls(start_point(p, "heading"))
        exact, verdict = score(s, base)
        results.append({"benchmark": name, "solver": "baseline: straight line to the goal", "runs": 1,
                        "success": int(verdict), "exact_mean": exact, "seconds": 0.0, "cpu_seconds": 0.0})
        for m in args.methods.split(","):
            row = run_strelc(name, s, m, args.seeds)
            if args.min_robustness is not None:
                row["solver"] += f" (min_robustness {args.min_robustness:g})"
            row["compile_seconds"] = compile_s
            row["with_compile"] = compile_s + row["rows"][0]["seconds"]
            results.append(row)
            _print(row)
        if peers:
            row = run_stlpy(name, s)
            results.append(row)
            _print(row)
    print()
    _table(results)
    return _write(Path(args.out), results)


def variants(args: argparse.Namespace) -> int:
    """``--variants K``: each method on K shifted instances of each problem (see the module doc)."""
    results: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.only.split(","):
            for k in range(1, args.variants + 1):
                s = load_scenario(variant(name, k, Path(tmp)))
                for m in args.methods.split(","):
                    row = run_strelc(f"{name} v{k}", s, m, args.seeds)
                    results.append(row)
                    _print(row)
    print()
    print("| instance | " + " | ".join(args.methods.split(",")) + " |")
    print("|---|" + "---|" * len(args.methods.split(",")))
    for name in dict.fromkeys(r["benchmark"] for r in results):
        rows = [r for r in results if r["benchmark"] == name]
        print(f"| {name} | " + " | ".join(f"{r['success']}/{r['runs']}" for r in rows) + " |")
    total = {m: sum(r["success"] for r in results if r["solver"] == f"strelc {m}") for m in args.methods.split(",")}
    runs = {m: sum(r["runs"] for r in results if r["solver"] == f"strelc {m}") for m in args.methods.split(",")}
    print("| all | " + " | ".join(f"{total[m]}/{runs[m]}" for m in total) + " |")
    return _write(Path(args.out).with_name(Path(args.out).stem + "_variants.json"), results)


def _write(out: Path, results: list[dict[str, Any]]) -> int:
    """The rows as JSON with the command and the machine that measured them."""
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"command": " ".join(["python", "benchmarks/stl_benchmarks.py", *sys.argv[1:]]),
            "machine": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version()}
    out.write_text(json.dumps({"meta": meta, "results": results}, indent=2, default=float) + "\n")
    print(f"wrote {out}")
    return 0


def _print(row: dict[str, Any]) -> None:
    print(f"{row['benchmark']:15s} {row['solver']:28s} {row['success']}/{row['runs']}  "
          f"exact {row['exact_mean']:+.3f}  {row['seconds']:.3f} s/solve ({row['cpu_seconds']:.3f} s CPU)", flush=True)


def _table(results: list[dict[str, Any]]) -> None:
    print("| benchmark | solver | strict success | mean exact robustness | s/solve (wall) | s/solve (CPU) | "
          "s with compile | x faster than stlpy (CPU) | stlpy rho |")
    print("|---|---|---|---|---|---|---|---|---|")
    peer = {r["benchmark"]: r["cpu_seconds"] for r in results if "stlpy_rho" in r}
    for r in results:
        wc = f"{r['with_compile']:.2f}" if "with_compile" in r else ("" if r["seconds"] == 0 else f"{r['seconds']:.2f}")
        rho = f"{r['stlpy_rho']:+.3f}" if "stlpy_rho" in r else ""
        ratio = (f"{peer[r['benchmark']] / r['cpu_seconds']:.0f}" if r["benchmark"] in peer and r["cpu_seconds"] > 0
                 and "stlpy_rho" not in r else "")
        print(f"| {r['benchmark']} | {r['solver']} | {r['success']}/{r['runs']} | {r['exact_mean']:+.3f} | "
              f"{r['seconds']:.3f} | {r['cpu_seconds']:.3f} | {wc} | {ratio} | {rho} |")


if __name__ == "__main__":
    raise SystemExit(main())
