"""The paper's Ex. 2 and 3 (Alsalehi et al., CDC 2021, Sec. II) and its Sec. IV discussion, worked by hand.

The paper's Fig. 1 is not available, so the graph below is one consistent with every claim
in the text (agents numbered 1..8 as in the paper; array index = agent - 1):

    types: a3 = a5 = a6 = endDevice (E), a1 = a7 = a8 = coordinator (C), a2 = a4 = router (R)
    edges: 2-3, 2-5, 4-3, 5-6, 6-3, 1-5, 1-6, 7-8              (undirected)

    3 - 2 - 5            hops(3,2) = hops(5,2) = 1, hops(6,2) = 2            (Sec. IV)
    | \\   / |            router 2 has the endDevice neighbours 3 and 5,
    4   6 - 1            router 4 only 3                                     (Sec. IV)
                         coordinator 1 sees only endDevices; 7 - 8 is an isolated pair
    7 - 8                of coordinators                                     (Ex. 2, surround)

Distances used below (hops): d(5,4) = 3 (5-2-3-4), d(6,x) <= 2 for every x in 6's component,
d(1,4) = 3, d(3,x) <= 2 for every x.  rho_max = 1, so every atom is +-1.  A spatial max over
no admissible endpoint is -inf by definition; strelc's finite convention (docs/semantics.md)
gives min(-rho_max, every operand value at that step) = -1 here (all operands are +-1).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import reference as ref

import strelc
from strelc.lower.config import Params

E, C, R = "endDevice", "coordinator", "router"
ROLES = np.array([C, R, E, R, E, E, C, C])  # agents 1..8
EDGES = [(2, 3), (2, 5), (4, 3), (5, 6), (6, 3), (1, 5), (1, 6), (7, 8)]

DECLS = "attribute role: {coordinator, router, endDevice};\n"


def manet() -> ref.Trace:
    adj = np.zeros((1, 8, 8), dtype=bool)
    for a, b in EDGES:
        adj[0, a - 1, b - 1] = adj[0, b - 1, a - 1] = True
    return ref.Trace(signals={}, attributes={"role": ROLES}, adjacency=adj, edges={})


def run(formula: str, semantics: str = "robust", **params: object) -> tuple[np.ndarray, np.ndarray]:
    m = strelc.compile(DECLS + f"spec phi = {formula};\n", semantics=semantics, **params)
    r = m(manet())
    return np.asarray(r.values)[0], np.asarray(r.team)[0]


def reference(formula: str, semantics: str = "robust", empty: str = "strelc", **params: object) -> np.ndarray:
    spec = strelc.check(DECLS + f"spec phi = {formula};\n").spec()
    return ref.evaluate(spec.formula, manet(), Params(semantics=semantics, **params), empty=empty)[0]  # type: ignore[arg-type]


def sig(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


def sigma_routes(rp: int, rm: int, k: float = 1.0) -> float:
    return max(sig(-k * rm), sig(k * (rp - rm)))


def test_graph_distances_match_the_paper() -> None:
    succ = ref.successors(manet(), 0, "hops")
    d = {a: ref.shortest_distances(succ, a - 1) for a in range(1, 9)}
    assert d[3][1] == d[5][1] == 1 and d[6][1] == 2  # hops(3,2) = hops(5,2) = 1 < hops(6,2) = 2
    assert [b + 1 for b, _ in succ[1] if ROLES[b] == E] == [3, 5]  # router 2: endDevices 3 and 5
    assert [b + 1 for b, _ in succ[3] if ROLES[b] == E] == [3]  # router 4: endDevice 3 only
    assert d[5][3] == 3 and d[1][3] == 3


# ---------------------------------------------------------------- Ex. 2: router reach[hops <= 1] endDevice

def test_router_reach_endDevice_robust() -> None:
    # agents 2 and 4 (routers): route 2,3 (or 4,3) gives min(rho2(3), rho1(2)) = min(1, 1) = 1.
    # endDevices 3, 5, 6: the empty route (i = 0, length 0) gives rho2(l) = 1 (no rho1 term).
    # coordinators: i = 0 gives rho2 = -1; any longer route has rho1(l) = -1 in its min -> -1.
    expected = [-1, 1, 1, 1, 1, 1, -1, -1]
    values, team = run("router reach[hops <= 1] endDevice")
    np.testing.assert_array_equal(values, expected)
    np.testing.assert_array_equal(reference("router reach[hops <= 1] endDevice", empty="inf"), expected)
    assert team == -1  # min over agents
    # the original semantics cannot tell agent 2 (two satisfying routes) from agent 4 (one): both 1
    assert values[1] == values[3] == 1


def test_router_reach_endDevice_counting() -> None:
    # Counting, route_count='targets': R+ / R- = admissible targets l' != l whose best route is > 0 / <= 0;
    # value = min(sigma_routes(R+, R-) * rho, sigma_dist<=(d_S(l, l*) / d)), l* the best target.
    # Agent 2: targets 3 (+1), 5 (+1): R+ = 2, R- = 0, sigma_routes = max(1/2, sig(2)) = 0.8808;
    #   the best target 3 is at d_S = 1 = the bound.  The paper's d = 1 gives d_norm = 1, sigma_dist = 0:
    #   value 0, a satisfied bound that scores nothing.  strelc normalises a hop bound half a hop out
    #   (d = 1 + 1/2, docs/semantics.md): d_norm = 2/3, sigma_dist = tanh(2/3) = 0.5828 -> value 0.5828.
    # Agent 4: target 3 (+1): sigma_routes(1, 0) = sig(1) = 0.7311, d_norm = 2/3 -> 0.5828 as well.
    # Agent 1: targets 5, 6 via rho1(1) = -1: R+ = 0, R- = 2, sigma_routes = sig(-2) = 0.1192,
    #   value -1 * 0.1192; l* = 1 itself (d = 0): sigma_dist = tanh(2) = 0.964 -> -0.1192.
    # Agent 3: satisfied by the empty route (rho2(3) = 1); targets 2, 4, 6 all -1 (rho1(3) = -1):
    #   R+ = 0, R- = 3: 1 * sig(-3) = 0.0474; l* = 3 (d = 0) -> min(0.0474, 0.964) = 0.0474.
    # Agent 7: target 8 via rho1(7) = -1: R- = 1, sig(-1) = 0.2689 -> -0.2689 (l* = 7, d = 0).
    values, _ = run("router reach[hops <= 1] endDevice", semantics="counting")
    assert values[1] == pytest.approx(math.tanh(2 / 3), abs=1e-12)
    assert values[3] == pytest.approx(math.tanh(2 / 3), abs=1e-12)
    assert values[0] == pytest.approx(-sig(-2), abs=1e-12)
    assert values[2] == pytest.approx(sig(-3), abs=1e-12)
    assert values[6] == pytest.approx(-sig(-1), abs=1e-12)
    np.testing.assert_allclose(values, reference("router reach[hops <= 1] endDevice", "counting"), atol=1e-12)


def test_route_counting_separates_agents_2_and_4() -> None:
    # hops <= 1 normalises at 1.5 (as hops <= 1.5 and hops < 2, which admit the same routes): the best
    # target sits at d_norm = 1/1.5, sigma_dist = -tanh(k_d (2/3 - 1)) = tanh(k_d / 3); with k_d = 6:
    # tanh(2) = 0.964 > sigma_routes.
    # Agent 2: min(sigma_routes(2, 0) = sig(2) = 0.8808, 0.964) = 0.8808.
    # Agent 4: min(sigma_routes(1, 0) = sig(1) = 0.7311, 0.964) = 0.7311: fewer satisfying routes, lower value.
    values, _ = run("router reach[hops <= 1] endDevice", semantics="counting", k_d=6.0)
    assert values[1] == pytest.approx(sig(2), abs=1e-12)
    assert values[3] == pytest.approx(sig(1), abs=1e-12)
    for same in ("router reach[hops <= 1.5] endDevice", "router reach[hops < 2] endDevice"):
        np.testing.assert_allclose(run(same, semantics="counting", k_d=6.0)[0], values, atol=1e-15)
    np.testing.assert_allclose(values, reference("router reach[hops <= 1.5] endDevice", "counting", k_d=6.0),
                               atol=1e-12)


# ------------------------------------------------------- Sec. IV: endDevice reach[hops <= 2] router

def test_endDevice_reach_router_robust_ignores_distance() -> None:
    # 3 -> 2 and 5 -> 2 (1 hop), 6 -> 5 -> 2 (2 hops, 5 an endDevice): all min(1, 1, ...) = 1.
    values, _ = run("endDevice reach[hops <= 2] router")
    assert values[2] == values[4] == values[5] == 1


def test_endDevice_reach_router_counting() -> None:
    # Agent 3: targets 2 (+1), 4 (+1) at d = 1; 6 (-1, an endDevice), 5 via 6 (-1), 1 via 6 (-1):
    #   R+ = 2, R- = 3: sigma_routes = max(sig(-3), sig(-1)) = 0.2689; l* = 2 (lowest index of the best),
    #   d_norm = 1/2.5 (a hop bound normalises half a hop out): sigma_dist = tanh(1.2) = 0.8337 -> 0.2689.
    # Agent 5: targets 2 (+1); 6, 1, 3 (-1): R+ = 1, R- = 3: max(sig(-3), sig(-2)) = 0.1192; l* = 2 at d = 1
    #   -> min(0.1192, 0.8337) = 0.1192.
    # Agent 6: targets 2 (+1, via 5 or 3), 4 (+1, via 3); 5, 3, 1 (-1): R+ = 2, R- = 3: 0.2689; but l* = 2
    #   is at d_S = 2 = the bound: d_norm = 2/2.5, sigma_dist = tanh(0.4) = 0.3799 -> 0.2689 (the paper's
    #   d = 2 would give d_norm = 1, sigma_dist = 0: value 0).  The distance still matters (the paper's
    #   point): sigma_dist is 0.3799 at agent 6 against 0.8337 at agent 3, whose router is nearer.
    values, _ = run("endDevice reach[hops <= 2] router", semantics="counting")
    assert values[2] == pytest.approx(sig(-1), abs=1e-12)
    assert values[4] == pytest.approx(sig(-2), abs=1e-12)
    assert values[5] == pytest.approx(sig(-1), abs=1e-12)
    np.testing.assert_allclose(values, reference("endDevice reach[hops <= 2] router", "counting"), atol=1e-12)


# ------------------------------------------------------------------ Ex. 2: escape[hops > 2] !endDevice

def test_escape_not_endDevice_canonical() -> None:
    # Canonical escape: max over walks from l and endpoints l' with d_S(l, l') > 2 of the min of rho
    # over the whole walk, l and l' included.  rho = !endDevice.
    # Agent 5: 5 is an endDevice, rho(5) = -1 is in every walk's min; 4 is at d = 3 -> value -1.
    # Agent 6: every agent of its component is within 2 hops: no admissible endpoint -> -inf (literal).
    # Agent 1: rho(1) = 1, but every walk leaves 1 through the endDevices 5 or 6 -> 4 at d = 3 gives -1.
    # Agent 4: 5 and 1 are at d = 3, reached through endDevice 3 -> -1.  Agent 2, 3, 7, 8: no l' beyond 2.
    literal = reference("escape[hops > 2] !endDevice", empty="inf")
    np.testing.assert_array_equal(literal, [-1, -np.inf, -np.inf, -1, -1, -np.inf, -np.inf, -np.inf])
    values, _ = run("escape[hops > 2] !endDevice")
    np.testing.assert_array_equal(values, literal)  # the exact robust default is the definition
    # So the canonical semantics says: violated at 5 AND at 6.  The paper says "satisfied at agent 5
    # because all of the agents in the route 5, 6, 3 are endDevices" and "violated at 6": that reading
    # is `escape[hops > 2] endDevice` (no negation) with the endpoint left out of the min, as the paper's
    # eq. (3) prints it (min over j < tau(l')): route 5, 6, 3, 4 with d(5, 4) = 3 > 2.  See below.


def _escape_endpoint_excluded(rho: np.ndarray, l: int, lo: int) -> float:
    """The paper's printed eq. (3) for escape, read literally: min over the route *before* l'."""
    succ = ref.successors(manet(), 0, "hops")
    dist = ref.shortest_distances(succ, l)
    best = -np.inf
    for w in ref.walks(succ, l, 6):
        if dist[w[-1]] > lo and len(w) > 1:
            best = max(best, min(rho[j] for j in w[:-1]))
    return best


def test_escape_paper_prose_matches_endpoint_excluded_reading() -> None:
    rho = np.where(ROLES == E, 1.0, -1.0)  # endDevice
    assert _escape_endpoint_excluded(rho, 4, 2) == 1  # agent 5: route 5, 6, 3, 4
    assert _escape_endpoint_excluded(rho, 5, 2) == -np.inf  # agent 6: nothing beyond 2 hops
    # ... while the canonical escape of endDevice is violated at 5 too (no endDevice is 3 hops from 5)
    assert reference("escape[hops > 2] endDevice")[4] == -1


# -------------------------------------------------------- Ex. 2: coordinator surround[hops <= 2] endDevice

def test_coordinator_surround_endDevice() -> None:
    # surround = p1 & !(p1 reach[<= 2] !(p1 | p2)) & !escape[> 2] p1 & p1 reach[<= 2] p2, p1 = coordinator.
    # Agent 1: p1 = 1; routes from 1 leave through endDevices 5, 6, so no router is reached through
    #   coordinators: leak = -1, !leak = 1; escape[> 2] coordinator = -1 (4 at d = 3 only through 5 or 6),
    #   !escape = 1; reach endDevice: 1, 5 -> min(1, 1) = 1.  Value min(1, 1, 1, 1) = 1: satisfied.
    # Agents 7, 8: p1 = 1, no leak (!leak = 1), cannot escape (no admissible endpoint: -inf, !escape = +inf;
    #   strelc: -1, !escape = 1), but no endDevice is reachable: last term -1 -> value -1: violated.
    # Every other agent: p1 = -1 -> -1.
    values, _ = run("coordinator surround[hops <= 2] endDevice")
    np.testing.assert_array_equal(values, [1, -1, -1, -1, -1, -1, -1, -1])
    np.testing.assert_array_equal(reference("coordinator surround[hops <= 2] endDevice", empty="inf"),
                                  [1, -1, -1, -1, -1, -1, -1, -1])
    # The classic surround (no extra reach term) is satisfied at 7 and 8, as the paper remarks.
    classic = reference("coordinator & !(coordinator reach[hops <= 2] !(coordinator | endDevice))"
                        " & !escape[hops > 2] coordinator")
    np.testing.assert_array_equal(classic[[0, 6, 7]], [1, 1, 1])
    # The paper prints the escape term without "!": read literally, agent 1 (truly surrounded) would fail.
    literal = reference("coordinator & !(coordinator reach[hops <= 2] !(coordinator | endDevice))"
                        " & escape[hops > 2] coordinator & coordinator reach[hops <= 2] endDevice")
    assert literal[0] == -1


def test_boolean_verdicts_of_the_examples() -> None:
    for text, sat in [("router reach[hops <= 1] endDevice", [0, 1, 1, 1, 1, 1, 0, 0]),
                      ("escape[hops > 2] !endDevice", [0] * 8),
                      ("coordinator surround[hops <= 2] endDevice", [1, 0, 0, 0, 0, 0, 0, 0])]:
        values, team = run(text, semantics="boolean")
        np.testing.assert_array_equal(values, np.array(sat, dtype=bool))
        assert bool(team) is False


def test_counting_team_robustness() -> None:
    # Team value = sigma_ag(Ag+, Ag-) * min over agents (Ag+: value > 0, Ag-: value <= 0), with the paper's
    # eq. (12) as printed: max(1/(1+e^{-k Ag-}), 1/(1+e^{k (Ag- - Ag+)})).
    # router reach[hops <= 1] endDevice (counting): values > 0 at 2, 3, 4, 5, 6; < 0 at 1, 7, 8:
    #   Ag+ = 5, Ag- = 3: sigma_ag = max(sig(3), sig(-2)) = 0.9526; min = -sig(-1) (agents 7, 8) = -0.2689.
    values, team = run("router reach[hops <= 1] endDevice", semantics="counting")
    assert int((values > 0).sum()) == 5
    assert team == pytest.approx(max(sig(3), sig(-2)) * -sig(-1), abs=1e-12)
