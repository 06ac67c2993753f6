"""Team layouts for scaling studies: the case study grown to many agents, and sampled more finely.

``Ring(n_agents, n_controlled)`` is the case-study problem at another team size: the controlled
endDevices start outside a ring (for large teams, a few staggered rings) of routers and
coordinators and must reach the goal disc in the middle by the end, connected to a router from
step 3 and never closer than 0.15 to anybody (``examples/ring/scaled.strel``, the case-study spec
with its windows and goal radius as parameters).  The goal disc grows with the controlled team
so that its agents fit with room to spare (about a seventh of the disc covered by their 0.15-wide
discs);
routers and coordinators sit ``spacing`` apart along a ring, so that an endDevice passes between
two of them with room to spare, each moved by ``jitter`` (1e-4) of seeded normal noise, the same for
every start seed: on exact circles some Voronoi and proximity edges lie exactly on the rule's
boundary, and the last bit of a distance, which each compiled program may round its own way,
decided them, so the same seed gave other controls in another process.  ``RING_TEAMS`` are the
sizes ``benchmarks/synth_scale.py`` runs.

``fine(scenario_dict, H)`` is the case study at horizon H instead of 13: the control bound scaled
by 13 / H (the same distances reachable) and the spec's windows by H / 13.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from strelc.diagnostics import StrelError

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario

RING_TEAMS: dict[int, int] = {7: 2, 14: 6, 26: 12, 46: 24, 100: 50}  # agents: controlled endDevices
CASE_HORIZON = 13
SEMANTICS = {"name": "counting", "beta": 20.0, "rho_max": 4.0, "k_d": 2.0, "k_R": 1.0, "k_ag": 1.0}  # the case study's


def windows(horizon: int) -> dict[str, int]:
    """The case-study spec's window ends at horizon H: G[0, H], G[3H/13, H], F[12H/13, H]."""
    if horizon % CASE_HORIZON:
        raise StrelError(f"the case study's windows scale to a horizon that is a multiple of 13, got {horizon}")
    k = horizon // CASE_HORIZON
    return {"T": horizon, "T3": 3 * k, "T12": 12 * k}


