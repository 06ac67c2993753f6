"""Synthesis against team size and horizon: the case-study spec on the ring layouts of 7 to 100 agents,
and the case study at H = 13, 52, 104 (control bound x 13/H, windows x H/13).

    python benchmarks/synth_scale.py [--seeds 10] [--sizes 7,14,26,46,100] [--horizons 13,52,104]
                                     [--methods auto] [--horizon-methods auto,pso+sqp] [--quick] [--append]
                                     [--ball dense,auto]

Ring layouts: ``strelc.agents.layouts.Ring`` (controlled endDevices outside staggered rings of
routers and coordinators, the goal disc in the middle, grown with the team; spec
examples/ring/scaled.strel); start seed s draws the endDevices' positions (``Ring.starts(s)``),
the optimiser's seed is s too.  Horizon rows: the case study's own seeded starts
(``strelc synth --seed s``).  Every method named runs from every start; the ``lines`` baseline
steers each endDevice in a straight line (``strelc.agents.heading_controls``) to a point of a
hexagonal grid in the goal disc (assigned to minimise the total distance), arriving at the start
of the goal window.  A run succeeds when the boolean verdict of its trace is true.  ``--ball``: the
ring layouts' ``[semantics] ball`` settings to run, each its own rows and compilation (``dense``:
unset, the dense spatial forms; ``auto``; or a capacity), the form compiled in the ``spatial`` column;
``peak`` is the process's peak resident memory after the row (a high-water mark: it never falls).

Seconds per run: ``wall`` (Result.seconds, compilation excluded: one compile per size serves
every start) and ``cpu`` (the process's CPU seconds over the same span: what the run would take
alone on one core of a shared machine).  One thread.  Prints a table, writes
benchmarks/results/synth_scale.json and the figure docs/img/synth_scale.png.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tomllib  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from scipy.optimize import linear_sum_assignment  # noqa: E402

from strelc.agents import heading_controls  # noqa: E402
from strelc.agents.layouts import RING_TEAMS, Ring, fine  # noqa: E402
from strelc.agents.scenario import Scenario, scenario_from_dict  # noqa: E402
from strelc.synth import Problem, solve  # noqa: E402
from strelc.synth.result import team_values  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "ring" / "scaled.strel"
CASE = ROOT / "examples" / "manet" / "scenario.toml"


def grid_targets(q0: np.ndarray, radius: float) -> np.ndarray:
    """A point of a hexagonal grid (pitch 0.3) inside 0.8 ``radius`` for each start (n, 2), assigned to
    minimise the total distance (more points than starts: the pitch shrinks until they fit)."""
    pitch = 0.3
    while True:
        a = np.arange(-radius, radius + pitch, pitch)
        pts = np.array([(x + (j % 2) * pitch / 2, y) for j, y in enumerate(a * np.sqrt(3) / 2) for x in a])
        pts = pts[np.linalg.norm(pts, axis=-1) <= 0.8 * radius]
        if len(pts) >= len(q0):
            break
        pitch *= 0.9
    rows, cols = linear_sum_assignment(np.linalg.norm(q0[:, None] - pts[None], axis=-1))
    return pts[cols[np.argsort(rows)]]


def lines(s: Scenario, q0: np.ndarray, goal: float) -> tuple[bool, float, float]:
    """The straight-line baseline: (satisfied, exact robustness, seconds)."""
    t0 = time.perf_counter()
    c = list(s.controlled)
    assert s.dynamics.bounds is not None
    arrive = int(s.spec_params["T12"])
    u = heading_controls(s, grid_targets(q0[c], goal), arrive, limit=float(np.max(s.dynamics.bounds.hi)), initial=q0)
    seconds = time.perf_counter() - t0
    _, exact, ok = team_values(s, s.rollout(u, initial=q0))
    return ok, exact, seconds


def run_rows(label: str, size: int, s: Scenario, starts: list[np.ndarray], goal: float, methods: list[str],
             seeds: list[int], draw: bool, ball: str = "dense", baseline: bool = True) -> list[dict[str, Any]]:
    """One row per method: success over the starts, seconds per run."""
    rows = []
    for method in (*methods, *(["lines"] if baseline else [])):
        runs = []
        compile_s = 0.0
        picked, spatial, regrown = method, "-", 0
        for seed, q0 in zip(seeds, starts, strict=True):
            if method == "lines":
                ok, exact, wall = lines(s, q0, goal)
                runs.append({"seed": seed, "satisfied": ok, "exact": exact, "wall": wall, "cpu": wall})
                continue
            p = Problem.from_scenario(s, seed=seed) if draw else Problem.from_scenario(s, initial=q0)
            r = solve(p, method, seed=seed)
            compile_s = max(compile_s, r.compile_seconds)
            picked, spatial = r.method, r.info.get("spatial", "-")
            regrown += int(r.info.get("ball_regrown", 0))
            runs.append({"seed": seed, "satisfied": r.satisfied, "exact": r.exact_robustness, "wall": r.seconds,
                         "cpu": r.info["cpu_seconds"], "auto": r.info.get("auto"), "satisfy": r.info.get("satisfy")})
            print(f"  {label} {size:>4} {method:>8} seed {seed}: {'ok ' if r.satisfied else 'NOT'} exact "
                  f"{r.exact_robustness:+.4f}, {r.seconds:.1f} s wall, {r.info['cpu_seconds']:.1f} s cpu"
                  + (f", satisfy stage {r.info['satisfy']}" if "satisfy" in r.info else "")
                  + f", {spatial}", flush=True)
        ok = sum(x["satisfied"] for x in runs)
        rows.append({"family": label, "size": size, "controlled": s.n_controlled,
                     "dim": s.horizon * s.n_controlled * 2, "horizon": s.horizon, "method": method, "ran": picked,
                     "ball": ball if method != "lines" else "-", "spatial": spatial, "ball_regrown": regrown,
                     "peak_gb": _peak_gb(),
                     "success": ok, "starts": len(runs), "wall_median": statistics.median(x["wall"] for x in runs),
                     "wall_max": max(x["wall"] for x in runs), "cpu_median": statistics.median(x["cpu"] for x in runs),
                     "cpu_max": max(x["cpu"] for x in runs), "compile": compile_s, "runs": runs})
        print(_line(rows[-1]), flush=True)
    return rows


def _peak_gb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB on Linux


def _line(r: dict[str, Any]) -> str:
    return (f"{r['family']:>5} {r['size']:>4} {r['controlled']:>4} {r['dim']:>5}  {r['method']:>8} "
            f"{r['ran']:>16} {r.get('spatial', '-'):>9}  {r['success']:>3}/{r['starts']:<3} {r['wall_median']:7.2f} "
            f"{r['wall_max']:7.2f} {r['cpu_median']:7.2f} {r['cpu_max']:7.2f} {r['compile']:7.1f} "
            f"{r.get('peak_gb', float('nan')):6.2f}")


HEADER = (f"{'':>5} {'N/H':>4} {'nc':>4} {'dim':>5}  {'method':>8} {'ran':>16} {'spatial':>9}  {'ok':>7} {'wall':>7} "
          f"{'max':>7} {'cpu':>7} {'max':>7} {'compile':>7} {'peakGB':>6}")


def figure(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    ring = [r for r in rows if r["family"] == "ring"]
    def label(r: dict[str, Any]) -> str:
        return r["method"] if r.get("ball", "dense") in ("dense", "-") else f"{r['method']}, ball {r['ball']}"

    for method in dict.fromkeys(label(r) for r in ring):
        rs = [r for r in ring if label(r) == method]
        x = [r["size"] for r in rs]
        a.plot(x, [100 * r["success"] / r["starts"] for r in rs], "o-", label=method)
        if method != "lines":
            b.plot(x, [r["cpu_median"] for r in rs], "o-", label=f"{method} (cpu, median)")
            b.plot(x, [r["wall_median"] for r in rs], "o--", alpha=0.5, label=f"{method} (wall, median)")
    a.axhline(90, color="grey", lw=0.8, ls=":")
    a.set(xscale="log", xlabel="agents (ring layouts)", ylabel="satisfied starts (%)", ylim=(-5, 105))
    b.set(xscale="log", yscale="log", xlabel="agents (ring layouts)", ylabel="seconds per run")
    for ax in (a, b):
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle("case-study spec on ring layouts: success and seconds per run")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--sizes", default=",".join(map(str, RING_TEAMS)))
    ap.add_argument("--horizons", default="13,52,104")
    ap.add_argument("--methods", default="auto", help="methods on the ring layouts")
    ap.add_argument("--horizon-methods", default="auto,pso+sqp", help="methods on the case study at each horizon")
    ap.add_argument("--ball", default="dense",
                    help="the ring layouts' [semantics] ball settings, comma-separated: dense (unset), auto or a "
                         "capacity")
    ap.add_argument("--quick", action="store_true", help="2 seeds, sizes 7,14,26, horizons 13,52")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "synth_scale.json"))
    ap.add_argument("--append", action="store_true",
                    help="keep the rows of --out that this run does not measure (the figure shows all)")
    ap.add_argument("--figure", default=str(ROOT / "docs" / "img" / "synth_scale.png"))
    args = ap.parse_args()
    if args.quick:
        args.seeds, args.sizes, args.horizons = 2, "7,14,26", "13,52"
    seeds = list(range(args.seeds))
    methods = args.methods.split(",")
    rows: list[dict[str, Any]] = []
    print(HEADER)
    for n in (int(v) for v in args.sizes.split(",") if v):
        ring = Ring(n, RING_TEAMS[n])
        for i, ball in enumerate(args.ball.split(",")):
            s = ring.scenario(SPEC, ball=None if ball == "dense" else ball if ball == "auto" else int(ball))
            rows += run_rows("ring", n, s, [ring.starts(k) for k in seeds], ring.goal, methods, seeds, draw=False,
                             ball=ball, baseline=i == 0)
    data = tomllib.loads(CASE.read_text())
    for H in (int(v) for v in args.horizons.split(",") if v):
        s = scenario_from_dict(fine(data, H, SPEC), str(CASE), base=CASE.parent)
        starts = [s.sample_initial(1, seed=k)[0] for k in seeds]
        rows += run_rows("H", H, s, starts, 0.4, args.horizon_methods.split(","), seeds, draw=True)
    print(HEADER)
    for r in rows:
        print(_line(r))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    print(f"load average (1 min) at the end: {load}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    runs = [{"argv": sys.argv[1:], "seeds": args.seeds, "loadavg_1min": load}]
    if args.append and out.exists():
        old = json.loads(out.read_text())
        def key(r: dict[str, Any]) -> tuple[Any, ...]:
            return r["family"], r["size"], r["method"], r.get("ball", "dense")

        new = {key(r) for r in rows}
        rows = [r for r in old["rows"] if key(r) not in new] + rows
        runs = old.get("runs", []) + runs
    rows.sort(key=lambda r: (r["family"] != "ring", r["size"]))
    out.write_text(json.dumps({"runs": runs, "cores": os.cpu_count(), "rows": rows}, indent=1, default=float) + "\n")
    if any(r["family"] == "ring" for r in rows):
        figure(rows, Path(args.figure))
    print(f"wrote {out}" + (f", {args.figure}" if any(r["family"] == "ring" for r in rows) else ""))


if __name__ == "__main__":
    main()
