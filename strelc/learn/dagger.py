"""DAgger for the learned controller: relabel its own runs with the optimiser, retrain, repeat.

Imitating PSO+SQP plans leaves the closed loop well below the teacher.  Plans from nearby starts
often take different routes (the teacher's modes), and the network learns their average, which
may match none of them.  Its small errors also add up over the horizon, to states that no plan
visits.  Each round here works on both (docs/learning.md, "DAgger"):

1. **relabel**: from ``starts`` fresh initial states (round r's block of relabel seeds, 2000000..),
   run the current controller in closed loop.  Then solve the synthesis problem by SQP, started
   at the controller's own controls: the result satisfies the spec and stays close to what the
   network does, on the same route.  Where SQP fails from there, the dataset's own method
   (``fallback``, PSO+SQP) solves from scratch.  These are dataset jobs (method ``relabel``), so
   a round is resumable and runs on local processes or Dask like ``strelc dataset``.
2. **teach correction**: the network learns each plan (q*, u*) and, from the same start, two kinds
   of runs labelled with the tracking target

       u_k = admissible((q*_{k+1} - q_k) / dt)        (the step back onto the plan)

   one the controller's own run (the states it really visits), and ``copies`` runs of that
   target with Gaussian noise ``noise`` added to each executed step (DART).  A start where the
   controller failed the spec is learnt ``focus`` times (with fresh noise each time), so the few
   states that still go wrong weigh more than the many it already handles.
3. **train**: imitation from the current weights on the sequences of every round so far, or of
   the last ``window`` rounds (``epochs``, Adam ``lr``, cosine-annealed), then the fine-tuning stage of
   :mod:`strelc.learn.finetune` when ``settings.finetune.steps`` > 0.

Round r's model is ``OUT.dagger/r{r}.pt`` (round 0: plain ``strelc train``, or ``--start``).  A
rerun skips the rounds whose model exists.  ``OUT`` is the round with the best strict success on
the validation starts (:mod:`strelc.seeds`; the evaluation's held-out starts stay unseen).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from strelc import seeds as seeds_
from strelc.learn.jobs import JobSpec, Record, kind_settings, register, solved_record
from strelc.learn.settings import DaggerSettings, TrainSettings
from strelc.threads import torch_threads

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario
    from strelc.learn.controller import Controller
    from strelc.learn.executors import Executor
    from strelc.learn.model import LSTMController

FIRST_SEED = seeds_.RELABEL.first  # relabelling starts: seeds 2000000.. (strelc.seeds)


# ------------------------------------------------------------------ step 1: the relabel job
@register
@dataclass(frozen=True)
class Relabel:
    """Seed ``seed``'s start: the controller ``policy`` (a MODEL.pt's bytes) in closed loop, then SQP
    from its controls (step 1; ``fallback`` where SQP fails from there)."""

    kind: ClassVar[str] = "relabel"
    policy: bytes = field(default=b"", repr=False)
    iterations: int = DaggerSettings.iterations
    fallback: str = DaggerSettings.fallback
    backend: str = "jax"

    @property
    def name(self) -> str:
        return "relabel"

    def controller(self, scenario: Scenario) -> Controller:
        """The policy, loaded once per scenario object (of a worker process) and kept with it."""
        from strelc.learn.controller import controller_from_dict
        from strelc.learn.modelfile import model_from_bytes

        key = (Relabel, hashlib.sha256(self.policy).hexdigest())
        return scenario.cached(key, lambda: controller_from_dict(model_from_bytes(self.policy)))  # type: ignore[no-any-return]

    def run(self, scenario: Scenario, seed: int) -> Record:
        from strelc.learn.closed_loop import closed_loop, score
        from strelc.synth import Problem, solve

        t0 = time.perf_counter()
        ctl = self.controller(scenario)
        problem = Problem.from_scenario(scenario, seed=seed)
        own, u = closed_loop(scenario, ctl, problem.initial[None])
        verdict = score(scenario, own)
        r = solve(problem, "sqp", x0=u[0].ravel(), iterations=self.iterations)
        if not r.satisfied and self.fallback != "none":
            other = solve(Problem.from_scenario(scenario, seed=seed), self.fallback, seed=seed)
            r = other if other.robustness > r.robustness else r
        rec = solved_record(seed, problem, r, t0)
        if rec["status"] == "ok":  # the whole job's time, the controller's run beside the plan
            rec |= {"seconds": time.perf_counter() - t0, "policy_positions": np.asarray(own[0], dtype=np.float64),
                    "policy_controls": np.asarray(u[0], dtype=np.float64),
                    "policy_exact_robustness": float(verdict["exact_robustness"][0]),
                    "policy_satisfied": bool(verdict["satisfied"][0])}
        return rec

    def config(self) -> dict[str, Any]:
        """The relabelling's effective settings, for the dataset manifest."""
        from strelc.synth.sqp import SQP

        return {"sqp": asdict(SQP(iterations=int(self.iterations))), "fallback": str(self.fallback)}

    def settings(self) -> dict[str, Any]:
        return kind_settings(self, {"fallback": self.fallback, "iterations": self.iterations}) | {
            "policy_sha256": hashlib.sha256(self.policy).hexdigest()}