@dataclass(frozen=True)
class Ring:
    """The ring layout of ``n_agents`` agents, the first ``n_controlled`` of them the controlled
    endDevices (see the module doc); positions in the plane around the goal at the origin.  ``jitter``
    moves the routers and coordinators off their exact circles by a fixed draw so that no graph edge
    sits exactly on its rule's boundary (0: the exact circles, whose ties make runs differ between
    processes)."""

    n_agents: int
    n_controlled: int
    spacing: float = 0.5  # between neighbouring routers/coordinators on a ring (an endDevice passes between)
    gap: float = 0.45  # from the goal disc to the first ring, and between rings
    separation: float = 0.3  # between the endDevices' drawn starts (twice the spec's 0.15)
    depth: float = 0.5  # width of the annulus the starts are drawn from
    jitter: float = 1e-4  # std of the fixed noise on the routers/coordinators (breaks exact ties; 0: exact circles)

    def __post_init__(self) -> None:
        if not 1 <= self.n_controlled < self.n_agents:
            raise StrelError(f"a ring needs 1 <= n_controlled < n_agents, got {self.n_controlled} of {self.n_agents}")

    @property
    def goal(self) -> float:
        """The goal disc's radius: the case study's 0.4 up to 6 endDevices, then growing with sqrt(n_controlled)
        so that their 0.15-wide discs cover about a seventh of it."""
        return max(0.4, 0.2 * math.sqrt(self.n_controlled) - 0.075)

    def infrastructure(self) -> np.ndarray:
        """The routers' and coordinators' positions (n_agents - n_controlled, 2): rings gap apart from the
        goal disc outwards, each holding as many as fit spacing apart (the last ring what is left), each
        turned half a spacing against the one inside, then each moved by ``jitter`` times a standard
        normal draw from a generator of its own (seed 0), so no two distances tie exactly."""
        left, j, out = self.n_agents - self.n_controlled, 0, []
        while left:
            r = self.goal + self.gap * (j + 1)
            m = min(left, max(3, int(2 * math.pi * r / self.spacing)))
            a = 2 * math.pi * (np.arange(m) + 0.5 * (j % 2)) / m
            out.append(r * np.stack([np.cos(a), np.sin(a)], axis=-1))
            left, j = left - m, j + 1
        exact = np.concatenate(out)
        return exact + self.jitter * np.random.default_rng(0).standard_normal(exact.shape)

    @property
    def outer(self) -> float:
        """The radius of the outermost router or coordinator."""
        return float(np.linalg.norm(self.infrastructure(), axis=-1).max())

    @property
    def roles(self) -> list[str]:
        """endDevice for the controlled agents, then router and coordinator in turn around the rings."""
        rest = self.n_agents - self.n_controlled
        return ["endDevice"] * self.n_controlled + ["router" if i % 2 == 0 else "coordinator" for i in range(rest)]

    def starts(self, seed: int) -> np.ndarray:
        """Team positions (n_agents, 2): the endDevices drawn one by one, uniform in area on the annulus
        ``outer + separation .. + depth`` and ``separation`` from every agent placed before (seeded)."""
        rng = np.random.default_rng(seed)
        infra = self.infrastructure()
        r0 = self.outer + self.separation
        placed: list[np.ndarray] = []
        for _ in range(self.n_controlled):
            for _ in range(10_000):
                r = math.sqrt(rng.uniform(r0 * r0, (r0 + self.depth) ** 2))
                a = rng.uniform(0.0, 2 * math.pi)
                p = np.array([r * math.cos(a), r * math.sin(a)])
                if all(np.linalg.norm(p - q) >= self.separation for q in (*placed, *infra)):
                    placed.append(p)
                    break
            else:
                raise StrelError(f"ring of {self.n_agents}: cannot place {self.n_controlled} endDevices "
                                 f"{self.separation} apart on the start annulus (widen depth)")
        return np.concatenate([np.asarray(placed), infra])

    def scenario_dict(self, spec_file: str | Path, horizon: int = CASE_HORIZON, seed: int = 0,
                      ball: int | str | None = None) -> dict[str, Any]:
        """The layout as a scenario (the dict a scenario file parses to) with the starts of ``seed``;
        ``ball``: its ``[semantics] ball`` (None: unset)."""
        k = CASE_HORIZON / horizon
        return {
            "name": f"ring{self.n_agents}",
            "horizon": horizon,
            "spec": {"file": str(spec_file), "name": "phi", "params": {**windows(horizon), "goal": self.goal}},
            "semantics": dict(SEMANTICS) | ({} if ball is None else {"ball": ball}),
            "agents": {"controlled": list(range(1, self.n_controlled + 1)), "attributes": {"role": self.roles}},
            "initial": {"positions": self.starts(seed).tolist()},
            "dynamics": {"model": "single_integrator", "bounds": [-0.2 * k, 0.2 * k], "bound_mode": "clip"},
            "graph": {"rules": [{"kind": "proximity", "radius": 2.0}, {"kind": "voronoi"}], "edges": ["dist"]},
            "signals": {"builtin": ["x", "y", "nearest"]},
            "cost": {"control": 0.01},
        }

    def scenario(self, spec_file: str | Path, horizon: int = CASE_HORIZON, seed: int = 0,
                 ball: int | str | None = None) -> Scenario:
        """:meth:`scenario_dict` loaded (``spec_file``: ``examples/ring/scaled.strel``)."""
        from strelc.agents.scenario import scenario_from_dict

        return scenario_from_dict(self.scenario_dict(spec_file, horizon, seed, ball), f"<ring {self.n_agents}>")


def fine(data: dict[str, Any], horizon: int, spec_file: str | Path) -> dict[str, Any]:
    """The case study's scenario dict ``data`` at ``horizon``: the control bound x 13 / H, the spec
    ``spec_file`` (``examples/ring/scaled.strel``) with its windows x H / 13 and the case study's goal."""
    k = CASE_HORIZON / horizon
    lo, hi = data["dynamics"]["bounds"]
    return {**data, "name": f"{data.get('name', 'scenario')}-H{horizon}", "horizon": horizon,
            "spec": {"file": str(spec_file), "name": "phi", "params": {**windows(horizon), "goal": 0.4}},
            "dynamics": {**data["dynamics"], "bounds": [lo * k, hi * k]}}
