"""Scenario files (TOML): a team, its dynamics, graph rule, signals, spec and semantics.

``load_scenario(path)`` reads and validates one file; every mistake raises
:class:`strelc.diagnostics.ScenarioError` naming the file, the key and what was expected.
docs/agents.md documents every key; examples/manet/scenario.toml is the paper's case study.
Agent labels in files are 1-based, as in the paper; in Python they are 0-based indices.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from strelc.agents.ball import AUTO, BallRequest
from strelc.agents.costs import Cost, Limits, Target
from strelc.agents.dynamics import BOUND_MODES, Bounds, Dynamics, get_model
from strelc.agents.graphs import EDGE_ATTRIBUTES, AllOf, Delaunay, NoEdges, Proximity, Rule, Voronoi
from strelc.agents.motion import MOTION_SIGNALS, VELOCITY_MODELS, has_velocity, motion_signals
from strelc.agents.signals import BUILTIN_SIGNALS, POSITION_SIGNALS, SignalSpec
from strelc.diagnostics import Diagnostic, ScenarioError, StrelCheckError, StrelError
from strelc.lower.config import LINK_EDGE, SEMANTICS, Params
from strelc.lower.ir import Escape, Reach
from strelc.source import Source, Span
from strelc.suggest import did_you_mean
from strelc.tomlspan import code_only, locate

Array = Any
TOP_KEYS = ("name", "horizon", "spec", "semantics", "agents", "initial", "dynamics", "graph", "signals", "cost",
            "constraints", "synth")


@dataclass(frozen=True)
class Sampler:
    """Seeded uniform sampler of initial positions with a minimum separation.

    Positions are uniform inside the box ``bounds``, or, when ``radius = (r0, r1)`` is set,
    uniform (in area) on the annulus r0 <= |q - center| <= r1 (intersected with the box when
    both are given).  Only the agents in ``agents`` (0-based) are re-drawn; the others keep the
    fixed initial positions (when there are any), and the separation is enforced against all.
    """

    seed: int
    bounds: tuple[tuple[float, float], tuple[float, float]] | None
    min_separation: float
    agents: tuple[int, ...]
    max_tries: int = 10_000
    radius: tuple[float, float] | None = None
    center: tuple[float, float] = (0.0, 0.0)

    def _draw(self, rng: np.random.Generator, k: int) -> np.ndarray:
        if self.radius is None:
            assert self.bounds is not None
            lo = np.array([b[0] for b in self.bounds])
            hi = np.array([b[1] for b in self.bounds])
            return rng.uniform(lo, hi, size=(k, 2))
        r0, r1 = self.radius
        r = np.sqrt(rng.uniform(r0 * r0, r1 * r1, size=k))
        a = rng.uniform(0.0, 2.0 * np.pi, size=k)
        return np.asarray(self.center) + np.stack([r * np.cos(a), r * np.sin(a)], axis=-1)

    def _inside(self, q: np.ndarray) -> bool:
        if self.bounds is None:
            return True
        return all(self.bounds[c][0] <= v <= self.bounds[c][1] for p in q for c, v in enumerate(p))

    def sample(self, base: np.ndarray, n: int, seed: int | None = None) -> np.ndarray:
        """``n`` initial team positions (n, N, 2), reproducible for a given seed."""
        rng = np.random.default_rng(self.seed if seed is None else seed)
        out = np.repeat(base[None], n, axis=0).astype(np.float64)
        idx = list(self.agents)
        for s in range(n):
            for _ in range(self.max_tries):
                cand = out[s].copy()
                cand[idx] = self._draw(rng, len(idx))
                d = np.where(np.eye(len(cand), dtype=bool), np.inf, np.linalg.norm(cand[:, None] - cand[None], axis=-1))
                if d.min() >= self.min_separation and (self.radius is None or self._inside(cand[idx])):
                    out[s] = cand
                    break
            else:
                where = f"radius {self.radius}" if self.radius is not None else f"{self.bounds}"
                raise ScenarioError(f"could not place the agents {self.min_separation} apart inside "
                                    f"{where} in {self.max_tries} tries (loosen [initial.random])")
        return out


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario; ``rollout(controls)`` turns controls into a monitorable trace."""

    name: str
    n_agents: int
    attributes: Mapping[str, tuple[str, ...]]
    controlled: tuple[int, ...]
    initial: np.ndarray
    dynamics: Dynamics
    graph: Rule
    edges: tuple[str, ...]
    signals: SignalSpec
    horizon: int
    params: Params = field(default_factory=Params)
    costs: Cost = field(default_factory=Cost)
    limits: Limits = field(default_factory=Limits)
    spec_file: Path | None = None
    spec_name: str | None = None
    spec_params: Mapping[str, float] = field(default_factory=dict)  # a parametric spec's values ([spec.params])
    sampler: Sampler | None = None
    headings: np.ndarray | None = None
    velocities: np.ndarray | None = None  # (n_controlled, 2) initial velocities (models with one); None: zeros
    path: Path | None = None
    search_box: tuple[tuple[float, float], tuple[float, float]] = ((-1.0, -1.0), (1.0, 1.0))  # (lo, hi) per component
    min_robustness: float | None = None  # [synth] min_robustness: smooth robustness >= this as a hard constraint
    ball: BallRequest = None  # [semantics] ball: the torch/jax monitors' ball capacity, "auto" or unset (ball.py)
    _monitors: dict[tuple[str, tuple[tuple[str, Any], ...]], Any] = field(default_factory=dict, repr=False,
                                                                          compare=False)
    # what consumers compile for this scenario (see ``cached``); not an init field, so that
    # dataclasses.replace gives a new scenario an empty one
    _cache: dict[Hashable, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def n_controlled(self) -> int:
        return len(self.controlled)

    @cached_property
    def attribute_arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, dtype=str) for k, v in self.attributes.items()}

    def zero_controls(self, batch: tuple[int, ...] = ()) -> np.ndarray:
        """Zero controls (*batch, horizon, n_controlled, 2)."""
        return np.zeros((*batch, self.horizon, self.n_controlled, 2))

    def sample_initial(self, n: int, seed: int | None = None) -> np.ndarray:
        """``n`` initial positions (n, N, 2) from the scenario's sampler."""
        if self.sampler is None:
            raise file_error(self._where(), "the scenario has no [initial.random] sampler")
        return self.sampler.sample(self.initial, n, seed)

    @property
    def initial_rest(self) -> np.ndarray | None:
        """The rest of the controlled agents' initial state beyond their positions (nc, S - 2), None for
        zeros (:meth:`strelc.agents.dynamics.Dynamics.initial_state`): the unicycle's headings."""
        if self.headings is not None and self.dynamics.model == "unicycle":
            return np.asarray(self.headings, dtype=np.float64)[:, None]
        if self.velocities is not None and has_velocity(self.dynamics.model):
            return np.asarray(self.velocities, dtype=np.float64)
        return None

    def initial_state(self, B: Any, initial: Array) -> Array:
        """The controlled agents' state (*batch, nc, S) for team positions ``initial`` (*batch, N, 2)."""
        q0c = initial[..., list(self.controlled), :]
        rest = self.initial_rest
        return self.dynamics.initial_state(B, q0c, None if rest is None else B.asarray(rest, like=q0c))

    def rollout(self, controls: Array, backend: Any = None, initial: Array | None = None) -> Any:
        """The :class:`strelc.agents.rollout.Rollout` (a Trace with positions) of ``controls``; the
        backend is the controls' array library unless named."""
        from strelc.agents.rollout import rollout
        from strelc.backends import backend_of

        return rollout(self, controls, backend=backend or backend_of(controls), initial=initial)

    def monitor(self, backend: str = "numpy", **overrides: Any) -> Any:
        """The compiled monitor of the scenario's spec and semantics (cached per backend)."""
        if not isinstance(backend, str) and not hasattr(backend, "jit"):  # a name or a backend object
            raise StrelError(_not_a_backend(backend))
        if self.spec_file is None:
            raise file_error(self._where(), "the scenario names no [spec] file")
        key = (backend, tuple(sorted(overrides.items())))
        if key not in self._monitors:
            import strelc

            kwargs = self.semantics_kwargs() | overrides
            if "ball" not in kwargs and backend != "numpy":
                kwargs["ball"] = self.ball_capacity
            if kwargs.get("semantics") != "counting":
                kwargs.pop("k_link", None)  # an option of the counting semantics (the verdict never reads it)
            self._monitors[key] = strelc.compile(str(self.spec_file), backend=backend, spec=self.spec_name,
                                                 params=dict(self.spec_params), **kwargs)
        return self._monitors[key]

    @cached_property
    def ball_capacity(self) -> int | None:
        """The ``Params.ball`` of this scenario's torch and jax monitors: ``[semantics] ball``, "auto"
        resolved by probing the scenario (:func:`strelc.agents.ball.capacity`)."""
        from strelc.agents.ball import capacity

        return capacity(self, self.ball)

    def semantics_kwargs(self) -> dict[str, Any]:
        p = self.params
        return {"semantics": p.semantics, "beta": p.beta, "rho_max": p.rho_max, "k_d": p.k_d, "k_R": p.k_R,
                "k_ag": p.k_ag, "route_count": p.route_count, "k_link": p.k_link}

    @property
    def trace_edges(self) -> tuple[str, ...]:
        """The edge attributes a rollout carries: ``[graph] edges``, and the link margins when the
        semantics reads them (``[semantics] k_link``)."""
        return (*self.edges, LINK_EDGE) if self.params.k_link is not None else tuple(self.edges)

    @property
    def gamma(self) -> float:
        """The control cost's weight (the paper's gamma, ``[cost] control``)."""
        return self.costs.control

    def cost(self, controls: Array, backend: Any = None, states: Array | None = None,
             initial: Array | None = None, applied: bool = False) -> Array:
        """The ``[cost]`` of the admissible controls (*batch,): control, velocity, position and terminal
        terms (:mod:`strelc.agents.costs`), in the controls' array library unless ``backend`` is named (a
        torch tensor keeps its graph).  The state terms read ``states`` (*batch, H+1, nc, S) (a rollout's),
        or roll the controlled agents out from the team's ``initial`` positions (N, 2).  ``controls`` are
        the optimiser's, put through the bounds here, or with ``applied=True`` what the agents applied
        (a Result's): tanh bounds are not idempotent, so those must not be squashed twice."""
        from strelc.backends import backend_of, get_backend

        B = get_backend(backend or backend_of(controls))
        if isinstance(controls, list | tuple):
            controls = np.asarray(controls, dtype=np.float64)
        u = controls if applied else self.dynamics.admissible(B, controls)
        if states is None and self.costs.needs_states:
            if initial is None:
                raise StrelError("this scenario's cost has state terms (velocity, position or terminal): pass the "
                                 "rollout's states= or the team's initial= positions")
            q0 = B.asarray(np.asarray(initial, dtype=np.float64), like=u)
            states = self.dynamics.states(B, self.initial_state(B, q0), controls, applied=applied)
        return self.costs(B, self.dynamics.model, u, states)

    def _where(self) -> str:
        return str(self.path) if self.path else self.name

    def fingerprint(self) -> dict[str, Any]:
        """The shape a controller depends on (stored in MODEL.pt, compared by ``strelc evaluate``); the
        controlled agents are 1-based, as in scenario files."""
        return {"name": self.name, "n_agents": self.n_agents,
                "controlled": [int(c) + 1 for c in self.controlled], "horizon": self.horizon,
                "dynamics": self.dynamics.model, "spec": self.spec_name}

    def cached(self, key: Hashable, make: Callable[[], Any]) -> Any:
        """``make()``, made once for this scenario and ``key`` and kept with it: what a consumer compiles
        for the scenario (the receding horizon's tail objective), or loads for it by content (a policy,
        keyed by its hash), lives and dies with the scenario object."""
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]


