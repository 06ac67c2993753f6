"""One dataset job: from the initial state of seed i, what the job's kind does (solve the synthesis
problem, run the receding horizon, relabel a controller's run), as plain arrays.

A :class:`JobSpec` carries the scenario *text* and the spec *text* (not paths) and a job kind, so
a worker on another machine (a Dask cluster) needs the package, not the files.  The kinds are
small classes registered in :data:`KINDS`: :class:`Solve` here, the receding horizon in
:mod:`strelc.learn.receding`, DAgger's relabelling in :mod:`strelc.learn.dagger`.  Each worker process loads
the scenario once and keeps it (the compiled jax objective is cached on the Scenario object,
so only the first job of a process pays the compile).  ``run_job(spec, seed)`` never raises
for a failed solve: the record says ``status = "failed"`` with the error.
"""

from __future__ import annotations

import atexit
import hashlib
import json
import shutil
import tempfile
import time
import tomllib
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, TypeVar

import numpy as np

from strelc.threads import pin_process

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario

Record = dict[str, Any]


class JobKind(Protocol):
    """What one job does from a start (registered by its ``kind``: :data:`KINDS`).

    ``run(scenario, seed)`` returns the job's record (it may raise: :func:`run_job` records the
    failure); ``config()`` the effective parameters, defaults included; ``settings()`` what a
    dataset's manifest keeps of the kind (``method``, ``backend``, ``options``, ``method_config``:
    two runs belong to one dataset only where these agree)."""

    kind: ClassVar[str]

    @property
    def backend(self) -> str: ...  # the objective's ("torch" pins torch's threads too)

    @property
    def name(self) -> str: ...  # the manifest's "method"

    def run(self, scenario: Scenario, seed: int) -> Record: ...

    def config(self) -> Any: ...

    def settings(self) -> dict[str, Any]: ...


KINDS: dict[str, type[JobKind]] = {}
K = TypeVar("K", bound=JobKind)


def register(cls: type[K]) -> type[K]:
    """Register a job kind by its ``kind`` (one class per name)."""
    if KINDS.get(cls.kind, cls) is not cls:
        raise ValueError(f"a job kind '{cls.kind}' is registered already ({KINDS[cls.kind].__qualname__})")
    KINDS[cls.kind] = cls
    return cls


def kind_settings(kind: JobKind, options: dict[str, Any]) -> dict[str, Any]:
    """The manifest settings of ``kind`` with these ``options``."""
    return {"method": kind.name, "backend": kind.backend, "options": options, "method_config": kind.config()}


@register
@dataclass(frozen=True)
class Solve:
    """Solve the synthesis problem from ``sample_initial(1, seed=seed)[0]`` with ``method`` (or
    ``optimizer``, an Optimizer object: API only) seeded by ``seed``."""

    kind: ClassVar[str] = "solve"
    method: str = "pso+sqp"
    options: tuple[tuple[str, Any], ...] = ()  # keyword options of the method (e.g. PSO iterations)
    backend: str = "jax"
    optimizer: Any = field(default=None, compare=False)

    @property
    def name(self) -> str:
        opt = self.optimizer
        return self.method if opt is None else str(getattr(opt, "name", type(opt).__name__))

    def run(self, scenario: Scenario, seed: int) -> Record:
        from strelc.synth import Problem, solve

        t0 = time.perf_counter()
        problem = Problem.from_scenario(scenario, seed=seed, backend=self.backend)
        r = solve(problem, self.method if self.optimizer is None else self.optimizer, seed=seed, **dict(self.options))
        return solved_record(seed, problem, r, t0)

    def config(self) -> Any:
        import dataclasses

        from strelc.synth import get_method

        opt = self.optimizer if self.optimizer is not None else get_method(self.method, **dict(self.options))
        if dataclasses.is_dataclass(opt) and not isinstance(opt, type):
            return json.loads(json.dumps(dataclasses.asdict(opt), default=str))
        return type(opt).__name__

    def settings(self) -> dict[str, Any]:
        return kind_settings(self, dict(self.options))


