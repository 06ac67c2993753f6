"""Plots: files are written (PNG, SVG) atomically, and the drawn geometry matches the data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from strelc.agents import Voronoi, load_scenario
from strelc.agents.plot import colours_for, plot_robustness, plot_snapshots, save_figure
from strelc.backends.numpy import NumpyBackend
from strelc.cli import main
from strelc.diagnostics import StrelError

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
        (dashed,) = _by_gid(ax, "voronoi")
        assert len(dashed.get_segments()) == int(vor[k].sum() // 2)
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
