"""``strelc train DIR --out MODEL.pt``: fit the paper's LSTM controller to a dataset's kept runs."""

from __future__ import annotations

import argparse
import json
from typing import Any

HELP = "train an LSTM controller (state history -> next control) on a dataset made by strelc dataset"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", metavar="DIR", help="a dataset directory (strelc dataset --out DIR)")
    p.add_argument("--out", metavar="MODEL.pt", required=True,
                   help="the trained model (MODEL.loss.png beside it; MODEL.pt.ckpt while training)")
    p.add_argument("--epochs", type=int, default=700, metavar="E", help="epochs (default 700, the paper's)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="split and training seed (default 0)")
    p.add_argument("--hidden", type=int, default=64, help="LSTM width (default 64)")
    p.add_argument("--layers", type=int, default=4, help="LSTM layers (default 4)")
    p.add_argument("--lr", type=float, default=3e-3, help="Adam learning rate, cosine-annealed (default 3e-3)")
    p.add_argument("--batch-size", type=int, default=64, help="sequences per step (default 64)")
    p.add_argument("--val-fraction", type=float, default=0.245, help="held-out share of the runs (default 0.245)")
    p.add_argument("--keep", choices=("smooth", "strict"), default="smooth",
                   help="learn from runs with smooth robustness >= 0.001 (default, the paper) or exact > 0")
    p.add_argument("--finetune", type=int, default=0, metavar="STEPS",
                   help="then fine-tune through the closed-loop robustness for STEPS batches of 64 (default 0: off)")
    p.add_argument("--finetune-lr", type=float, default=1e-3,
                   help="Adam learning rate of the fine-tuning, cosine-annealed (1e-3)")
    p.add_argument("--finetune-starts", choices=("fresh", "dataset"), default="fresh",
                   help="fine-tune from new sampler draws at every step (default) or from the dataset's starts")
    p.add_argument("--finetune-validate", type=int, default=256, metavar="M",
                   help="score the closed loop on M fixed starts every 25 steps and keep the best weights "
                        "(default 256; 0: keep the last)")
    p.add_argument("--finetune-batch", type=int, default=64, metavar="B", help="teams per fine-tuning step (64)")
    p.add_argument("--finetune-margin", type=float, default=0.05, metavar="M",
                   help="cap on each team's robustness in the fine-tuning objective (0.05)")
    p.add_argument("--finetune-explore", type=float, default=0.0, metavar="SIGMA",
                   help="add a score-function term from noisy runs (noise std SIGMA on each control) that gives a "
                        "gradient where the robustness is flat in the positions (default 0: off; 0.03 on the hard "
                        "layout)")
    p.add_argument("--finetune-explore-weight", type=float, default=0.3, metavar="W",
                   help="that term's weight in the objective (0.3)")
    p.add_argument("--start", metavar="MODEL.pt",
                   help="reuse this model's imitation (trained on the same dataset): only fine-tune it")
    g = p.add_argument_group("DAgger rounds (docs/learning.md, \"DAgger\")")
    g.add_argument("--dagger", type=int, default=0, metavar="ROUNDS",
                   help="then ROUNDS rounds of relabelling the controller's own runs by SQP and retraining "
                        "(default 0: off); MODEL.pt is the round that validates best, MODEL.pt.dagger/ holds each")
    g.add_argument("--dagger-starts", type=int, default=2000, metavar="M",
                   help="fresh starts relabelled per round (2000)")
    g.add_argument("--dagger-epochs", type=int, default=100, metavar="E", help="imitation epochs per round (100)")
    g.add_argument("--dagger-lr", type=float, default=1e-3, help="Adam learning rate of a round's imitation (1e-3)")
    g.add_argument("--dagger-copies", type=int, default=2, metavar="C",
                   help="noisy tracking runs learnt per relabelled start (2)")
    g.add_argument("--dagger-noise", type=float, default=0.03, metavar="SIGMA",
                   help="std of the noise on each step of those runs (0.03)")
    g.add_argument("--dagger-window", type=int, default=0, metavar="W",
                   help="each round's imitation learns the last W rounds' relabelled starts (default 0: all so far); "
                        "caps a round's cost as the rounds add up")
    g.add_argument("--dagger-focus", type=int, default=1, metavar="K",
                   help="learn each relabelled start where the controller failed K times, with fresh noisy runs "
                        "(default 1)")
    g.add_argument("--workers", type=int, default=None, metavar="K", help="relabelling processes (default: all cores)")
    g.add_argument("--executor", default="local", choices=("local", "dask", "serial"),
                   help="where the relabelling jobs run: local processes (default), a Dask cluster, this process")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler (with --executor dask)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1: fastest for this small net)")
    p.add_argument("--restart", action="store_true", help="ignore a checkpoint of an earlier run")
    p.add_argument("--quiet", action="store_true", help="no progress output")


