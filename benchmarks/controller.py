"""Time of one control step of the paper's LSTM (4 x 64), one team and many, side by side.

    python benchmarks/controller.py [--repeat 5] [--steps 2000] [--teams 1000]

Rows: the NumPy stepper the closed loop uses (``strelc.learn.model.LSTMStepper``) in float32
and float64, torch's own ``nn.LSTM`` called one step at a time (what a torch user would
write), and the whole closed loop of one team on the case study (``strelc.learn.closed_loop``:
``simulate`` of the folded ``LSTMPolicy``, its registered fast form; with the distance inputs
``strelc train`` uses; a step is a trajectory's time over H = 13), and the plain ``simulate``
loop of the same policy (``fast=False``).  The weights are random (the time does not depend on
them).  Each cell is the median over ``--repeat`` passes of wall-clock and CPU microseconds per
step; one thread (BLAS and torch).  Prints a table and writes benchmarks/results/controller.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

N_INPUTS, N_OUTPUTS = 15, 4  # the case study: 7 agents x (x, y) + the clock in, 2 endDevices x (ux, uy) out


def timed(step: Callable[[], Any], steps: int, repeat: int) -> tuple[float, float]:
    """Median (wall, CPU) microseconds per call."""
    step()
    walls, cpus = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            step()
        walls.append((time.perf_counter() - t0) / steps * 1e6)
        cpus.append((time.process_time() - c0) / steps * 1e6)
    return statistics.median(walls), statistics.median(cpus)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--teams", type=int, default=1000)
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/controller.json"))
    args = ap.parse_args()

    import torch
    from threadpoolctl import threadpool_limits

    from strelc.learn.model import LSTMController, NumpyLSTM

    torch.set_num_threads(1)
    torch.manual_seed(0)
    model = LSTMController(N_INPUTS, N_OUTPUTS).eval()
    net = NumpyLSTM(model)
    rows: list[dict[str, Any]] = []
    with threadpool_limits(1):
        for teams in (1, args.teams):
            x = np.random.default_rng(0).normal(size=(teams, N_INPUTS))
            n = args.steps if teams == 1 else max(args.steps // 50, 5)
            for dtype in (np.float32, np.float64):
                stepper = net.stepper(teams, dtype=dtype)
                wall, cpu = timed(lambda s=stepper, x=x: s(x), n, args.repeat)
                rows.append({"form": f"numpy stepper {np.dtype(dtype).name}", "teams": teams, "wall_us": wall,
                             "cpu_us": cpu})
            z = torch.as_tensor(x[:, None], dtype=torch.float32)
            state: list[Any] = [None]

            def torch_step(z: torch.Tensor = z, state: list[Any] = state) -> None:
                with torch.no_grad():
                    _, state[0] = model(z, state[0])

            wall, cpu = timed(torch_step, n, args.repeat)
            rows.append({"form": "torch nn.LSTM, one step per call", "teams": teams, "wall_us": wall, "cpu_us": cpu})
        rows += closed_loop_rows(args.repeat)
    print("| form | teams | us per step (wall) | us per step (CPU) | CPU us per team step |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['form']} | {r['teams']} | {r['wall_us']:.1f} | {r['cpu_us']:.1f} | "
              f"{r['cpu_us'] / r['teams']:.3f} |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"rows": rows, "repeat": args.repeat}, indent=1) + "\n")
    print(f"wrote {out}")


def closed_loop_rows(repeat: int) -> list[dict[str, Any]]:
    """One team's closed loop on the case study, per step: the fast form and the plain loop."""
    import torch

    from strelc.agents import load_scenario
    from strelc.learn import closed_loop as cl
    from strelc.learn.controller import Controller
    from strelc.learn.features import Normalizer, control_scale
    from strelc.learn.model import LSTMController, NumpyLSTM

    s = load_scenario(ROOT / "examples/manet/scenario.toml")
    pos = np.repeat(cl.initial_states(s, range(50))[:, None], s.horizon + 1, axis=1)
    norm = Normalizer.fit(pos, control_scale(s), s.horizon, s.controlled)
    torch.manual_seed(0)
    model = LSTMController(norm.n_inputs, N_OUTPUTS).eval()
    fingerprint = s.fingerprint() if hasattr(s, "fingerprint") else {}
    ctl = Controller(NumpyLSTM(model), norm, fingerprint, {}, model)
    q0 = cl.initial_states(s, range(1_000_000, 1_000_100))
    forms: list[tuple[str, Callable[[np.ndarray], Any]]] = [
        ("closed loop, one team (closed_loop: simulate's fast form)", lambda q: cl.closed_loop(s, ctl, q))]
    if hasattr(cl, "simulate_controller"):  # (absent before simulate: the benchmark also runs on older trees)
        forms.append(("closed loop, one team (simulate, plain loop)",
                      lambda q: cl.simulate_controller(s, ctl, q, fast=False)))
    rows = []
    for form, run in forms:
        i = iter(range(10**9))
        wall, cpu = timed(lambda run=run, i=i: run(q0[next(i) % 100][None]), 200, repeat)
        rows.append({"form": form, "teams": 1, "wall_us": wall / s.horizon, "cpu_us": cpu / s.horizon})
    return rows


if __name__ == "__main__":
    main()
