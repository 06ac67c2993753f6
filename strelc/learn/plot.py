"""The paper's Fig. 3: closed-loop trajectories of the learned controller against the optimiser's."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from strelc.agents.plot import colours_for, pyplot, save_figure

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario


def plot_trajectories(scenario: Scenario, learned: np.ndarray, optimised: np.ndarray | None, titles: Sequence[str],
                      path: str | os.PathLike[str], goal: tuple[tuple[float, float], float] | None = ((0.0, 0.0), 0.4),
                      columns: int = 3, names: tuple[str, str] = ("learned (RNN)", "PSO+SQP")) -> None:
    """One panel per team: the controlled agents' paths, learned (solid red) and optimised (dashed red),
    their start (red cross), the other agents (disks coloured by type) and the goal disc (dotted);
    ``names`` label the two kinds of path in the legend."""
    from matplotlib.patches import Circle

    learned = np.asarray(learned)
    n = len(learned)
    cols = min(columns, n)
    rows = -(-n // cols)
    plt = pyplot()
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 3.4 * rows), squeeze=False)
    labels = scenario.attributes.get("role", ("agent",) * scenario.n_agents)
    colours = colours_for(labels)
    ctrl = list(scenario.controlled)
    both = learned if optimised is None else np.concatenate([learned, optimised])
    lo, hi = both.reshape(-1, 2).min(0) - 0.3, both.reshape(-1, 2).max(0) + 0.3
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for t, ax in enumerate(axes.flat[:n]):
        if goal is not None:
            ax.add_patch(Circle(goal[0], goal[1], fill=False, ls=":", color="grey", gid="goal"))
        for i in range(scenario.n_agents):
            if i in ctrl:
                continue
            ax.add_patch(Circle(tuple(learned[t, 0, i]), 0.08, color=colours[i], gid=f"agent-{i}", zorder=4))
            ax.text(*learned[t, 0, i], str(i + 1), color="white", ha="center", va="center", fontsize=7, zorder=5)
        for j, i in enumerate(ctrl):
            ax.plot(learned[t, :, i, 0], learned[t, :, i, 1], "-", color="red", lw=1.4, marker=".", ms=3,
                    label=names[0] if j == 0 else None, gid=f"learned-{i}")
            if optimised is not None:
                ax.plot(optimised[t, :, i, 0], optimised[t, :, i, 1], "--", color="darkred", lw=1.2,
                        label=names[1] if j == 0 else None, gid=f"optimised-{i}")
            ax.plot(*learned[t, 0, i], "x", color="red", ms=8, mew=2, gid=f"start-{i}")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_title(titles[t], fontsize=8)
    handles, names = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="upper center", ncol=len(names), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    save_figure(fig, path)