def _not_a_backend(x: Any) -> str:
    """What ``scenario.monitor(x)`` should have been when ``x`` is not a backend (a trace: call the monitor)."""
    from strelc.backends import backend_of
    from strelc.traces import Trace

    what = type(x).__name__
    if not isinstance(x, Trace):
        return f"scenario.monitor(backend) takes a backend name ('numpy', 'torch' or 'jax'), got a {what}"
    lib, var = backend_of(x.adjacency), "rollout" if what == "Rollout" else "trace"
    call = f"scenario.monitor()({var})" if lib == "numpy" else f"scenario.monitor('{lib}')({var})"
    return (f"scenario.monitor(backend) takes a backend name ('numpy', 'torch' or 'jax'), not the {what} to "
            f"evaluate: call the monitor it returns, {call}")


# ----------------------------------------------------------------------------- loading

def file_error(file: str, message: str) -> ScenarioError:
    """``FILE: error: message`` as a ScenarioError."""
    d = Diagnostic(message, None, source=Source(file, ""))
    return ScenarioError(d.render(), [d])


def toml_error(file: str, text: str, e: tomllib.TOMLDecodeError) -> ScenarioError:
    """A TOML syntax error at its line and column, with the source line and a caret (tomllib puts
    the position in its message: "... (at line 3, column 5)")."""
    m = re.search(r"\s*\(at line (\d+), column (\d+)\)$", str(e))
    end = re.search(r"\s*\(at end of document\)$", str(e))
    message = str(e)[:m.start()] if m else str(e)[:end.start()] if end else str(e)
    span = None
    if m:
        line, col = int(m.group(1)), int(m.group(2))
        span = Span(line, col, line, col + 1)
    elif end:
        lines = text.splitlines() or [""]
        span = Span(len(lines), len(lines[-1]) + 1, len(lines), len(lines[-1]) + 2)
    d = Diagnostic(f"not valid TOML: {message}", span, source=Source(file, text))
    return ScenarioError(d.render(), [d])


