"""Value and value+gradient time of a compiled spec on NumPy, PyTorch and JAX (jitted), side by side.

Workloads (issue 4):

* ``case-study x64``: the paper's spec (examples/manet.strel) on the example trace
  (7 agents x 14 steps), batch of 64 perturbed copies (e.g. 64 PSO particles);
* ``100 agents x 100 steps``: agents random-walking in the unit square, an edge wherever two
  agents are closer than 0.165 (about 380 undirected edges per step), weight = distance.

Semantics: counting with smooth max/min (beta = 10), float64 (jax also in float32, its own
row).  The gradient is that of the summed team robustness with respect to the signals and the
edge weights (the adjacency is an input, held fixed).  NumPy has no autodiff: its value+grad
column is empty.  Everything runs on one thread (set below, before the libraries are
imported).  Target: jax value+grad of the case-study spec for 64 particles under 2 ms.

    python benchmarks/backends.py [--repeat 20] [--quick]
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from strelc.lower.monitor import compile_monitor  # noqa: E402
from strelc.traces import Trace, load_npz  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "manet.strel"
BETA = 10.0


def case_study(batch: int = 64, seed: int = 0) -> Trace:
    tr = load_npz(ROOT / "examples" / "manet_trace.npz")
    rng = np.random.default_rng(seed)
    sig = {k: v[None] + 0.01 * rng.normal(size=(batch, *v.shape)) for k, v in tr.signals.items()}
    edges = {k: np.broadcast_to(v, (batch, *v.shape)).copy() for k, v in tr.edges.items()}
    return Trace(sig, tr.attributes, np.broadcast_to(tr.adjacency, (batch, *tr.adjacency.shape)).copy(), edges)


def random_walk(N: int = 100, T: int = 100, radius: float = 0.165, seed: int = 0) -> Trace:
    rng = np.random.default_rng(seed)
    q = np.empty((T, N, 2))
    q[0] = rng.uniform(0, 1, (N, 2))
    for t in range(1, T):
        q[t] = np.clip(q[t - 1] + rng.normal(scale=0.01, size=(N, 2)), 0, 1)
    dist = np.linalg.norm(q[:, :, None] - q[:, None, :], axis=-1)
    adj = (dist < radius) & ~np.eye(N, dtype=bool)
    nearest = np.where(np.eye(N, dtype=bool), np.inf, dist).min(-1)
    roles = rng.choice(["endDevice", "router", "coordinator"], N, p=[0.3, 0.5, 0.2])
    return Trace({"x": q[..., 0] - 0.5, "y": q[..., 1] - 0.5, "nearest": nearest}, {"role": roles}, adj,
                 {"dist": dist})


def timeit(fn: Callable[[], object], repeat: int) -> float:
    fn()  # warm up (jit compile, caches)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_numpy(tr: Trace, repeat: int) -> dict[str, float | None]:
    m = compile_monitor(str(SPEC), backend="numpy", semantics="counting", beta=BETA)
    return {"value": timeit(lambda: m(tr), repeat), "value+grad": None}


def bench_torch(tr: Trace, repeat: int) -> dict[str, float | None]:
    import torch

    torch.set_num_threads(1)
    m = compile_monitor(str(SPEC), backend="torch", semantics="counting", beta=BETA)
    sig = {k: torch.tensor(v) for k, v in tr.signals.items()}
    adj = torch.tensor(tr.adjacency)
    dist = torch.tensor(tr.edges["dist"])

    def value() -> object:
        with torch.no_grad():
            return m.robustness(sig, tr.attributes, adj, {"dist": dist}).team

    def value_grad() -> object:
        s = {k: v.clone().requires_grad_(True) for k, v in sig.items()}
        d = dist.clone().requires_grad_(True)
        team = m.robustness(s, tr.attributes, adj, {"dist": d}).team
        team.sum().backward()
        return s["x"].grad

    return {"value": timeit(value, repeat), "value+grad": timeit(value_grad, repeat)}


def bench_jax(tr: Trace, repeat: int, dtype: str = "float64") -> dict[str, float | None]:
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)  # this script's own process: float64 arrays stay float64

    m = compile_monitor(str(SPEC), backend="jax", semantics="counting", beta=BETA)
    sig = {k: jnp.asarray(v, dtype=dtype) for k, v in tr.signals.items()}
    adj = jnp.asarray(tr.adjacency)
    dist = jnp.asarray(tr.edges["dist"], dtype=dtype)

    def team(s: dict, d: object) -> object:
        return m.robustness(s, tr.attributes, adj, {"dist": d}).team

    value = jax.jit(team)
    vg = jax.jit(jax.value_and_grad(lambda s, d: jnp.sum(team(s, d)), argnums=(0, 1)))
    return {"value": timeit(lambda: value(sig, dist).block_until_ready(), repeat),
            "value+grad": timeit(lambda: jax.block_until_ready(vg(sig, dist)), repeat)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--quick", action="store_true", help="3 repeats, smaller large case (CI smoke run)")
    args = ap.parse_args()
    repeat = 3 if args.quick else args.repeat
    workloads = {"case-study x64": case_study(64),
                 "100 agents x 100 steps": random_walk(T=20 if args.quick else 100)}
    results: dict[str, dict[str, dict[str, float | None]]] = {}
    for wname, tr in workloads.items():
        edges = int(tr.adjacency.sum() / 2 / np.prod(tr.adjacency.shape[:-2]))
        results[wname] = {}
        for bname, fn in (("numpy", bench_numpy), ("torch", bench_torch), ("jax (jit)", bench_jax),
                          ("jax f32", lambda tr, r: bench_jax(tr, r, "float32"))):
            results[wname][bname] = fn(tr, repeat)
        results[wname]["_shape"] = {"shape": list(tr.adjacency.shape), "edges_per_step": edges}  # type: ignore[dict-item]

    def ms(v: float | None) -> str:
        return "-" if v is None else f"{v * 1e3:9.2f}"

    print(f"counting semantics, beta={BETA}, float64 unless marked f32, one thread; median of {repeat} runs (ms)")
    print(f"{'workload':<24} {'backend':<10} {'value':>9} {'value+grad':>11}")
    for wname, row in results.items():
        for bname, r in row.items():
            if bname.startswith("_"):
                continue
            print(f"{wname:<24} {bname:<10} {ms(r['value'])} {ms(r['value+grad']):>11}")
    for bname in ("jax (jit)", "jax f32"):
        target = results["case-study x64"][bname]["value+grad"]
        print(f"target: {bname} value+grad, case study x64, < 2 ms: {ms(target).strip()} ms "
              f"({'met' if target is not None and target < 2e-3 else 'NOT met'})")
    out = ROOT / "benchmarks" / "results" / "backends.json"
    out.parent.mkdir(parents=True, exist_ok=True)  # absent on a fresh clone (its JSON is not committed)
    out.write_text(json.dumps({"machine": platform.platform(), "processor": platform.processor(),
                               "python": platform.python_version(), "repeat": repeat, "beta": BETA,
                               "semantics": "counting", "seconds": results}, indent=2) + "\n")
    print(f"wrote {out.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