@dataclass(frozen=True)
class JobSpec:
    """Everything a worker needs to run job ``seed``: the scenario and spec texts and the job's kind."""

    scenario_name: str  # the scenario file's name (for messages)
    scenario_text: str
    spec_text: str
    kind: JobKind = field(default_factory=Solve)
    threads: int | None = 1  # pin BLAS/XLA to this many threads per worker process (None: leave alone)

    @classmethod
    def from_file(cls, path: str | Path, kind: JobKind | None = None, threads: int | None = 1,
                  **solve: Any) -> JobSpec:
        """The spec of the scenario file ``path``; ``kind`` (default: :class:`Solve` of the keywords
        ``method``, ``options``, ``backend``, ``optimizer``)."""
        from strelc.agents.scenario import load_scenario

        s = load_scenario(path)  # validates (one-line errors) before any job starts
        spec_text = "" if s.spec_file is None else Path(s.spec_file).read_text(encoding="utf-8")
        if kind is not None and solve:
            raise TypeError(f"give a job kind or the keywords of Solve, not both ({', '.join(solve)})")
        return cls(Path(path).name, Path(path).read_text(encoding="utf-8"), spec_text,
                   Solve(**solve) if kind is None else kind, threads)

    @property
    def method(self) -> str:
        return self.kind.name

    @property
    def scenario_sha256(self) -> str:
        """Of the parsed scenario (keys and values): editing a comment or the layout does not count."""
        data = json.dumps(tomllib.loads(self.scenario_text), sort_keys=True)
        return hashlib.sha256(data.encode()).hexdigest()

    @property
    def spec_sha256(self) -> str:
        return hashlib.sha256(self.spec_text.encode()).hexdigest()


_SCENARIOS: dict[tuple[str, str], Scenario] = {}  # this process's scenarios, by the hashes of their texts


def scenario_of(spec: JobSpec) -> Scenario:
    """The spec's scenario, loaded once per process (the spec text written to a private file)."""
    key = (spec.scenario_sha256, spec.spec_sha256)
    if key not in _SCENARIOS:
        from strelc.agents.scenario import scenario_from_dict

        data = tomllib.loads(spec.scenario_text)
        folder = Path(tempfile.mkdtemp(prefix="strelc-job-"))
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
        if "spec" in data and "file" in data["spec"]:
            spec_path = folder / Path(str(data["spec"]["file"])).name
            spec_path.write_text(spec.spec_text, encoding="utf-8")
            data["spec"]["file"] = str(spec_path)
        _SCENARIOS[key] = scenario_from_dict(data, spec.scenario_name, base=folder, text=spec.scenario_text)
    return _SCENARIOS[key]


def failed(seed: int, error: str, seconds: float = 0.0) -> Record:
    return {"seed": seed, "status": "failed", "error": error, "seconds": seconds}


def run_job(spec: JobSpec, seed: int) -> Record:
    """``spec.kind.run`` from seed ``seed``'s start; a failure (an exception) is recorded, never raised."""
    pin_process(spec.threads, torch=spec.kind.backend == "torch")  # one job per core
    t0 = time.perf_counter()
    try:
        return spec.kind.run(scenario_of(spec), seed)
    except Exception as e:  # a failed job is data, not a crash of the run
        return _failure(seed, e, time.perf_counter() - t0)


def solved_record(seed: int, problem: Any, r: Any, t0: float) -> Record:
    """The record of an optimiser's Result ``r`` for ``problem`` (a failure when a value is not finite)."""
    from strelc.synth import EPS_MIN

    values = {"robustness": r.robustness, "exact_robustness": r.exact_robustness, "cost": r.cost}
    # the exact robustness may be infinite (an empty set under the definition's semantics); NaN is a failure
    bad = [k for k, v in values.items() if (np.isnan(v) if k == "exact_robustness" else not np.isfinite(v))]
    if bad or not np.all(np.isfinite(r.controls)):
        what = ", ".join(bad) if bad else "controls"
        return failed(seed, f"non-finite {what}", time.perf_counter() - t0)
    return {"seed": seed, "status": "ok", "error": "", "method": r.method,
            "initial": np.asarray(problem.initial, dtype=np.float64),
            "positions": np.asarray(r.trace.positions, dtype=np.float64),
            "controls": np.asarray(r.controls, dtype=np.float64),
            "robustness": float(r.robustness), "exact_robustness": float(r.exact_robustness),
            "satisfied": bool(r.satisfied), "kept": bool(r.robustness >= EPS_MIN), "cost": float(r.cost),
            "seconds": float(r.seconds), "compile_seconds": float(r.compile_seconds)}


def _failure(seed: int, e: BaseException, seconds: float) -> Record:
    """A failed job's record: the exception and the line that raised it."""
    last = traceback.extract_tb(e.__traceback__)[-1] if e.__traceback__ else None
    where = f" ({Path(last.filename).name}:{last.lineno})" if last else ""
    message = " ".join(str(e).split()) or type(e).__name__
    return failed(seed, f"{type(e).__name__}: {message}{where}", seconds)