class _Reader:
    """Typed access to a TOML table that reports file, key and expectation on every mistake."""

    def __init__(self, file: str, text: str = "") -> None:
        self.file = file
        self.source = Source(file, text)

    def fail(self, key: str, expected: str, got: Any = ...) -> ScenarioError:
        tail = "" if got is ... else f", got {got!r}"
        return self.at(key, f"expected {expected}{tail}")

    def at(self, key: str, message: str, near: tuple[str, ...] = ()) -> ScenarioError:
        """``key 'KEY': message`` at the key's line (when it is not written, at the first of ``near`` that is)."""
        span = next((sp for k in (key, *near) if (sp := locate(self.source.text, k)) is not None), None)
        d = Diagnostic(f"key '{key}': {message}", span, source=self.source)
        return ScenarioError(d.render(), [d])

    def label(self, key: str, index: int, value: str, message: str) -> ScenarioError:
        """:meth:`at`, with the caret under the ``index``-th string of the list set at ``key`` when found."""
        err = self.at(key, message)
        span = err.diagnostics[0].span
        if span is None:
            return err
        lines = self.source.text.splitlines()
        strings = re.compile(r"\"(?:[^\"\\]|\\.)*\"|'[^']*'")
        seen = 0
        for ln in range(span.line - 1, len(lines)):
            code = code_only(lines[ln])
            start = span.end_column if ln == span.line - 1 else 0
            for m in strings.finditer(lines[ln], start):
                if m.start() >= len(code) or code[m.start()] != lines[ln][m.start()]:  # in a comment
                    continue
                if seen == index:
                    at = Span(ln + 1, m.start() + 2, ln + 1, m.start() + 2 + len(value))
                    d = Diagnostic(f"key '{key}': {message}", at, source=self.source)
                    return ScenarioError(d.render(), [d])
                seen += 1
            if "]" in code:
                break
        return err

    def table(self, data: Mapping[str, Any], key: str, allowed: tuple[str, ...], required: bool = False
              ) -> dict[str, Any]:
        val = _dig(data, key)
        if val is None:
            if required:
                raise self.fail(key, "a table [" + key + "]")
            return {}
        if not isinstance(val, dict):
            raise self.fail(key, "a table [" + key + "]", val)
        for k in val:
            if k not in allowed:
                raise self.fail(f"{key}.{k}", f"one of the keys {', '.join(allowed)} (unknown key)")
        return val

    def number(self, data: Mapping[str, Any], key: str, full: str, default: Any = ..., positive: bool = False
               ) -> Any:
        if key not in data:
            if default is ...:
                raise self.fail(full, "a number (missing)")
            return default
        v = data[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.fail(full, "a number", v)
        if positive and not v > 0:
            raise self.fail(full, "a positive number", v)
        return float(v)

    def integer(self, data: Mapping[str, Any], key: str, full: str, default: Any = ..., minimum: int | None = None
                ) -> Any:
        if key not in data:
            if default is ...:
                raise self.fail(full, "an integer (missing)")
            return default
        v = data[key]
        if isinstance(v, bool) or not isinstance(v, int) or (minimum is not None and v < minimum):
            raise self.fail(full, "an integer" + ("" if minimum is None else f" >= {minimum}"), v)
        return v

    def string(self, data: Mapping[str, Any], key: str, full: str, default: Any = ...,
               choices: tuple[str, ...] | None = None) -> Any:
        if key not in data:
            if default is ...:
                raise self.fail(full, "a string (missing)")
            return default
        v = data[key]
        if not isinstance(v, str) or (choices is not None and v not in choices):
            raise self.fail(full, "a string" + ("" if choices is None else " among " + ", ".join(choices)), v)
        return v

    def points(self, v: Any, full: str, n: int | None = None) -> np.ndarray:
        ok = isinstance(v, list) and all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(c, int | float) and not isinstance(c, bool)
                                                         for c in p) for p in v)
        if not ok or (n is not None and len(v) != n):
            count = "" if n is None else f"{n} "
            raise self.fail(full, f"a list of {count}[x, y] number pairs", v)
        return np.asarray(v, dtype=np.float64).reshape(-1, 2)


