"""Job kinds: registered classes, each saying what a dataset's manifest keeps of it; caches owned by
the scenario they belong to."""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

from strelc.agents import load_scenario
from strelc.learn.dagger import Relabel
from strelc.learn.jobs import KINDS, JobSpec, Solve
from strelc.learn.receding import Receding
from strelc.learn.store import settings_of
from strelc.synth.mpc import RecedingHorizon
from strelc.synth.sqp import SQP

SCENARIO = Path(__file__).resolve().parents[1] / "examples" / "manet" / "scenario.toml"


def test_the_three_kinds_are_registered_by_name() -> None:
    assert KINDS == {"solve": Solve, "mpc": Receding, "relabel": Relabel}


def test_each_kind_writes_the_manifest_settings_it_always_had() -> None:
    mpc = JobSpec.from_file(SCENARIO, Receding(0.06))
    s = settings_of(mpc)
    assert (s["method"], s["backend"], s["options"]) == ("mpc", "jax", {"noise": 0.06})
    assert s["method_config"] == RecedingHorizon().config()
    assert s["method_config"]["replan"] == {"method": "sqp", "iterations": 30, "ftol": 1e-9, "start": "zeros",
                                            "name": "sqp"}
    relabel = settings_of(dataclasses.replace(mpc, kind=Relabel(b"model bytes", iterations=7, fallback="none")))
    assert (relabel["method"], relabel["options"]) == ("relabel", {"fallback": "none", "iterations": 7})
    assert relabel["method_config"] == {"sqp": dataclasses.asdict(SQP(iterations=7)), "fallback": "none"}
    assert relabel["policy_sha256"] == hashlib.sha256(b"model bytes").hexdigest()
    solve = settings_of(JobSpec.from_file(SCENARIO, method="pso", options=(("iterations", 3),)))
    assert (solve["method"], solve["options"], solve["method_config"]["iterations"]) == ("pso", {"iterations": 3}, 3)
    assert JobSpec.from_file(SCENARIO).kind == Solve("pso+sqp") and JobSpec.from_file(SCENARIO).method == "pso+sqp"


def test_a_scenarios_cache_is_its_own() -> None:
    s = load_scenario(SCENARIO)
    made: list[int] = []

    def make() -> int:
        made.append(1)
        return len(made)

    assert s.cached("k", make) == 1 and s.cached("k", make) == 1 and made == [1]
    other = dataclasses.replace(s, horizon=s.horizon - 1)  # a new scenario never sees the old one's objects
    assert other.cached("k", make) == 2
    assert s.fingerprint() == {"name": s.name, "n_agents": 7, "controlled": [1, 2], "horizon": 13,
                               "dynamics": "single_integrator", "spec": s.spec_name}
