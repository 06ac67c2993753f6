"""Figures of a rollout: team snapshots (as in the paper's Fig. 3) and robustness over time.

matplotlib is imported inside the functions (Agg backend), so ``import strelc.agents``
stays light.  Every artist carries a ``gid`` ("connection", "voronoi", "trajectory-<i>",
"agent-<i>", "label-<i>", "goal", "point-<name>", "robustness-<i>", "team") so tests and users can
find what was drawn.
Inputs are NumPy arrays (call ``B.to_numpy`` on backend arrays first).
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from strelc.agents.goals import Disc
from strelc.diagnostics import StrelError

COLOURS: dict[str, str] = {"endDevice": "red", "router": "black", "coordinator": "blue"}
FALLBACK_COLOURS = ("tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")
FORMATS = (".png", ".svg", ".pdf")


def colours_for(labels: Sequence[str]) -> list[str]:
    """Agent colours by type: endDevice red, router black, coordinator blue, others from a palette."""
    extra = sorted({str(lab) for lab in labels} - set(COLOURS))
    table = COLOURS | {lab: FALLBACK_COLOURS[i % len(FALLBACK_COLOURS)] for i, lab in enumerate(extra)}
    return [table[str(lab)] for lab in labels]


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (files only, never a window)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _edges(adj: np.ndarray) -> list[tuple[int, int]]:
    i, j = np.nonzero(np.triu(np.asarray(adj, dtype=bool), 1))
    return list(zip(i.tolist(), j.tolist(), strict=True))


ROLE_MARKERS = ("o", "s", "^", "D", "p", "h", "v")  # role shapes when the fill shows the verdict
VERDICT_COLOURS = {True: "tab:green", False: "tab:red"}


@dataclass(frozen=True)
class Team:
    """What a snapshot draws, for every step: ``positions`` (T, N, 2), ``connection`` and ``voronoi``
    (T, N, N; ``voronoi`` None when the graph has no Voronoi rule), the agents whose trajectories are
    drawn, goal discs, named points, and ``verdict`` (N,) bools (then the fill shows the verdict and the
    shape the role)."""

    positions: np.ndarray
    labels: Sequence[str]
    connection: np.ndarray
    voronoi: np.ndarray | None = None
    trails: Sequence[int] = ()
    goals: Sequence[Disc] = ()
    keepouts: Sequence[Disc] = ()  # discs the spec keeps the agents out of
    points: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    verdict: np.ndarray | None = None
    radius: float | None = None  # None: 3.2% of the drawn extent

    @property
    def steps(self) -> int:
        return int(self.positions.shape[0])


def team_of(positions: np.ndarray, labels: Sequence[str], connection: np.ndarray, **kw: Any) -> Team:
    """A :class:`Team` with its arrays checked (positions (T, N, 2), graphs (T, N, N))."""
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[-1] != 2:
        raise StrelError(f"positions must have shape (T, N, 2), got {positions.shape}")
    T, N, _ = positions.shape
    for name, g in (("connection", connection), ("voronoi", kw.get("voronoi"))):
        if g is not None and np.shape(g) != (T, N, N):
            raise StrelError(f"{name} has shape {np.shape(g)}, expected ({T}, {N}, {N})")
    if len(labels) != N:
        raise StrelError(f"{len(labels)} labels for {N} agents")
    if kw.get("radius") is None:
        kw["radius"] = 0.032 * float(np.ptp(positions.reshape(-1, 2), axis=0).max() + 0.6)
    return Team(positions, [str(x) for x in labels], np.asarray(connection, dtype=bool), **kw)


def plot_snapshots(positions: np.ndarray, labels: Sequence[str], connection: np.ndarray,
                   voronoi: np.ndarray | None = None, steps: Sequence[int] | None = None,
                   controlled: Sequence[int] = (), goals: Sequence[Disc] = (),
                   points: Mapping[str, tuple[float, float]] | None = None, verdict: np.ndarray | None = None,
                   radius: float | None = None, columns: int = 4, title: str | None = None,
                   keepouts: Sequence[Disc] = ()) -> Any:
    """One panel per step in ``steps``: the connection graph (solid), Voronoi adjacencies that are not
    connections (dashed), numbered agents coloured by type (or by ``verdict``), the trajectories of the
    ``controlled`` agents (0-based) up to that step, goal and keep-out discs and named points; a legend below.
    ``positions`` (T, N, 2); graphs (T, N, N)."""
    team = team_of(positions, labels, connection, voronoi=voronoi, trails=tuple(controlled), goals=tuple(goals),
                   keepouts=tuple(keepouts), points=dict(points or {}), verdict=verdict, radius=radius)
    T = team.steps
    steps = list(range(0, T, max(1, T // 4))) if steps is None else list(steps)
    for k in steps:
        if not 0 <= k < T:
            raise StrelError(f"step {k} is outside the rollout (steps 0..{T - 1})")
    plt = pyplot()
    cols = min(columns, len(steps))
    rows = -(-len(steps) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.2 * rows + 0.9), squeeze=False,
                             layout="constrained")
    for ax in axes.flat[len(steps):]:
        ax.set_visible(False)
    for ax, k in zip(axes.flat, steps, strict=False):
        draw_step(ax, team, k)
    if title:
        fig.suptitle(title)
    _legend(fig, team)
    return fig


def animate_snapshots(team: Team, title: str | None = None, fps: float = 3.0) -> Any:
    """A matplotlib animation of ``team``, one frame per step (save it with :func:`save_animation`)."""
    plt = pyplot()
    from matplotlib.animation import FuncAnimation

    fig, ax = plt.subplots(figsize=(4.6, 5.2), layout="constrained")
    if title:
        fig.suptitle(title)
    _legend(fig, team, columns=2)

    def frame(k: int) -> list[Any]:
        ax.clear()
        draw_step(ax, team, k)
        return list(ax.get_children())

    return FuncAnimation(fig, frame, frames=range(team.steps), interval=1000.0 / fps, blit=False)


def save_animation(anim: Any, path: str | os.PathLike[str], fps: float = 3.0) -> None:
    """Write ``anim`` to ``path`` (.gif, PillowWriter) atomically, then close its figure."""
    from matplotlib.animation import PillowWriter

    target = check_animation_path(path)
    folder = os.path.dirname(os.path.abspath(target))
    tmp = os.path.join(folder, f".strelc-{os.getpid()}-{os.path.basename(target)}")
    try:
        anim.save(tmp, writer=PillowWriter(fps=fps))  # type: ignore[arg-type]
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
        pyplot().close(anim._fig)


def check_animation_path(path: str | os.PathLike[str]) -> str:
    """``path`` if an animation can be written there (a .gif in an existing folder), else a one-line error."""
    target = os.fspath(path)
    if os.path.splitext(target)[1].lower() != ".gif":
        raise StrelError(f"cannot write an animation to '{target}' (expected a name ending in .gif)")
    if not os.path.isdir(os.path.dirname(os.path.abspath(target))):
        raise StrelError(f"cannot write '{target}': no such directory")
    return target


def draw_step(ax: Any, team: Team, k: int) -> None:
    """Step ``k`` of ``team`` on ``ax``; every artist carries a gid (see the module doc)."""
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle

    p = team.positions[k]
    marked = [c for c, _ in (*team.goals, *team.keepouts)] + list(team.points.values())
    everything = np.concatenate([team.positions.reshape(-1, 2), np.array(marked).reshape(-1, 2)])
    lo, hi = everything.min(0) - 0.3, everything.max(0) + 0.3
    for c, r in team.goals:
        ax.add_patch(Circle(c, r, fill=True, alpha=0.12, color="tab:green", lw=0, gid="goal", zorder=0))
        ax.add_patch(Circle(c, r, fill=False, ls=":", color="tab:green", gid="goal-edge", zorder=0))
    for c, r in team.keepouts:
        ax.add_patch(Circle(c, r, fill=True, alpha=0.12, color="tab:red", lw=0, gid="keepout", zorder=0))
        ax.add_patch(Circle(c, r, fill=False, ls=":", color="tab:red", gid="keepout-edge", zorder=0))
    for name, (px, py) in team.points.items():
        ax.plot([px], [py], marker="x", color="tab:purple", ms=7, mew=1.5, ls="none", gid=f"point-{name}", zorder=1)
        ax.annotate(name, (px, py), xytext=(4, -9), textcoords="offset points", fontsize=7, color="tab:purple",
                    gid=f"point-label-{name}")
    if team.voronoi is not None:
        long = np.asarray(team.voronoi[k], dtype=bool) & ~team.connection[k]
        ax.add_collection(LineCollection([[p[i], p[j]] for i, j in _edges(long)], colors="tab:blue",
                                         linestyles="dashed", linewidths=0.8, gid="voronoi", zorder=1))
    ax.add_collection(LineCollection([[p[i], p[j]] for i, j in _edges(team.connection[k])], colors="tab:blue",
                                     linewidths=1.6, gid="connection", zorder=2))
    for i in team.trails:
        ax.plot(team.positions[: k + 1, i, 0], team.positions[: k + 1, i, 1], color="red", lw=1.2,
                gid=f"trajectory-{i}", zorder=3)
    _agents(ax, team, p)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_title(f"k = {k}")


def _agents(ax: Any, team: Team, p: np.ndarray) -> None:
    """Disks (or role shapes, when the fill is the verdict) and their numbers, moved off the disk when
    disks overlap so that every number stays readable."""
    import matplotlib.patheffects as pe
    from matplotlib.patches import Circle, RegularPolygon

    r = float(team.radius or 0.08)
    roles = list(dict.fromkeys(team.labels))
    colours = colours_for(team.labels)
    places, inside = label_positions(p, r)
    for i in range(len(p)):
        if team.verdict is None:
            ax.add_patch(Circle(tuple(p[i]), r, color=colours[i], gid=f"agent-{i}", zorder=4))
        else:
            ax.add_patch(_shape(ROLE_MARKERS[roles.index(team.labels[i]) % len(ROLE_MARKERS)], p[i], r,
                                VERDICT_COLOURS[bool(team.verdict[i])], f"agent-{i}", Circle, RegularPolygon))
        if inside[i]:
            ax.text(p[i, 0], p[i, 1], str(i + 1), color="white", ha="center", va="center", fontsize=7,
                    fontweight="bold", gid=f"label-{i}", zorder=6)
        else:
            ax.annotate(str(i + 1), tuple(p[i]), xytext=tuple(places[i]), ha="center", va="center", fontsize=7,
                        color="black", gid=f"label-{i}", zorder=6,
                        path_effects=[pe.withStroke(linewidth=2.5, foreground="white")],
                        arrowprops={"arrowstyle": "-", "color": "grey", "lw": 0.6, "shrinkA": 0, "shrinkB": 0})


def _shape(marker: str, c: np.ndarray, r: float, colour: str, gid: str, circle: Any, polygon: Any) -> Any:
    """A patch of the role's shape (the markers of :data:`ROLE_MARKERS`) centred at ``c``."""
    kw = {"facecolor": colour, "edgecolor": "black", "lw": 0.8, "gid": gid, "zorder": 4}
    if marker == "o":
        return circle(tuple(c), r, **kw)
    sides, angle = {"s": (4, np.pi / 4), "^": (3, 0.0), "D": (4, 0.0), "p": (5, 0.0), "h": (6, 0.0),
                    "v": (3, np.pi)}[marker]
    return polygon(tuple(c), numVertices=sides, radius=r * (1.5 if sides == 3 else 1.3), orientation=angle, **kw)


