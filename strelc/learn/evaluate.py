"""``strelc evaluate``'s work: closed-loop success, robustness and timing, optionally against PSO+SQP."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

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
from strelc.seeds import HELD_OUT
from strelc.traces import atomic_write

EVAL_FIRST_SEED = HELD_OUT.first  # held-out initial states, never learnt from (strelc.seeds)


def evaluate(model: str | os.PathLike[str], scenario_path: str | os.PathLike[str], out: str | os.PathLike[str],
             n: int = 275, first_seed: int = EVAL_FIRST_SEED, compare: bool = False, batch_teams: int = 1000,
             executor: Any = None, plot: int = 3, progress: bool = True, noise: float = 0.0,
             shield: Any = None, bare: bool = False) -> dict[str, Any]:
    """Write ``out``/summary.json, rollouts.npz and trajectories.png; return the summary.

    ``noise`` > 0: every start meets its disturbance (``strelc.synth.mpc.disturbance``), the RNN in
    closed loop and, with ``compare``, the PSO+SQP plan run blind (open loop).  ``shield``: a
    :class:`strelc.agents.separation.SeparationFilter` after the network (the summary's ``filter``
    says so; timings include it); PSO+SQP is never filtered.  A model trained behind a filter runs behind
    it (the summary's ``filter.trained`` is true), unless ``bare``: its network alone; ``shield`` is for a
    model without one (a one-line error otherwise)."""
    from strelc.agents.scenario import load_scenario
    from strelc.learn.controller import load_controller

    scenario = load_scenario(Path(scenario_path))
    ctl = load_controller(model)
    check_fits(scenario, ctl, str(model))
    if shield is not None and ctl.shield is not None and not bare:
        from strelc.diagnostics import StrelError

        raise StrelError(f"{model} was trained behind the separation filter {ctl.shield.separation:g} and runs "
                         "behind it; --filter-separation is for a model without one (--no-filter: its bare network)")
    trained = ctl.shield is not None and shield is None and not bare
    ctl = ctl.bare() if bare else ctl
    shield = shield if shield is not None else ctl.shield
    policy = controller_policy(scenario, ctl, shield)  # a filter for other dynamics fails here, before any work
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = np.arange(first_seed, first_seed + n)
    q0 = initial_states(scenario, seeds)
    pushes = _disturbances(scenario, seeds, noise)
    run = simulate_controller(scenario, ctl, q0, pushes, policy=policy)
    positions, controls = run.positions, run.controls
    sc = score(scenario, positions)
    H = scenario.horizon
    per_traj, per_traj_cpu = time_single(scenario, ctl, q0[: min(n, 100)], shield=shield)
    big = initial_states(scenario, np.arange(first_seed, first_seed + batch_teams)) if batch_teams else None
    batch_s, batch_cpu = time_batched(scenario, ctl, big, shield=shield) if big is not None else (None, None)
    learnt = ctl.info.get("dataset", {}).get("seeds", [0, -1])
    summary: dict[str, Any] = {
        "controller": "rnn", "selection": _selection(policy, len(ctl.alternatives) + 1),
        "filter": None if shield is None else {
            **shield.to_dict(), "changed_team_steps": policy.projection.changed / (n * H), "trained": trained},
        "model": str(model), "scenario": str(scenario_path), "n": n, "noise": noise,
        "seeds": [int(seeds[0]), int(seeds[-1])],
        "held_out": bool(seeds[0] > learnt[1] or seeds[-1] < learnt[0]),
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
        summary["compare"], opt = _compare(scenario, scenario_path, out / "pso+sqp", seeds, executor, progress, pushes)
        opt_positions = opt.pop("positions")
        arrays |= {f"pso_sqp_{k}": v for k, v in opt.items()} | {"pso_sqp_positions": opt_positions}
        if opt_positions.ndim != positions.ndim:  # every PSO+SQP run failed: nothing of it to draw
            opt_positions = None
        won = np.nan_to_num(opt["exact_robustness"], nan=-1.0) > 0  # the states PSO+SQP solves
        summary["compare"]["states_solved"] = int(won.sum())
        summary["compare"]["rnn_on_solved_states"] = rates(sc["robustness"][won], sc["exact_robustness"][won],
                                                           sc["satisfied"][won]) if won.any() else None
    atomic_write(out / "rollouts.npz", lambda f: np.savez(f, **arrays))
    if plot:
        from strelc.learn.plot import plot_trajectories

        pick = list(range(min(plot, n)))
        rnn = "RNN" if shield is None else "RNN + filter"
        titles = [_title(int(seeds[i]), sc["exact_robustness"][i],
                         None if opt_positions is None else arrays["pso_sqp_exact_robustness"][i], rnn) for i in pick]
        plot_trajectories(scenario, positions[pick], None if opt_positions is None else opt_positions[pick], titles,
                          out / "trajectories.png",
                          names=("learned (RNN)" if shield is None else
                                 f"learned (RNN), separation filter {shield.separation:g}", "PSO+SQP"))
    text = json.dumps(summary, indent=1)
    atomic_write(out / "summary.json", lambda f: f.write(text + "\n"), mode="w")
    return summary


def _selection(policy: Any, k: int) -> dict[str, Any] | None:
    """How often each network of a selection (strelc.learn.selection) ran; None for one network."""
    if k == 1:
        return None
    sel = getattr(policy, "policy", policy)  # behind the filter, or not
    return {"networks": k, "chosen": np.bincount(sel.chosen, minlength=k).tolist()}


def _title(seed: int, rnn: float, opt: float | None, name: str = "RNN") -> str:
    t = f"seed {seed}: {name} rho {rnn:+.3f}"
    return t if opt is None or np.isnan(opt) else f"{t}, PSO+SQP {opt:+.3f}"


def _disturbances(scenario: Any, seeds: np.ndarray, noise: float) -> np.ndarray | None:
    if noise == 0:
        return None
    from strelc.synth.mpc import disturbance

    return np.stack([disturbance(int(s), noise, scenario.horizon, scenario.n_controlled) for s in seeds])


def _compare(scenario: Any, scenario_path: Any, folder: Path, seeds: np.ndarray, executor: Any,
             progress: bool, pushes: np.ndarray | None = None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """PSO+SQP from the same initial states (a resumable dataset in ``folder``); with ``pushes``,
    each plan is then run blind under its start's disturbance and scored on what happened."""
    from strelc.learn.generate import generate
    from strelc.learn.jobs import JobSpec
    from strelc.learn.store import load_dataset

    spec = JobSpec.from_file(scenario_path, method="pso+sqp")
    generate(spec, folder, seeds.tolist(), executor, progress=progress, desc="pso+sqp")
    recs = load_dataset(folder).records(seeds.tolist())
    ok = [r for r in recs if r["status"] == "ok"]
    shape = np.shape(ok[0]["positions"]) if ok else (0,)
    nan = np.full(shape, np.nan)
    arrays = {"robustness": np.array([r["robustness"] for r in recs]),
              "exact_robustness": np.array([r["exact_robustness"] for r in recs]),
              "satisfied": np.array([r["satisfied"] for r in recs]),
              "positions": np.stack([r.get("positions", nan) for r in recs])}
    if pushes is not None and ok:
        from strelc.synth.mpc import apply_open_loop

        rows = [i for i, r in enumerate(recs) if r["status"] == "ok"]
        blind = np.stack([apply_open_loop(scenario, recs[i]["initial"], recs[i]["controls"], pushes[i]) for i in rows])
        sc = score(scenario, blind)
        for key in ("robustness", "exact_robustness", "satisfied"):
            arrays[key] = arrays[key].astype(np.float64 if key != "satisfied" else bool)
            arrays[key][rows] = sc[key]
        arrays["positions"][rows] = blind
    good = ~np.isnan(arrays["robustness"])
    summary = {"method": "pso+sqp", "loop": "open" if pushes is not None else "plan", "failed": int((~good).sum()),
               **rates(arrays["robustness"][good], arrays["exact_robustness"][good], arrays["satisfied"][good],
                       failed=int((~good).sum())),
               "ms_per_trajectory": 1e3 * float(np.mean([r["seconds"] for r in ok])) if ok else None,
               "compile_seconds": float(np.mean([r["compile_seconds"] for r in ok])) if ok else None}
    return summary, arrays


def evaluate_mpc(scenario_path: str | os.PathLike[str], out: str | os.PathLike[str], n: int = 30,
                 first_seed: int = EVAL_FIRST_SEED, noise: float = 0.0, compare: bool = False, executor: Any = None,
                 plot: int = 3, progress: bool = True, shield: Any = None) -> dict[str, Any]:
    """The receding-horizon controller (``strelc.synth.mpc``) in closed loop from the same held-out
    starts and under the same disturbances as :func:`evaluate`; runs are a resumable dataset in
    ``out``/mpc.  ``compare`` adds its step-0 PSO+SQP plan run blind (open loop).  ``shield``: a
    :class:`strelc.agents.separation.SeparationFilter` after the controller, each applied control filtered
    (the summary's ``filter`` says so; the blind plan is not filtered)."""
    from strelc.agents.scenario import load_scenario
    from strelc.learn.generate import generate
    from strelc.learn.jobs import JobSpec
    from strelc.learn.receding import Receding
    from strelc.learn.store import load_dataset

    scenario = load_scenario(Path(scenario_path))
    if shield is not None:
        shield.bind(scenario)  # a filter for other dynamics fails here, before any work
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = np.arange(first_seed, first_seed + n)
    spec = JobSpec.from_file(Path(scenario_path), Receding(float(noise), shield=shield))
    generate(spec, out / "mpc", seeds.tolist(), executor, progress=progress, desc="receding horizon")
    recs = load_dataset(out / "mpc").records(seeds.tolist())
    ok = [r for r in recs if r["status"] == "ok"]
    if not ok:
        from strelc.diagnostics import StrelError

        raise StrelError(f"{out}/mpc: every receding-horizon run failed ({recs[0]['error']})")
    H = scenario.horizon
    col = {k: np.array([r[k] for r in ok]) for k in ("robustness", "exact_robustness", "satisfied", "seconds",
                                                   "replan_seconds", "first_seconds", "open_loop_robustness",
                                                   "open_loop_exact_robustness", "open_loop_satisfied")}
    summary: dict[str, Any] = {
        "controller": "mpc", "filter": None if shield is None else {
            **shield.to_dict(), "changed_team_steps": sum(r["filter_changed"] for r in ok) / (len(ok) * H),
            "trained": False},
        "scenario": str(scenario_path), "n": n, "noise": noise, "failed": len(recs) - len(ok),
        "seeds": [int(seeds[0]), int(seeds[-1])],
        **rates(col["robustness"], col["exact_robustness"], col["satisfied"], failed=len(recs) - len(ok)),
        "ms_per_step": 1e3 * float(np.mean(col["seconds"])) / H,
        "ms_per_replan": 1e3 * float(np.mean(col["replan_seconds"])),
        "ms_first_solve": 1e3 * float(np.mean(col["first_seconds"])),
        "ms_per_trajectory": 1e3 * float(np.mean(col["seconds"]))}
    if compare:
        summary["compare"] = {"method": "pso+sqp", "loop": "open",
                              **rates(col["open_loop_robustness"], col["open_loop_exact_robustness"],
                                      col["open_loop_satisfied"], failed=len(recs) - len(ok)),
                              "ms_per_trajectory": summary["ms_first_solve"]}
    if plot:
        from strelc.learn.plot import plot_trajectories

        pick = ok[: min(plot, len(ok))]
        blind = np.stack([r["open_loop_positions"] for r in pick]) if compare else None
        titles = [f"seed {r['seed']}: MPC rho {r['exact_robustness']:+.3f}" +
                  (f", open loop {r['open_loop_exact_robustness']:+.3f}" if compare else "") for r in pick]
        plot_trajectories(scenario, np.stack([r["positions"] for r in pick]), blind, titles,
                          out / "trajectories.png",
                          names=("receding horizon" if shield is None else
                                 f"receding horizon, separation filter {shield.separation:g}", "PSO+SQP, open loop"))
    text = json.dumps(summary, indent=1)
    atomic_write(out / "summary.json", lambda f: f.write(text + "\n"), mode="w")
    return summary