# ------------------------------------------------------------------ step 2: what the network learns
def tracking_runs(scenario: Scenario, plans: np.ndarray, own: np.ndarray, copies: int, noise: float,
                  seed: int, plan_controls: np.ndarray | None = None,
                  own_controls: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Positions (M (1 + copies), T, N, 2), tracking targets (M (1 + copies), H, nc, 2) and the state
    features the network reads (M (1 + copies), T, nc, F; None for the single integrator) of step 2:
    the controller's own runs ``own`` and ``copies`` noisy runs per plan, each labelled with the
    model's admissible step back onto its plan ``plans`` (M, T, N, 2)
    (:func:`strelc.agents.simulate.track`; the noisy runs are
    :func:`strelc.agents.simulate.simulate` of :class:`strelc.agents.simulate.Tracking`).  A model
    whose state is more than the position needs the plans' and the runs' controls (M, H, nc, 2),
    from which their states are re-integrated."""
    from strelc.agents.simulate import Tracking, simulate, track
    from strelc.backends import get_backend

    plan_states = _states(scenario, plans, plan_controls)
    own_states = _states(scenario, own, own_controls)
    observe = scenario.dynamics.spec.observe
    B = get_backend("numpy")
    out_q, out_e = [own], [observe(B, own_states)]
    out_u = [np.stack([track(scenario, own_states[:, k], plan_states, _or_zeros(plan_controls, own), k)
                       for k in range(scenario.horizon)], axis=1)]
    rng = seeds_.tracking_rng(seed)
    for _ in range(copies):
        policy = Tracking(scenario, plan_states, _or_zeros(plan_controls, own), noise, rng)
        run = simulate(scenario, policy, plans[:, 0])
        out_q.append(np.asarray(run.positions))
        out_u.append(np.stack(policy.targets, axis=1))
        out_e.append(observe(B, np.asarray(run.states)))
    features = None if out_e[0] is None else np.concatenate([np.asarray(e) for e in out_e])
    return np.concatenate(out_q), np.concatenate(out_u), features


def _states(scenario: Scenario, positions: np.ndarray, controls: np.ndarray | None) -> np.ndarray:
    """The controlled agents' states (M, T, nc, S) of runs: their positions for the single integrator,
    else re-integrated from the start under their (admissible) controls."""
    from strelc.backends import get_backend
    from strelc.learn.trainer import TrainError

    dyn = scenario.dynamics
    if dyn.state_size == 2:
        return np.asarray(positions)[:, :, list(scenario.controlled)]
    if controls is None:
        raise TrainError(f"DAgger's tracking targets on {dyn.model} dynamics need the runs' controls")
    B = get_backend("numpy")
    return np.asarray(dyn.states(B, scenario.initial_state(B, np.asarray(positions)[:, 0]), controls, applied=True))


def _or_zeros(controls: np.ndarray | None, like: np.ndarray) -> np.ndarray:
    return np.asarray(controls) if controls is not None else np.zeros((len(like), like.shape[1] - 1, 1, 2))


def round_sequences(scenario: Scenario, folders: list[Path], settings: DaggerSettings,
                    seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Positions, control targets, row ids and state features (None for the single integrator) of
    every relabelled start in ``folders`` (the rounds learnt, :func:`learnt_folders`): the plans,
    the controller's runs and the noisy runs, all labelled (step 2); a start the controller failed
    ``settings.focus`` times."""
    from strelc.learn.features import state_features
    from strelc.learn.store import load_dataset
    from strelc.learn.trainer import TrainError

    qs, us, ids, es = [], [], [], []
    for i, folder in enumerate(folders):
        rows = [r for r in load_dataset(folder).records() if r["status"] == "ok" and r["satisfied"]]
        rows = [r for r in rows for _ in range(1 if r.get("policy_satisfied", True) else settings.focus)]
        if not rows:
            continue
        plans = np.stack([r["positions"] for r in rows])
        own = np.stack([r["policy_positions"] for r in rows])
        plan_u = np.stack([r["controls"] for r in rows])
        own_u = np.stack([r["policy_controls"] for r in rows]) if "policy_controls" in rows[0] else None
        tq, tu, te = tracking_runs(scenario, plans, own, settings.copies, settings.noise, seed + i, plan_u, own_u)
        qs += [plans, tq]
        us += [plan_u, tu]
        es += [state_features(scenario, plans, plan_u), te]
        seeds = np.array([r["seed"] for r in rows], dtype=np.int64)
        ids += [seeds] * (2 + settings.copies)
    if not qs:
        raise TrainError("DAgger: no relabelled start satisfied the spec; nothing to learn from")
    features = None if es[0] is None else np.concatenate([np.asarray(e) for e in es])
    return np.concatenate(qs), np.concatenate(us), np.concatenate(ids), features


# ------------------------------------------------------------------ the rounds
def dagger(dataset_dir: str | os.PathLike[str], out: str | os.PathLike[str], settings: TrainSettings,
           start: str | os.PathLike[str] | None = None, executor: Executor | None = None, progress: bool = True,
           callbacks: tuple[Any, ...] = (), finetune_callback: Any = None, restart: bool = False) -> dict[str, Any]:
    """Run the ``settings.dagger`` rounds (see the module doc); ``out`` gets the best round's model."""
    rounds = settings.dagger
    seeds_.relabel_starts(rounds.rounds, rounds.starts)  # every round's starts fit the relabel seeds: fail before work

    from strelc.learn.controller import filter_entry, start_model, train_controller, tuned_train_settings
    from strelc.learn.generate import generate
    from strelc.learn.modelfile import model_from_bytes, read_model, write_model
    from strelc.learn.store import load_dataset

    out = Path(out)
    work = out.with_name(out.name + ".dagger")
    data = load_dataset(dataset_dir)
    scenario = data.scenario()
    first = work / "r0.pt"
    if start is not None:  # checked before anything is made
        start_model(start, data)
    if restart and work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True, exist_ok=True)
    if not first.exists():
        if start is not None:  # the starting controller, behind this run's filter (if any)
            write_model(first, {**start_model(start, data), "filter": filter_entry(settings.filter.shield())})
        else:
            train_controller(dataset_dir, first, settings, callbacks=callbacks, finetune_callback=finetune_callback)
    src = data.manifest["sources"]
    log: list[dict[str, Any]] = []
    for r in range(1, rounds.rounds + 1):
        model_path = work / f"r{r}.pt"
        if model_path.exists():
            log.append(dict(read_model(model_path)["history"]["dagger_round"]))
            continue
        previous = (work / f"r{r - 1}.pt").read_bytes()
        spec = JobSpec(src["scenario_name"], src["scenario_text"], src["spec_text"],
                       Relabel(previous, iterations=rounds.iterations, fallback=rounds.fallback))
        d = model_from_bytes(previous, str(work / f"r{r - 1}.pt"))
        t0 = time.perf_counter()
        seeds, screened = relabelled_starts(scenario, d, r, rounds, settings.fit.seed)
        generate(spec, work / f"relabel-r{r}", seeds, executor, progress=progress, desc=f"relabel {r}")
        relabelled = time.perf_counter() - t0
        entry = _train_round(scenario, work, r, d, hashlib.sha256(previous).hexdigest(), settings, rounds,
                             callbacks, finetune_callback)
        recs = load_dataset(work / f"relabel-r{r}").records()
        own = float(np.mean([x.get("policy_satisfied", False) for x in recs])) if screened is None else screened
        entry |= {"relabel_seconds": relabelled, "starts": rounds.starts, "relabelled": len(recs),
                  "policy_success": own,
                  "label_success": float(np.mean([x["status"] == "ok" and x["satisfied"] for x in recs]))}
        d["history"] = {**d.get("history", {}), "dagger_round": entry}
        d["state_dict"] = entry.pop("_state_dict")
        d["dagger"] = asdict(rounds)  # what this round ran (the settings may change between runs)
        d["train"] = tuned_train_settings(d, round_settings(settings))
        d["filter"] = filter_entry(settings.filter.shield())
        write_model(model_path, d)
        log.append(entry)
    return _choose(work, out, log, scenario, settings)