def label_positions(p: np.ndarray, r: float) -> tuple[np.ndarray, list[bool]]:
    """Where each agent's number goes: on its disk when no other disk overlaps it; else, for each group
    of overlapping disks, evenly around the group, 2.6 radii beyond its farthest member, in the order of
    the members' own directions from the group's centre (so no two numbers of a group share a spot)."""
    n = len(p)
    group = list(range(n))

    def root(i: int) -> int:
        while group[i] != i:
            i = group[i]
        return i

    for i, j in itertools.combinations(range(n), 2):
        if np.linalg.norm(p[i] - p[j]) < 2 * r:
            group[root(j)] = root(i)
    places = p.copy()
    inside = [True] * n
    for g in {root(i) for i in range(n)}:
        members = [i for i in range(n) if root(i) == g]
        if len(members) < 2:
            continue
        c = p[members].mean(0)
        angle = {i: float(np.arctan2(*(p[i] - c)[::-1])) for i in members}
        order = sorted(members, key=lambda i: (angle[i], i))
        reach = max(float(np.linalg.norm(p[i] - c)) for i in members) + 2.6 * r
        for k, i in enumerate(order):
            theta = angle[order[0]] + 2 * np.pi * k / len(order)
            places[i] = c + reach * np.array([np.cos(theta), np.sin(theta)])
            inside[i] = False
    return places, inside