def _dig(data: Mapping[str, Any], dotted: str) -> Any:
    cur: Any = data
    for part in dotted.split("."):
        if not isinstance(cur, dict) or part not in cur:
            return None
        cur = cur[part]
    return cur


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (relative paths inside it are relative to the file)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise file_error(str(path), f"cannot read the scenario file ({e.strerror})") from e
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise toml_error(str(path), text, e) from None
    return scenario_from_dict(data, str(path), base=path.parent, path=path, text=text)


def scenario_from_dict(data: Mapping[str, Any], file: str = "<scenario>", base: Path | None = None,
                       path: Path | None = None, text: str = "") -> Scenario:
    """Validate a parsed scenario (the dict ``tomllib`` returns; ``text`` locates errors)."""
    r = _Reader(file, text)
    for k in data:
        if k not in TOP_KEYS:
            raise r.fail(k, f"one of the top-level keys {', '.join(TOP_KEYS)} (unknown key)")
    name = r.string(data, "name", "name", default=Path(file).stem)
    horizon = r.integer(data, "horizon", "horizon", minimum=1)

    # agents
    agents = r.table(data, "agents", ("count", "controlled", "attributes"), required=True)
    n = r.integer(agents, "count", "agents.count", default=None, minimum=1)
    initial = r.table(data, "initial", ("positions", "velocities", "random"), required=True)
    fixed = None
    if "positions" in initial:
        fixed = r.points(initial["positions"], "initial.positions", n)
        n = len(fixed) if n is None else n
    attrs_raw = r.table(data, "agents.attributes", tuple(_dig(data, "agents.attributes") or ()))
    attributes: dict[str, tuple[str, ...]] = {}
    for k, v in attrs_raw.items():
        if not isinstance(v, list) or not all(isinstance(s, str) for s in v) or (n is not None and len(v) != n):
            raise r.fail(f"agents.attributes.{k}", "a list of label strings, one per agent"
                         + ("" if n is None else f" ({n})"), v)
        n = len(v) if n is None else n
        attributes[k] = tuple(v)
    if n is None:
        raise r.fail("agents.count", "the number of agents (or initial.positions, or agents.attributes)")
    controlled_raw = agents.get("controlled", list(range(1, n + 1)))
    if (not isinstance(controlled_raw, list) or not controlled_raw
            or not all(isinstance(i, int) and not isinstance(i, bool) and 1 <= i <= n for i in controlled_raw)
            or len(set(controlled_raw)) != len(controlled_raw)):
        raise r.fail("agents.controlled", f"a non-empty list of distinct agent labels in 1..{n}", controlled_raw)
    controlled = tuple(i - 1 for i in controlled_raw)

    sampler = None
    rnd = r.table(data, "initial.random", ("seed", "bounds", "radius", "center", "min_separation", "agents"))
    if rnd:
        box = None
        bounds = rnd.get("bounds")
        if bounds is not None or "radius" not in rnd:
            ok = (isinstance(bounds, list) and len(bounds) == 2 and all(
                isinstance(b, list) and len(b) == 2 and all(_num(c) for c in b) and b[0] < b[1] for b in bounds))
            if not ok:
                raise r.fail("initial.random.bounds", "[[xmin, xmax], [ymin, ymax]] with min < max", bounds)
            assert isinstance(bounds, list)
            box = ((float(bounds[0][0]), float(bounds[0][1])), (float(bounds[1][0]), float(bounds[1][1])))
        radius = None
        if "radius" in rnd:
            rad = rnd["radius"]
            if not (isinstance(rad, list) and len(rad) == 2 and all(_num(c) for c in rad) and 0 <= rad[0] < rad[1]):
                raise r.fail("initial.random.radius", "[r_min, r_max] with 0 <= r_min < r_max", rad)
            radius = (float(rad[0]), float(rad[1]))
        center = (0.0, 0.0)
        if "center" in rnd:
            c = r.points([rnd["center"]], "initial.random.center")[0]
            center = (float(c[0]), float(c[1]))
        which = r.string(rnd, "agents", "initial.random.agents", default="all", choices=("all", "controlled"))
        if which == "controlled" and fixed is None:
            raise r.fail("initial.random.agents", "'all' when initial.positions is not given", which)
        sampler = Sampler(seed=r.integer(rnd, "seed", "initial.random.seed", default=0), bounds=box,
                          min_separation=r.number(rnd, "min_separation", "initial.random.min_separation", default=0.0),
                          agents=controlled if which == "controlled" else tuple(range(n)), radius=radius,
                          center=center)
    if fixed is None:
        if sampler is None:
            raise r.fail("initial", "initial.positions or an [initial.random] sampler")
        fixed = sampler.sample(np.zeros((n, 2)), 1)[0]

    # dynamics
    dyn = r.table(data, "dynamics", ("model", "bounds", "bound_mode", "dt", "headings"))
    model = r.string(dyn, "model", "dynamics.model", default="single_integrator")
    try:
        model_spec = get_model(model)
    except StrelError as e:
        raise r.at("dynamics.model", e.message) from e
    mode = r.string(dyn, "bound_mode", "dynamics.bound_mode", default="clip", choices=BOUND_MODES)
    if "bounds" in dyn:
        bounds_obj = _bounds(r, dyn["bounds"], mode)
    else:
        bounds_obj = None if model_spec.bounds is None else Bounds(model_spec.bounds.lo, model_spec.bounds.hi, mode)  # type: ignore[arg-type]
    dt = r.number(dyn, "dt", "dynamics.dt", default=1.0, positive=True)
    velocities = None
    if "velocities" in initial:
        if not has_velocity(model):
            raise r.at("initial.velocities", f"the {model} model's state has no velocity (a first-order model: "
                       f"only {', '.join(VELOCITY_MODELS)} starts with one)", near=("dynamics.model",))
        velocities = r.points(initial["velocities"], "initial.velocities", len(controlled))
    headings = None
    if "headings" in dyn:
        if model != "unicycle":
            raise r.fail("dynamics.headings", "no headings: only the unicycle has one", dyn["headings"])
        h = dyn["headings"]
        if not isinstance(h, list) or len(h) != len(controlled) or not all(
                isinstance(x, int | float) and not isinstance(x, bool) for x in h):
            raise r.fail("dynamics.headings", f"a list of {len(controlled)} angles (radians), one per controlled agent",
                         h)
        headings = np.asarray(h, dtype=np.float64)

    # spec and semantics (first: what the spec reads decides the defaults of [graph] and [signals])
    spec = r.table(data, "spec", ("file", "name", "params"))
    spec_file = None
    if "file" in spec:
        f = r.string(spec, "file", "spec.file")
        spec_file = ((base or Path(".")) / f).resolve()
        if not spec_file.is_file():
            raise r.fail("spec.file", "a path to a .strel file, relative to the scenario file", f)
    spec_name = r.string(spec, "name", "spec.name", default=None)
    spec_params = spec.get("params", {})
    if not isinstance(spec_params, dict):
        raise r.fail("spec.params", "a table of parameter values (params = { LB = 0, UB = 2 })", spec_params)
    for k, v in spec_params.items():
        if not _num(v):
            raise r.fail(f"spec.params.{k}", "a number (the value of the spec's parameter)", v)
    reads = None if spec_file is None else _read_spec(r, spec_file, spec_name, spec_params)
    sem = r.table(data, "semantics", ("name", "beta", "rho_max", "k_d", "k_R", "k_ag", "route_count", "k_link",
                                      "ball"))
    ball = sem.get("ball")
    if ball is not None and ball != AUTO and (isinstance(ball, bool) or not isinstance(ball, int) or ball < 1):
        raise r.fail("semantics.ball", 'a positive whole number of agents or "auto"', ball)
    try:
        params = Params(
            semantics=r.string(sem, "name", "semantics.name", default="robust", choices=SEMANTICS),
            beta=r.number(sem, "beta", "semantics.beta", default=None, positive=True),
            rho_max=r.number(sem, "rho_max", "semantics.rho_max", default=1.0, positive=True),
            k_d=r.number(sem, "k_d", "semantics.k_d", default=2.0, positive=True),
            k_R=r.number(sem, "k_R", "semantics.k_R", default=1.0, positive=True),
            k_ag=r.number(sem, "k_ag", "semantics.k_ag", default=1.0, positive=True),
            route_count=r.string(sem, "route_count", "semantics.route_count", default="targets",
                                 choices=("targets", "simple")),
            k_link=r.number(sem, "k_link", "semantics.k_link", default=None, positive=True))
    except ScenarioError:
        raise
    except StrelError as e:
        raise file_error(file, f"[semantics] {e.message}") from e

    # graph: optional for one agent or a spec without spatial operators (then no agent is connected)
    spatial = reads is None or any(isinstance(x, Reach | Escape) for x in reads[1].nodes)
    if "graph" not in data and (n == 1 or not spatial):
        rule: Rule = NoEdges()
        edges: list[str] = list(reads[1].edge_functions()) if reads is not None else []
    else:
        if "graph" not in data:
            raise r.at("graph", f"a [graph] with rules: the spec's spatial operators (reach, escape, somewhere, "
                       f"everywhere) connect {n} agents through it", near=("spec.file",))
        graph = r.table(data, "graph", ("rules", "edges"), required=True)
        rules_raw = graph.get("rules")
        if not isinstance(rules_raw, list) or not rules_raw:
            raise r.fail("graph.rules", "a non-empty list of rules like {kind = \"proximity\", radius = 2.0}",
                         rules_raw)
        rules = [_rule(r, x, f"graph.rules[{i}]") for i, x in enumerate(rules_raw)]
        rule = rules[0] if len(rules) == 1 else AllOf(tuple(rules))
        edges = graph.get("edges", ["dist"])
        if not isinstance(edges, list) or not all(isinstance(e, str) and e in EDGE_ATTRIBUTES for e in edges):
            raise r.fail("graph.edges", f"a list of edge attributes among {', '.join(EDGE_ATTRIBUTES)}", edges)

    # signals: the built-in ones default to what the spec reads
    sig = r.table(data, "signals", ("builtin", "points", "nearest_beta"))
    if "builtin" in sig:
        builtin = sig["builtin"]
    elif reads is not None:
        builtin = [x for x in reads[1].signals() if x in BUILTIN_SIGNALS]
    else:
        builtin = [x for x in POSITION_SIGNALS if n > 1 or x != "nearest"]
    if not isinstance(builtin, list) or not all(isinstance(s, str) and s in BUILTIN_SIGNALS for s in builtin):
        raise r.fail("signals.builtin", f"a list of signal names among {', '.join(BUILTIN_SIGNALS)}", builtin)
    for x in builtin:
        if x in MOTION_SIGNALS and x not in motion_signals(model):
            has = ", ".join(motion_signals(model)) or "none"
            raise r.at("signals.builtin", f"signal '{x}' needs a model whose state has it; the {model} model's "
                       f"state gives {has}", near=("dynamics.model", "spec.file"))
        if x == "nearest" and n < 2:
            raise r.at("signals.builtin", "signal 'nearest' needs at least two agents", near=("spec.file",))
    pts_raw = r.table(data, "signals.points", tuple(_dig(data, "signals.points") or ()))
    points: dict[str, tuple[float, float]] = {}
    for k, v in pts_raw.items():
        if k in BUILTIN_SIGNALS:
            raise r.fail(f"signals.points.{k}", "a name that is not a built-in signal")
        xy = r.points([v], f"signals.points.{k}")[0]
        points[k] = (float(xy[0]), float(xy[1]))
    nearest_beta = r.number(sig, "nearest_beta", "signals.nearest_beta", default=None, positive=True)

    costs = _cost(r, data, model)
    limits = _limits(r, data, model)
    synth = r.table(data, "synth", ("search_box", "min_robustness"))
    search = ((-1.0, -1.0), (1.0, 1.0))
    if "search_box" in synth:
        box = _box2(synth["search_box"])
        if box is None:
            raise r.fail("synth.search_box", "[lo, hi] with lo < hi for both components, or [[lo1, hi1], [lo2, hi2]]",
                         synth["search_box"])
        search = box
    margin = r.number(synth, "min_robustness", "synth.min_robustness", default=None)
    if margin is not None and not (math.isfinite(margin) and margin >= 0):
        raise r.fail("synth.min_robustness", "a finite number >= 0", synth["min_robustness"])

    signals = SignalSpec(tuple(builtin), points, nearest_beta)
    if reads is not None:
        _check_spec_inputs(r, reads, signals, tuple(edges), attributes)

    return Scenario(name=name, n_agents=n, attributes=attributes, controlled=controlled, initial=fixed,
                    dynamics=Dynamics(model, bounds_obj, dt), graph=rule, edges=tuple(edges),
                    signals=signals, horizon=horizon, params=params, costs=costs, limits=limits,
                    spec_file=spec_file, spec_name=spec_name, spec_params=spec_params, sampler=sampler,
                    headings=headings, velocities=velocities, path=path, search_box=search,
                    min_robustness=margin, ball=ball)


