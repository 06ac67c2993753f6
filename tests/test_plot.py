"""Plots: files are written (PNG, SVG) atomically, and the drawn geometry matches the data."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest

from strelc.agents import Proximity, Voronoi, load_scenario
from strelc.agents.plot import (
    colours_for,
    label_positions,
    plot_robustness,
    plot_snapshots,
    rollout_figures,
    save_figure,
)
from strelc.agents.signals import SignalSpec
from strelc.agents.trace_plot import trace_figures
from strelc.backends.numpy import NumpyBackend
from strelc.cli import main
from strelc.diagnostics import StrelError
from strelc.traces import load_npz

matplotlib = pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[1]
MANET = ROOT / "examples" / "manet" / "scenario.toml"


def _by_gid(ax, gid: str) -> list:  # type: ignore[no-untyped-def, type-arg]
    return [a for a in ax.get_children() if a.get_gid() == gid]


def _segments(collection) -> set[tuple[tuple[float, float], tuple[float, float]]]:  # type: ignore[no-untyped-def]
    return {tuple(sorted((tuple(np.round(s[0], 9)), tuple(np.round(s[1], 9))))) for s in collection.get_segments()}


def test_snapshot_geometry_matches_the_rollout() -> None:
    s = load_scenario(MANET)
    u = np.random.default_rng(0).uniform(-0.2, 0.2, size=(13, 2, 2))
    r = s.rollout(u)
    vor = Voronoi().adjacency(NumpyBackend(), r.positions)
    steps = [0, 5, 13]
    fig = plot_snapshots(r.positions, list(s.attributes["role"]), r.adjacency, vor, steps, s.controlled)
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 3
    colours = {"endDevice": (1.0, 0.0, 0.0), "router": (0.0, 0.0, 0.0), "coordinator": (0.0, 0.0, 1.0)}
    for ax, k in zip(axes, steps, strict=True):
        p = r.positions[k]
        for i in range(7):
            (disk,) = _by_gid(ax, f"agent-{i}")
            np.testing.assert_allclose(disk.center, p[i])
            assert tuple(disk.get_facecolor()[:3]) == colours[s.attributes["role"][i]]
            (label,) = _by_gid(ax, f"label-{i}")
            assert label.get_text() == str(i + 1)
            np.testing.assert_allclose(label.get_position(), p[i])
        (conn,) = _by_gid(ax, "connection")
        expected = {tuple(sorted((tuple(np.round(p[i], 9)), tuple(np.round(p[j], 9)))))
                    for i in range(7) for j in range(i + 1, 7) if r.adjacency[k, i, j]}
        assert _segments(conn) == expected and len(conn.get_segments()) == int(r.adjacency[k].sum() // 2)
        (dashed,) = _by_gid(ax, "voronoi")  # the Voronoi adjacencies that are not connections
        assert len(dashed.get_segments()) == int((vor[k] & ~r.adjacency[k]).sum() // 2)
        assert dashed.get_linestyle()[0][1] is not None  # dashed, not solid
        for i in s.controlled:
            (traj,) = _by_gid(ax, f"trajectory-{i}")
            np.testing.assert_allclose(np.column_stack(traj.get_data()), r.positions[: k + 1, i])
        assert not _by_gid(ax, "trajectory-3")  # uncontrolled agents draw no trajectory


def test_robustness_plot_data() -> None:
    values = np.arange(12.0).reshape(4, 3) / 10 - 0.5
    team = values.min(axis=1)
    fig = plot_robustness(values, ["endDevice", "router", "router"], team)
    ax = fig.axes[0]
    for i in range(3):
        (line,) = _by_gid(ax, f"robustness-{i}")
        x, y = line.get_data()
        np.testing.assert_array_equal(x, np.arange(4))
        np.testing.assert_allclose(y, values[:, i])
    (t,) = _by_gid(ax, "team")
    np.testing.assert_allclose(t.get_data()[1], team)
    assert colours_for(["endDevice", "router", "coordinator", "relay"])[:3] == ["red", "black", "blue"]


def test_save_figure_png_svg_and_errors(tmp_path: Path) -> None:
    fig = plot_robustness(np.zeros((3, 2)))
    save_figure(fig, tmp_path / "r.png")
    assert (tmp_path / "r.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    save_figure(plot_robustness(np.zeros((3, 2))), tmp_path / "r.svg")
    assert b"<svg" in (tmp_path / "r.svg").read_bytes()[:1000]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".strelc-")] == []  # no temporary left
    with pytest.raises(StrelError, match="figure format"):
        save_figure(plot_robustness(np.zeros((3, 2))), tmp_path / "r.txt")
    with pytest.raises(StrelError, match="outside the rollout"):
        plot_snapshots(np.zeros((3, 2, 2)), ["a", "b"], np.zeros((3, 2, 2), bool), steps=[5])


def test_cli_plot(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    controls = tmp_path / "u.npz"
    np.savez(controls, controls=np.full((13, 2, 2), 0.05))
    out = tmp_path / "team.svg"
    assert main(["plot", str(MANET), "--controls", str(controls), "--steps", "0,4,8,12", "-o", str(out)]) == 0
    assert b"<svg" in out.read_bytes()[:1000]
    png = tmp_path / "rob.png"
    assert main(["plot", str(MANET), "--robustness", "-o", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    bad = tmp_path / "bad.npz"
    np.savez(bad, controls=np.zeros((13, 3, 2)))
    assert main(["plot", str(MANET), "--controls", str(bad), "-o", str(out)]) == 1
    assert f"{bad}: error: controls has shape (13, 3, 2), expected (13, 2, 2)" in capsys.readouterr().err
    for wrong in [(10, 2, 2), (14, 2, 2), (2, 13, 2, 2)]:  # the horizon is 13: neither shorter nor longer
        np.savez(bad, controls=np.zeros(wrong))
        assert main(["plot", str(MANET), "--controls", str(bad), "-o", str(out)]) == 1
        err = capsys.readouterr().err
        assert err.startswith(f"{bad}: error: controls has shape {wrong}, expected (13, 2, 2) (horizon 13, "
                              "2 controlled agents, 2 components)"), err
    bad.write_bytes(b"")
    assert main(["plot", str(MANET), "--controls", str(bad), "-o", str(out)]) == 1
    assert "the file is empty" in capsys.readouterr().err
    assert main(["plot", str(MANET), "--steps", "0,x", "-o", str(out)]) == 1
    assert main(["plot", str(MANET), "--steps", "99", "-o", str(out)]) == 1
    assert "outside the rollout" in capsys.readouterr().err


def _legend_texts(fig) -> list[str]:  # type: ignore[no-untyped-def]
    return [t.get_text() for leg in fig.legends for t in leg.get_texts()]


def _inside_figure(fig, artist) -> bool:  # type: ignore[no-untyped-def]
    box = artist.get_window_extent(fig.canvas.get_renderer())
    return box.x0 >= 0 and box.y0 >= 0 and box.x1 <= fig.bbox.width and box.y1 <= fig.bbox.height


def test_scenario_snapshots_legend_goal_and_titles_in_view() -> None:
    s = load_scenario(MANET)
    fig = rollout_figures(s, steps=[0, 13], title="a long title " * 4)
    assert _legend_texts(fig) == ["endDevice", "coordinator", "router", "connection",
                                  "Voronoi-adjacent, not connected", "trajectory", "goal (from the spec)"]
    fig.canvas.draw()
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 2
    for ax in axes:
        (goal,) = _by_gid(ax, "goal")  # the spec's F[12,13] sqrt(x^2 + y^2) <= goal, goal = 0.4
        assert tuple(goal.center) == (0.0, 0.0) and goal.radius == 0.4
        assert _inside_figure(fig, ax.title)
    assert _inside_figure(fig, fig._suptitle) and _inside_figure(fig, fig.legends[0])


def test_no_voronoi_without_a_voronoi_rule_and_points_drawn() -> None:
    s = load_scenario(MANET)
    s = dataclasses.replace(s, graph=Proximity(2.0), signals=SignalSpec(s.signals.builtin, {"home": (1.0, -1.0)}))
    fig = rollout_figures(s, steps=[4])
    ax = fig.axes[0]
    assert not _by_gid(ax, "voronoi")
    assert not any("Voronoi" in t for t in _legend_texts(fig))
    (home,) = _by_gid(ax, "point-home")
    assert np.column_stack(home.get_data()).tolist() == [[1.0, -1.0]]
    assert "point" in _legend_texts(fig)


def test_labels_move_off_overlapping_disks() -> None:
    p = np.array([[[0.0, 0.0], [0.01, 0.0], [0.01, 0.0], [2.0, 2.0]]])  # three agents on one spot, one alone
    adj = np.zeros((1, 4, 4), bool)
    fig = plot_snapshots(p, ["router"] * 4, adj, steps=[0], radius=0.1)
    ax = fig.axes[0]
    spots = []
    for i in range(3):
        (label,) = _by_gid(ax, f"label-{i}")
        spots.append(np.asarray(label.xyann))
        assert 0.2 < np.linalg.norm(spots[-1] - p[0, i]) < 0.3  # beside its disk, not on it
    assert min(np.linalg.norm(a - b) for a, b in itertools.combinations(spots, 2)) > 0.1
    (alone,) = _by_gid(ax, "label-3")
    np.testing.assert_allclose(alone.get_position(), p[0, 3])  # a disk nobody overlaps keeps its number
    _, inside = label_positions(p[0], 0.1)
    assert inside == [False, False, False, True]


def test_team_line_above_the_agents() -> None:
    fig = plot_robustness(np.zeros((4, 3)), ["router"] * 3, np.zeros(4))
    ax = fig.axes[0]
    (team,) = _by_gid(ax, "team")
    assert team.get_zorder() > max(_by_gid(ax, f"robustness-{i}")[0].get_zorder() for i in range(3))


TRACE = ROOT / "examples" / "manet_trace.npz"
SPEC = ROOT / "examples" / "manet.strel"


def test_trace_snapshots_colour_agents_by_their_verdict() -> None:
    import strelc

    tr = load_npz(TRACE)
    mon = strelc.compile(SPEC)
    fig = trace_figures(tr, mon, steps=[0, 13])
    verdict = np.asarray(mon(tr).values)[0] > 0
    assert 0 < verdict.sum() < 7  # the example has both kinds
    green, red = (matplotlib.colors.to_rgba(c) for c in ("tab:green", "tab:red"))
    for ax in (a for a in fig.axes if a.get_visible()):
        for i in range(7):
            (agent,) = _by_gid(ax, f"agent-{i}")
            assert tuple(agent.get_facecolor()) == (green if verdict[i] else red)
        (goal,) = _by_gid(ax, "goal")
        assert goal.radius == 0.4
    x, y = tr.signals["x"][13], tr.signals["y"][13]
    for i in range(7):
        (agent,) = _by_gid(fig.axes[1], f"agent-{i}")
        np.testing.assert_allclose(agent.center if hasattr(agent, "center") else agent.xy, (x[i], y[i]))
    texts = _legend_texts(fig)
    assert {"endDevice", "router", "coordinator", "satisfied at k = 0", "violated at k = 0"} <= set(texts)
    assert fig._suptitle.get_text() == f"phi: satisfied by {int(verdict.sum())} of 7 agents at k = 0"


def test_cli_plot_trace_and_animation(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    from PIL import Image

    png, gif = tmp_path / "t.png", tmp_path / "t.gif"
    assert main(["plot", str(TRACE), "--spec", str(SPEC), "--steps", "0,13", "-o", str(png),
                 "--animate", str(gif)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    with Image.open(gif) as im:
        assert im.n_frames == 14  # one frame per step of the trace
    assert main(["plot", str(TRACE), "--spec", str(SPEC), "--robustness", "-o", str(png)]) == 0
    assert main(["plot", str(MANET), "--animate", str(gif)]) == 0
    with Image.open(gif) as im:
        assert im.n_frames == 14  # horizon 13: q[0..13]
    assert main(["plot", str(TRACE), "-o", str(png)]) == 1
    assert "needs --spec" in capsys.readouterr().err
    assert main(["plot", str(TRACE), "--spec", str(SPEC), "--xy", "x,z", "-o", str(png)]) == 1
    assert "no signal/z to draw positions from (signals: nearest, x, y)" in capsys.readouterr().err
    assert main(["plot", str(MANET)]) == 1
    assert "nothing to write" in capsys.readouterr().err
    assert main(["plot", str(MANET), "--animate", str(tmp_path / "a.png")]) == 1
    assert "expected a name ending in .gif" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.gif", "t.png"]  # nothing half-written


def test_cli_plot_trace_of_a_parametric_spec(tmp_path: Path, capsys, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """``--param`` binds a parametric spec as ``strelc monitor``'s does: the title counts the agents
    that satisfy it with that value."""
    import strelc
    import strelc.agents.plot as plot

    spec = tmp_path / "near.strel"
    spec.write_text("signal x, y;\nspec near(th) = F[0, 3] (x > th);\n")
    drawn = []
    monkeypatch.setattr(plot, "save_figure", lambda fig, path: drawn.append(fig._suptitle.get_text()))
    tr = load_npz(TRACE)
    counts = []
    for th in ("-0.5", "1.5"):
        assert main(["plot", str(TRACE), "--spec", str(spec), "--param", f"th={th}", "-o",
                     str(tmp_path / "t.png")]) == 0
        held = int(np.sum(np.asarray(strelc.compile(str(spec), params={"th": float(th)})(tr).values)[0] > 0))
        counts.append(held)
        assert drawn[-1] == f"near(th={th}): satisfied by {held} of 7 agents at k = 0"
    assert counts[0] != counts[1]  # the value matters
    assert main(["plot", str(TRACE), "--spec", str(spec), "-o", str(tmp_path / "t.png")]) == 1
    assert "spec 'near': parameter 'th' has no value" in capsys.readouterr().err
    assert main(["plot", str(MANET), "--param", "th=1", "-o", str(tmp_path / "t.png")]) == 1
    assert "--param is for a recorded trace" in capsys.readouterr().err
