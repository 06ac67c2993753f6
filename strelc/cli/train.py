"""``strelc train DIR --out MODEL.pt``: fit the paper's LSTM controller to a dataset's kept runs."""

from __future__ import annotations

import argparse
import json
from typing import Any

HELP = "train an LSTM controller (state history -> next control) on a dataset made by strelc dataset"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from strelc.learn.settings import add_arguments as add_settings

    p.add_argument("dataset", metavar="DIR", help="a dataset directory (strelc dataset --out DIR)")
    p.add_argument("--out", metavar="MODEL.pt", required=True,
                   help="the trained model (MODEL.loss.png beside it; MODEL.pt.ckpt while training)")
    p.add_argument("--recipe", metavar="FILE.toml", default=None,
                   help="the settings from a recipe file ([model], [fit], [finetune], [dagger], [filter] tables with "
                        "the keys below, e.g. examples/manet/hard-dagger.toml); flags given as well override it")
    p.add_argument("--start", metavar="MODEL.pt",
                   help="reuse this model's imitation (trained on the same dataset): only fine-tune it")
    g = p.add_argument_group("where the DAgger relabelling runs")
    g.add_argument("--workers", type=int, default=None, metavar="K", help="relabelling processes (default: all cores)")
    g.add_argument("--executor", default="local", choices=("local", "dask", "serial"),
                   help="where the relabelling jobs run: local processes (default), a Dask cluster, this process")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler (with --executor dask)")
    p.add_argument("--restart", action="store_true", help="ignore a checkpoint of an earlier run")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    add_settings(p)  # one flag per training setting (strelc.learn.settings), defaults shown there once


def run(args: argparse.Namespace) -> int:
    from strelc.diagnostics import StrelError
    from strelc.learn.settings import from_arguments

    settings = from_arguments(args, args.recipe)  # validated: one-line errors naming the flag or recipe key
    steps, rounds = settings.finetune.steps, settings.dagger.rounds
    if args.start is not None and not (steps or rounds):
        raise StrelError("strelc train: --start reuses a model's imitation to fine-tune it; give --finetune STEPS "
                         "or --dagger ROUNDS")
    if rounds == 0 and (args.executor != "local" or args.workers is not None or args.scheduler):
        raise StrelError("strelc train: --workers, --executor and --scheduler run the DAgger relabelling; "
                         "give --dagger")
    if args.workers is not None and args.workers < 1:
        raise StrelError(f"strelc train: --workers must be >= 1, got {args.workers}")
    if args.scheduler and args.executor != "dask":
        raise StrelError("strelc train: --scheduler needs --executor dask")
    if not args.out.endswith(".pt"):
        raise StrelError(f"strelc train: --out must name a .pt file, got '{args.out}'")
    from strelc.learn.controller import train_controller
    from strelc.learn.store import load_dataset

    data = load_dataset(args.dataset)  # one-line error before torch is imported
    if settings.fit.keep == "smooth":
        _warn_few_kept(data)
    shield = settings.filter.shield()
    if shield is not None:  # a filter the dynamics cannot take: one line, before any work
        shield.bind(data.scenario())
    if args.start is not None:  # and for a missing or mismatched model, before any progress bar
        from strelc.learn.controller import start_model

        start_model(args.start, data)
    from tqdm import tqdm

    # imitation runs unless --start reuses a model's; every DAgger round imitates again
    bar = tqdm(total=settings.fit.epochs, disable=args.quiet or (args.start is not None and not rounds), unit="epoch",
               desc="train", dynamic_ncols=True, delay=1e-3)  # delay: no bar for a stage that never runs

    begun: set[str] = set()  # the stages whose first report came: a bar's clock starts there, not at launch

    def progress(trainer: Any, epoch: int, logs: dict[str, float]) -> None:
        if epoch < bar.n or "train" not in begun:  # an imitation begins (each DAgger round's): its own time and rate
            begun.add("train")
            bar.reset()
        bar.total = trainer.config.epochs  # the first training's, then each round's
        bar.n = epoch
        shown = {k: f"{logs[k]:.4g}" for k in ("train", "val") if k in logs}  # a DAgger round has no val split
        bar.set_postfix(shown, refresh=False)
        bar.refresh()

    from strelc.learn.dagger import round_settings

    each = round_settings(settings).finetune.steps  # a DAgger round's own ([dagger] finetune_steps)
    first = each if rounds and args.start is not None else steps  # round 0 is --start's model: no fine-tuning
    tune = tqdm(total=first, disable=args.quiet or not (steps or (rounds and each)), unit="step", desc="finetune",
                dynamic_ncols=True, delay=1e-3)

    last: dict[str, str] = {}  # the latest validation, shown until the next

    def tuning(step: int, logs: dict[str, float]) -> None:
        if step < tune.n or "tune" not in begun:  # a fine-tuning begins: round 0's, or a round's own steps
            tune.reset(total=each if "tune" in begun else first)
            begun.add("tune")
        tune.n = step
        if "val_success" in logs:
            last["val_strict"] = f"{logs['val_success']:.3f}"
        batch = logs.get("exact_success", logs.get("smooth_success", 0.0))  # by the target's robustness
        post = {"objective": f"{logs['objective']:.4g}", "batch_success": f"{batch:.2f}", **last}
        tune.set_postfix(post, refresh=False)
        tune.refresh()

    try:
        if rounds:
            from strelc.learn.dagger import dagger
            from strelc.learn.executors import make_executor

            out = dagger(args.dataset, args.out, settings, start=args.start, progress=not args.quiet,
                         executor=make_executor(args.executor, args.workers, args.scheduler),
                         callbacks=(progress,), finetune_callback=tuning, restart=args.restart)
        else:
            out = train_controller(args.dataset, args.out, settings, callbacks=(progress,), restart=args.restart,
                                   finetune_callback=tuning, start=args.start)
    finally:
        bar.close()
        tune.close()
    print(f"wrote {args.out}: " + json.dumps(out))
    return 0


def _warn_few_kept(data: Any) -> None:
    """Say so when the kept runs (the ones learnt from) are few or far fewer than the satisfied ones."""
    import sys

    from strelc.learn.generate import keep_note

    ok = [r for r in data.records() if r["status"] == "ok"]
    note = keep_note(sum(bool(r["kept"]) for r in ok), sum(bool(r["satisfied"]) for r in ok),
                     sum(bool(r["satisfied"]) and not r["kept"] for r in ok))
    if note:
        print(f"strelc train: warning: {note}", file=sys.stderr)