def _train_round(scenario: Scenario, work: Path, r: int, previous: dict[str, Any], previous_sha256: str,
                 settings: TrainSettings, rounds: DaggerSettings, callbacks: tuple[Any, ...],
                 finetune_callback: Any) -> dict[str, Any]:
    """Step 3 of round r: imitation from the previous round's weights (its stored dict) on every round's
    sequences, then fine-tuning."""
    from strelc.learn.controller import controller_from_dict, tune_model
    from strelc.learn.finetune import validation_success
    from strelc.learn.trainer import SequenceData, Trainer, adam, cosine

    base = controller_from_dict(previous)
    model, norm = _lstm(base), base.normalizer
    seed = settings.fit.seed + r
    settings = round_settings(settings)
    q, u, ids, e = round_sequences(scenario, learnt_folders(work, r, rounds.window), rounds, seed)
    cfg = replace(settings.fit, epochs=rounds.epochs, seed=seed, keep_best=False)
    trainer = Trainer(lambda: model, optimizer=adam(rounds.lr), schedule=cosine, callbacks=callbacks, config=cfg)
    meta = {"dagger": asdict(rounds), "round": r, "previous": previous_sha256}
    t0 = time.perf_counter()
    history = trainer.fit(SequenceData(norm.sequence(q, e), norm.targets(u), ids),
                          checkpoint=work / f"r{r}.pt.ckpt", meta=meta)
    imitation = time.perf_counter() - t0
    val = validation_starts(scenario, settings)
    entry: dict[str, Any] = {"round": r, "sequences": len(q), "imitation_seconds": imitation,
                             "train_loss": history["train"][-1]}
    shield = settings.filter.shield()
    if val is not None:
        entry["val_success_imitation"] = validation_success(scenario, model, norm, val, shield)
    t0 = time.perf_counter()
    if settings.finetune.steps:
        with torch_threads(settings.fit.threads):
            tuned = tune_model(scenario, model, norm, settings, work / f"r{r}.pt", finetune_callback, meta)
        entry["finetune_best_step"] = tuned["best_step"]
    entry["finetune_seconds"] = time.perf_counter() - t0
    if val is not None:
        entry["val_success"] = validation_success(scenario, model, norm, val, shield)
        entry["val_starts"] = len(val)
    (work / f"r{r}.pt.ckpt").unlink(missing_ok=True)
    (work / f"r{r}.pt.tune.ckpt").unlink(missing_ok=True)
    entry["_state_dict"] = model.state_dict()
    return entry


