"""One dataset job: solve the synthesis problem from the initial state of seed i, as plain arrays.

A :class:`JobSpec` carries the scenario *text* and the spec *text* (not paths), so a worker on
another machine (a Dask cluster) needs the package, not the files.  Each worker process loads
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
from typing import TYPE_CHECKING, Any

import numpy as np

from strelc.threads import pin_process

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario

Record = dict[str, Any]


@dataclass(frozen=True)
class JobSpec:
    """Everything a worker needs to run job ``seed``: the scenario and spec texts, the method."""

    scenario_name: str  # the scenario file's name (for messages)
    scenario_text: str
    spec_text: str
    method: str = "pso+sqp"
    backend: str = "jax"
    options: tuple[tuple[str, Any], ...] = ()  # keyword options of the method (e.g. PSO iterations)
    threads: int | None = 1  # pin BLAS/XLA to this many threads per worker process (None: leave alone)
    optimizer: Any = field(default=None, compare=False)  # an Optimizer object instead of `method` (API only)
    policy: bytes = field(default=b"", compare=False, repr=False)  # method relabel: the MODEL.pt it relabels

    @classmethod
    def from_file(cls, path: str | Path, **kw: Any) -> JobSpec:
        from strelc.agents.scenario import load_scenario

        s = load_scenario(path)  # validates (one-line errors) before any job starts
        spec_text = "" if s.spec_file is None else Path(s.spec_file).read_text(encoding="utf-8")
        return cls(Path(path).name, Path(path).read_text(encoding="utf-8"), spec_text, **kw)

    @property
    def scenario_sha256(self) -> str:
        """Of the parsed scenario (keys and values): editing a comment or the layout does not count."""
        data = json.dumps(tomllib.loads(self.scenario_text), sort_keys=True)
        return hashlib.sha256(data.encode()).hexdigest()

    @property
    def spec_sha256(self) -> str:
        return hashlib.sha256(self.spec_text.encode()).hexdigest()


_SCENARIOS: dict[tuple[str, str], Scenario] = {}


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


MPC = "mpc"  # the receding-horizon controller as a job: ``options`` may hold ("noise", sigma)
RELABEL = "relabel"  # DAgger's relabelling of a controller's run (strelc.learn.dagger); ``policy`` holds it


def run_job(spec: JobSpec, seed: int) -> Record:
    """Solve from ``sample_initial(1, seed=seed)[0]`` with ``spec.method`` seeded by ``seed``
    (``mpc``: run the receding-horizon controller in closed loop from there, see :func:`_mpc_job`;
    ``relabel``: SQP from the closed loop of ``spec.policy``, see :func:`strelc.learn.dagger.relabel_job`)."""
    pin_process(spec.threads, torch=spec.backend == "torch")  # one job per core
    t0 = time.perf_counter()
    try:
        from strelc.synth import Problem, solve

        s = scenario_of(spec)
        if spec.method == MPC and spec.optimizer is None:
            return _mpc_job(s, seed, **dict(spec.options))
        if spec.method == RELABEL and spec.optimizer is None:
            from strelc.learn.dagger import relabel_job

            return relabel_job(s, seed, spec.policy, **dict(spec.options))
        problem = Problem.from_scenario(s, seed=seed, backend=spec.backend)
        method = spec.optimizer if spec.optimizer is not None else spec.method
        r = solve(problem, method, seed=seed, **dict(spec.options))
        return solved_record(seed, problem, r, t0)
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


def _mpc_job(s: Scenario, seed: int, noise: float = 0.0) -> Record:
    """One closed-loop receding-horizon run from seed ``seed``'s initial state, under the disturbance
    ``strelc.synth.mpc.disturbance(seed, noise, ...)``; the step-0 plan run blind under the same
    disturbance is kept beside it (``open_loop_*``)."""
    from strelc.synth import EPS_MIN
    from strelc.synth.mpc import RecedingHorizon

    t0 = time.perf_counter()
    run = _CONTROLLERS.setdefault(id(s), RecedingHorizon()).run(s, seed=seed, noise=noise)
    seconds = time.perf_counter() - t0
    smooth, exact, verdict = run.robustness, run.exact_robustness, run.satisfied
    blind = run.open_loop_robustness, run.open_loop_exact_robustness, run.open_loop_satisfied
    assert run.open_loop_positions is not None and None not in blind
    if not np.isfinite(smooth) or np.isnan(exact):
        return failed(seed, "non-finite robustness", seconds)
    return {"seed": seed, "status": "ok", "error": "", "method": MPC,
            "initial": np.asarray(run.positions[0], dtype=np.float64),
            "positions": np.asarray(run.positions, dtype=np.float64),
            "controls": np.asarray(run.controls, dtype=np.float64),
            "robustness": float(smooth), "exact_robustness": float(exact), "satisfied": bool(verdict),
            "kept": bool(smooth >= EPS_MIN), "cost": float(s.cost(run.controls)), "seconds": seconds,
            "compile_seconds": 0.0, "first_seconds": float(run.first_seconds),
            "replan_seconds": float(np.mean(run.step_seconds)) if run.step_seconds else 0.0,
            "open_loop_robustness": float(blind[0]), "open_loop_exact_robustness": float(blind[1]),
            "open_loop_satisfied": bool(blind[2]),
            "open_loop_positions": np.asarray(run.open_loop_positions, dtype=np.float64)}


_CONTROLLERS: dict[int, Any] = {}  # one RecedingHorizon (and its compiled tail objective) per scenario


def _failure(seed: int, e: BaseException, seconds: float) -> Record:
    """A failed job's record: the exception and the line that raised it."""
    last = traceback.extract_tb(e.__traceback__)[-1] if e.__traceback__ else None
    where = f" ({Path(last.filename).name}:{last.lineno})" if last else ""
    message = " ".join(str(e).split()) or type(e).__name__
    return failed(seed, f"{type(e).__name__}: {message}{where}", seconds)