def _cost(r: _Reader, data: Mapping[str, Any], model: str) -> Cost:
    """[cost]: every weight >= 0; a velocity term only for a model whose state has a velocity."""
    cost = r.table(data, "cost", ("control", "gamma", "velocity", "position", "terminal"))
    if "control" in cost and "gamma" in cost:
        raise r.at("cost.gamma", "give the control weight once (gamma is another name for control)")
    key = "gamma" if "gamma" in cost else "control"

    def weight(raw: Any, full: str) -> float:
        if isinstance(raw, bool) or not isinstance(raw, int | float) or not raw >= 0:
            raise r.fail(full, "a weight >= 0", raw)
        return float(raw)

    control = weight(cost[key], f"cost.{key}") if key in cost else 0.0
    vel = weight(cost["velocity"], "cost.velocity") if "velocity" in cost else 0.0
    if vel and not has_velocity(model):
        raise r.at("cost.velocity", f"the {model} model's state has no velocity (only "
                   f"{', '.join(VELOCITY_MODELS)} has one)", near=("dynamics.model",))
    targets: dict[str, Target] = {}
    for term in ("position", "terminal"):
        if term not in cost:
            continue
        raw = cost[term]
        if not isinstance(raw, dict) or set(raw) - {"weight", "target"} or "weight" not in raw:
            raise r.fail(f"cost.{term}", "{ weight = W, target = [x, y] }", raw)
        w = weight(raw["weight"], f"cost.{term}.weight")
        t = r.points([raw.get("target", [0.0, 0.0])], f"cost.{term}.target")[0]
        targets[term] = Target(w, (float(t[0]), float(t[1])))
    return Cost(control, vel, targets.get("position"), targets.get("terminal"))


