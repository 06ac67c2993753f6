"""Speed of strelc.env: one team's Gymnasium env against the vector env of many teams.

    python benchmarks/env.py [examples/manet/hard.toml]

Runs whole episodes (H steps, the last one scoring the trajectory) with zero actions, best of 3
passes, one thread, and prints the wall and CPU microseconds per team step for each reward mode;
writes benchmarks/results/env-SCENARIO.json.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

import strelc.env


def per_team_step(env: object, teams: int, episodes: int) -> tuple[float, float]:
    """Microseconds (wall, CPU) per team step over ``episodes`` episodes, best of 3 passes."""
    H = env.teams.H  # type: ignore[attr-defined]
    action = np.zeros((teams, env.teams.nc, 2)) if teams > 1 else np.zeros((env.teams.nc, 2))  # type: ignore[attr-defined]
    wall = cpu = np.inf
    for _ in range(3):
        env.reset(seed=0)  # type: ignore[attr-defined]
        t0, c0 = time.perf_counter(), time.process_time()
        for _e in range(episodes):
            for _k in range(H):
                env.step(action)  # type: ignore[attr-defined]
            if teams == 1:
                env.reset()  # type: ignore[attr-defined]
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    steps = episodes * H * teams
    return 1e6 * wall / steps, 1e6 * cpu / steps


def main() -> None:
    scenario = sys.argv[1] if len(sys.argv) > 1 else "examples/manet/hard.toml"
    threadpool_limits(1)
    rows = []
    print(f"{'form':10} {'teams':>6} {'reward':>7} {'us/team step (wall)':>20} {'(CPU)':>8}")
    for reward in strelc.env.REWARDS:
        for teams, episodes in ((1, 20), (64, 4), (1024, 1)):
            env = strelc.env.make(scenario, reward) if teams == 1 else strelc.env.make_vector(scenario, teams, reward)
            per_team_step(env, teams, 1)  # compile the monitors first
            wall, cpu = per_team_step(env, teams, episodes)
            form = "env" if teams == 1 else "vector"
            rows.append({"form": form, "teams": teams, "reward": reward, "us_per_team_step": wall,
                         "cpu_us_per_team_step": cpu})
            print(f"{form:10} {teams:6d} {reward:>7} {wall:20.1f} {cpu:8.1f}")
    path = Path(__file__).parent / "results" / f"env-{Path(scenario).stem}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"scenario": scenario, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