def round_settings(settings: TrainSettings) -> TrainSettings:
    """What a round's imitation and fine-tuning run: ``settings`` with the round's own batch size and
    fine-tuning steps where ``settings.dagger`` sets them."""
    rounds = settings.dagger
    fit = {} if rounds.batch_size is None else {"batch_size": rounds.batch_size}
    tune = {} if rounds.finetune_steps is None else {"steps": rounds.finetune_steps}
    return settings.but(fit=fit, finetune=tune)


def relabelled_starts(scenario: Scenario, previous: dict[str, Any], r: int, rounds: DaggerSettings,
                      seed: int) -> tuple[list[int], float | None]:
    """Round r's relabelled start seeds and, where not all are relabelled, the previous round's strict
    success on all of them: with ``rounds.successes`` < 1, one batched closed loop of that controller
    picks every start it fails and a seeded ``successes`` share of those it satisfies (the plan of a start
    it already satisfies teaches less than one it fails)."""
    from strelc.learn.closed_loop import closed_loop, initial_states, score
    from strelc.learn.controller import controller_from_dict

    seeds = list(seeds_.relabel_starts(r, rounds.starts))
    if rounds.successes >= 1:
        return seeds, None
    q, _ = closed_loop(scenario, controller_from_dict(previous), initial_states(scenario, seeds))
    ok = score(scenario, q)["satisfied"]
    drawn = seeds_.screening_rng(seed + r).random(len(seeds)) < rounds.successes
    return [s for s, o, d in zip(seeds, ok, drawn, strict=True) if not o or d], float(np.mean(ok))


def learnt_folders(work: Path, r: int, window: int = 0) -> list[Path]:
    """The relabel sets round r learns: every round's so far, or the last ``window`` rounds'."""
    first = max(1, r - window + 1) if window else 1
    return [work / f"relabel-r{i}" for i in range(first, r + 1)]


def _lstm(c: Controller) -> LSTMController:
    from strelc.learn.model import LSTMController

    assert isinstance(c.torch_model, LSTMController)
    return c.torch_model


def validation_starts(scenario: Scenario, settings: TrainSettings) -> np.ndarray | None:
    from strelc.learn.closed_loop import initial_states

    n = settings.finetune.validate
    return initial_states(scenario, seeds_.validation_starts(n)) if n else None


