"""Explanations: following the witness alone reproduces the value, checked against the brute-force
reference of the definition (tests/reference.py) on random formulas and traces, and by hand."""

from __future__ import annotations

import math
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
import reference as ref
from hypothesis import given, settings
from hypothesis import strategies as st

import strelc
from strelc.checker.model import CheckedSpec
from strelc.cli import main
from strelc.explain import Explanation, explain, explain_spec, render
from strelc.explain.witness import window
from strelc.syntax import ast

FORMULAS, TRACES, _, _ = ref._strategies()


def _walk_ok(trace: ref.Trace, t: int, route: tuple[int, ...]) -> bool:
    adj = np.asarray(trace.adjacency, dtype=bool)[t]
    return all(adj[a, b] for a, b in pairwise(route))


def _length(trace: ref.Trace, t: int, route: tuple[int, ...], fn: str) -> float:
    succ = ref.successors(trace, t, fn)
    return float(ref.walk_length(succ, route)[-1])


def check_node(e: Explanation, trace: ref.Trace, cache: dict) -> None:
    """The node's value is the definition's, and its witness reproduces it."""

    def val(f: ast.Formula) -> np.ndarray:
        if f not in cache:
            cache[f] = ref.evaluate(f, trace)
        return cache[f]

    assert val(e.formula)[e.t, e.agent] == e.value
    f = e.formula
    if isinstance(f, (ast.Reach, ast.Spatial, ast.Escape)):
        if e.route is None:  # no admissible route at all: the max (min) over the empty set
            assert e.value == (math.inf if isinstance(f, ast.Spatial) and f.op == "everywhere" else -math.inf)
            succ = ref.successors(trace, e.t, f.bound.function)
            x = val(f.operand if not isinstance(f, ast.Reach) else f.right)[e.t]
            targets = (ref.escape_targets(succ, e.agent, x, ref.ref_bound(f.bound)) if isinstance(f, ast.Escape)
                       else ref.reach_targets(succ, e.agent, None, x, ref.ref_bound(f.bound)))
            assert not targets
            assert not e.children
            return
        route = e.route
        assert route[0] == e.agent and _walk_ok(trace, e.t, route)
        bound = ref.ref_bound(f.bound)
        if isinstance(f, ast.Escape):
            dist = ref.shortest_distances(ref.successors(trace, e.t, f.bound.function), route[0])
            assert bound.admits(dist[route[-1]]) and float(dist[route[-1]]) == e.length
            chain = [float(val(f.operand)[e.t, j]) for j in route]
            assert min(chain) == e.value
        else:
            assert bound.admits(_length(trace, e.t, route, f.bound.function)) if len(route) > 1 else bound.admits(0)
            assert _length(trace, e.t, route, f.bound.function) == e.length
            right = f.right if isinstance(f, ast.Reach) else f.operand
            end = float(val(right)[e.t, route[-1]])
            if isinstance(f, ast.Spatial):
                assert end == e.value
            else:
                assert min([end, *(float(val(f.left)[e.t, j]) for j in route[:-1])]) == e.value
        assert [a for a, _ in e.route_values] == ([route[-1]] if isinstance(f, ast.Spatial) else list(route))
    elif isinstance(f, ast.Temporal) and e.children:
        assert e.children[0].t in window(f.op in ("F", "G"), f.interval, e.t, trace.adjacency.shape[0])
    if e.children and not isinstance(f, ast.Surround):
        (c,) = e.children
        assert c.sign * c.value == e.value
    for c in e.children:
        check_node(c, trace, cache)


@settings(max_examples=120, deadline=None)
@given(FORMULAS, TRACES(), st.data())
def test_witness_reproduces_the_value(f: ast.Formula, trace: ref.Trace, data: st.DataObject) -> None:
    T, N = np.asarray(trace.adjacency).shape[:2]
    t = data.draw(st.integers(0, T - 1))
    agent = data.draw(st.none() | st.integers(0, N - 1))
    report = explain_spec(CheckedSpec("phi", f, 0, 0, ast.NOSPAN), trace, t, agent)
    expected = ref.evaluate(f, trace)
    if agent is None:
        assert report.team == expected[t].min() == report.tree.value
    check_node(report.tree, trace, {})
    assert render(report).count("\n") >= 1


def _path_trace(x: list[float], w: list[float] | None = None) -> strelc.Trace:
    """One step, path 0 - 1 - ... - n-1, signal x, edge weights w (default 1)."""
    n = len(x)
    adj = np.zeros((1, n, n), dtype=bool)
    wt = np.zeros((1, n, n))
    for i in range(n - 1):
        adj[0, i, i + 1] = adj[0, i + 1, i] = True
        wt[0, i, i + 1] = wt[0, i + 1, i] = 1.0 if w is None else w[i]
    return strelc.Trace({"x": np.array([x])}, {"role": np.array(["a"] * n)}, adj, {"w": wt})


SRC = "attribute role: {a, b};\nsignal x;\nedge w;\n"


