"""Scenario files: the case study loads in one line; every mistake names the file and the key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from strelc.agents import AllOf, Proximity, Voronoi, load_scenario
from strelc.diagnostics import ScenarioError, StrelError

ROOT = Path(__file__).resolve().parents[1]
MANET = ROOT / "examples" / "manet" / "scenario.toml"

MINIMAL = """
horizon = 3
[agents]
controlled = [1]
[agents.attributes]
kind = ["a", "b"]
[initial]
positions = [[0.0, 0.0], [1.0, 0.0]]
[graph]
rules = [{ kind = "proximity", radius = 1.5 }]
"""


def test_manet_loads_in_one_line() -> None:
    s = load_scenario(MANET)
    assert s.n_agents == 7 and s.horizon == 13 and s.controlled == (0, 1)
    assert s.attributes["role"] == ("endDevice", "endDevice", "coordinator", "router", "router", "coordinator",
                                    "router")
    assert s.graph == AllOf((Proximity(2.0), Voronoi()))
    assert s.edges == ("dist",)
    assert s.signals.names == ("x", "y", "nearest")
    assert s.spec_file == (ROOT / "examples" / "manet.strel").resolve() and s.spec_name == "phi"
    assert s.params.semantics == "counting" and s.gamma == 0.01
    assert s.dynamics.model == "single_integrator"
    assert s.dynamics.bounds is not None and s.dynamics.bounds.lo == (-0.2, -0.2) and s.dynamics.bounds.hi == (0.2, 0.2)
    # endDevices start away from the origin
    r = np.linalg.norm(s.initial[:2], axis=1)
    assert np.all((r > 1.0) & (r < 1.5))


def test_sampler_is_seeded_and_separated() -> None:
    s = load_scenario(MANET)
    a = s.sample_initial(20)
    np.testing.assert_array_equal(a, s.sample_initial(20))
    assert not np.array_equal(a, s.sample_initial(20, seed=1))
    assert a.shape == (20, 7, 2)
    np.testing.assert_array_equal(a[:, 2:], np.broadcast_to(s.initial[2:], (20, 5, 2)))  # only endDevices re-drawn
    d = np.linalg.norm(a[:, :, None] - a[:, None], axis=-1) + np.eye(7) * 1e9
    assert d.min() >= 0.3
    r = np.linalg.norm(a[:, :2], axis=-1)
    assert np.all((r >= 1.5) & (r <= 3.0))


def test_minimal_scenario_defaults(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text(MINIMAL)
    s = load_scenario(f)
    assert s.name == "s" and s.n_agents == 2 and s.params.semantics == "robust" and s.gamma == 0.0
    assert s.spec_file is None
    assert s.zero_controls((4,)).shape == (4, 3, 1, 2)


@pytest.mark.parametrize(("edit", "key", "expected"), [
    (lambda t: t.replace("horizon = 3", "horizon = 0"), "horizon", "an integer >= 1"),
    (lambda t: t.replace("horizon = 3", "horizon = 'x'"), "horizon", "an integer"),
    (lambda t: t.replace("horizon = 3", ""), "horizon", "missing"),
    (lambda t: t.replace("controlled = [1]", "controlled = [3]"), "agents.controlled", "labels in 1..2"),
    (lambda t: t.replace('kind = ["a", "b"]', 'kind = ["a"]'), "agents.attributes.kind", "one per agent"),
    (lambda t: t.replace("[[0.0, 0.0], [1.0, 0.0]]", "[[0.0, 0.0], [1.0]]"), "initial.positions", "[x, y]"),
    (lambda t: t.replace('"proximity", radius = 1.5', '"proximity"'), "graph.rules[0].radius", "a number"),
    (lambda t: t.replace('"proximity", radius = 1.5', '"proximity", radius = -1'), "graph.rules[0].radius",
     "positive"),
    (lambda t: t.replace('"proximity"', '"knn"'), "graph.rules[0].kind", "proximity, voronoi, delaunay"),
    (lambda t: t.replace("radius = 1.5", "radius = 1.5, r = 2"), "graph.rules[0].r", "unknown key"),
    (lambda t: t + "[dynamics]\nmodel = 'car'\n", "dynamics.model", "single_integrator"),
    (lambda t: t + "[dynamics]\nbounds = [0.2, -0.2]\n", "dynamics.bounds", "[lo, hi]"),
    (lambda t: t + "[dynamics]\nbound_mode = 'soft'\n", "dynamics.bound_mode", "clip, tanh"),
    (lambda t: t + "[semantics]\nname = 'fuzzy'\n", "semantics.name", "boolean, robust, counting"),
    (lambda t: t + "[semantics]\nbeta = 0\n", "semantics.beta", "positive"),
    (lambda t: t + "[spec]\nfile = 'nope.strel'\n", "spec.file", "relative to the scenario file"),
    (lambda t: t + "[signals]\nbuiltin = ['accel']\n", "signals.builtin", "x, y, nearest, vx, vy, speed, heading"),
    (lambda t: t + "[signals]\nbuiltin = ['speed']\n", "signals.builtin",
     "signal 'speed' needs a model whose state has it; the single_integrator model's state gives none"),
    (lambda t: t + "[constraints]\nspeed = 1.0\n", "constraints.speed", "the single_integrator model's state has "
     "no velocity"),
    (lambda t: t + "[constraints]\nposition = [[1.0, 0.0], [0.0, 1.0]]\n", "constraints.position",
     "an empty box: a lower end above its upper end"),
    (lambda t: t + "[constraints]\nposition = [0.0, 1.0]\n", "constraints.position", "[[xmin, xmax], [ymin, ymax]]"),
    (lambda t: t + "[cost]\nvelocity = -0.1\n", "cost.velocity", "a weight >= 0"),
    (lambda t: t + "[cost]\nposition = { weight = -1.0, target = [0.0, 0.0] }\n", "cost.position.weight",
     "a weight >= 0"),
    (lambda t: t + "[cost]\ncontrol = 0.1\ngamma = 0.1\n", "cost.gamma", "give the control weight once"),
    (lambda t: t + "[cost]\nvelocity = 0.1\n", "cost.velocity", "the single_integrator model's state has no velocity"),
    (lambda t: t.replace("positions = [[0.0, 0.0], [1.0, 0.0]]", "positions = [[0.0, 0.0], [1.0, 0.0]]\n"
                         "velocities = [[0.0, 0.0]]"), "initial.velocities", "a first-order model"),
    (lambda t: t.replace("positions = [[0.0, 0.0], [1.0, 0.0]]", "positions = [[0.0, 0.0], [1.0, 0.0]]\n"
                         "velocities = [[0.0, 0.0], [1.0, 1.0]]") + "[dynamics]\nmodel = 'double_integrator'\n",
     "initial.velocities", "a list of 1 [x, y] number pairs"),
    (lambda t: t + "[synth]\nsearch_box = [1.0, -1.0]\n", "synth.search_box", "[lo, hi] with lo < hi"),
    (lambda t: t + "[synth]\nmin_robustness = -0.1\n", "synth.min_robustness", "a finite number >= 0"),
    (lambda t: t + "[synth]\nmin_robustness = 'satisfied'\n", "synth.min_robustness", "a number"),
    (lambda t: t + "[dynamics]\nbounds = 'off'\n", "dynamics.bounds", '"none" (unbounded controls)'),
    (lambda t: t + "[signals.points]\ngoal = [0.0]\n", "signals.points.goal", "[x, y]"),
    (lambda t: t + "[cost]\ngamma = -1\n", "cost.gamma", ">= 0"),
    (lambda t: t + "[initial.random]\nbounds = [[1, 0], [0, 1]]\n", "initial.random.bounds", "min < max"),
    (lambda t: "colour = 1\n" + t, "colour", "unknown key"),
])
def test_validation_errors_name_file_and_key(tmp_path: Path, edit, key: str, expected: str) -> None:  # type: ignore[no-untyped-def]
    f = tmp_path / "bad.toml"
    f.write_text(edit(MINIMAL))
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    msg = str(e.value)
    assert str(f) in msg and f"'{key}'" in msg and expected in msg, msg


def test_bad_schema_input_is_one_line_at_the_key(tmp_path: Path) -> None:
    """FILE:LINE:COL at the key that is wrong, the source line and a caret; no traceback, one message line."""
    f = tmp_path / "bad.toml"
    f.write_text(MINIMAL + "[constraints]\nposition = [[0.0, 10.0], [5.0, 4.0]]\n")
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    line = len(MINIMAL.splitlines()) + 2
    head = str(e.value).splitlines()[0]
    assert head == (f"{f}:{line}:1: error: key 'constraints.position': an empty box: a lower end above its upper end "
                    "in [[0.0, 10.0], [5.0, 4.0]]")


def test_the_control_problem_schema_loads(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text("""horizon = 4
[agents]
count = 1
[initial]
positions = [[1.0, 2.0]]
velocities = [[0.5, -0.5]]
[dynamics]
model = "double_integrator"
bounds = "none"
[cost]
control = 0.1
velocity = 0.2
position = { weight = 0.3, target = [1.0, 1.0] }
terminal = { weight = 2.0, target = [7.5, 8.5] }
[constraints]
position = [[0.0, 10.0], [0.0, 10.0]]
speed = 1.0
[synth]
search_box = [-2.0, 2.0]
""")
    s = load_scenario(f)
    assert s.dynamics.bounds is None and s.search_box == ((-2.0, -2.0), (2.0, 2.0))
    assert s.gamma == 0.1 and s.costs.velocity == 0.2 and s.costs.terminal.target == (7.5, 8.5)  # type: ignore[union-attr]
    assert s.limits.position == ((0.0, 10.0), (0.0, 10.0)) and s.limits.speed == 1.0
    assert s.signals.builtin == ("x", "y") and s.graph.adjacency  # one agent, no [graph], no spec: no nearest
    # the cost, term by term, by hand: v0 = (0.5, -0.5), u = (1, 0) at every step
    u = np.zeros((4, 1, 2))
    u[:, 0, 0] = 1.0
    q, v = np.array([1.0, 2.0]), np.array([0.5, -0.5])
    want = 0.1 * 4.0
    for _ in range(4):
        want += 0.2 * v @ v + 0.3 * np.sum((q - [1.0, 1.0]) ** 2)
        q, v = q + v, v + u[0, 0]
    want += 2.0 * np.sum((q - [7.5, 8.5]) ** 2)
    assert float(s.cost(u, initial=s.initial)) == pytest.approx(want, abs=1e-12)
    assert float(s.cost(u, states=s.rollout(u).states)) == pytest.approx(want, abs=1e-12)
    with pytest.raises(StrelError, match="this scenario's cost has state terms"):
        s.cost(u)
    np.testing.assert_allclose(s.rollout(u).positions[-1, 0], q)


def test_not_toml_and_missing_file(tmp_path: Path) -> None:
    f = tmp_path / "x.toml"
    f.write_text("horizon = = 3")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(f)
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.toml")


def test_random_only_initialisation(tmp_path: Path) -> None:
    text = MINIMAL.replace("positions = [[0.0, 0.0], [1.0, 0.0]]", "").replace("[initial]\n", "")
    text += "[initial.random]\nseed = 4\nbounds = [[0, 1], [0, 1]]\nmin_separation = 0.2\n"
    f = tmp_path / "r.toml"
    f.write_text(text)
    s = load_scenario(f)
    assert s.initial.shape == (2, 2) and np.linalg.norm(s.initial[0] - s.initial[1]) >= 0.2
    np.testing.assert_array_equal(s.initial, load_scenario(f).initial)


SPEC_READS = ("attribute kind: {a, b};\nsignal x, goal_dist;\nedge dist;\n"
              "spec phi = a reach[dist <= 1] (goal_dist < x);\n")


@pytest.mark.parametrize(("edit", "key", "line", "message"), [
    (lambda t: t, "signals.points", None,
     "spec 'phi' reads signal 'goal_dist', which the scenario does not compute; add goal_dist = [x, y] "
     "(the distance to that point) under [signals.points]"),
    (lambda t: t + "[signals]\nbuiltin = ['y']\npoints = { goal_dist = [0.0, 0.0] }\n", "signals.builtin",
     "builtin = ['y']", "spec 'phi' reads signal 'x', which the scenario does not compute; add 'x' to signals.builtin"),
    (lambda t: t.replace("[graph]", "[graph]\nedges = ['hops']") + "[signals.points]\ngoal_dist = [0.0, 0.0]\n",
     "graph.edges", "edges = ['hops']", "spec 'phi' reads edge attribute 'dist'; add it to graph.edges (now ['hops'])"),
])
def test_scenario_computes_what_its_spec_reads(tmp_path: Path, edit, key: str, line: str | None,  # type: ignore[no-untyped-def]
                                              message: str) -> None:
    (tmp_path / "s.strel").write_text(SPEC_READS)
    f = tmp_path / "bad.toml"
    f.write_text(edit(MINIMAL + "[spec]\nfile = 's.strel'\n"))
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    d = e.value.diagnostics[0]
    assert d.message == f"key '{key}': {message}"
    assert d.span is not None
    assert f.read_text().splitlines()[d.line - 1] == (line or "file = 's.strel'")


def test_scenario_with_what_its_spec_reads_loads(tmp_path: Path) -> None:
    (tmp_path / "s.strel").write_text(SPEC_READS)
    f = tmp_path / "ok.toml"
    f.write_text(MINIMAL + "[spec]\nfile = 's.strel'\n[signals.points]\ngoal_dist = [0.0, 0.0]\n")
    assert load_scenario(f).signals.points == {"goal_dist": (0.0, 0.0)}


def test_error_caret_skips_commented_out_keys_and_strings(tmp_path: Path) -> None:
    """The position of a bad key is where it is set, not a comment or a string mentioning it."""
    f = tmp_path / "bad.toml"
    text = MINIMAL.replace("horizon = 3", 'horizon = 3\nname = "radius = 1"  # radius = 2 was better')
    text = text.replace("[graph]\n", "[graph]\n# rules = [{ kind = \"proximity\", radius = 3 }]\n")
    f.write_text(text.replace("radius = 1.5 }", "radius = -1 }"))
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    line = next(i for i, ln in enumerate(f.read_text().splitlines(), 1) if "radius = -1" in ln)
    col = f.read_text().splitlines()[line - 1].index("radius = -1") + 1
    d = e.value.diagnostics[0]
    assert (d.line, d.column) == (line, col), str(e.value)


def test_graph_is_needed_only_for_spatial_operators_among_several_agents(tmp_path: Path) -> None:
    """Two agents and a spec without reach/escape load without [graph] (nobody connected) and compute only the
    signals the spec reads; a spatial spec without [graph] is an error at the key."""
    text = MINIMAL[:MINIMAL.index("[graph]")] + "[spec]\nfile = 's.strel'\n"
    (tmp_path / "s.strel").write_text("signal x, y;\nspec p = F[0, 3] (x > 1);\n")
    f = tmp_path / "s.toml"
    f.write_text(text)
    s = load_scenario(f)
    assert s.signals.builtin == ("x",) and s.edges == ()
    assert not np.any(s.rollout(np.zeros((3, 1, 2))).adjacency)
    (tmp_path / "s.strel").write_text("attribute kind: {a, b};\nsignal x;\nedge dist;\n"
                                      "spec p = a reach[dist <= 1] (x > 0);\n")
    with pytest.raises(ScenarioError, match=r"key 'graph': a \[graph\] with rules: the spec's spatial operators"):
        load_scenario(f)
