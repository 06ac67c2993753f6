"""Make the README figures of the case study: team snapshots and robustness over time.

    .venv/bin/python examples/manet/make_plots.py      # writes docs/img/manet_*.png

The controls are hand-made, not optimised: straight lines that bring the endDevices 1 and 2
(clipped to |u| <= 0.2 per component) to points 0.21 from the origin on their own side in
11 steps, then hold.  They satisfy the spec; an optimiser would raise the margin.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from strelc.agents import heading_controls, load_scenario
from strelc.agents.goals import goal_discs
from strelc.agents.plot import plot_robustness, plot_snapshots, save_figure

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
TARGETS = np.array([[-0.15, 0.15], [0.15, -0.15]])


def main() -> None:
    from strelc.agents import Voronoi
    from strelc.backends.numpy import NumpyBackend

    s = load_scenario(HERE / "scenario.toml")
    u = heading_controls(s, TARGETS, 11)
    r = s.rollout(u)
    out = ROOT / "docs" / "img"
    out.mkdir(parents=True, exist_ok=True)
    voronoi = Voronoi().adjacency(NumpyBackend(), r.positions)
    roles = list(s.attributes["role"])
    fig = plot_snapshots(r.positions, roles, r.adjacency, voronoi, steps=[0, 4, 8, 13], controlled=s.controlled,
                         goals=goal_discs(s.monitor().spec.formula))
    save_figure(fig, out / "manet_snapshots.png")
    res = s.monitor(beta=None)(r)
    fig = plot_robustness(res.values, roles, res.team, title="manet: phi, counting semantics (exact max/min)")
    save_figure(fig, out / "manet_robustness.png")
    boolean = s.monitor(semantics="boolean", beta=None)(r).team[0]
    print(f"team robustness at k=0: {float(res.team[0]):.4f} (satisfied: {bool(boolean)}), "
          f"cost gamma*sum|u|^2 = {float(s.cost(u)):.4f}")
    np.savez(HERE / "hand_controls.npz", controls=u)


if __name__ == "__main__":
    main()
