"""Time per ``update`` of the online monitor (strelc.lower.online), against the offline monitor.

Workloads: the paper's case study (7 agents, examples/manet_trace.npz repeated to 140 steps, its
spec phi, delay 13) and 100 agents random-walking in the unit square (the geometric trace of
benchmarks/monitor.py, edge where closer than 0.165, 100 steps) with a past-time spec and the
nested bounded-future spec of benchmarks/monitor.py.  Each row is the median ms of one update in
the steady state (after the first ``delay`` steps) and the offline monitor's ms for the whole
trace; the online values are checked against the offline ones.  Prints a table and writes
benchmarks/results/online.json.

Run with one thread:  OMP_NUM_THREADS=1 python benchmarks/online.py [--backends numpy,torch]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
from monitor import HEADER, SPECS, geometric_trace, timed, write_result

import strelc
from strelc.lower.online import samples
from strelc.traces import Trace, load_npz

ROOT = Path(__file__).resolve().parents[1]
PAST = "H[0, 10] (O[0, 5] ((x > 0.3) reach[w <= 0.2] (y > 0.6)) | everywhere[hops <= 2] (x < 0.9))"


def convert(tr: Trace, backend: str) -> Trace:
    if backend == "numpy":
        return tr
    import torch

    f = lambda a: torch.tensor(np.asarray(a))  # noqa: E731
    return Trace({k: f(v) for k, v in tr.signals.items()}, tr.attributes, f(tr.adjacency),
                 {k: f(v) for k, v in tr.edges.items()})


def as_np(x: Any) -> np.ndarray:
    return np.asarray(x.detach().numpy() if hasattr(x, "detach") else x, dtype=float)


def repeated(tr: Trace, k: int) -> Trace:
    return Trace({n: np.concatenate([v] * k) for n, v in tr.signals.items()}, tr.attributes,
                 np.concatenate([tr.adjacency] * k), {n: np.concatenate([v] * k) for n, v in tr.edges.items()})


def run(mon: Any, tr: Trace) -> dict[str, Any]:
    """Per-update times (steady state), the largest |online - offline| and the offline time."""
    live = mon.online(tr.attributes)
    times, got = [], {}
    for t, sample in enumerate(samples(tr)):
        t0 = time.perf_counter()
        step = live.update(*sample)
        if t >= live.delay:
            times.append((time.perf_counter() - t0) * 1e3)
        if step is not None:
            got[step.t] = as_np(step.values)
    got.update({s.t: as_np(s.values) for s in live.finish()})
    ref = as_np(mon(tr).values)
    err = float(np.max(np.abs(np.stack([got[t] for t in range(len(got))]) - ref)))
    return {"delay": live.delay, "ms_per_update": statistics.median(times), "max_abs_diff": err,
            "offline_ms": timed(lambda: mon(tr), 3), "steps": len(got), "buffered": live.buffered}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--backends", default="numpy,torch")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "online.json"))
    args = ap.parse_args()

    manet = repeated(load_npz(ROOT / "examples" / "manet_trace.npz"), 10)
    hard = geometric_trace()
    work = [("case study 7 agents", "phi", ROOT / "examples" / "manet.strel", manet),
            ("100 agents", "past-time", HEADER + f"spec s = {PAST};", hard),
            ("100 agents", "nested (future)", HEADER + f"spec s = {SPECS['nested']};", hard)]
    rows = []
    for backend in args.backends.split(","):
        for workload, label, src, tr in work:
            for sem in ("robust", "counting"):
                mon = strelc.compile(src, backend=backend, semantics=sem)
                rows.append({"workload": workload, "spec": label, "semantics": sem, "backend": backend,
                             **run(mon, convert(tr, backend))})
    print(f"{'workload':<20} {'spec':<16} {'semantics':<9} {'backend':<7} {'delay':>5} {'ms/update':>9} "
          f"{'offline ms (T steps)':>21} {'max|diff|':>9}")
    for r in rows:
        print(f"{r['workload']:<20} {r['spec']:<16} {r['semantics']:<9} {r['backend']:<7} {r['delay']:>5} "
              f"{r['ms_per_update']:>9.3f} {r['offline_ms']:>12.2f} ({r['steps']:>3}) {r['max_abs_diff']:>9.2g}")
    write_result(args.out, {"rows": rows})


if __name__ == "__main__":
    main()
