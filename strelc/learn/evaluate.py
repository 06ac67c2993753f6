"""``strelc evaluate``'s work: closed-loop success, robustness and timing, optionally against PSO+SQP."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from strelc.learn.closed_loop import check_fits, closed_loop, initial_states, rates, score, time_batched, time_single
from strelc.traces import atomic_write

EVAL_FIRST_SEED = 1_000_000  # far from the dataset's seeds 0..n-1: held-out initial states


def evaluate(model: str | os.PathLike[str], scenario_path: str | os.PathLike[str], out: str | os.PathLike[str],
             n: int = 275, first_seed: int = EVAL_FIRST_SEED, compare: bool = False, batch_teams: int = 1000,
             executor: Any = None, plot: int = 3, progress: bool = True) -> dict[str, Any]:
    """Write ``out``/summary.json, rollouts.npz and trajectories.png; return the summary."""
    from strelc.agents.scenario import load_scenario
    from strelc.learn.controller import load_controller

    scenario = load_scenario(Path(scenario_path))
    ctl = load_controller(model)
    check_fits(scenario, ctl, str(model))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = np.arange(first_seed, first_seed + n)
    q0 = initial_states(scenario, seeds)
    positions, controls = closed_loop(scenario, ctl, q0)
    sc = score(scenario, positions)
    H = scenario.horizon
    per_traj, per_traj_cpu = time_single(scenario, ctl, q0[: min(n, 100)])
    big = initial_states(scenario, np.arange(first_seed, first_seed + batch_teams)) if batch_teams else None
    batch_s, batch_cpu = time_batched(scenario, ctl, big) if big is not None else (None, None)
    trained = ctl.info.get("dataset", {}).get("seeds", [0, -1])
    summary: dict[str, Any] = {
        "model": str(model), "scenario": str(scenario_path), "n": n, "seeds": [int(seeds[0]), int(seeds[-1])],
        "held_out": bool(seeds[0] > trained[1] or seeds[-1] < trained[0]),
        **rates(sc["robustness"], sc["exact_robustness"], sc["satisfied"]),
        "ms_per_step": 1e3 * per_traj / H, "ms_per_trajectory": 1e3 * per_traj,
        "cpu_ms_per_step": 1e3 * per_traj_cpu / H, "cpu_ms_per_trajectory": 1e3 * per_traj_cpu,
        "batched": None if batch_s is None or batch_cpu is None else {
            "teams": batch_teams, "ms_per_step": 1e3 * batch_s / H, "ms_per_team_step": 1e3 * batch_s / H / batch_teams,
            "ms_per_trajectory_all": 1e3 * batch_s, "cpu_ms_per_team_step": 1e3 * batch_cpu / H / batch_teams}}
    arrays: dict[str, Any] = {"seed": seeds, "initial": q0, "positions": positions, "controls": controls,
                                     **sc}
    opt_positions = None
    if compare:
        summary["compare"], opt = _compare(scenario_path, out / "pso+sqp", seeds, executor, progress)
        opt_positions = opt.pop("positions")
        arrays |= {f"pso_sqp_{k}": v for k, v in opt.items()} | {"pso_sqp_positions": opt_positions}
        won = np.nan_to_num(opt["exact_robustness"], nan=-1.0) > 0  # the states PSO+SQP solves
        summary["compare"]["states_solved"] = int(won.sum())
        summary["compare"]["rnn_on_solved_states"] = rates(sc["robustness"][won], sc["exact_robustness"][won],
                                                           sc["satisfied"][won]) if won.any() else None
    atomic_write(out / "rollouts.npz", lambda f: np.savez(f, **arrays))
    if plot:
        from strelc.learn.plot import plot_trajectories

        pick = list(range(min(plot, n)))
        titles = [_title(int(seeds[i]), sc["exact_robustness"][i],
                         None if opt_positions is None else arrays["pso_sqp_exact_robustness"][i]) for i in pick]
        plot_trajectories(scenario, positions[pick], None if opt_positions is None else opt_positions[pick], titles,
                          out / "trajectories.png")
    text = json.dumps(summary, indent=1)
    atomic_write(out / "summary.json", lambda f: f.write(text + "\n"), mode="w")
    return summary


def _title(seed: int, rnn: float, opt: float | None) -> str:
    t = f"seed {seed}: RNN rho {rnn:+.3f}"
    return t if opt is None or np.isnan(opt) else f"{t}, PSO+SQP {opt:+.3f}"


def _compare(scenario_path: Any, folder: Path, seeds: np.ndarray, executor: Any,
             progress: bool) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """PSO+SQP from the same initial states (a resumable dataset in ``folder``)."""
    from strelc.learn.generate import generate
    from strelc.learn.jobs import JobSpec
    from strelc.learn.store import load_dataset

    spec = JobSpec.from_file(scenario_path, method="pso+sqp")
    generate(spec, folder, seeds.tolist(), executor, progress=progress)
    recs = load_dataset(folder).records(seeds.tolist())
    ok = [r for r in recs if r["status"] == "ok"]
    shape = np.shape(ok[0]["positions"]) if ok else (0,)
    nan = np.full(shape, np.nan)
    arrays = {"robustness": np.array([r["robustness"] for r in recs]),
              "exact_robustness": np.array([r["exact_robustness"] for r in recs]),
              "satisfied": np.array([r["satisfied"] for r in recs]),
              "positions": np.stack([r.get("positions", nan) for r in recs])}
    good = ~np.isnan(arrays["robustness"])
    summary = {"method": "pso+sqp", "failed": int((~good).sum()),
               **(rates(arrays["robustness"][good], arrays["exact_robustness"][good], arrays["satisfied"][good])
                  if good.any() else {}),
               "ms_per_trajectory": 1e3 * float(np.mean([r["seconds"] for r in ok])) if ok else None,
               "compile_seconds": float(np.mean([r["compile_seconds"] for r in ok])) if ok else None}
    return summary, arrays
