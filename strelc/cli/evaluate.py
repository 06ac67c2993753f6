"""``strelc evaluate MODEL.pt SCENARIO.toml -n 275 --out DIR``: the learned controller in closed loop;
``strelc evaluate SCENARIO.toml --controller mpc``: the receding-horizon controller instead."""

from __future__ import annotations

import argparse
import json

HELP = ("run a controller (a trained RNN, or receding-horizon re-planning) in closed loop from new initial states: "
        "success, robustness, timing (and PSO+SQP)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("paths", nargs="+", metavar="[MODEL.pt] SCENARIO",
                   help="a model made by strelc train and the scenario .toml file it was trained for "
                        "(with --controller mpc: the scenario alone)")
    p.add_argument("--controller", choices=("rnn", "mpc"), default="rnn",
                   help="rnn: the model (default); mpc: re-solve the synthesis problem at every step "
                        "from the state reached")
    p.add_argument("--noise", type=float, default=0.0, metavar="SIGMA",
                   help="add N(0, SIGMA^2) to each controlled position at every step, the same draw for every "
                        "controller from a start (default 0)")
    p.add_argument("--filter-separation", type=float, default=None, metavar="D",
                   help="pass the controller's controls (the RNN's, or with --controller mpc each applied step's) "
                        "through the separation filter: the least change that keeps every controlled agent D "
                        "(+ slack) from every other agent at the next step (single integrator; beyond the paper; "
                        "the summary's filter key records it)")
    p.add_argument("--no-filter", action="store_true",
                   help="a model trained behind the separation filter ([filter] of its recipe) runs behind it; "
                        "this scores its bare network instead")
    p.add_argument("--filter-slack", type=float, default=1e-3, metavar="S",
                   help="with --filter-separation: the margin kept beyond D (default 0.001)")
    p.add_argument("--filter-sweeps", type=int, default=3, metavar="K",
                   help="with --filter-separation: projection sweeps per step (default 3)")
    p.add_argument("-n", type=int, default=275, metavar="N", help="initial states (default 275, the paper's)")
    from strelc.seeds import HELD_OUT

    p.add_argument("--seed", type=int, default=HELD_OUT.first, metavar="S",
                   help="initial states of seeds S..S+N-1 (default 1000000, far from the dataset's 0..)")
    p.add_argument("--compare", action="store_true",
                   help="also solve PSO+SQP from the same initial states (with --noise: its plan run blind)")
    p.add_argument("--workers", type=int, default=None, metavar="K",
                   help="processes for --compare and for mpc runs (default: all cores)")
    p.add_argument("--batch-teams", type=int, default=1000, metavar="B",
                   help="time the batched mode on B teams at once (default 1000; 0: skip)")
    p.add_argument("--plot", type=int, default=3, metavar="K", help="teams in trajectories.png (default 3; 0: none)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", metavar="DIR", required=True, help="summary.json, rollouts.npz, trajectories.png")


def run(args: argparse.Namespace) -> int:
    from strelc.diagnostics import StrelError

    if args.n < 1 or args.seed < 0 or args.batch_teams < 0 or args.plot < 0 or not args.noise >= 0:
        raise StrelError("strelc evaluate: -n must be >= 1; --seed, --batch-teams, --plot and --noise >= 0")
    want = 1 if args.controller == "mpc" else 2
    if len(args.paths) != want:
        usage = "SCENARIO.toml --controller mpc" if want == 1 else "MODEL.pt SCENARIO.toml"
        raise StrelError(f"strelc evaluate: expected {usage}, got {len(args.paths)} path(s): {' '.join(args.paths)}")
    from strelc.learn.evaluate import evaluate, evaluate_mpc
    from strelc.learn.executors import LocalExecutor

    shield = None
    if args.no_filter and (args.filter_separation is not None or args.controller == "mpc"):
        raise StrelError("strelc evaluate: --no-filter scores a filtered model's bare network; not with "
                         + ("--filter-separation" if args.controller == "rnn" else "--controller mpc"))
    if args.filter_separation is not None:
        from strelc.agents.separation import SeparationFilter

        shield = SeparationFilter(args.filter_separation, args.filter_slack, args.filter_sweeps)

    if args.controller == "mpc":
        s = evaluate_mpc(args.paths[0], args.out, n=args.n, first_seed=args.seed, noise=args.noise,
                         compare=args.compare, executor=LocalExecutor(args.workers), plot=args.plot,
                         progress=not args.quiet, shield=shield)
        keys: tuple[str, ...] = ("success_rate", "success_rate_smooth", "mean_robustness", "ms_per_replan",
                                 "ms_per_trajectory")
        f = s["filter"]
        name = "receding horizon" if f is None else (f"receding horizon + separation filter {f['separation']:g} "
                                                    f"(changed {f['changed_team_steps']:.2%} of team steps)")
        print(f"{name} ({s['n']} teams, noise {args.noise}): " +
              json.dumps({k: round(s[k], 5) for k in keys}))
        if "compare" in s:
            c = s["compare"]
            print("PSO+SQP plan, open loop: " + json.dumps({k: round(c[k], 5) for k in keys[:3]}))
        print(f"wrote {args.out}/summary.json")
        return 0
    s = evaluate(args.paths[0], args.paths[1], args.out, n=args.n, first_seed=args.seed, compare=args.compare,
                 batch_teams=args.batch_teams, executor=LocalExecutor(args.workers) if args.compare else None,
                 plot=args.plot, progress=not args.quiet, noise=args.noise, shield=shield,
                 bare=args.no_filter)
    keys = ("success_rate", "success_rate_smooth", "mean_robustness", "ms_per_step", "ms_per_trajectory",
            "cpu_ms_per_step")
    f = s["filter"]
    sel = s["selection"]
    rnn = "RNN" if sel is None else f"RNN selection of {sel['networks']} networks (chosen {sel['chosen']})"
    name = rnn if f is None else (f"{rnn} + separation filter {f['separation']:g}"
                                  f"{' (trained behind it)' if f['trained'] else ''} (changed "
                                  f"{f['changed_team_steps']:.2%} of team steps)")
    print(f"{name} ({s['n']} teams): " + json.dumps({k: round(s[k], 5) for k in keys}))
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