def _limits(r: _Reader, data: Mapping[str, Any], model: str) -> Limits:
    """[constraints]: a position box with lo <= hi, a positive speed bound on a model with a velocity."""
    con = r.table(data, "constraints", ("position", "speed"))
    box = None
    if "position" in con:
        raw = con["position"]
        ok = isinstance(raw, list) and len(raw) == 2 and all(
            isinstance(b, list) and len(b) == 2 and all(_num(c) for c in b) for b in raw)
        if not ok:
            raise r.fail("constraints.position", "[[xmin, xmax], [ymin, ymax]]", raw)
        if any(b[0] > b[1] for b in raw):
            raise r.at("constraints.position", f"an empty box: a lower end above its upper end in {raw}")
        box = ((float(raw[0][0]), float(raw[0][1])), (float(raw[1][0]), float(raw[1][1])))
    speed = None
    if "speed" in con:
        speed = r.number(con, "speed", "constraints.speed", positive=True)
        if not has_velocity(model):
            raise r.at("constraints.speed", f"the {model} model's state has no velocity (only "
                       f"{', '.join(VELOCITY_MODELS)} has one)", near=("dynamics.model",))
    return Limits(box, speed)


def _read_spec(r: _Reader, spec_file: Path, spec_name: str | None, spec_params: Mapping[str, float]
               ) -> tuple[str, Any, Any, Path]:
    """The chosen spec's name, lowered graph (what it reads), program and file; errors at the [spec] keys."""
    from strelc.checker import load
    from strelc.lower.lower import lower_spec

    program = load(spec_file)
    if spec_name is not None and spec_name not in {sp.name for sp in program.specs}:
        known = ", ".join(sp.name for sp in program.specs) or "none"
        raise r.fail("spec.name", f"a spec of {spec_file.name} (it has: {known})", spec_name)
    try:
        chosen = program.spec(spec_name, spec_params)
    except StrelCheckError:
        raise
    except StrelError as e:  # a parameter missing, unknown or ill-typed: at the key
        raise r.at("spec.params", str(e).split("error: ", 1)[-1], near=("spec.file",)) from None
    return chosen.name, lower_spec(chosen, program.decls), program, spec_file


