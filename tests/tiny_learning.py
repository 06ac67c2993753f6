"""A hand-made dataset of straight-line runs on the shipped layout, for the learning tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from strelc.agents import load_scenario
from strelc.learn import JobSpec, open_dataset

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "examples" / "manet" / "scenario.toml"


def straight_lines(scenario, q0: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Controls that take the endDevices in straight lines to either side of the goal by step 12."""
    targets = np.array([[-0.15, 0.15], [0.15, -0.15]])
    q = q0[list(scenario.controlled)].copy()
    u = np.zeros((scenario.horizon, len(q), 2))
    for k in range(scenario.horizon):
        u[k] = np.clip((targets - q) / max(12 - k, 1), -0.2, 0.2)
        q = q + u[k]
    return u


def straight_line_dataset(folder: Path, n: int = 16) -> Path:
    """``n`` runs (seeds 0..n-1) of :func:`straight_lines`, stored as a dataset in ``folder``."""
    s = load_scenario(SCENARIO)
    data = open_dataset(folder, JobSpec.from_file(SCENARIO), range(n))
    for seed in range(n):
        q0 = s.sample_initial(1, seed=seed)[0]
        u = straight_lines(s, q0)
        r = s.rollout(u, initial=q0)
        data.write({"seed": seed, "status": "ok", "initial": q0, "positions": r.positions, "controls": u,
                    "robustness": 0.01, "exact_robustness": 0.01, "satisfied": True, "kept": True, "cost": 0.0,
                    "seconds": 0.0, "compile_seconds": 0.0})
    return folder