def run(args: argparse.Namespace) -> int:
    from strelc.diagnostics import StrelError

    if args.finetune < 0 or not args.finetune_lr > 0 or args.finetune_validate < 0 or args.finetune_batch < 1 \
            or not args.finetune_margin > 0 or not args.finetune_explore >= 0 or not args.finetune_explore_weight >= 0:
        raise StrelError("strelc train: --finetune, --finetune-validate, --finetune-explore and "
                         "--finetune-explore-weight must be >= 0, --finetune-batch >= 1, --finetune-lr and "
                         "--finetune-margin > 0")
    if args.start is not None and not (args.finetune or args.dagger):
        raise StrelError("strelc train: --start reuses a model's imitation to fine-tune it; give --finetune STEPS "
                         "or --dagger ROUNDS")
    if args.epochs < 1 or args.hidden < 1 or args.layers < 1 or args.batch_size < 1 or not args.lr > 0:
        raise StrelError("strelc train: --epochs, --hidden, --layers, --batch-size must be >= 1 and --lr > 0")
    if not 0 <= args.val_fraction < 1:
        raise StrelError(f"strelc train: --val-fraction must be in [0, 1), got {args.val_fraction}")
    if args.dagger < 0 or args.dagger_starts < 1 or args.dagger_epochs < 1 or args.dagger_copies < 0 \
            or not args.dagger_lr > 0 or args.dagger_noise < 0 or args.dagger_window < 0 \
            or args.dagger_focus < 1:
        raise StrelError("strelc train: --dagger and --dagger-copies must be >= 0, --dagger-starts, --dagger-epochs "
                         "and --dagger-focus >= 1, --dagger-lr > 0, --dagger-noise and --dagger-window >= 0")
    if args.dagger == 0 and (args.executor != "local" or args.workers is not None or args.scheduler):
        raise StrelError("strelc train: --workers, --executor and --scheduler run the DAgger relabelling; "
                         "give --dagger")
    if args.scheduler and args.executor != "dask":
        raise StrelError("strelc train: --scheduler needs --executor dask")
    if not args.out.endswith(".pt"):
        raise StrelError(f"strelc train: --out must name a .pt file, got '{args.out}'")
    from strelc.learn.controller import TrainSettings, train_controller
    from strelc.learn.store import load_dataset

    data = load_dataset(args.dataset)  # one-line error before torch is imported
    if args.keep == "smooth":
        _warn_few_kept(data)
    if args.start is not None:  # and for a missing or mismatched model, before any progress bar
        from strelc.learn.controller import start_model

        start_model(args.start, data)
    from tqdm import tqdm

    settings = TrainSettings(epochs=args.epochs, seed=args.seed, hidden=args.hidden, layers=args.layers, lr=args.lr,
                             batch_size=args.batch_size, val_fraction=args.val_fraction, keep=args.keep,
                             threads=args.threads, finetune_steps=args.finetune, finetune_lr=args.finetune_lr,
                             finetune_starts=args.finetune_starts, finetune_validate=args.finetune_validate,
                             finetune_batch=args.finetune_batch, finetune_margin=args.finetune_margin,
                             finetune_explore=args.finetune_explore,
                             finetune_explore_weight=args.finetune_explore_weight)
    # imitation runs unless --start reuses a model's; every DAgger round imitates again
    bar = tqdm(total=args.epochs, disable=args.quiet or (args.start is not None and not args.dagger), unit="epoch",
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

    tune = tqdm(total=args.finetune, disable=args.quiet or not args.finetune, unit="step", desc="finetune",
                dynamic_ncols=True, delay=1e-3)

    last: dict[str, str] = {}  # the latest validation, shown until the next

    def tuning(step: int, logs: dict[str, float]) -> None:
        if step < tune.n or "tune" not in begun:  # a fine-tuning begins
            begun.add("tune")
            tune.reset()
        tune.n = step
        if "val_success" in logs:
            last["val_strict"] = f"{logs['val_success']:.3f}"
        post = {"objective": f"{logs['objective']:.4g}", "batch_success": f"{logs['smooth_success']:.2f}", **last}
        tune.set_postfix(post, refresh=False)
        tune.refresh()

    try:
        if args.dagger:
            from strelc.learn.dagger import DaggerSettings, dagger
            from strelc.learn.executors import make_executor

            rounds = DaggerSettings(rounds=args.dagger, starts=args.dagger_starts, epochs=args.dagger_epochs,
                                    lr=args.dagger_lr, copies=args.dagger_copies, noise=args.dagger_noise,
                                    window=args.dagger_window, focus=args.dagger_focus)
            out = dagger(args.dataset, args.out, settings, rounds, start=args.start, progress=not args.quiet,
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
