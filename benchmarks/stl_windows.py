"""STL windows at scale: strelc (every t, and asked for t = 0 only) beside TorCheck, on one core.

    python benchmarks/stl_windows.py [--repeat 50] [--torcheck PATH]

Workload: ``F[0,5] (x > 0) & G[0,10] (y < 1)``, robust (exact) semantics, T = 1000 samples,
batch 64, float64; value, and value + gradient of the summed t = 0 robustness with respect to
both signals.  strelc runs NumPy, PyTorch and JAX (jitted), each over the whole trace and with
``at=0`` (only the samples that reach t = 0); TorCheck (its STL module, max_pool1d windows) runs
when it is importable: installed, or from a checkout given with ``--torcheck`` (its code is never
part of strelc).  Its t = 0 values are checked against strelc's.  Median ms per call; prints a
table and writes benchmarks/results/stl_windows.json.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import strelc  # noqa: E402

SPEC = "signal x, y; spec s = F[0, 5] (x > 0) & G[0, 10] (y < 1);"
T, BATCH = 1000, 64


def _ms(fn: Callable[[], Any], repeat: int) -> float:
    fn()
    fn()
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return 1e3 * statistics.median(out)


def _strelc(backend: str, x: np.ndarray, y: np.ndarray, at: int | None) -> tuple[Callable[[], Any],
                                                                                Callable[[], Any] | None, Any]:
    m = strelc.compile(SPEC, backend=backend)
    adj = np.ones((T, 1, 1), dtype=bool)
    if backend == "numpy":
        def value() -> Any:
            return m.robustness({"x": x, "y": y}, {}, adj, at=at).team[..., 0]
        return value, None, value()
    if backend == "torch":
        import torch

        tx, ty, tadj = torch.tensor(x), torch.tensor(y), torch.tensor(adj)

        def tvalue() -> Any:
            with torch.no_grad():
                return m.robustness({"x": tx, "y": ty}, {}, tadj, at=at).team[..., 0]

        def tgrad() -> Any:
            gx, gy = tx.clone().requires_grad_(True), ty.clone().requires_grad_(True)
            m.robustness({"x": gx, "y": gy}, {}, tadj, at=at).team[..., 0].sum().backward()
            return gx.grad, gy.grad

        return tvalue, tgrad, tvalue().numpy()
    import jax

    jax.config.update("jax_enable_x64", True)
    jx, jy, jadj = jax.numpy.asarray(x), jax.numpy.asarray(y), jax.numpy.asarray(adj)
    f = jax.jit(lambda a, b: m.robustness({"x": a, "y": b}, {}, jadj, at=at).team[..., 0])
    g = jax.jit(jax.grad(lambda a, b: f(a, b).sum(), argnums=(0, 1)))
    return (lambda: f(jx, jy).block_until_ready()), (lambda: jax.block_until_ready(g(jx, jy))), np.asarray(f(jx, jy))


def _torcheck(x: np.ndarray, y: np.ndarray) -> tuple[Callable[[], Any], Callable[[], Any], Any] | None:
    try:
        stl = importlib.import_module("torcheck.stl")
    except ImportError:
        return None
    import torch

    phi = stl.And(stl.Eventually(stl.Atom(var_index=0, threshold=0, lte=False), right_time_bound=5),
                  stl.Globally(stl.Atom(var_index=1, threshold=1, lte=True), right_time_bound=10))
    sig = torch.tensor(np.concatenate([x, y], axis=-1).transpose(0, 2, 1).copy())  # (batch, vars, T)

    def value() -> Any:
        with torch.no_grad():
            return phi.quantitative(sig)

    def grad() -> Any:
        s = sig.clone().requires_grad_(True)
        phi.quantitative(s).sum().backward()
        return s.grad

    return value, grad, value().numpy()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=50)
    ap.add_argument("--torcheck", metavar="PATH", default=None, help="a TorCheck checkout to import it from")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/stl_windows.json"))
    args = ap.parse_args()
    if args.torcheck:
        sys.path.insert(0, args.torcheck)
    import torch

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(2, BATCH, T, 1))
    rows: dict[str, dict[str, float | None]] = {}
    ref = None
    for backend in ("numpy", "torch", "jax"):
        for at in (None, 0):
            value, grad, v0 = _strelc(backend, x, y, at)
            ref = np.asarray(v0) if ref is None else ref
            np.testing.assert_allclose(np.asarray(v0), ref, rtol=1e-12, atol=1e-12)
            name = f"strelc {backend}, {'every t' if at is None else 't = 0 only'}"
            rows[name] = {"value": _ms(value, args.repeat),
                          "value+grad": None if grad is None else _ms(grad, args.repeat)}
    tc = _torcheck(x, y)
    if tc is not None:
        np.testing.assert_allclose(tc[2], ref, rtol=1e-12, atol=1e-12)  # the same robustness at t = 0
        rows["TorCheck (STL, every t, max_pool1d)"] = {"value": _ms(tc[0], args.repeat),
                                                     "value+grad": _ms(tc[1], args.repeat)}
    lines = ["| monitor | value ms | value+grad ms |", "|---|---|---|"]
    for name, r in rows.items():
        vg = "" if r["value+grad"] is None else f"{r['value+grad']:.3f}"
        lines.append(f"| {name} | {r['value']:.3f} | {vg} |")
    print("\n".join(lines) + ("" if tc is not None else "\n(TorCheck not importable: pass --torcheck PATH)"))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    out.write_text(json.dumps({"spec": SPEC, "T": T, "batch": BATCH, "repeat": args.repeat, "loadavg_1min": load,
                               "python": platform.python_version(), "rows": rows}, indent=1) + "\n")
    print(f"wrote {out} (load average {load})")


if __name__ == "__main__":
    main()
