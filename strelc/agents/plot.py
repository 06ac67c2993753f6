"""Figures of a rollout: team snapshots (as in the paper's Fig. 3) and robustness over time.

matplotlib is imported inside the functions (Agg backend), so ``import strelc.agents``
stays light.  Every artist carries a ``gid`` ("connection", "voronoi", "trajectory-<i>",
"agent-<i>", "goal", "robustness-<i>", "team") so tests and users can find what was drawn.
Inputs are NumPy arrays (call ``B.to_numpy`` on backend arrays first).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from strelc.diagnostics import StrelError

COLOURS: dict[str, str] = {"endDevice": "red", "router": "black", "coordinator": "blue"}
FALLBACK_COLOURS = ("tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")
FORMATS = (".png", ".svg", ".pdf")


def colours_for(labels: Sequence[str]) -> list[str]:
    """Agent colours by type: endDevice red, router black, coordinator blue, others from a palette."""
    extra = sorted({str(lab) for lab in labels} - set(COLOURS))
    table = COLOURS | {lab: FALLBACK_COLOURS[i % len(FALLBACK_COLOURS)] for i, lab in enumerate(extra)}
    return [table[str(lab)] for lab in labels]


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _edges(adj: np.ndarray) -> list[tuple[int, int]]:
    i, j = np.nonzero(np.triu(np.asarray(adj, dtype=bool), 1))
    return list(zip(i.tolist(), j.tolist(), strict=True))


def plot_snapshots(positions: np.ndarray, labels: Sequence[str], connection: np.ndarray,
                   voronoi: np.ndarray | None = None, steps: Sequence[int] | None = None,
                   controlled: Sequence[int] = (), goal: tuple[tuple[float, float], float] | None = None,
                   radius: float = 0.08, columns: int = 4) -> Any:
    """One panel per step in ``steps``: connection graph (solid blue), Voronoi/Delaunay graph
    (dashed blue), labelled disks coloured by type, and the trajectories of the ``controlled``
    agents (0-based) up to that step (solid red).  ``positions`` (T, N, 2); graphs (T, N, N)."""
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[-1] != 2:
        raise StrelError(f"positions must have shape (T, N, 2), got {positions.shape}")
    T, N, _ = positions.shape
    steps = list(range(0, T, max(1, T // 4))) if steps is None else list(steps)
    for k in steps:
        if not 0 <= k < T:
            raise StrelError(f"step {k} is outside the rollout (steps 0..{T - 1})")
    plt = _pyplot()
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle

    cols = min(columns, len(steps))
    rows = -(-len(steps) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.2 * rows), squeeze=False)
    colours = colours_for(labels)
    lo, hi = positions.reshape(-1, 2).min(0) - 0.3, positions.reshape(-1, 2).max(0) + 0.3
    for ax in axes.flat[len(steps):]:
        ax.set_visible(False)
    for ax, k in zip(axes.flat, steps, strict=False):
        p = positions[k]
        if goal is not None:
            ax.add_patch(Circle(goal[0], goal[1], fill=False, ls=":", color="grey", gid="goal"))
        if voronoi is not None:
            segs = [[p[i], p[j]] for i, j in _edges(voronoi[k])]
            ax.add_collection(LineCollection(segs, colors="tab:blue", linestyles="dashed", linewidths=0.8,
                                             gid="voronoi", zorder=1))
        segs = [[p[i], p[j]] for i, j in _edges(connection[k])]
        ax.add_collection(LineCollection(segs, colors="tab:blue", linewidths=1.6, gid="connection", zorder=2))
        for i in controlled:
            ax.plot(positions[: k + 1, i, 0], positions[: k + 1, i, 1], color="red", lw=1.2,
                    gid=f"trajectory-{i}", zorder=3)
        for i in range(N):
            ax.add_patch(Circle(tuple(p[i]), radius, color=colours[i], gid=f"agent-{i}", zorder=4))
            ax.text(p[i, 0], p[i, 1], str(i + 1), color="white", ha="center", va="center", fontsize=7,
                    gid=f"label-{i}", zorder=5)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_title(f"k = {k}")
    fig.tight_layout()
    return fig


def plot_robustness(values: np.ndarray, labels: Sequence[str] | None = None, team: np.ndarray | None = None,
                    title: str = "robustness over time") -> Any:
    """Robustness (T, N) per agent over time (one line per agent, coloured by type), the team value dashed."""
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 2:
        raise StrelError(f"robustness values must have shape (T, N), got {values.shape}")
    T, N = values.shape
    labels = list(labels) if labels is not None else ["agent"] * N
    colours = colours_for(labels)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.2, 3.6))
    styles = ["-", "--", "-.", ":"]
    seen: dict[str, int] = {}
    steps = np.arange(T)
    for i in range(N):
        n = seen.get(labels[i], 0)
        seen[labels[i]] = n + 1
        ax.plot(steps, values[:, i], color=colours[i], ls=styles[n % len(styles)], marker="o", ms=3,
                label=f"{i + 1} {labels[i]}", gid=f"robustness-{i}")
    if team is not None:
        ax.plot(steps, np.asarray(team, dtype=np.float64), color="grey", lw=2.5, alpha=0.6, label="team",
                gid="team")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("time step k")
    ax.set_ylabel("robustness of the spec at k")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return fig


def save_figure(fig: Any, path: str | os.PathLike[str], dpi: int = 150) -> None:
    """Write ``fig`` to ``path`` (.png, .svg or .pdf by suffix) atomically, then close it."""
    from strelc.traces import atomic_write

    suffix = os.path.splitext(os.fspath(path))[1].lower()
    if suffix not in FORMATS:
        raise StrelError(f"cannot tell the figure format of '{os.fspath(path)}' "
                         f"(expected a name ending in {', '.join(FORMATS)})")
    try:
        atomic_write(path, lambda f: fig.savefig(f, format=suffix[1:], dpi=dpi))
    except FileNotFoundError as e:
        raise StrelError(f"cannot write '{os.fspath(path)}': no such directory") from e
    finally:
        _pyplot().close(fig)


def rollout_figures(scenario: Any, controls: np.ndarray | None = None, steps: Sequence[int] | None = None,
                    robustness: bool = False, goal: tuple[tuple[float, float], float] | None = None,
                    initial: np.ndarray | None = None) -> Any:
    """The snapshot figure (or, with ``robustness``, the robustness figure) of a scenario rollout (NumPy),
    from the scenario's initial positions or ``initial`` (N, 2)."""
    from strelc.agents.graphs import Voronoi

    u = scenario.zero_controls() if controls is None else np.asarray(controls, dtype=np.float64)
    if u.shape[-3:] != (scenario.horizon, scenario.n_controlled, 2):
        raise StrelError(f"controls have shape {u.shape}, expected {(scenario.horizon, scenario.n_controlled, 2)} "
                         "(horizon, controlled agents, 2)")
    r = scenario.rollout(u, initial=initial)
    labels = _type_labels(scenario)
    if r.positions.ndim != 3:
        raise StrelError(f"plots need one rollout, got a batch of controls with shape {u.shape}")
    if robustness:
        result = scenario.monitor()(r)
        return plot_robustness(np.asarray(result.values, dtype=np.float64), labels,
                               np.asarray(result.team, dtype=np.float64),
                               title=f"{scenario.name}: {scenario.spec_name or 'spec'} ({scenario.params.semantics})")
    vor = Voronoi().adjacency(scenario_backend(), r.positions)
    return plot_snapshots(r.positions, labels, r.adjacency, vor, steps, scenario.controlled, goal=goal)


def scenario_backend() -> Any:
    from strelc.backends.numpy import NumpyBackend

    return NumpyBackend()


def _type_labels(scenario: Any) -> list[str]:
    """The labels used for colours: the attribute holding endDevice/router/coordinator, else the first one."""
    attrs = scenario.attributes
    for values in attrs.values():
        if set(values) & set(COLOURS):
            return list(values)
    return list(next(iter(attrs.values()))) if attrs else ["agent"] * scenario.n_agents
