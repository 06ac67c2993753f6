"""The paper's Table I (Sec. VI) and its semantics experiment, on both case-study layouts.

    python benchmarks/table1.py                      # everything, 100 seeds (about 10 min on one core)
    python benchmarks/table1.py --n 20 --only table  # a quick look
    python benchmarks/table1.py --n 20 --only table --methods pso+sqp --k-link 1   # with link margins
    taskset -c 0 python benchmarks/table1.py         # one core, as docs/results.md reports

For every seed i, the initial state is ``scenario.sample_initial(1, seed=i)`` (endDevices
uniform on the annulus 1.5 <= |q| <= 3) and every method starts from it with optimiser seed i.
Experiments:

* ``table``: the hand-made baseline (straight lines to the goal disc, arriving at step 12),
  SQP, PSO, PSO+SQP and SCP: success the paper's way (smooth counting robustness >= 0.001)
  and strictly (the boolean semantics holds: exact robustness > 0), mean smooth robustness,
  seconds per run (compilation apart; wall clock, and CPU time of the process, which is what
  a run costs alone on one core when the machine is shared), and PSO's 64-particle
  evaluation time.
* ``naive``: PSO on the original robustness with the naive team minimum against PSO on the
  counting robustness (the paper: 0 vs 69 satisfied out of 100).
* ``regime``: the naive experiment in the paper's likely set-up (rho_max = 1 and a uniform,
  random-walk swarm initialisation), then each of the two changes alone, against ours
  (``--only regime``; not in the default run).
* ``sweep``: PSO+SQP success and time against beta, k_R and rho_max on the first 20 seeds.

A start is *certainly infeasible* when an endDevice cannot come within range 2 of any router
by step 3 (it moves at most 0.2 per component and step) or cannot reach the goal disc by step
13; the table reports success among the other starts too.  Writes benchmarks/results/table1.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from strelc.agents import heading_controls, load_scenario  # noqa: E402
from strelc.synth import EPS_MIN, Problem, solve  # noqa: E402
from strelc.synth.result import team_values  # noqa: E402

LAYOUTS = {"shipped": ROOT / "examples/manet/scenario.toml", "hard": ROOT / "examples/manet/hard.toml"}
METHODS = ("sqp", "pso", "pso+sqp", "scp")
PAPER = {"sqp": (44.7, 0.0048, 23.3), "pso": (71.7, 0.0037, 30.0), "pso+sqp": (93.8, 0.0050, 32.9)}
RANGE, GOAL, SAFE_STEP, CONNECT_FROM, GOAL_BY = 2.0, 0.4, 0.2, 3, 13


def variant(scenario: Any, **params: Any) -> Any:
    """The scenario with other semantics parameters (a fresh object: its own compiled monitors)."""
    return dataclasses.replace(scenario, params=dataclasses.replace(scenario.params, **params), _monitors={})


def certainly_infeasible(scenario: Any, q0: np.ndarray) -> bool:
    """A necessary condition of the case-study spec fails (see the module doc)."""
    roles = np.asarray(scenario.attributes["role"])
    routers = q0[roles == "router"]
    for i in scenario.controlled:
        reach = SAFE_STEP * np.sqrt(2) * CONNECT_FROM
        if np.min(np.linalg.norm(routers - q0[i], axis=1)) - reach > RANGE:
            return True
        if np.max(np.abs(q0[i])) - SAFE_STEP * GOAL_BY > GOAL:  # Chebyshev distance to the disc's bounding box
            return True
    return False


def baseline(scenario: Any, q0: np.ndarray) -> dict[str, Any]:
    """Straight lines to the goal disc (to 0.2 from the origin, along the start direction), arriving at step 12."""
    c = q0[list(scenario.controlled)]
    targets = 0.2 * c / np.linalg.norm(c, axis=1, keepdims=True)
    t0, c0 = time.perf_counter(), time.process_time()
    u = heading_controls(scenario, targets, 12, initial=q0)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    smooth, exact, verdict = team_values(scenario, scenario.rollout(u, initial=q0))
    return {"satisfied": verdict, "robustness": smooth, "exact_robustness": exact, "seconds": seconds,
            "cpu_seconds": cpu}


def run_method(scenario: Any, method: Any, seed: int) -> dict[str, Any]:
    r = solve(Problem.from_scenario(scenario, seed=seed), method, seed=seed)
    return {k: v for k, v in r.summary().items() if k != "history"}


def rate(rows: list[dict[str, Any]], key: str = "satisfied") -> float:
    if key == "smooth":
        return 100.0 * float(np.mean([r["robustness"] >= EPS_MIN for r in rows])) if rows else float("nan")
    return 100.0 * float(np.mean([bool(r[key]) for r in rows])) if rows else float("nan")


def batch_ms(scenario: Any, particles: int = 64, repeat: int = 30) -> float:
    """Median ms of one batched objective evaluation (a PSO iteration's monitor call)."""
    p = Problem.from_scenario(scenario, seed=0)
    p.compile(particles)
    lo, hi = p.bounds
    X = np.random.default_rng(0).uniform(lo, hi, size=(particles, p.dim))
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        p.loss(X)
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def table(n: int, layouts: list[str], methods: list[str], k_link: float | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in layouts:
        s = load_scenario(LAYOUTS[name])
        if k_link is not None:  # the counting reach's link margins (docs/semantics.md, "Link margins")
            s = variant(s, k_link=k_link)
        t0 = time.perf_counter()
        Problem.from_scenario(s, seed=0).compile(64)
        compile_s = time.perf_counter() - t0
        rows: dict[str, list[dict[str, Any]]] = {m: [] for m in ("baseline", *methods)}
        infeasible = []
        for seed in tqdm(range(n), desc=f"table {name}", file=sys.stderr):
            q0 = s.sample_initial(1, seed=seed)[0]
            infeasible.append(certainly_infeasible(s, q0))
            rows["baseline"].append(baseline(s, q0) | {"seed": seed})
            for m in methods:
                rows[m].append(run_method(s, m, seed))
        out[name] = {"rows": rows, "infeasible": infeasible, "compile_seconds": compile_s,
                     "pso_batch_ms": batch_ms(s)}
    return out


def naive(n: int, layouts: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in layouts:
        s = load_scenario(LAYOUTS[name])
        res = {}
        for label, sc in (("original (naive team min)", variant(s, semantics="robust")), ("counting", s)):
            rows = [run_method(sc, "pso", seed) for seed in tqdm(range(n), desc=f"naive {name} {label}",
                                                                 file=sys.stderr)]
            res[label] = rows
        out[name] = res
    return out


REGIMES = {"ours (rho_max 4, straight-line swarm)": (4.0, "headings"), "rho_max 1 alone": (1.0, "headings"),
           "uniform swarm alone": (4.0, "uniform"),
           "the paper's likely regime (rho_max 1, uniform swarm)": (1.0, "uniform")}


def regime(n: int, layouts: list[str]) -> dict[str, Any]:
    """The naive experiment in the paper's likely set-up, then each of its two changes alone: PSO on the original
    robustness (naive team min) against counting, under rho_max and the swarm initialisation of each regime."""
    from strelc.synth import PSO

    out: dict[str, Any] = {}
    for name in layouts:
        s = load_scenario(LAYOUTS[name])
        res: dict[str, Any] = {}
        for label, (rho_max, init) in REGIMES.items():
            for sem, sc in (("original (naive team min)", variant(s, semantics="robust", rho_max=rho_max)),
                            ("counting", variant(s, rho_max=rho_max))):
                rows = [run_method(sc, PSO(init=init), seed)
                        for seed in tqdm(range(n), desc=f"regime {name} {label} {sem}", file=sys.stderr)]
                res[f"{label} | {sem}"] = rows
        out[name] = res
    return out


def sweep(n: int, layouts: list[str]) -> dict[str, Any]:
    grid = [{"beta": b, "k_R": k} for b in (10.0, 20.0, 50.0) for k in (0.5, 1.0, 2.0)]
    grid += [{"rho_max": 1.0}, {"rho_max": 2.0}]
    out: dict[str, Any] = {}
    for name in layouts:
        s = load_scenario(LAYOUTS[name])
        res = []
        for params in tqdm(grid, desc=f"sweep {name}", file=sys.stderr):
            sc = variant(s, **params)
            rows = [run_method(sc, "pso+sqp", seed) for seed in range(n)]
            res.append({"params": params, "rows": rows})
        out[name] = res
    return out


def _fmt(x: float, d: int = 1) -> str:
    return "-" if x != x else f"{x:.{d}f}"


def report(results: dict[str, Any]) -> str:
    lines: list[str] = []
    for name, t in results.get("table", {}).items():
        ok = [not f for f in t["infeasible"]]
        lines += [f"\n### Table I, {name} layout ({len(ok)} seeded starts, {len(ok) - sum(ok)} certainly infeasible)",
                  "", "| method | success (smooth >= 0.001) % | strict success % | strict, feasible starts % "
                  "| mean robustness | s per run | CPU s per run | paper: success % / robustness / s |",
                  "|---|---|---|---|---|---|---|---|"]
        for m, rows in t["rows"].items():
            feas = [r for r, f in zip(rows, ok, strict=True) if f]
            paper = PAPER.get(m)
            ps = f"{paper[0]} / {paper[1]} / {paper[2]}" if paper else "-"
            lines.append(f"| {m} | {_fmt(rate(rows, 'smooth'))} | {_fmt(rate(rows))} | {_fmt(rate(feas))} | "
                         f"{statistics.mean(r['robustness'] for r in rows):.4f} | "
                         f"{statistics.mean(r['seconds'] for r in rows):.3f} | "
                         f"{statistics.mean(r['cpu_seconds'] for r in rows):.3f} | {ps} |")
        lines.append(f"\nPSO: one 64-particle objective evaluation {t['pso_batch_ms']:.2f} ms (median); "
                     f"compile {t['compile_seconds']:.1f} s once per layout.")
    for name, res in results.get("naive", {}).items():
        lines += [f"\n### PSO, original vs counting robustness, {name} layout", "",
                  "| objective | satisfied (strict) | smooth >= 0.001 | mean smooth robustness |", "|---|---|---|---|"]
        for label, rows in res.items():
            lines.append(f"| {label} | {sum(r['satisfied'] for r in rows)} / {len(rows)} | "
                         f"{sum(r['robustness'] >= EPS_MIN for r in rows)} / {len(rows)} | "
                         f"{statistics.mean(r['robustness'] for r in rows):.4f} |")
    for name, res in results.get("regime", {}).items():
        lines += [f"\n### PSO, original vs counting robustness by regime, {name} layout", "",
                  "| regime | objective | satisfied (strict) | smooth >= 0.001 | mean smooth robustness |",
                  "|---|---|---|---|---|"]
        for key, rows in res.items():
            label, sem = key.split(" | ")
            lines.append(f"| {label} | {sem} | {sum(r['satisfied'] for r in rows)} / {len(rows)} | "
                         f"{sum(r['robustness'] >= EPS_MIN for r in rows)} / {len(rows)} | "
                         f"{statistics.mean(r['robustness'] for r in rows):.4f} |")
    for name, res in results.get("sweep", {}).items():
        lines += [f"\n### PSO+SQP sensitivity, {name} layout (first {len(res[0]['rows'])} seeds)", "",
                  "| parameters | strict success % | smooth success % | mean robustness | s per run |",
                  "|---|---|---|---|---|"]
        for entry in res:
            rows = entry["rows"]
            p = ", ".join(f"{k}={v:g}" for k, v in entry["params"].items())
            lines.append(f"| {p} | {_fmt(rate(rows))} | {_fmt(rate(rows, 'smooth'))} | "
                         f"{statistics.mean(r['robustness'] for r in rows):.4f} | "
                         f"{statistics.mean(r['seconds'] for r in rows):.3f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100, help="seeded starts per layout (default 100)")
    ap.add_argument("--sweep-n", type=int, default=20, help="starts per sweep point (default 20)")
    ap.add_argument("--layouts", default="shipped,hard")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--only", default="table,naive,sweep", help="which experiments (comma-separated)")
    ap.add_argument("--k-link", type=float, default=None,
                    help="table: optimise with the counting reach's link margins, weight K (default: off, the paper)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/table1.json"))
    args = ap.parse_args()
    layouts, which = args.layouts.split(","), args.only.split(",")
    results: dict[str, Any] = {"machine": {"platform": platform.platform(), "processor": platform.processor(),
                                           "cpus": len(os.sched_getaffinity(0)), "python": platform.python_version()},
                               "n": args.n, "k_link": args.k_link}
    t0 = time.perf_counter()
    if "table" in which:
        results["table"] = table(args.n, layouts, args.methods.split(","), args.k_link)
    if "naive" in which:
        results["naive"] = naive(args.n, layouts)
    if "regime" in which:
        results["regime"] = regime(args.n, layouts)
    if "sweep" in which:
        results["sweep"] = sweep(args.sweep_n, layouts)
    results["wall_seconds"] = time.perf_counter() - t0
    text = report(results)
    print(text)
    print(f"\n({results['machine']['cpus']} CPU(s) available to the process; "
          f"{results['wall_seconds']:.0f} s in all)")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1, default=float) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