def _choose(work: Path, out: Path, log: list[dict[str, Any]], scenario: Scenario,
            settings: TrainSettings) -> dict[str, Any]:
    """Copy the round with the best validation success (the last without validation) to ``out``, with the
    next ``select - 1`` rounds' networks as its alternatives (:mod:`strelc.learn.selection`); a round
    validated on another number of starts (an earlier run's ``--finetune-validate``) is scored again."""

    from strelc.learn.controller import controller_from_dict, member_entry
    from strelc.learn.finetune import validation_success
    from strelc.learn.modelfile import read_model, write_model

    val = validation_starts(scenario, settings)

    def rate(r: int) -> float:  # the round's own score where it used these starts, else scored again
        if val is None:
            return 0.0
        if r and log[r - 1].get("val_starts") == len(val):
            return float(log[r - 1]["val_success"])
        c = controller_from_dict(read_model(work / f"r{r}.pt"))
        return validation_success(scenario, _lstm(c), c.normalizer, val, settings.filter.shield())

    rates = [rate(r) for r in range(len(log) + 1)]
    # the rounds by validation, best first (the earliest first on ties); without validation, the latest first
    order = sorted(range(len(rates)), key=lambda r: (-rates[r], r)) if val is not None else \
        list(range(len(rates)))[::-1]
    best = order[0]
    d = read_model(work / f"r{best}.pt")
    d["history"] = {**d.get("history", {}), "dagger": [{k: v for k, v in e.items() if not k.startswith("_")}
                                                       for e in log]}
    d["history"]["dagger_val_success"] = rates
    d["history"]["dagger_best_round"] = best
    kept = order[: settings.dagger.select]
    if isinstance(d.get("train", {}).get("dagger"), dict):  # the file says how it was kept
        d["train"] = {**d["train"], "dagger": {**d["train"]["dagger"], "select": settings.dagger.select}}
    if len(kept) > 1:  # the selection (strelc.learn.selection): the best round's network first
        d["alternatives"] = [member_entry(read_model(work / f"r{r}.pt")) for r in kept[1:]]
        d["history"]["dagger_selection"] = kept
        if val is not None:
            d["history"]["dagger_selection_val_success"] = selection_success(scenario, d, val)
    write_model(out, d)
    plot_rounds(d["history"], out.with_suffix(".dagger.png"))
    return {"rounds": len(log), "best_round": best, "val_success": rates, "selection": kept,
            "selection_val_success": d["history"].get("dagger_selection_val_success"),
            "policy_success": [e.get("policy_success") for e in log],
            "seconds": sum(e.get("relabel_seconds", 0.0) + e.get("imitation_seconds", 0.0)
                           + e.get("finetune_seconds", 0.0) for e in log)}


def selection_success(scenario: Scenario, d: dict[str, Any], starts: np.ndarray) -> float:
    """Strict success of a MODEL.pt dict's controller (a selection, behind its filter) from ``starts``."""
    from strelc.learn.closed_loop import closed_loop, score
    from strelc.learn.controller import controller_from_dict

    q, _ = closed_loop(scenario, controller_from_dict(d), starts)
    return float(np.mean(score(scenario, q)["satisfied"]))


def plot_rounds(history: dict[str, Any], path: str | os.PathLike[str]) -> None:
    """Strict success per round: the controller on the round's fresh starts (before the round), the
    relabelled plans, and the validation starts after the round's imitation and fine-tuning."""
    from strelc.agents.plot import pyplot, save_figure

    plt = pyplot()
    log, val = history.get("dagger", []), history.get("dagger_val_success", [])
    fig, ax = plt.subplots(figsize=(6, 4))
    rounds = np.arange(1, len(log) + 1)
    if val:
        ax.plot(np.arange(len(val)), val, "o-", color="tab:green", label="validation (after the round)", gid="val")
    ax.plot(rounds, [e.get("policy_success", np.nan) for e in log], "s--", color="tab:blue", gid="policy",
            label="controller on the round's starts (before it)")
    ax.plot(rounds, [e.get("val_success_imitation", np.nan) for e in log], "^:", color="tab:orange",
            gid="imitation", label="validation after the imitation only")
    ax.plot(rounds, [e.get("label_success", np.nan) for e in log], "x", color="grey", gid="labels",
            label="relabelled plans (SQP from the controller)")
    if history.get("dagger_best_round") is not None:
        ax.axvline(history["dagger_best_round"], color="grey", ls=":", gid="best",
                   label=f"kept (round {history['dagger_best_round']})")
    ax.set_xlabel("DAgger round (0: the starting controller)")
    ax.set_ylabel("strict success")
    ax.set_ylim(0, 1.02)
    ax.set_xticks(np.arange(len(log) + 1))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title("DAgger rounds")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
