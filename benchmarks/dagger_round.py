"""Where a DAgger round's time goes: each part timed alone, then a round of each recipe composed from them.

    python benchmarks/dagger_round.py                    # the hard layout, from examples/manet/hard-rnn.pt
    python benchmarks/dagger_round.py --jobs 40          # fewer relabel jobs timed (quicker)

CPU seconds of this process (one torch and one BLAS thread), which a shared machine inflates
less than the wall clock: the screening closed loop, one relabel job (SQP from the controller's
controls; the first job's compile apart), the sequences of a relabelled start, an imitation
epoch per 1000 sequences at several batch sizes, a fine-tuning step at several batches (with
and without exploration) and a validation.  The rounds of ``examples/manet/hard-dagger.toml``
(the kept 22-round model's recipe) and ``hard-dagger-fast.toml`` are then estimated from these
parts with their settings.  Prints a table and writes benchmarks/results/dagger_round.json.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from strelc.agents import load_scenario
from strelc.learn.closed_loop import closed_loop, initial_states, score
from strelc.learn.controller import load_controller
from strelc.learn.dagger import Relabel, round_settings, tracking_runs
from strelc.learn.features import state_features
from strelc.learn.finetune import Target, exploration_objective, tuning_objective, validation_success
from strelc.learn.settings import TuneSettings, load_recipe
from strelc.learn.trainer import SequenceData, Trainer, adam, cosine
from strelc.seeds import RELABEL, TRAINING, validation_starts
from strelc.threads import pin_process

ROOT = Path(__file__).resolve().parents[1]
MANET = ROOT / "examples" / "manet"


def cpu(f: Callable[[], Any], repeat: int = 1) -> tuple[float, Any]:
    """CPU seconds per call of ``f`` (best of ``repeat``) and its last result."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.process_time()
        out = f()
        best = min(best, time.process_time() - t)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=100, help="relabel jobs timed (after one that compiles)")
    ap.add_argument("--iterations", type=int, default=Relabel.iterations, help="SQP iterations of a relabel job")
    ap.add_argument("--fallback", default=Relabel.fallback, help="the method where SQP fails (none: keep SQP's end)")
    ap.add_argument("--relabel-only", action="store_true", help="time the relabel jobs and stop")
    args = ap.parse_args()
    pin_process(1, torch=True)  # XLA, BLAS and torch on one thread, as in a relabel worker
    s = load_scenario(MANET / "hard.toml")
    ctl = load_controller(MANET / "hard-rnn.pt")
    model, norm = ctl.torch_model, ctl.normalizer
    t: dict[str, float] = {}
    q0 = initial_states(s, RELABEL.take(2000))
    t["screen_per_1000_starts"] = cpu(lambda: score(s, closed_loop(s, ctl, q0)[0]))[0] / 2
    job = Relabel((MANET / "hard-rnn.pt").read_bytes(), iterations=args.iterations, fallback=args.fallback)
    t["relabel_first_job"], _ = cpu(lambda: job.run(s, RELABEL.first))
    recs, job_cpu = [], []
    for i in range(1, args.jobs + 1):
        c, rec = cpu(lambda i=i: job.run(s, RELABEL.first + i))
        recs.append(rec)
        job_cpu.append(c)
    t["relabel_job"] = float(np.mean(job_cpu))
    ok = [r for r in recs if r["status"] == "ok" and r["satisfied"]]
    failed = [r for r in recs if not r.get("policy_satisfied", False)]
    t["relabel_label_success"] = len(ok) / len(recs)
    t["relabel_label_success_where_policy_failed"] = (
        sum(r["status"] == "ok" and r["satisfied"] for r in failed) / len(failed) if failed else float("nan"))
    t["relabel_job_where_policy_failed"] = float(np.mean([c for c, r in zip(job_cpu, recs, strict=True)
                                                          if not r.get("policy_satisfied", False)]))
    if args.relabel_only:
        for k, v in t.items():
            print(f"{k:42} {v:9.4f}")
        return
    plans, own = np.stack([r["positions"] for r in ok]), np.stack([r["policy_positions"] for r in ok])
    plan_u = np.stack([r["controls"] for r in ok])
    t["sequences_per_start"], (tq, tu, te) = cpu(lambda: tracking_runs(s, plans, own, 2, 0.03, 0, plan_u))
    t["sequences_per_start"] /= len(ok)
    q, u = np.concatenate([plans, tq]), np.concatenate([plan_u, tu])
    reps = -(-1000 // len(q))  # about 1000 sequences
    data = SequenceData(np.tile(norm.sequence(q, np.concatenate([state_features(s, plans, plan_u), te])
                                              if te is not None else None), (reps, 1, 1)),
                        np.tile(norm.targets(u), (reps, 1, 1)), np.zeros(reps * len(q), dtype=np.int64))
    fit = load_recipe(MANET / "hard-dagger.toml").fit
    for b in (64, 256, 1024):
        tr = Trainer(lambda: model, optimizer=adam(1e-4), schedule=cosine,
                     config=replace(fit, epochs=1, batch_size=b, keep_best=False))
        t[f"epoch_per_1000_sequences_batch_{b}"] = cpu(lambda tr=tr: tr.fit(data), 2)[0] * 1000 / len(data)
    target, rng = Target(s, "smooth", 0.1), np.random.default_rng(0)

    def step(batch: int, explore: float) -> None:
        start = torch.as_tensor(initial_states(s, rng.integers(TRAINING.first, TRAINING.stop, batch)))
        obj, _ = tuning_objective(s, model, norm, target, start)
        if explore:
            cfg = TuneSettings(explore=explore)
            more = torch.as_tensor(initial_states(s, rng.integers(TRAINING.first, TRAINING.stop, cfg.explore_starts)))
            obj = obj + cfg.explore_weight * exploration_objective(s, model, norm, target, more, cfg,
                                                                   torch.Generator().manual_seed(0))
        (-obj).backward()

    for b, x in ((64, 0.0), (512, 0.0), (64, 0.03), (512, 0.03)):
        t[f"finetune_step_batch_{b}" + ("_explore" if x else "")] = cpu(lambda b=b, x=x: step(b, x), 3)[0]
    val = initial_states(s, validation_starts(1024))
    t["validation_per_1000_starts"] = cpu(lambda: validation_success(s, model, norm, val))[0] * 1000 / 1024
    success = float(np.mean([r.get("policy_satisfied", False) for r in recs]))
    out: dict[str, Any] = {"parts_cpu_seconds": t, "policy_success": success, "jobs": args.jobs, "recipes": {}}
    print(f"{'part':42} {'CPU s':>9}")
    for k, v in t.items():
        print(f"{k:42} {v:9.4f}")
    print(f"\n{'recipe (one round, CPU s)':28} {'screen':>7} {'relabel':>8} {'imitation':>10} {'finetune':>9} "
          f"{'validate':>9} {'total':>7}")
    for name in ("hard-dagger.toml", "hard-dagger-fast.toml"):
        r = round_settings(load_recipe(MANET / name))
        d, f = r.dagger, r.finetune
        screened = d.successes < 1
        labelled = d.starts * ((1 - success) + success * d.successes)
        seqs = labelled * (2 + d.copies) * max(d.window, 1)  # (the focus adds a few failed copies)
        b = min((64, 256, 1024), key=lambda x: abs(x - r.fit.batch_size))
        step_key = f"finetune_step_batch_{min((64, 512), key=lambda x: abs(x - f.batch))}" + (
            "_explore" if f.explore else "")
        parts = {"screen": t["screen_per_1000_starts"] * d.starts / 1000 if screened else 0.0,
                 "relabel": labelled * (t["relabel_job"] + t["sequences_per_start"]),
                 "imitation": d.epochs * seqs / 1000 * t[f"epoch_per_1000_sequences_batch_{b}"],
                 "finetune": f.steps * t[step_key],
                 "validate": (f.steps // f.every + 2) * f.validate / 1000 * t["validation_per_1000_starts"]}
        out["recipes"][name] = parts | {"total": sum(parts.values()), "relabelled": labelled, "sequences": seqs}
        print(f"{name:28} " + " ".join(f"{v:{w}.0f}" for v, w in zip(parts.values(), (7, 8, 10, 9, 9), strict=True))
              + f" {sum(parts.values()):7.0f}")
    path = Path(__file__).parent / "results" / "dagger_round.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
