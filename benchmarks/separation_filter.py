"""The separation filter (strelc.agents.separation) after the shipped controllers and the baseline.

    OMP_NUM_THREADS=1 python benchmarks/separation_filter.py            # both layouts, 275 + 2000 starts
    OMP_NUM_THREADS=1 python benchmarks/separation_filter.py --only hard-rnn.pt --sets held-out

For each shipped model (examples/manet/*.pt on its layout) and for the hand-made baseline
(straight lines to the goal disc, arriving at step 12: ``table1.baseline``'s controls, run as
an open-loop plan), with and without the filter (separation 0.15, the spec's ``safe``, slack
0.001, 3 sweeps): strict success (exact robustness > 0, as ``strelc evaluate`` rates it) on the
275 held-out starts of ``strelc evaluate -n 275`` (seeds 1000000..) and on 2000 further ones
(seeds 3000000..), the same among the starts that are not certainly infeasible
(``table1.certainly_infeasible``), the failures that brush an agent (nearest <= 0.15 at some
step), and the share of team steps the filter changed.  Then the cost: CPU ms per step of one
team at a time (best of 3 passes over 100 starts) and per team step with 1000 teams at once,
with and without.  Prints a table and writes benchmarks/results/separation_filter.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from table1 import certainly_infeasible

from strelc.agents import heading_controls, load_scenario
from strelc.agents.separation import Filtered, SeparationFilter
from strelc.agents.simulate import OpenLoop, simulate
from strelc.learn.closed_loop import (
    check_fits,
    controller_policy,
    initial_states,
    rates,
    score,
    simulate_controller,
    time_batched,
    time_single,
)
from strelc.learn.controller import load_controller
from strelc.seeds import HELD_OUT, HELD_OUT_2

ROOT = Path(__file__).resolve().parents[1]
MODELS = {"hard-rnn.pt": "hard.toml", "rnn.pt": "scenario.toml"}
SETS = {"held-out": (HELD_OUT.first, 275), "further": (HELD_OUT_2.first, 2000)}
FILTER = SeparationFilter(0.15)


def brushes(positions: np.ndarray, controlled: tuple[int, ...], safe: float = 0.15) -> np.ndarray:
    """Per team: does a controlled agent come within ``safe`` of another agent at some step?"""
    d = np.linalg.norm(positions[:, :, :, None] - positions[:, :, None], axis=-1)
    n = positions.shape[2]
    d[:, :, np.arange(n), np.arange(n)] = np.inf
    return np.asarray(d[:, :, list(controlled)].min(axis=(1, 2, 3)) <= safe)


def baseline_plans(s: Any, q0: np.ndarray) -> np.ndarray:
    """``table1.baseline``'s controls from each start: straight to 0.2 from the origin, at step 12."""
    c = q0[:, list(s.controlled)]
    targets = 0.2 * c / np.linalg.norm(c, axis=-1, keepdims=True)
    return np.stack([heading_controls(s, t, 12, initial=q) for t, q in zip(targets, q0, strict=True)])


def row(s: Any, positions: np.ndarray, feasible: np.ndarray, changed: float | None) -> dict[str, Any]:
    sc = score(s, positions)
    ok = sc["exact_robustness"] > 0
    hit = brushes(positions, s.controlled)
    return {**rates(sc["robustness"], sc["exact_robustness"], sc["satisfied"]),
            "successes": int(ok.sum()), "success_rate_feasible": float(np.mean(ok[feasible])),
            "failures": int((~ok).sum()), "failures_brushing": int((~ok & hit).sum()), "brushing": int(hit.sum()),
            "changed_team_steps": changed}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", choices=tuple(MODELS), default=None)
    ap.add_argument("--sets", nargs="+", choices=tuple(SETS), default=list(SETS))
    ap.add_argument("--no-timing", action="store_true")
    args = ap.parse_args()
    out: dict[str, Any] = {"filter": FILTER.to_dict(), "load": os.getloadavg()[0], "rows": {}}
    print(f"{'controller':24} {'starts':>16} {'filter':>7} {'strict':>8} {'feasible':>9} {'strict, feas.':>14} "
          f"{'fail':>5} {'brush':>6} {'changed':>8}")
    for model, layout in MODELS.items():
        if args.only and model != args.only:
            continue
        s = load_scenario(ROOT / "examples" / "manet" / layout)
        ctl = load_controller(ROOT / "examples" / "manet" / model)
        check_fits(s, ctl, model)
        for name in args.sets:
            first, n = SETS[name]
            q0 = initial_states(s, range(first, first + n))
            feasible = np.array([not certainly_infeasible(s, q) for q in q0])
            plans = baseline_plans(s, q0)
            for who in (model, f"baseline ({layout})"):
                for on in (False, True):
                    if who == model:
                        policy = controller_policy(s, ctl, FILTER if on else None)
                        positions = simulate_controller(s, ctl, q0, policy=policy).positions
                    else:
                        policy = Filtered(s, OpenLoop(plans), FILTER) if on else OpenLoop(plans)
                        positions = simulate(s, policy, q0).positions
                    changed = policy.projection.changed / (n * s.horizon) if on else None
                    r = row(s, positions, feasible, changed) | {"seeds": [first, first + n - 1],
                                                                "feasible": int(feasible.sum())}
                    out["rows"][f"{who}|{name}|{'filtered' if on else 'bare'}"] = r
                    print(f"{who:24} {f'{n} from {first}':>16} {'on' if on else 'off':>7} {r['success_rate']:8.2%} "
                          f"{r['feasible']:9d} {r['success_rate_feasible']:14.2%} {r['failures']:5d} "
                          f"{r['failures_brushing']:6d} {'' if changed is None else f'{changed:.2%}':>8}")
        if not args.no_timing:
            q0 = initial_states(s, range(HELD_OUT.first, HELD_OUT.first + 1000))
            t: dict[str, Any] = {}
            for on in (False, True):
                f = FILTER if on else None
                wall, cpu = time_single(s, ctl, q0[:100], shield=f)
                bwall, bcpu = time_batched(s, ctl, q0, shield=f)
                H = s.horizon
                t["filtered" if on else "bare"] = {
                    "ms_per_step": 1e3 * wall / H, "cpu_ms_per_step": 1e3 * cpu / H,
                    "batched_ms_per_team_step": 1e3 * bwall / H / 1000,
                    "batched_cpu_ms_per_team_step": 1e3 * bcpu / H / 1000}
            out["rows"][f"{model}|timing"] = t
            b, f_ = t["bare"], t["filtered"]
            print(f"{model}: one team, CPU ms per step {b['cpu_ms_per_step']:.4f} bare, {f_['cpu_ms_per_step']:.4f} "
                  f"filtered; 1000 teams, CPU ms per team step {b['batched_cpu_ms_per_team_step']:.5f} bare, "
                  f"{f_['batched_cpu_ms_per_team_step']:.5f} filtered")
    out["load_after"] = os.getloadavg()[0]
    path = Path(__file__).parent / "results" / "separation_filter.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path} (load average {out['load']:.2f} before, {out['load_after']:.2f} after)")


if __name__ == "__main__":
    main()
