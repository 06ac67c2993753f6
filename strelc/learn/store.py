"""The dataset directory: ``manifest.json`` plus one ``.npz`` shard per job (docs/learning.md).

    DIR/manifest.json          settings (scenario and spec hashes, semantics, method, version)
    DIR/jobs/seed-000042.npz   job 42: written atomically once it finishes (ok or failed)

A shard exists only complete (written to a temporary file and renamed), so the set of shards
is exactly the set of finished jobs: resuming runs the seeds that have none.  Resuming with
settings different from the manifest's is refused (:func:`open_dataset`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from strelc.diagnostics import StrelError
from strelc.learn.jobs import JobSpec, Record
from strelc.traces import atomic_write

FORMAT = "strelc-dataset"
FORMAT_VERSION = 1
SHARDS = "jobs"
ARRAYS = ("initial", "positions", "controls")
SCALARS = ("robustness", "exact_robustness", "cost", "seconds", "compile_seconds")
FLAGS = ("satisfied", "kept")


class DatasetError(StrelError):
    """A dataset directory that is missing, unreadable, or made with other settings."""


def settings_of(spec: JobSpec) -> dict[str, Any]:
    """What must agree for two runs to belong to one dataset."""
    from strelc import __version__
    from strelc.synth import EPS_MIN

    data = _scenario_facts(spec)
    return {"scenario_sha256": spec.scenario_sha256, "spec_sha256": spec.spec_sha256,
            "semantics": data["semantics"], **spec.kind.settings(), "strelc_version": __version__, "eps_min": EPS_MIN}


def method_config(spec: JobSpec) -> Any:
    """The job kind's effective parameters (defaults included, so a change of defaults is a change)."""
    return spec.kind.config()


def _scenario_facts(spec: JobSpec) -> dict[str, Any]:
    from strelc.learn.features import control_scale
    from strelc.learn.jobs import scenario_of

    s = scenario_of(spec)
    semantics = {k: v for k, v in s.semantics_kwargs().items() if v is not None} | {"gamma": s.gamma}
    return {"u_scale": control_scale(s).tolist(), "semantics": semantics,
            "scenario": s.fingerprint() | {"file": spec.scenario_name}}


@dataclass(frozen=True)
class Dataset:
    """An opened dataset directory."""

    root: Path
    manifest: dict[str, Any]

    @property
    def shard_dir(self) -> Path:
        return self.root / SHARDS

    def shard_path(self, seed: int) -> Path:
        return self.shard_dir / f"seed-{seed:06d}.npz"

    def done(self) -> set[int]:
        """Seeds with a finished shard."""
        out = set()
        for p in self.shard_dir.glob("seed-*.npz"):
            try:
                out.add(int(p.stem.split("-", 1)[1]))
            except ValueError:
                continue
        return out

    def scenario(self) -> Any:
        """The scenario the dataset was made for (rebuilt from the texts kept in the manifest)."""
        from strelc.learn.jobs import scenario_of

        src = self.manifest.get("sources")
        if not src:
            raise DatasetError(f"{self.root}: the manifest keeps no scenario text")
        return scenario_of(JobSpec(src["scenario_name"], src["scenario_text"], src["spec_text"]))

    def failed(self) -> set[int]:
        return {r["seed"] for r in self.records() if r["status"] == "failed"}

    def clean(self) -> None:
        """Remove temporary files a killed run left behind (never a finished shard)."""
        for p in self.shard_dir.glob(".strelc-*"):
            p.unlink(missing_ok=True)

    def write(self, record: Record) -> None:
        """Store one job's record atomically."""
        arrays: dict[str, Any] = {"seed": np.int64(record["seed"]), "status": np.str_(record["status"]),
                                  "error": np.str_(record.get("error", "")),
                                  "method": np.str_(record.get("method", self.manifest["settings"]["method"]))}
        for k in SCALARS:
            arrays[k] = np.float64(record.get(k, np.nan))
        for k in FLAGS:
            arrays[k] = np.bool_(record.get(k, False))
        for k in ARRAYS:
            if k in record:
                arrays[k] = np.asarray(record[k], dtype=np.float64)
        for k, v in record.items():  # a method's own values (e.g. mpc's replan_seconds, open_loop_*)
            if k in arrays:
                continue
            if isinstance(v, bool | int | float):
                arrays[k] = np.bool_(v) if isinstance(v, bool) else np.float64(v)
            elif isinstance(v, np.ndarray):
                arrays[k] = np.asarray(v, dtype=np.float64)
        atomic_write(self.shard_path(int(record["seed"])), lambda f: np.savez(f, **arrays))

    def records(self, seeds: Iterable[int] | None = None) -> list[Record]:
        """The stored records (sorted by seed), arrays as NumPy, scalars as Python values."""
        wanted = sorted(self.done() if seeds is None else seeds)
        return [read_shard(self.shard_path(s)) for s in wanted]

    def arrays(self, kept_only: bool = True) -> dict[str, np.ndarray]:
        """Stacked arrays of the ok (or kept) jobs: seed (M,), initial (M, N, 2), positions (M, T, N, 2),
        controls (M, H, nc, 2), and the scalar columns (M,)."""
        rows = [r for r in self.records() if r["status"] == "ok" and (r["kept"] or not kept_only)]
        if not rows:
            raise DatasetError(f"{self.root}: no {'kept' if kept_only else 'successful'} jobs in the dataset")
        out = {"seed": np.array([r["seed"] for r in rows], dtype=np.int64)}
        for k in (*ARRAYS, *SCALARS, *FLAGS):
            out[k] = np.stack([np.asarray(r[k]) for r in rows])
        return out


