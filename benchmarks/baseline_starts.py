"""The hand-made baseline on the learned controller's evaluation starts.

    python benchmarks/baseline_starts.py examples/manet/hard.toml             # the 275 held-out starts
    python benchmarks/baseline_starts.py examples/manet/hard.toml -n 2000 --seed 3000000

Straight lines to the goal disc, arriving at step 12 (``table1.baseline``), from the starts that
``strelc evaluate`` uses (seeds S..S+N-1, ``strelc.learn.closed_loop.initial_states``): the row a
results table of the learned controller carries beside it, rated as ``strelc evaluate`` rates
its runs (``strelc.learn.closed_loop.rates``).  Prints the rates and writes
benchmarks/results/baseline_starts-SCENARIO-SEED-N.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from table1 import baseline

from strelc.agents import load_scenario
from strelc.learn.closed_loop import initial_states, rates


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("-n", type=int, default=275)
    ap.add_argument("--seed", type=int, default=1_000_000)
    args = ap.parse_args()
    s = load_scenario(args.scenario)
    rows = [baseline(s, q0) for q0 in initial_states(s, range(args.seed, args.seed + args.n))]
    values = {k: np.array([r[k] for r in rows]) for k in ("robustness", "exact_robustness", "satisfied")}
    out = {"scenario": args.scenario, "n": args.n, "seeds": [args.seed, args.seed + args.n - 1],
           **rates(values["robustness"], values["exact_robustness"], values["satisfied"])}
    print(json.dumps(out, indent=1))
    path = Path(__file__).parent / "results" / f"baseline_starts-{Path(args.scenario).stem}-{args.seed}-{args.n}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
