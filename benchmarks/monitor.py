"""Time per evaluation of whole specs through ``strelc.compile`` (NumPy backend).

Two workloads, as issue 3 asks:

* the paper's case study (7 agents x 14 steps, examples/manet_trace.npz), its spec and
  each spatial operator on its own;
* 100 agents random-walking in the unit square for 100 steps, an edge wherever two agents
  are closer than 0.165 (about 380 undirected edges per step), weight = distance, reach
  bound 0.2 — the hard case on which MoonLight and TorCheck explode.

On the hard case the reach and escape values of the first steps are compared with an
independent brute force (pruned simple-path search for reach; per-threshold
breadth-first search for escape).  Prints a table and writes benchmarks/results/monitor.json.

Run with one thread for the one-core target:  OMP_NUM_THREADS=1 python benchmarks/monitor.py
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

import numpy as np

import strelc
from strelc.traces import Trace, load_npz

ROOT = Path(__file__).resolve().parents[1]
HEADER = "signal x, y; edge w;\n"
SPECS = {
    "reach": "(x > 0.3) reach[w <= 0.2] (y > 0.6)",
    "escape": "escape[w > 0.2] (x > 0.3)",
    "somewhere": "somewhere[w <= 0.2] (y > 0.6)",
    "everywhere": "everywhere[w <= 0.2] (y > 0.2)",
    "surround": "(x > 0.3) surround[w <= 0.2] (y > 0.6)",
    "nested": "G[0,10] (F[0,5] ((x > 0.3) reach[w <= 0.2] (y > 0.6)) | everywhere[hops <= 2] (x < 0.9))",
}


def geometric_trace(n: int = 100, steps: int = 100, radius: float = 0.165, seed: int = 0) -> Trace:
    """Agents random-walking in the unit square; edge where closer than ``radius``."""
    rng = np.random.default_rng(seed)
    pos = np.empty((steps, n, 2))
    pos[0] = rng.random((n, 2))
    for k in range(1, steps):
        step = np.abs(pos[k - 1] + rng.normal(scale=0.01, size=(n, 2)))
        pos[k] = 1.0 - np.abs(1.0 - step)  # reflect at the walls, keeping the density uniform
    dist = np.linalg.norm(pos[:, :, None, :] - pos[:, None, :, :], axis=-1)
    adj = (dist < radius) & ~np.eye(n, dtype=bool)
    return Trace(signals={"x": pos[..., 0], "y": pos[..., 1]}, attributes={},
                 adjacency=adj, edges={"w": np.where(adj, dist, 0.0)})


def timed(fn: Callable[[], object], repeat: int) -> float:
    """Median wall time of ``fn`` in milliseconds (one warm-up call first)."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


# ----------------------------------------------------------------- brute force on the hard case

def brute_reach(rho1: np.ndarray, rho2: np.ndarray, adj: np.ndarray, w: np.ndarray, hi: float) -> np.ndarray:
    """max over simple paths of length <= hi of min(rho2(end), min rho1 before the end).

    With a zero lower bound simple paths suffice (a walk's loop only lowers the bottleneck
    and lengthens the route), so a depth-first search pruned at length ``hi`` is exact."""
    n = len(rho2)
    nbrs = [np.flatnonzero(adj[i]) for i in range(n)]
    out = np.empty(n)
    for src in range(n):
        best = rho2[src]
        stack = [(src, 0.0, np.inf, (src,))]
        while stack:
            node, length, bott, path = stack.pop()
            b = min(bott, rho1[node])
            for nxt in nbrs[node]:
                ln = length + w[node, nxt]
                if ln <= hi and nxt not in path:
                    best = max(best, min(b, rho2[nxt]))
                    stack.append((nxt, ln, b, (*path, nxt)))
        out[src] = best
    return out