def read_shard(path: Path) -> Record:
    try:
        with np.load(path, allow_pickle=False) as z:
            rec: Record = {k: z[k] for k in z.files}
    except (OSError, ValueError) as e:
        raise DatasetError(f"{path}: cannot read the shard ({e})") from e
    for k in ("seed",):
        rec[k] = int(rec[k])
    for k in ("status", "error", "method"):
        rec[k] = str(rec[k])
    for k in SCALARS:
        rec[k] = float(rec[k])
    for k in FLAGS:
        rec[k] = bool(rec[k])
    for k, v in rec.items():
        if isinstance(v, np.ndarray) and v.ndim == 0:
            rec[k] = v.item()
    return rec


def _read_manifest(root: Path) -> dict[str, Any]:
    path = root / "manifest.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as e:
        raise DatasetError(f"{root}: no dataset here (no manifest.json; make one with `strelc dataset`)") from e
    except (OSError, ValueError) as e:
        raise DatasetError(f"{path}: cannot read the manifest ({e})") from e
    if data.get("format") != FORMAT:
        raise DatasetError(f"{path}: not a strelc dataset manifest")
    return data  # type: ignore[no-any-return]


def load_dataset(root: str | os.PathLike[str]) -> Dataset:
    """Open an existing dataset directory (one-line error when there is none)."""
    root = Path(root)
    return Dataset(root, _read_manifest(root))


def open_dataset(root: str | os.PathLike[str], spec: JobSpec, seeds: Iterable[int]) -> Dataset:
    """Create ``root`` for ``spec``, or reopen it after checking that its settings are ``spec``'s."""
    root = Path(root)
    settings = settings_of(spec)
    seeds = sorted(set(seeds))
    if (root / "manifest.json").exists():
        manifest = _read_manifest(root)
        mismatch = _differences(manifest.get("settings", {}), settings)
        if mismatch:
            raise DatasetError(f"{root}: the dataset was made with other settings ({mismatch}); "
                               "use another --out, or the same settings to resume")
        manifest["seeds"] = sorted(set(manifest.get("seeds", [])) | set(seeds))
        manifest.setdefault("sources", _sources(spec))  # (manifests of the first version lacked them)
    else:
        if root.exists() and not root.is_dir():
            raise DatasetError(f"{root}: exists and is not a directory")
        if root.is_dir() and any(root.iterdir()):
            raise DatasetError(f"{root}: the directory is not empty and holds no dataset (pick another --out)")
        manifest = {"format": FORMAT, "version": FORMAT_VERSION, "settings": settings,
                    **_scenario_facts(spec), "seeds": seeds,
                    "sources": _sources(spec),
                    "seed_rule": "job i solves from scenario.sample_initial(1, seed=i)[0] with the optimiser seeded i"}
    data = Dataset(root, manifest)
    data.shard_dir.mkdir(parents=True, exist_ok=True)
    text = json.dumps(manifest, indent=1, sort_keys=True)
    atomic_write(root / "manifest.json", lambda f: f.write(text + "\n"), mode="w")
    return data


def _sources(spec: JobSpec) -> dict[str, str]:
    return {"scenario_name": spec.scenario_name, "scenario_text": spec.scenario_text, "spec_text": spec.spec_text}


def _differences(old: Mapping[str, Any], new: Mapping[str, Any]) -> str:
    names = {"scenario_sha256": "scenario file", "spec_sha256": "spec file"}
    diffs = []
    for k in sorted(set(old) | set(new)):
        if old.get(k) == new.get(k) or (k == "method_config" and old.get("method") != new.get("method")):
            continue
        if k in names:
            diffs.append(f"the {names[k]} changed")
            continue
        a, b = _flat(old.get(k), k), _flat(new.get(k), k)
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                diffs.append(f"{key} {_short(a.get(key))} there, {_short(b.get(key))} now")
    return "; ".join(diffs)


def _flat(v: Any, prefix: str) -> dict[str, Any]:
    """Nested dicts as dotted keys, so a message names the one parameter that differs."""
    if not isinstance(v, Mapping) or not v:
        return {prefix: v}
    out: dict[str, Any] = {}
    for k, x in v.items():
        out |= _flat(x, f"{prefix}.{k}")
    return out


def _short(v: Any) -> str:
    return json.dumps(v, sort_keys=True) if not isinstance(v, str) else repr(v)
