"""Receding-horizon control against the open-loop PSO+SQP plan under a disturbance, on both layouts.

    python benchmarks/mpc.py [--n 30] [--noise 0,0.03,0.06,0.1]

For seed i the start is ``scenario.sample_initial(1, seed=i)``; the disturbance is Gaussian,
added to each controlled agent's position at every step (the same draw for both controllers).
Success is strict (the boolean semantics holds on the realised trajectory).  Prints a table and
writes benchmarks/results/mpc.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from strelc.agents import load_scenario  # noqa: E402
from strelc.synth.mpc import RecedingHorizon  # noqa: E402

LAYOUTS = {"shipped": ROOT / "examples/manet/scenario.toml", "hard": ROOT / "examples/manet/hard.toml"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--noise", default="0,0.03,0.06,0.1")
    ap.add_argument("--layouts", default="shipped,hard")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/mpc.json"))
    args = ap.parse_args()
    levels = [float(x) for x in args.noise.split(",")]
    results: dict[str, Any] = {}
    lines = ["| layout | noise sigma | open-loop PSO+SQP success % | receding horizon success % | "
             "ms per re-plan (median) | s for the step-0 solve (mean) |", "|---|---|---|---|---|---|"]
    for name in args.layouts.split(","):
        s = load_scenario(LAYOUTS[name])
        mpc = RecedingHorizon()
        for sigma in levels:
            runs = [mpc.run(s, seed=i, noise=sigma) for i in tqdm(range(args.n), desc=f"{name} {sigma}",
                                                                  file=sys.stderr)]
            row = {"open_loop": 100 * float(np.mean([bool(r.open_loop_satisfied) for r in runs])),
                   "mpc": 100 * float(np.mean([r.satisfied for r in runs])),
                   "ms_per_replan": 1e3 * statistics.median(t for r in runs for t in r.step_seconds),
                   "first_seconds": statistics.mean(r.first_seconds for r in runs)}
            results.setdefault(name, {})[str(sigma)] = row
            lines.append(f"| {name} | {sigma:g} | {row['open_loop']:.0f} | {row['mpc']:.0f} | "
                         f"{row['ms_per_replan']:.1f} | {row['first_seconds']:.2f} |")
    print("\n".join(lines))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"n": args.n, "results": results}, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
