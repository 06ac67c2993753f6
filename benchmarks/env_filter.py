"""The straight-line baseline through strelc.env, bare and behind the separation filter.

    python benchmarks/env_filter.py [examples/manet/hard.toml] [--n 275] [--separation 0.15]

The baseline is ``table1.baseline``'s plan (straight to 0.2 from the origin, arriving at step
12), fed step by step to ``strelc.env.make_vector`` from ``strelc evaluate``'s held-out starts
(seeds 1000000..), bare and with ``shield=SeparationFilter(D)``; the same plans run as
``Filtered(OpenLoop(plan))`` in the closed loop (benchmarks/separation_filter.py's rows) must
give the same trajectories.  Prints strict success and the CPU microseconds per team step of
the env (best of 3, one thread); writes benchmarks/results/env_filter-SCENARIO.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).parent))
from separation_filter import baseline_plans

import strelc.env
from strelc.agents import load_scenario
from strelc.agents.separation import Filtered, SeparationFilter
from strelc.agents.simulate import OpenLoop, simulate
from strelc.learn.closed_loop import initial_states, score
from strelc.seeds import HELD_OUT


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario", nargs="?", default="examples/manet/hard.toml")
    p.add_argument("--n", type=int, default=275)
    p.add_argument("--separation", type=float, default=0.15)
    args = p.parse_args()
    threadpool_limits(1)
    s = load_scenario(Path(args.scenario))
    seeds = np.arange(HELD_OUT.first, HELD_OUT.first + args.n)
    q0 = initial_states(s, seeds)
    plan = baseline_plans(s, q0)
    shield = SeparationFilter(args.separation)
    rows = []
    for name, f in (("bare", None), (f"separation filter {args.separation:g}", shield)):
        env = strelc.env.make_vector(s, args.n, shield=f)
        cpu = np.inf
        for _ in range(3):
            env.reset(seed=int(seeds[0]))
            c0 = time.process_time()
            for k in range(s.horizon):
                *_, infos = env.step(plan[:, k])
            cpu = min(cpu, time.process_time() - c0)
        loop = simulate(s, OpenLoop(plan.copy()) if f is None else Filtered(s, OpenLoop(plan.copy()), f), q0)
        same = bool(np.array_equal(infos["exact_robustness"], score(s, np.asarray(loop.positions))["exact_robustness"]))
        wins = int(np.sum(infos["exact_robustness"] > 0))
        rows.append({"env": name, "teams": args.n, "successes": wins, "success_rate": wins / args.n,
                     "same_as_closed_loop": same, "cpu_us_per_team_step": 1e6 * cpu / (args.n * s.horizon)})
        print(f"{name:24} {wins} of {args.n} ({wins / args.n:.2%}) strict; as the closed loop: {same}; "
              f"{rows[-1]['cpu_us_per_team_step']:.0f} us CPU per team step")
    path = Path(__file__).parent / "results" / f"env_filter-{Path(args.scenario).stem}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"scenario": args.scenario, "seeds": [int(seeds[0]), int(seeds[-1])], "rows": rows},
                               indent=1) + "\n")


if __name__ == "__main__":
    main()