def _legend(fig: Any, team: Team, columns: int | None = None) -> None:
    """Roles (colours, or shapes beside the verdict colours), then what the lines and marks mean."""
    from matplotlib.lines import Line2D

    roles = list(dict.fromkeys(team.labels))
    handles = []
    if team.verdict is None:
        colour = dict(zip(team.labels, colours_for(team.labels), strict=True))
        handles += [Line2D([], [], marker="o", ls="none", color=colour[r], ms=8, label=r) for r in roles]
    else:
        handles += [Line2D([], [], marker=ROLE_MARKERS[i % len(ROLE_MARKERS)], ls="none", mfc="lightgrey",
                           mec="black", ms=8, label=r) for i, r in enumerate(roles)]
        handles += [Line2D([], [], marker="o", ls="none", color=VERDICT_COLOURS[v], ms=8, label=text)
                    for v, text in ((True, "satisfied at k = 0"), (False, "violated at k = 0"))]
    handles.append(Line2D([], [], color="tab:blue", lw=1.6, label="connection"))
    if team.voronoi is not None:
        handles.append(Line2D([], [], color="tab:blue", lw=0.8, ls="--", label="Voronoi-adjacent, not connected"))
    if team.trails:
        handles.append(Line2D([], [], color="red", lw=1.2, label="trajectory"))
    if team.goals:
        handles.append(Line2D([], [], marker="o", ls="none", mfc=(0.17, 0.63, 0.17, 0.25), mec="tab:green",
                              ms=10, label="goal (from the spec)"))
    if team.keepouts:
        handles.append(Line2D([], [], marker="o", ls="none", mfc=(0.84, 0.15, 0.16, 0.25), mec="tab:red",
                              ms=10, label="keep out (from the spec)"))
    if team.points:
        handles.append(Line2D([], [], marker="x", ls="none", color="tab:purple", ms=7, label="point"))
    fits = max(1, int(fig.get_figwidth() / 1.9))  # entries one row of this figure holds
    rows = -(-len(handles) // fits)
    fig.legend(handles=handles, loc="outside lower center", ncols=columns or -(-len(handles) // rows), fontsize=8,
               frameon=False)


def plot_robustness(values: np.ndarray, labels: Sequence[str] | None = None, team: np.ndarray | None = None,
                    title: str = "robustness over time") -> Any:
    """Robustness (T, N) per agent over time (one line per agent, coloured by type), the team value dashed."""
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 2:
        raise StrelError(f"robustness values must have shape (T, N), got {values.shape}")
    T, N = values.shape
    labels = list(labels) if labels is not None else ["agent"] * N
    colours = colours_for(labels)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.2, 3.6))
    styles = ["-", "--", "-.", ":"]
    seen: dict[str, int] = {}
    steps = np.arange(T)
    for i in range(N):
        n = seen.get(labels[i], 0)
        seen[labels[i]] = n + 1
        ax.plot(steps, values[:, i], color=colours[i], ls=styles[n % len(styles)], marker="o", ms=3,
                label=f"{i + 1} {labels[i]}", gid=f"robustness-{i}", zorder=2)
    if team is not None:  # above the agents' lines: the team value is what the spec's verdict reads
        ax.plot(steps, np.asarray(team, dtype=np.float64), color="tab:green", lw=2.5, alpha=0.85, label="team",
                gid="team", zorder=5)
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
        pyplot().close(fig)


