"""MoonLight's own .mls scripts (tests/fixtures/moonlight_scripts, Apache-2.0, see its README) run by
MoonLight 0.3.1 and by strelc (``strelc import``) on the same random traces.

``SCRIPTS`` is the committed list: for each script, whether MoonLight 0.3.1 loads it and, if not,
where strelc's one-line error points (MoonLight's own position where it reports one); for the
parametric formulas, the parameter settings each is monitored at.  docs/moonlight.md has the
same list with the results of ``python -m pytest -m moonlight tests/test_moonlight_scripts.py``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent / "fixtures" / "moonlight_scripts"


@dataclass(frozen=True)
class Script:
    path: str  # relative to the MoonLight repository (and to ROOT)
    loads: bool  # MoonLight 0.3.1 loads it
    error: tuple[int, int] | None = None  # strelc's error (line, column) where it does not
    moonlight_error: tuple[int, int] | None = None  # MoonLight's position (line, column + 1), where it gives one
    #: formula -> parameter settings (in declaration order), for the parametric formulas
    settings: dict[str, tuple[tuple[float, ...], ...]] = field(default_factory=dict)
    #: formula -> why its values are compared on signals constant over time (a documented difference)
    constant_signals: dict[str, str] = field(default_factory=dict)
    #: formula -> why its values are compared on signals and a graph constant over time
    static: dict[str, str] = field(default_factory=dict)

    @property
    def text(self) -> str:
        return (ROOT / self.path).read_text(encoding="utf-8")


_TRANSMISSION = {"Spec1": ((2.0,), (3.0,), (3.5,)), "Spec2": ((3.0, 0.5), (2.5, 1.0), (3.5, 0.0)),
                 "Spec6": ((3.0, 0.5, 0.2), (2.5, 1.0, 0.4), (3.5, 0.0, 0.3)),
                 "Spec7": ((3.0, 0.5, 0.2), (2.5, 1.0, 0.4), (3.5, 0.0, 0.3))}
_NEXT_STEP = ("MoonLight's somewhere, everywhere, escape and reach read their operand at the next change point with "
              "the graph of step t (docs/moonlight.md): compared where the operand is the same at both")
_NEXT_GRAPH = _NEXT_STEP + "; the operand reads the graph, so the graph is constant too"

SCRIPTS: tuple[Script, ...] = (
    Script("console/src/test/resources/testscript.mls", False, (3, 4), (3, 4)),
    Script("distribution_files/matlab/examples/SpatioTemporalExamples/Pattern/patternMonitorScript.mls", True),
    Script("distribution_files/matlab/examples/SpatioTemporalExamples/SensorNetworkExample/SpatialEvalPaper/"
           "sensorScript.mls", False, (14, 1), (14, 1)),
    Script("distribution_files/matlab/examples/SpatioTemporalExamples/SensorNetworkExample/sensorNetMonitorScript.mls",
           True, settings={"Ppar": ((1.0,), (2.0,), (3.0,))},
           constant_signals={f: _NEXT_STEP for f in ("P1", "P3", "P3bis", "SensNetk", "SensBool", "PT2", "PE")},
           static={f: _NEXT_GRAPH for f in ("P5", "Pnest")}),
    Script("distribution_files/matlab/examples/TemporalExamples/AutomaticTransmission/Falsification/multiple_spec.mls",
           True, settings=_TRANSMISSION),
    Script("distribution_files/matlab/examples/TemporalExamples/AutomaticTransmission/multiple_spec.mls", True,
           settings=_TRANSMISSION),
    Script("distribution_files/matlab/examples/TemporalExamples/Old/oldExp/SimulinkModelFromBreach/TempFormScript.mls",
           False, (1, 1), (1, 1)),
    Script("distribution_files/matlab/examples/TemporalExamples/Old/oldExp/TempFormScript.mls", False, (1, 1), (1, 1)),
    Script("distribution_files/matlab/examples/TemporalExamples/RV20_exp/multiple_spec.mls", False, (4, 1), (4, 1)),
    Script("distribution_files/matlab/examples/TemporalExamples/RV20_exp/multiple_specBool.mls", False, (4, 1),
           (4, 1)),
    Script("distribution_files/matlab/examples/TemporalExamples/RV20_exp/multiple_specQuant.mls", False, (4, 1),
           (4, 1)),
    Script("distribution_files/matlab/examples/TemporalExamples/SimpleExamples/multipleMonitors.mls", True),
    Script("distribution_files/matlab/examples/TemporalExamples/SimpleExamples/parametricMonitor.mls", True,
           settings={"phi1": ((0.0, 0.2), (0.1, 0.3), (0.0, 0.5)), "phi2": ((-0.5,), (0.0,), (0.7,))}),
    Script("examples/spatio-temporal/epidemic/src/main/resources/epidemic.mls", False, (5, 48)),
    Script("examples/temporal/simpleTemporal/src/main/resources/booleanmonitor.mls", True),
    Script("examples/temporal/simpleTemporal/src/main/resources/multipleMonitors.mls", False, (1, 1), (1, 1)),
    Script("examples/temporal/simpleTemporal/src/main/resources/parametricMonitor.mls", False, (1, 1), (1, 1)),
    Script("matlab/src/test/resources/multipleMonitors.mls", False, (1, 24), (1, 24)),
    Script("python/examples/script.mls", True),
)


# ------------------------------------------------------------------------- random inputs


@dataclass(frozen=True)
class Inputs:
    """One random input of a script: sampling times, signals (T, N) by name, graph (T, N, N) and edge
    weights by name (empty for a temporal script)."""

    time: np.ndarray
    signals: dict[str, np.ndarray]
    adjacency: np.ndarray
    edges: dict[str, np.ndarray]


def random_inputs(script: Any, seed: int, constant: bool = False, static: bool = False) -> Inputs:
    """Signals of the script's declared types (``int`` ones small integers 1..3, ``real`` ones continuous,
    so every operand changes at every step), on a random symmetric graph per step for a spatial script;
    ``constant``: each agent's signals the same at every step; ``static``: the graph too.  Times 0, 0.1,
    0.2, ... (temporal) or 0, 1, 2, ... (spatial)."""
    rng = np.random.default_rng(seed)
    spatial = bool(script.edges)
    T, N = (6, 5) if spatial else (12, 1)
    time = np.arange(T, dtype=float) * (1.0 if spatial else 0.1)
    signals = {}
    for v in script.signals:
        shape = (1, N) if constant or static else (T, N)
        x = rng.integers(1, 4, size=shape).astype(float) if v.type == "int" else rng.uniform(-1, 4, size=shape)
        signals[v.name] = np.broadcast_to(x, (T, N)).copy()
    adj = np.zeros((T, N, N), dtype=bool)
    edges: dict[str, np.ndarray] = {}
    if spatial:
        upper = np.triu(rng.random((1 if static else T, N, N)) < 0.45, 1)
        upper = np.broadcast_to(upper, (T, N, N))
        adj = upper | upper.transpose(0, 2, 1)
        for v in script.edges:
            w = rng.uniform(10, 150, size=(T, N, N)) if v.name != "hop" else np.ones((T, N, N))
            edges[v.name] = np.where(adj, np.triu(w) + np.triu(w, 1).transpose(0, 2, 1), 0.0)
    return Inputs(time, signals, adj, edges)


# ------------------------------------------------------------------------------- runners


def moonlight_values(monitor: Any, script: Any, inp: Inputs, params: tuple[float, ...]) -> np.ndarray:
    """(T, N) MoonLight values at the sampling times (NaN where its output has not started)."""
    times = [float(t) for t in inp.time]
    T, N = inp.adjacency.shape[0], inp.adjacency.shape[1]
    comp = monitor.scriptComponent
    if not script.edges:
        res = [comp.monitorToArray(times, [[float(inp.signals[v.name][t, n]) for v in script.signals]
                                           for t in range(T)], *params) for n in range(N)]
    else:
        graph = [[[float(i), float(j), *(float(inp.edges[v.name][t, i, j]) for v in script.edges)]
                  for i in range(N) for j in range(N) if inp.adjacency[t, i, j]] for t in range(T)]
        for t in range(T):  # jnius cannot convert an empty edge list: a self loop of weight 0 changes nothing
            if not graph[t]:
                graph[t] = [[0.0, 0.0, *([0.0] * len(script.edges))]]
        values = [[[float(inp.signals[v.name][t, n]) for v in script.signals] for t in range(T)] for n in range(N)]
        res = comp.monitorToObjectArrayAdjacencyListWithPrint(times, graph, times, values, *params)
    out = np.full((T, N), np.nan)
    for n, loc in enumerate(res):
        pts = np.array(loc, dtype=float).reshape(-1, 2)
        for t, tau in enumerate(times):  # the last point ends MoonLight's output (a window leaves the trace)
            seen = pts[pts[:, 0] <= tau + 1e-9]
            if len(seen) and tau <= pts[-1, 0] + 1e-9:
                out[t, n] = seen[-1, 1]
    return out


def strelc_values(program: Any, name: str, inp: Inputs, params: dict[str, float], boolean: bool) -> np.ndarray:
    """(T, N) strelc values of spec or let ``name`` of the imported, checked program (float: 1/0 verdicts
    under the boolean domain)."""
    import strelc
    from strelc.traces import Trace

    lets = {let.name: let for let in program.lets}
    target = lets[name] if name in lets else program
    sem = "boolean" if boolean else "robust"
    kw = {} if name in lets else {"spec": name, "params": params}
    m = strelc.compile(target, semantics=sem, **kw)
    edges = {k if k != "hop" else "_hop": v for k, v in inp.edges.items()}
    tr = Trace(dict(inp.signals), {}, inp.adjacency, edges, time=inp.time)
    return np.asarray(m(tr).values, dtype=float)
