"""``strelc evaluate MODEL.pt SCENARIO.toml -n 275 --out DIR``: the learned controller in closed loop."""

from __future__ import annotations

import argparse
import json

HELP = "run a trained controller in closed loop from new initial states: success, robustness, timing (and PSO+SQP)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", metavar="MODEL.pt", help="a model made by strelc train")
    p.add_argument("scenario", metavar="SCENARIO", help="the scenario .toml file it was trained for")
    p.add_argument("-n", type=int, default=275, metavar="N", help="initial states (default 275, the paper's)")
    p.add_argument("--seed", type=int, default=1_000_000, metavar="S",
                   help="initial states of seeds S..S+N-1 (default 1000000, far from the dataset's 0..)")
    p.add_argument("--compare", action="store_true", help="also solve PSO+SQP from the same initial states")
    p.add_argument("--workers", type=int, default=None, metavar="K",
                   help="processes for --compare (default: all cores)")
    p.add_argument("--batch-teams", type=int, default=1000, metavar="B",
                   help="time the batched mode on B teams at once (default 1000; 0: skip)")
    p.add_argument("--plot", type=int, default=3, metavar="K", help="teams in trajectories.png (default 3; 0: none)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", metavar="DIR", required=True, help="summary.json, rollouts.npz, trajectories.png")


def run(args: argparse.Namespace) -> int:
    from strelc.diagnostics import StrelError

    if args.n < 1 or args.seed < 0 or args.batch_teams < 0 or args.plot < 0:
        raise StrelError("strelc evaluate: -n must be >= 1; --seed, --batch-teams and --plot >= 0")
    from strelc.learn.evaluate import evaluate
    from strelc.learn.executors import LocalExecutor

    s = evaluate(args.model, args.scenario, args.out, n=args.n, first_seed=args.seed, compare=args.compare,
                 batch_teams=args.batch_teams, executor=LocalExecutor(args.workers) if args.compare else None,
                 plot=args.plot, progress=not args.quiet)
    keys = ("success_rate", "success_rate_smooth", "mean_robustness", "ms_per_step", "ms_per_trajectory",
            "cpu_ms_per_step")
    print(f"RNN ({s['n']} teams): " + json.dumps({k: round(s[k], 5) for k in keys}))
    if s.get("batched"):
        b = s["batched"]
        print(f"batched, {b['teams']} teams at once: {b['ms_per_step']:.3f} ms per step ({b['ms_per_team_step']:.5f} "
              "ms per team step)")
    if "compare" in s:
        c = s["compare"]
        print("PSO+SQP (same states): " + json.dumps({k: round(c[k], 5) for k in (*keys[:3], "ms_per_trajectory")
                                                      if isinstance(c.get(k), float)}))
    print(f"wrote {args.out}/summary.json")
    return 0