def rollout_figures(scenario: Any, controls: np.ndarray | None = None, steps: Sequence[int] | None = None,
                    robustness: bool = False, initial: np.ndarray | None = None, title: str | None = None) -> Any:
    """The snapshot figure (or, with ``robustness``, the robustness figure) of a scenario rollout (NumPy),
    from the scenario's initial positions or ``initial`` (N, 2)."""
    r = _scenario_rollout(scenario, controls, initial)
    labels = _type_labels(scenario)
    if robustness:
        result = scenario.monitor()(r)
        return plot_robustness(np.asarray(result.values, dtype=np.float64), labels,
                               np.asarray(result.team, dtype=np.float64), title=title or
                               f"{scenario.name}: {scenario.spec_name or 'spec'} ({scenario.params.semantics})")
    return plot_snapshots(r.positions, labels, r.adjacency, steps=steps, title=title,
                          **_scenario_marks(scenario, r.positions))


def rollout_animation(scenario: Any, controls: np.ndarray | None = None, initial: np.ndarray | None = None,
                      title: str | None = None) -> Any:
    """The animation of a scenario rollout, one frame per step."""
    r = _scenario_rollout(scenario, controls, initial)
    marks = _scenario_marks(scenario, r.positions)
    team = team_of(r.positions, _type_labels(scenario), r.adjacency, voronoi=marks["voronoi"],
                   trails=tuple(marks["controlled"]), goals=tuple(marks["goals"]), keepouts=tuple(marks["keepouts"]),
                   points=marks["points"])
    return animate_snapshots(team, title or scenario.name)