def test_reach_route_by_hand() -> None:
    # path 1 - 2 - 3 - 4, x = 3, 1, 5, 4: (x > 0) reach[hops <= 3] (x > 4.5) from agent 1 goes 1 -> 2 -> 3,
    # bottleneck min(x(1), x(2)) = 1 at agent 2 (the endpoint's x - 4.5 = 0.5 is larger)
    prog = strelc.check(SRC + "spec p = (x > 0) reach[hops <= 3] (x > 4.5);")
    r = explain_spec(prog.spec("p"), _path_trace([3.0, 1.0, 5.0, 4.0]), 0, 0, source=prog.source)
    assert r.tree.value == 0.5 and r.tree.route == (0, 1, 2) and r.tree.length == 2
    assert r.tree.children[0].agent == 2 and r.tree.children[0].formula == prog.spec("p").formula.right
    text = render(r)
    assert "4:10" in text and "best route 1 -> 2 -> 3 (hops 2)" in text and "x > 4.5" in text


def test_escape_and_everywhere_by_hand() -> None:
    trace = _path_trace([5.0, 1.0, 3.0, 4.0], [1.0, 2.0, 0.5])
    prog = strelc.check(SRC + "spec e = escape[w >= 3] (x > 0);\nspec v = everywhere[w <= 3] (x > 2);")
    e = explain_spec(prog.spec("e"), trace, 0, 3).tree  # from 4 only agent 1 is at d_S >= 3 (3.5), past agent 2 (x = 1)
    assert (e.value, e.route, e.length) == (1.0, (3, 2, 1, 0), 3.5) and e.children[0].agent == 1
    v = explain_spec(prog.spec("v"), trace, 0, 0).tree  # endpoints within 3 of agent 1: 1, 2, 3 (w 0, 1, 3)
    assert v.value == -1.0 and v.route == (0, 1) and v.children[0].agent == 1


def test_empty_set_is_explained() -> None:
    # a lone agent has no route of 1 or 2 hops: the max over no route is -inf, everywhere's min +inf
    prog = strelc.check(SRC + "spec s = somewhere[hops in [1, 2]] (x > 0);\n"
                              "spec v = everywhere[hops in [1, 2]] (x > 0);")
    trace = _path_trace([2.0])
    for name, value in (("s", -math.inf), ("v", math.inf)):
        e = explain_spec(prog.spec(name), trace, 0, 0).tree
        assert e.value == value and e.route is None and "no route" in e.why


def test_monitor_explain_says_which_semantics() -> None:
    m = strelc.compile(SRC + "spec p = F[0, 0] (x > 1);", semantics="counting")
    r = explain(m, _path_trace([3.0, 0.5]))
    assert r.agent == 1 and r.tree.value == -0.5 and "exact robust" in r.note
    assert explain(strelc.compile(SRC + "spec p = x > 1;"), _path_trace([3.0, 0.5])).note == ""


def test_cli_explain_case_study(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["monitor", "examples/manet.strel", "examples/manet_trace.npz", "--explain", "--at", "0"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("spec phi at t=0, agent 1 (endDevice): -1")
    assert "23:12  collision_free & connected & at_goal" in out
    assert main(["monitor", "examples/manet.strel", "examples/manet_trace.npz", "--explain", "--agent", "8"]) == 1
    assert "--agent 8 is outside the team (agents 1..7)" in capsys.readouterr().err


def test_cli_explain_a_let_and_plot_its_route(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "route.png"
    assert main(["monitor", "examples/manet.strel", "examples/manet_trace.npz", "--explain", "--spec", "connected",
                 "--at", "2", "--plot", str(out)]) == 0
    text = capsys.readouterr().out
    assert "best route 1 -> 5 (dist 1.897): its endpoint's value decides" in text and out.stat().st_size > 0


def test_draw_route_draws_arrows() -> None:
    from strelc.agents.plot import draw_route, pyplot

    _fig, ax = pyplot().subplots()
    draw_route(ax, np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), (0, 1, 2))
    assert sum(p.get_gid() == "route" for p in ax.patches) == 3  # the start ring and two arrows
    with pytest.raises(strelc.StrelError, match=r"shape \(N, 2\)"):
        draw_route(ax, np.zeros((3, 3)), (0, 1))


@pytest.mark.parametrize("doc", ["docs/explain.md", "README.md"])
def test_documented_explanations_are_real(doc: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import re
    import shlex

    blocks = re.findall(r"```console\n\$ (strelc monitor [^\n]*--explain[^\n]*)\n(.*?)```", Path(doc).read_text(),
                        re.S)
    assert blocks
    for command, expected in blocks:
        argv = [str(tmp_path / "route.png") if a.endswith(".png") else a for a in shlex.split(command)[1:]]
        assert main(argv) == 0
        assert capsys.readouterr().out == expected, command


def test_nan_is_reported_not_chased() -> None:
    prog = strelc.check(SRC + "spec p = F[0, 0] (x > 1) & (x < 5);")
    e = explain_spec(prog.spec("p"), _path_trace([math.nan, 2.0]), 0, 0).tree
    assert math.isnan(e.value) and "not a number" in e.why and not e.children
