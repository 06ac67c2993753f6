"""``strelc dataset SCENARIO.toml -n N --out DIR``: solve from N seeded initial states, resumably."""

from __future__ import annotations

import argparse
import json
from typing import Any

HELP = "generate a training dataset: synthesis from n seeded initial states (local processes or Dask), resumable"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", metavar="SCENARIO", nargs="?", help="a scenario .toml file with [initial.random]")
    p.add_argument("-n", type=int, default=1200, metavar="N", help="jobs: seeds 0..N-1 (default 1200)")
    p.add_argument("--first-seed", type=int, default=0, metavar="S", help="seeds S..S+N-1 instead (default 0)")
    p.add_argument("--out", metavar="DIR", help="dataset directory (created, or resumed when it holds one)")
    p.add_argument("--method", default="pso+sqp", help="pso+sqp (default), pso, sqp or scp")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="an option of the method, e.g. --option particles=32 --option iterations=40 (pso, sqp)")
    p.add_argument("--backend", default="jax", choices=("jax", "torch"), help="objective backend (default jax)")
    p.add_argument("--workers", type=int, default=None, metavar="K", help="worker processes (default: all cores)")
    p.add_argument("--executor", default="local", choices=("local", "dask", "serial"),
                   help="local processes (default), a Dask cluster, or this process")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler, e.g. tcp://host:8786 (default: a LocalCluster of --workers processes)")
    p.add_argument("--retry-failed", action="store_true", help="run the failed jobs again")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--summary", metavar="DIR", default=None, help="print the statistics of an existing dataset")


def run(args: argparse.Namespace) -> int:
    from strelc.diagnostics import StrelError
    from strelc.learn.executors import make_executor
    from strelc.learn.generate import generate, keep_note, summarize
    from strelc.learn.jobs import JobSpec
    from strelc.learn.store import load_dataset

    if args.summary:
        print(format_summary(summarize(load_dataset(args.summary))))
        return 0
    if not args.scenario or not args.out:
        raise StrelError("strelc dataset: give SCENARIO and --out DIR (or --summary DIR)")
    if args.n < 1 or args.first_seed < 0:
        raise StrelError(f"strelc dataset: -n must be >= 1 and --first-seed >= 0, got {args.n} and {args.first_seed}")
    if args.workers is not None and args.workers < 1:
        raise StrelError(f"strelc dataset: --workers must be >= 1, got {args.workers}")
    if args.scheduler and args.executor != "dask":
        raise StrelError("strelc dataset: --scheduler needs --executor dask")
    from strelc.synth import get_method

    options = parse_options(args.option)
    try:
        get_method(args.method, **dict(options))
    except TypeError as e:
        raise StrelError(f"strelc dataset: bad --option for method '{args.method}' ({e})") from e
    spec = JobSpec.from_file(args.scenario, method=args.method, backend=args.backend, options=options,
                             threads=None if args.executor == "serial" else 1)
    seeds = range(args.first_seed, args.first_seed + args.n)
    try:
        rep = generate(spec, args.out, seeds, make_executor(args.executor, args.workers, args.scheduler),
                       progress=not args.quiet, retry_failed=args.retry_failed)
    except KeyboardInterrupt:
        _say_what_was_kept(args.out, seeds)
        raise
    print(f"{args.out}: {rep.total} jobs ({rep.ran} run now, {rep.skipped} already stored): "
          f"{rep.ok} ok, {rep.satisfied} satisfied (exact robustness > 0), {rep.kept} kept "
          f"(smooth robustness >= 0.001), {rep.failed} failed")
    note = keep_note(rep.kept, rep.satisfied, rep.satisfied_not_kept)
    if note:
        print(f"  {note}")
    return 0


def _say_what_was_kept(out: str, seeds: range) -> None:
    """After Ctrl-C: how many of the jobs are stored (kept) and how to go on."""
    import sys

    from strelc.diagnostics import StrelError
    from strelc.learn.store import load_dataset

    try:
        stored = len(load_dataset(out).done() & set(seeds))
    except StrelError:  # interrupted before the dataset existed
        stored = 0
    print(f"strelc dataset: stopped; {stored} of {len(seeds)} jobs are stored in {out} (the jobs running were "
          "dropped); run the same command again to continue", file=sys.stderr)


def parse_options(items: list[str]) -> tuple[tuple[str, object], ...]:
    """``KEY=VALUE`` strings -> sorted (key, int | float | str) pairs."""
    from strelc.diagnostics import StrelError

    out: dict[str, object] = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise StrelError(f"strelc dataset: --option expects KEY=VALUE, got '{item}'")
        parsed: object = value
        for kind in (int, float):
            try:
                parsed = kind(value)
                break
            except ValueError:
                continue
        out[key.strip()] = parsed
    return tuple(sorted(out.items()))


def format_summary(s: dict[str, Any]) -> str:
    lines = [f"{s['dir']}: scenario {s['scenario']}, method {s['method']}",
             f"  jobs: {s['done']} done of {s['planned']} planned; {s['ok']} ok, {s['failed']} failed",
             f"  kept (smooth robustness >= 0.001): {s['kept']} ({100 * float(s['success_rate_smooth']):.1f}%)",
             f"  satisfied (exact robustness > 0): {s['satisfied']} ({100 * float(s['success_rate']):.1f}%)"]
    from strelc.learn.generate import keep_note

    note = keep_note(int(s["kept"]), int(s["satisfied"]), int(s.get("satisfied_not_kept", 0)))
    if note:
        lines.append(f"  {note}")
    for key, label in (("robustness", "smooth robustness"), ("exact_robustness", "exact robustness"),
                       ("seconds", "seconds per run")):
        st = s[key]
        if isinstance(st, dict):
            lines.append(f"  {label}: mean {st['mean']:.4g}, median {st['median']:.4g}, "
                         f"min {st['min']:.4g}, max {st['max']:.4g}")
    errors = s.get("errors") or {}
    for msg, count in sorted(errors.items(), key=lambda kv: -kv[1])[:5]:
        lines.append(f"  failed x{count}: {msg}")
    lines.append("  " + json.dumps({k: s[k] for k in ("success_rate", "success_rate_smooth", "mean_robustness_kept")}))
    return "\n".join(lines)