def _scenario_rollout(scenario: Any, controls: np.ndarray | None, initial: np.ndarray | None) -> Any:
    u = scenario.zero_controls() if controls is None else np.asarray(controls, dtype=np.float64)
    if u.shape[-3:] != (scenario.horizon, scenario.n_controlled, 2):
        raise StrelError(f"controls have shape {u.shape}, expected {(scenario.horizon, scenario.n_controlled, 2)} "
                         "(horizon, controlled agents, 2)")
    r = scenario.rollout(u, initial=initial)
    if r.positions.ndim != 3:
        raise StrelError(f"plots need one rollout, got a batch of controls with shape {u.shape}")
    return r


def _scenario_marks(scenario: Any, positions: np.ndarray) -> dict[str, Any]:
    """What a scenario adds to its snapshots: its Voronoi adjacency (only when a rule reads it), the
    controlled agents' trajectories, the goal and keep-out discs of its spec and its named points."""
    from strelc.agents.goals import goal_discs, keepout_discs
    from strelc.agents.graphs import AllOf, Voronoi

    rules = scenario.graph.rules if isinstance(scenario.graph, AllOf) else (scenario.graph,)
    vor = next((g for g in rules if isinstance(g, Voronoi)), None)
    points = dict(scenario.signals.points)
    formula = None if scenario.spec_file is None else scenario.monitor().spec.formula
    return {"voronoi": None if vor is None else vor.adjacency(scenario_backend(), positions),
            "controlled": scenario.controlled, "points": points,
            "goals": [] if formula is None else goal_discs(formula, points=points),
            "keepouts": [] if formula is None else keepout_discs(formula, points=points)}


def scenario_backend() -> Any:
    from strelc.backends.numpy import NumpyBackend

    return NumpyBackend()


def _type_labels(scenario: Any) -> list[str]:
    return role_labels(scenario.attributes, scenario.n_agents)


def role_labels(attributes: Mapping[str, Any], n: int) -> list[str]:
    """The labels used for colours: the attribute holding endDevice/router/coordinator, else the first one."""
    attrs = [[str(v) for v in np.asarray(a).tolist()] for a in attributes.values()]
    for values in attrs:
        if set(values) & set(COLOURS):
            return values
    return attrs[0] if attrs else ["agent"] * n


def draw_route(ax: Any, positions: np.ndarray, route: Sequence[int], colour: str = "tab:orange") -> None:
    """Draw a route (0-based agents, in order) over a team snapshot: arrows between the agents'
    ``positions`` (N, 2) and a ring around its start; artists carry gid ``route``."""
    from matplotlib.patches import Circle, FancyArrowPatch

    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[-1] != 2:
        raise StrelError(f"positions must have shape (N, 2), got {p.shape}")
    ax.add_patch(Circle(tuple(p[route[0]]), 0.14, fill=False, lw=2.0, color=colour, gid="route", zorder=6))
    for a, b in itertools.pairwise(route):
        ax.add_patch(FancyArrowPatch(tuple(p[a]), tuple(p[b]), arrowstyle="-|>", mutation_scale=14, lw=2.4,
                                     color=colour, shrinkA=6, shrinkB=6, gid="route", zorder=6))