def brute_escape(rho: np.ndarray, adj: np.ndarray, w: np.ndarray, lo: float) -> np.ndarray:
    """max over thresholds v of v such that some l' with d_S(l, l') > lo is reachable from l
    through agents with rho >= v (both ends included); -inf when none."""
    from scipy.sparse.csgraph import shortest_path

    n = len(rho)
    d = shortest_path(np.where(adj, w, 0.0), directed=True)
    out = np.full(n, -np.inf)
    for src in range(n):
        for v in sorted(set(rho.tolist()), reverse=True):
            if rho[src] < v:
                continue
            seen, queue = {src}, deque([src])
            while queue:
                u = queue.popleft()
                for x in np.flatnonzero(adj[u]):
                    if x not in seen and rho[x] >= v:
                        seen.add(x)
                        queue.append(x)
            if any(d[src, x] > lo for x in seen):
                out[src] = v
                break
    return out


def brute_check(trace: Trace, steps: int) -> dict[str, float]:
    """Largest |fast - brute| over the first ``steps`` steps for reach and escape (robust, exact)."""
    x, y = trace.signals["x"], trace.signals["y"]
    reach = strelc.compile(HEADER + f"spec s = {SPECS['reach']};", semantics="robust")(trace).values
    esc = strelc.compile(HEADER + f"spec s = {SPECS['escape']};", semantics="robust")(trace).values
    err_r = err_e = 0.0
    for t in range(steps):
        adj, w = trace.adjacency[t], trace.edges["w"][t]
        br = brute_reach(x[t] - 0.3, y[t] - 0.6, adj, w, 0.2)
        be = brute_escape(x[t] - 0.3, adj, w, 0.2)
        err_r = max(err_r, float(np.max(np.abs(br - reach[t]))))
        finite = np.isfinite(be)  # no admissible endpoint: the monitor's finite convention applies
        err_e = max(err_e, float(np.max(np.abs(be[finite] - esc[t][finite]), initial=0.0)))
    return {"reach_max_abs_diff": err_r, "escape_max_abs_diff": err_e}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--brute-steps", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "monitor.json"))
    args = ap.parse_args()

    hard = geometric_trace()
    edges = int(hard.adjacency.sum()) // 2 / hard.adjacency.shape[0]
    manet = load_npz(ROOT / "examples" / "manet_trace.npz")
    manet_src = (ROOT / "examples" / "manet.strel").read_text()
    manet_ops = {
        "case-study spec phi": None,
        "reach endDevice->router": "endDevice reach[dist <= 2] router",
        "escape": "escape[dist > 1] !router",
        "somewhere": "somewhere[dist <= 2] router",
        "everywhere": "everywhere[hops <= 2] (nearest > 0.15)",
        "nested": "G[3,13] (endDevice -> F[0,2] (endDevice reach[dist <= 2] router))",
    }
    rows = []
    for sem in ("robust", "counting"):
        for label, formula in manet_ops.items():
            src = manet_src if formula is None else manet_src + f"\nspec op = {formula};"
            mon = strelc.compile(src, semantics=sem, spec=None if formula is None else "op")
            rows.append({"workload": "case study 7x14", "formula": label, "semantics": sem,
                         "ms": timed(lambda m=mon: m(manet), args.repeat * 4)})
        for label, formula in SPECS.items():
            mon = strelc.compile(HEADER + f"spec s = {formula};", semantics=sem)
            rows.append({"workload": f"geometric 100x100 (~{edges:.0f} edges/step)", "formula": label,
                         "semantics": sem, "ms": timed(lambda m=mon: m(hard), args.repeat)})

    check = brute_check(hard, args.brute_steps)
    width = max(len(r["workload"]) for r in rows)
    print(f"{'workload':<{width}}  {'formula':<24} {'semantics':<9} {'ms/eval':>9}")
    for r in rows:
        print(f"{r['workload']:<{width}}  {r['formula']:<24} {r['semantics']:<9} {r['ms']:>9.2f}")
    print(f"\nbrute force on the first {args.brute_steps} steps of the hard case: "
          f"reach max |diff| = {check['reach_max_abs_diff']:.3g}, "
          f"escape max |diff| = {check['escape_max_abs_diff']:.3g}")
    write_result(args.out, {"rows": rows, "brute_force": check})


def write_result(path: str, result: dict[str, object]) -> None:
    """``result`` with the platform's versions, as JSON at ``path`` (benchmarks/results/ by default)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"python": platform.python_version(), "numpy": np.__version__,
                               "machine": platform.machine(), **result}, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
