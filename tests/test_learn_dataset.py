"""Dataset generation: executors agree, a killed run resumes exactly, failures are recorded, manifests guard."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from strelc.learn import DaskExecutor, DatasetError, JobSpec, LocalExecutor, SerialExecutor, generate, load_dataset
from strelc.learn.generate import summarize

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "examples" / "manet" / "scenario.toml"
TINY = (("iterations", 2), ("particles", 6))  # a few-millisecond PSO on the torch objective (no jit compile)


def tiny_spec(**kw: object) -> JobSpec:
    return JobSpec.from_file(SCENARIO, method="pso", backend="torch", options=TINY, **kw)  # type: ignore[arg-type]


def columns(root: Path) -> dict[str, np.ndarray]:
    recs = load_dataset(root).records()
    keys = ("seed", "initial", "positions", "controls", "robustness", "exact_robustness", "satisfied", "cost")
    return {k: np.stack([np.asarray(r[k]) for r in recs]) for k in keys}


def assert_same(a: Path, b: Path) -> None:
    ca, cb = columns(a), columns(b)
    for k in ca:
        np.testing.assert_array_equal(ca[k], cb[k], err_msg=k)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "ds"
    rep = generate(tiny_spec(threads=None), out, range(6), SerialExecutor(), progress=False)
    assert (rep.ran, rep.ok, rep.failed) == (6, 6, 0)
    return out


def test_local_processes_and_dask_give_the_same_dataset(reference: Path, tmp_path: Path) -> None:
    generate(tiny_spec(), tmp_path / "local", range(6), LocalExecutor(2), progress=False)
    assert_same(reference, tmp_path / "local")
    generate(tiny_spec(), tmp_path / "dask", range(6), DaskExecutor(workers=1), progress=False)
    assert_same(reference, tmp_path / "dask")
    rec = load_dataset(tmp_path / "dask").records([3])[0]
    assert rec["positions"].shape == (14, 7, 2) and rec["controls"].shape == (13, 2, 2)
    assert rec["positions"].dtype == np.float64 and rec["seed"] == 3 and rec["status"] == "ok"


def test_a_killed_run_resumes_with_nothing_lost_or_duplicated(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "ds"
    n = 40
    cmd = [sys.executable, "-c", "from strelc.cli import entry; entry()", "dataset", str(SCENARIO), "-n", str(n),
           "--out", str(out), "--method", "pso", "--backend", "torch", "--option", "iterations=2",
           "--option", "particles=6", "--executor", "serial", "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(list((out / "jobs").glob("seed-*.npz"))) < 3:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = {p.name for p in (out / "jobs").glob("seed-*.npz")}
    assert 3 <= len(before) < n, "the run was not killed part-way"
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert f"{len(before)} already stored" in r.stdout
    names = sorted(p.name for p in (out / "jobs").iterdir())
    assert names == [f"seed-{i:06d}.npz" for i in range(n)]  # each seed once, no temporary file left
    for rec in load_dataset(out).records(range(6)):  # the same values as an uninterrupted run
        ref = load_dataset(reference).records([rec["seed"]])[0]
        np.testing.assert_array_equal(rec["controls"], ref["controls"])
        assert rec["robustness"] == ref["robustness"]


class Flaky:
    """A plug-in optimiser that raises on seed 1, returns non-finite controls on seed 2, else PSO."""

    name = "flaky"
    particles = 6  # solve() warms the objective up on a batch of this size

    def minimize(self, problem, seed=None, callback=None, x0=None):  # type: ignore[no-untyped-def]
        from strelc.synth import PSO

        if seed == 1:
            raise RuntimeError("solver exploded")
        if seed == 2:
            return problem.result(np.full(problem.dim, np.nan), self.name)
        return PSO(particles=6, iterations=2).minimize(problem, seed=seed)


def test_a_failed_job_is_recorded_and_the_others_run(tmp_path: Path) -> None:
    spec = JobSpec.from_file(SCENARIO, backend="torch", optimizer=Flaky(), threads=None)
    rep = generate(spec, tmp_path / "ds", range(4), SerialExecutor(), progress=False)
    assert (rep.ok, rep.failed) == (2, 2)
    recs = {r["seed"]: r for r in load_dataset(tmp_path / "ds").records()}
    assert recs[1]["status"] == "failed" and "RuntimeError: solver exploded" in recs[1]["error"]
    assert recs[2]["status"] == "failed" and "non-finite" in recs[2]["error"]
    assert recs[0]["status"] == recs[3]["status"] == "ok"
    s = summarize(load_dataset(tmp_path / "ds"))
    assert s["failed"] == 2 and s["ok"] == 2 and sum(s["errors"].values()) == 2


def test_resuming_with_other_settings_is_refused(reference: Path) -> None:
    other = JobSpec.from_file(SCENARIO, method="pso", backend="torch", options=(("iterations", 3),))
    with pytest.raises(DatasetError, match=r"other settings \(method_config.iterations 2 there, 3 now; "):
        generate(other, reference, range(6), SerialExecutor(), progress=False)
    from strelc.synth import PSO

    same_name = JobSpec.from_file(SCENARIO, backend="torch", optimizer=PSO(particles=6, iterations=3))
    with pytest.raises(DatasetError, match="method_config"):  # the same method name with other parameters
        generate(same_name, reference, range(6), SerialExecutor(), progress=False)
    rep = generate(tiny_spec(threads=None), reference, range(6), SerialExecutor(), progress=False)
    assert (rep.ran, rep.skipped) == (0, 6)


def test_summary_counts(reference: Path) -> None:
    s = summarize(load_dataset(reference))
    assert (s["done"], s["ok"], s["failed"]) == (6, 6, 0)
    assert 0 <= s["success_rate"] <= 1 and s["robustness"]["min"] <= s["robustness"]["max"]