def _check_spec_inputs(r: _Reader, reads: tuple[str, Any, Any, Path], signals: SignalSpec, edges: tuple[str, ...],
                       attributes: Mapping[str, tuple[str, ...]]) -> None:
    """The scenario computes every signal, edge attribute and attribute its spec reads.

    Checked at load, so that a missing ``signals.points`` entry fails here, at the TOML key,
    and not at the first ``--robustness`` or optimisation run as ``missing signal/...``.
    """
    name, graph, program, spec_file = reads
    which = f"spec '{name}'"
    made = (*signals.builtin, *signals.points)
    for name in graph.signals():
        if name in made:
            continue
        if name in BUILTIN_SIGNALS:
            raise r.at("signals.builtin", f"{which} reads signal '{name}', which the scenario does not compute; "
                       f"add '{name}' to signals.builtin", near=("spec.file",))
        raise r.at("signals.points", f"{which} reads signal '{name}', which the scenario does not compute; "
                   f"add {name} = [x, y] (the distance to that point) under [signals.points]",
                   near=("signals.builtin", "spec.file"))
    for name in graph.edge_functions():
        if name not in edges:
            raise r.at("graph.edges", f"{which} reads edge attribute '{name}'; add it to graph.edges "
                       f"(now {list(edges)})", near=("graph.rules",))
    for name, _ in graph.attributes():
        if name not in attributes:
            raise r.at("agents.attributes", f"{which} tests attribute '{name}'; add {name} = [...] under "
                       "[agents.attributes], one label per agent", near=("agents.controlled", "spec.file"))
    for name, labels in attributes.items():
        declared = program.decls.attributes.get(name)
        if declared is None:
            continue
        for i, label in enumerate(labels):
            if label not in declared:
                raise r.label(f"agents.attributes.{name}", i, label,
                              f"agent {i + 1}'s label '{label}' is not one that {spec_file.name} declares for "
                              f"attribute '{name}' ({', '.join(declared)}){did_you_mean(label, declared)}")


