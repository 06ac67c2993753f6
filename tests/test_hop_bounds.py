"""Counting semantics on hop bounds: a target exactly at a whole bound keeps a margin (docs/semantics.md,
"integer distances").  Hand-worked on the path drone 0 - drone 1 - relay 2."""

from __future__ import annotations

import math

import numpy as np
import pytest

import strelc
from strelc.traces import Trace

DECLS = "attribute role: {drone, relay};\nsignal x;\n"


def path() -> Trace:
    adj = np.zeros((1, 3, 3), dtype=bool)
    for a, b in ((0, 1), (1, 2)):
        adj[0, a, b] = adj[0, b, a] = True
    return Trace(signals={"x": np.array([[3.0, 2.0, 1.0]])}, attributes={"role": np.array(["drone", "drone", "relay"])},
                 adjacency=adj, edges={})


def counting(formula: str, **params: float) -> np.ndarray:
    m = strelc.compile(DECLS + f"spec mission = {formula};\n", semantics="counting", **params)
    return np.asarray(m(path()).values)[0]


def sig(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


def test_relay_exactly_at_the_hop_bound_scores_above_zero() -> None:
    # Agent 0: targets 1 (-1) and 2 (+1): R+ = R- = 1, sigma_routes = max(sig(-1), sig(0)) = 0.5; the
    # value is 1 (the relay); l* = 2 at d_S = 2 = the bound.  The paper's d = 2 gives d_norm = 1 and
    # sigma_dist = 0 (value 0); d = 2 + 1/2 gives d_norm = 0.8, sigma_dist = tanh(2 * 0.2) = 0.3799.
    v = counting("somewhere[hops <= 2] relay")
    assert v[0] == pytest.approx(min(0.5, math.tanh(0.4)), abs=1e-12)
    assert v[0] > 0.3
    # Agent 1: targets 0 (-1), 2 (+1) at d_S = 1: min(0.5, tanh(2 * (1 - 1/2.5))) = 0.5.
    assert v[1] == pytest.approx(0.5, abs=1e-12)
    # every bound admitting the hop counts 0..2 scores the same
    for same in ("somewhere[hops < 3] relay", "somewhere[hops <= 2.5] relay", "somewhere[hops in [0, 2]] relay"):
        np.testing.assert_allclose(counting(same), v, atol=1e-15)


def test_escape_at_its_lower_hop_bound_scores_above_zero() -> None:
    # escape[hops >= 2] (x > 0) from 0: the only admissible endpoint is 2 (d_S = 2), W = min(3, 2, 1) = 1,
    # R+ = 1, R- = 0: sigma_routes = sig(1) = 0.7311.  d = 2 - 1/2: d_norm = 4/3, sigma_dist^> =
    # tanh(2 / 3) = 0.5828 (the paper's d = 2: tanh(0) = 0).
    v = counting("escape[hops >= 2] (x > 0)")
    assert v[0] == pytest.approx(min(sig(1), math.tanh(2 / 3)), abs=1e-12)
    np.testing.assert_allclose(counting("escape[hops > 1] (x > 0)"), v, atol=1e-15)


def test_exact_team_robustness_of_a_satisfied_hop_bound_is_not_zero() -> None:
    # what synth reported as "-0.0000 (exact)": the team value of a satisfied spec
    m = strelc.compile(DECLS + "spec mission = drone -> somewhere[hops <= 2] relay;\n", semantics="counting")
    assert float(np.asarray(m(path()).team)[0]) > 0.1
