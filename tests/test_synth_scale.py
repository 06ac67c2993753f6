"""Synthesis at scale: the ring layouts, the case study at finer steps, the knot parametrisation and
``--method auto``."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from strelc.agents import load_scenario
from strelc.agents.layouts import RING_TEAMS, Ring, fine, windows
from strelc.agents.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
SCALED = ROOT / "examples" / "ring" / "scaled.strel"
CASE = ROOT / "examples" / "manet" / "scenario.toml"


def test_the_scaled_spec_at_13_steps_is_the_case_study() -> None:
    case = load_scenario(CASE)
    data = tomllib.loads(CASE.read_text())
    data["spec"] = {"file": str(SCALED), "name": "phi", "params": {**windows(13), "goal": 0.4}}
    same = scenario_from_dict(data, str(CASE), base=CASE.parent)
    u = np.random.default_rng(0).uniform(-0.2, 0.2, size=(3, *case.zero_controls().shape))
    for beta in (None, 20.0):
        a = case.monitor("numpy", beta=beta)(case.rollout(u)).values
        b = same.monitor("numpy", beta=beta)(same.rollout(u)).values
        np.testing.assert_array_equal(a, b)


def test_fine_steps_scale_the_bound_and_the_windows() -> None:
    s = scenario_from_dict(fine(tomllib.loads(CASE.read_text()), 52, SCALED), str(CASE), base=CASE.parent)
    assert s.horizon == 52 and dict(s.spec_params) == {"T": 52, "T3": 12, "T12": 48, "goal": 0.4}
    assert s.dynamics.bounds is not None and np.allclose(s.dynamics.bounds.hi, 0.05)  # 0.2 x 13 / 52
    with pytest.raises(Exception, match="multiple of 13"):
        windows(50)


def test_ring_layouts_keep_their_agents_apart() -> None:
    for n, c in RING_TEAMS.items():
        ring = Ring(n, c)
        q = ring.starts(seed=3)
        assert q.shape == (n, 2) and ring.roles.count("endDevice") == c
        d = np.linalg.norm(q[:, None] - q[None], axis=-1) + np.eye(n) * 9
        assert d.min() >= 0.3 - 1e-12
        # the endDevices start outside every router and coordinator, which stay clear of the goal disc
        r = np.linalg.norm(q, axis=-1)
        assert r[:c].min() > r[c:].max() and r[c:].min() >= ring.goal + ring.gap - 1e-12
    np.testing.assert_array_equal(Ring(14, 6).starts(1), Ring(14, 6).starts(1))
    assert Ring(7, 2).goal == 0.4 and Ring(100, 50).goal == pytest.approx(0.4 * np.sqrt(50 / 12))