def _num(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _box2(raw: Any) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """((lo1, lo2), (hi1, hi2)) of ``[lo, hi]`` (both components) or ``[[lo1, hi1], [lo2, hi2]]``, lo < hi."""
    if isinstance(raw, list) and len(raw) == 2 and all(_num(x) for x in raw) and raw[0] < raw[1]:
        return (float(raw[0]), float(raw[0])), (float(raw[1]), float(raw[1]))
    if (isinstance(raw, list) and len(raw) == 2 and all(isinstance(b, list) and len(b) == 2 and all(_num(x) for x in b)
                                                        and b[0] < b[1] for b in raw)):
        return (float(raw[0][0]), float(raw[1][0])), (float(raw[0][1]), float(raw[1][1]))
    return None


def _bounds(r: _Reader, raw: Any, mode: str) -> Bounds | None:
    if raw is False or raw == "none":
        return None
    box = _box2(raw)
    if box is None:
        raise r.fail("dynamics.bounds", "[lo, hi] for both components, [[lo1, hi1], [lo2, hi2]], or \"none\" "
                     "(unbounded controls)", raw)
    return Bounds(box[0], box[1], mode)  # type: ignore[arg-type]


def _rule(r: _Reader, raw: Any, full: str) -> Rule:
    if not isinstance(raw, dict) or "kind" not in raw:
        raise r.fail(full, "a table with a 'kind' among proximity, voronoi, delaunay", raw)
    kind = r.string(raw, "kind", f"{full}.kind", choices=("proximity", "voronoi", "delaunay"))
    allowed = {"proximity": ("kind", "radius"), "voronoi": ("kind", "method"), "delaunay": ("kind",)}[kind]
    for k in raw:
        if k not in allowed:
            raise r.fail(f"{full}.{k}", f"one of the keys {', '.join(allowed)} for a {kind} rule (unknown key)")
    if kind == "proximity":
        return Proximity(r.number(raw, "radius", f"{full}.radius", positive=True))
    if kind == "voronoi":
        return Voronoi(r.string(raw, "method", f"{full}.method", default="auto", choices=("auto", "bisector", "scipy")))
    return Delaunay()
