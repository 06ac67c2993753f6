"""Dataset generation (the paper's Sec. IV): solve from many seeded initial states, store every run.

``generate(spec, out, seeds, executor)`` opens (or resumes) the dataset directory, runs the
seeds that have no shard yet on the executor, and writes each record as it arrives.  A
progress bar shows done / kept / failed.  Interrupting it loses at most the jobs in flight.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from strelc.learn.executors import Executor, SerialExecutor
from strelc.learn.jobs import JobSpec, run_job
from strelc.learn.store import Dataset, open_dataset


@dataclass(frozen=True)
class Report:
    """What one ``generate`` call did: jobs run now, and the dataset's totals afterwards."""

    ran: int
    skipped: int
    total: int
    ok: int
    kept: int
    failed: int
    satisfied: int = 0
    satisfied_not_kept: int = 0


def generate(spec: JobSpec, out: str | os.PathLike[str], seeds: Iterable[int], executor: Executor | None = None,
             progress: bool = True, retry_failed: bool = False, desc: str = "dataset") -> Report:
    """Run the jobs of ``seeds`` that are not stored in ``out`` yet (see the module doc)."""
    seeds = sorted(set(int(s) for s in seeds))
    data = open_dataset(out, spec, seeds)
    data.clean()
    done = data.done()
    if retry_failed:
        done -= data.failed() & set(seeds)
    todo = [s for s in seeds if s not in done]
    counts = _counts(data, [s for s in seeds if s in done])
    bar = _bar(len(seeds), len(seeds) - len(todo), progress, desc)
    _postfix(bar, counts)
    ran = 0
    try:
        with executor or SerialExecutor() as ex:
            for rec in ex.imap(run_job, spec, todo):
                data.write(rec)
                ran += 1
                _count(counts, rec)
                bar.update(1)
                _postfix(bar, counts)
    finally:
        bar.close()
    final = _counts(data, seeds)
    return Report(ran=ran, skipped=len(seeds) - len(todo), total=len(seeds), ok=final["ok"], kept=final["kept"],
                  failed=final["failed"], satisfied=final["satisfied"], satisfied_not_kept=final["satisfied_not_kept"])


def _counts(data: Dataset, seeds: list[int]) -> dict[str, int]:
    counts = {"ok": 0, "kept": 0, "failed": 0, "satisfied": 0, "satisfied_not_kept": 0}
    for rec in data.records(s for s in seeds if data.shard_path(s).exists()):
        _count(counts, rec)
    return counts


def _count(counts: dict[str, int], rec: dict[str, Any]) -> None:
    if rec["status"] == "ok":
        counts["ok"] += 1
        counts["kept"] += int(bool(rec["kept"]))
        counts["satisfied"] += int(bool(rec["satisfied"]))
        counts["satisfied_not_kept"] += int(bool(rec["satisfied"]) and not rec["kept"])
    else:
        counts["failed"] += 1


def _bar(total: int, initial: int, enabled: bool, desc: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, disable=not enabled, unit="job", dynamic_ncols=True,
                desc=desc, smoothing=0.05)


def _postfix(bar: Any, counts: dict[str, int]) -> None:
    bar.set_postfix(kept=counts["kept"], failed=counts["failed"], refresh=False)


def summarize(data: Dataset) -> dict[str, Any]:
    """Counts, success rates and robustness statistics of a dataset (``strelc dataset --summary``)."""
    recs = data.records()
    ok = [r for r in recs if r["status"] == "ok"]
    out: dict[str, Any] = {"dir": str(data.root), "scenario": data.manifest.get("scenario", {}).get("name"),
                           "method": data.manifest["settings"]["method"],
                           "planned": len(data.manifest.get("seeds", [])), "done": len(recs), "ok": len(ok),
                           "failed": len(recs) - len(ok), "kept": sum(r["kept"] for r in ok),
                           "satisfied": sum(r["satisfied"] for r in ok),
                           "satisfied_not_kept": sum(bool(r["satisfied"]) and not r["kept"] for r in ok)}
    from strelc.learn.closed_loop import rates

    out |= {"success_rate": 0.0, "success_rate_smooth": 0.0}
    col = {k: np.array([r[k] for r in ok]) for k in ("robustness", "exact_robustness", "satisfied")}
    out |= {k: v for k, v in rates(col["robustness"], col["exact_robustness"], col["satisfied"],
                                   failed=out["failed"]).items() if k in ("success_rate", "success_rate_smooth")}
    for key in ("robustness", "exact_robustness", "seconds"):
        v = np.array([r[key] for r in ok], dtype=np.float64)
        out[key] = {"mean": float(v.mean()), "median": float(np.median(v)), "min": float(v.min()),
                    "max": float(v.max())} if len(v) else None
    kept = np.array([r["robustness"] for r in ok if r["kept"]])
    out["mean_robustness_kept"] = float(kept.mean()) if len(kept) else None
    errors: dict[str, int] = {}
    for r in recs:
        if r["status"] != "ok":
            errors[r["error"]] = errors.get(r["error"], 0) + 1
    out["errors"] = errors
    return out


#: Fewer kept runs than this and ``strelc train`` says so (a quarter goes to validation).
FEW_KEPT = 50


def keep_note(kept: int, satisfied: int, satisfied_not_kept: int) -> str | None:
    """Why fewer runs are kept than satisfied, and how to learn from the satisfied ones; None when
    the kept set is neither small nor far smaller than the satisfied one."""
    if satisfied_not_kept == 0 or (kept >= FEW_KEPT and kept >= satisfied / 2):
        return None
    return (f"{satisfied_not_kept} of the {satisfied} satisfied runs are not kept: their smooth robustness is below "
            f"eps_min = 0.001 (the smoothing sits up to ln(n)/beta below the exact value); strelc train learns "
            f"from the {kept} kept runs unless given --keep strict (the satisfied runs)")
