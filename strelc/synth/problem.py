"""The synthesis problem (the paper's Problem 1) for one scenario and one initial state.

    maximise  J(u) = rho~_c(x(u), phi, 0) - gamma * sum_k sum_l ||u_l[k]||^2
    subject to the scenario's dynamics and u in the control box,

where rho~_c is the team robustness of the scenario's semantics (smooth counting in the case
study).  Optimisers see a flat decision vector x in [lower, upper]^dim (dim = H x
n_controlled x 2, the controls of the controlled agents) and *minimise* the loss f = -J:
``loss(X)`` is batched over rows (one monitor call for a whole swarm), ``loss_and_grad(x)``
gives the exact gradient through the rollout (jax or torch).  ``result(x)`` re-evaluates a
decision with the exact (beta unset) semantics and the boolean verdict on NumPy.
"""

from __future__ import annotations

import math
import time
import weakref
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from strelc.checker.horizon import unbounded_future
from strelc.diagnostics import StrelError

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario
    from strelc.synth.result import Result

SYNTH_BACKENDS: tuple[str, ...] = ("jax", "torch")


class SynthError(StrelError):
    """A synthesis problem that cannot be posed or solved (bad scenario, non-finite objective)."""


def non_finite(method: str, iteration: int, what: str) -> SynthError:
    return SynthError(f"{method}: non-finite {what} at iteration {iteration} "
                      "(check the spec's terms and the scenario's signals for divisions or roots of negatives)")


class Objective:
    """J(u) compiled once per (scenario, backend): batched value and single value+gradient.

    The initial state is an argument, not a constant, so one compilation serves every initial
    configuration of a benchmark (jax recompiles only for a new batch size).
    """

    def __init__(self, scenario: Scenario, backend: str) -> None:
        if backend not in SYNTH_BACKENDS:
            raise SynthError(f"unknown synthesis backend '{backend}' (expected one of: {', '.join(SYNTH_BACKENDS)})")
        self.scenario = scenario
        self.backend = backend
        self.monitor = scenario.monitor(backend)
        self.compile_seconds = 0.0
        self._compiled: set[tuple[str, int]] = set()
        self._B = self.monitor._B
        if backend == "jax":
            import jax

            self._batch = jax.jit(self._value)
            self._single = jax.jit(jax.value_and_grad(self._value))

    def _value(self, u: Any, q0: Any) -> Any:
        s = self.scenario
        r = s.rollout(u, backend=self._B, initial=q0)
        team = self.monitor.robustness(r.signals, s.attribute_arrays, r.adjacency, r.edges).team
        return team[..., 0] - s.cost(u, backend=self._B)

    def _timed(self, kind: str, size: int, run: Any) -> Any:
        """Run ``run()``; the first call per (kind, batch size) counts as compile time."""
        if (kind, size) in self._compiled:
            return run()
        t0 = time.perf_counter()
        out = run()
        self.compile_seconds += time.perf_counter() - t0
        self._compiled.add((kind, size))
        return out

    def values(self, U: np.ndarray, q0: np.ndarray) -> np.ndarray:
        """J of a batch of controls (P, H, n_controlled, 2) -> (P,)."""
        if self.backend == "jax":
            with self._B.float64():  # synthesis runs in float64 whatever the user's jax setting
                return self._timed("batch", len(U), lambda: np.asarray(self._batch(U, q0)))
        import torch

        with torch.no_grad():
            out = self._value(torch.as_tensor(U, dtype=torch.float64), torch.as_tensor(q0, dtype=torch.float64))
        return out.numpy()

    def value_and_grad(self, u: np.ndarray, q0: np.ndarray) -> tuple[float, np.ndarray]:
        """J and dJ/du of one control sequence (H, n_controlled, 2)."""
        if self.backend == "jax":
            with self._B.float64():
                v, g = self._timed("grad", 1, lambda: self._single(u, q0))
                return float(v), np.asarray(g)
        import torch

        t = torch.as_tensor(u, dtype=torch.float64).clone().requires_grad_(True)
        v = self._value(t, torch.as_tensor(q0, dtype=torch.float64))
        (g,) = torch.autograd.grad(v, t)
        return float(v.detach()), g.numpy()

    def warm_up(self, batch: int, q0: np.ndarray) -> float:
        """Compile the batched and gradient forms now; returns the seconds it took (torch: nothing to
        compile, so nothing runs)."""
        if self.backend != "jax":
            return 0.0
        before = self.compile_seconds
        u = self.scenario.zero_controls()
        self.values(np.zeros((batch, *u.shape)), q0)
        self.value_and_grad(u, q0)
        return self.compile_seconds - before


_OBJECTIVES: weakref.WeakKeyDictionary[Any, dict[str, Objective]] = weakref.WeakKeyDictionary()


def objective_for(scenario: Scenario, backend: str) -> Objective:
    """The cached :class:`Objective` of ``scenario`` on ``backend``."""
    per = _OBJECTIVES.setdefault(scenario, {})
    if backend not in per:
        per[backend] = Objective(scenario, backend)
    return per[backend]


def search_box(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The control box per component: the dynamics' bounds (clip), or mid +- 3 half-widths (tanh),
    or [-1, 1] without bounds (PSO needs a box to draw particles from)."""
    b = scenario.dynamics.bounds
    if b is None:
        return np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    lo, hi = np.asarray(b.lo, dtype=np.float64), np.asarray(b.hi, dtype=np.float64)
    if b.mode == "tanh":
        mid, half = (lo + hi) / 2, (hi - lo) / 2
        return mid - 3 * half, mid + 3 * half
    return lo, hi


class Decisions:
    """The flat decision vector <-> controls (H, n_controlled, 2) map, from ``shape`` and ``dim``."""

    @property
    def shape(self) -> tuple[int, int, int]:
        raise NotImplementedError

    @property
    def dim(self) -> int:
        raise NotImplementedError

    def controls(self, x: np.ndarray) -> np.ndarray:
        """Decision vector(s) (..., dim) -> controls (..., H, n_controlled, 2)."""
        x = np.asarray(x, dtype=np.float64)
        return x.reshape(*x.shape[:-1], *self.shape)

    def vector(self, controls: np.ndarray) -> np.ndarray:
        """Controls (..., H, n_controlled, 2) -> decision vector(s) (..., dim)."""
        u = np.asarray(controls, dtype=np.float64)
        return u.reshape(*u.shape[:-3], self.dim)


@dataclass
class Problem(Decisions):
    """Problem 1 of the paper for one scenario and one initial state (see the module doc).

    Build it with :meth:`from_scenario`.  ``evaluations`` counts loss evaluations (a batch of P
    counts P); the clock for ``Result.seconds`` starts at the first evaluation or at ``begin()``.
    """

    scenario: Scenario
    initial: np.ndarray
    objective: Objective
    seed: int | None = None
    evaluations: int = 0
    gradients: int = 0
    _t0: float | None = field(default=None, repr=False)
    _c0: float = field(default=0.0, repr=False)

    @classmethod
    def from_scenario(cls, scenario: Scenario, seed: int | None = None, initial: np.ndarray | None = None,
                      backend: str = "jax") -> Problem:
        """The problem from the scenario's fixed initial positions, from ``initial`` (N, 2), or, with
        ``seed``, from the scenario's ``[initial.random]`` sampler (``sample_initial(1, seed)``)."""
        check_scenario(scenario)
        if initial is None:
            initial = scenario.initial if seed is None else scenario.sample_initial(1, seed=seed)[0]
        q0 = np.asarray(initial, dtype=np.float64)
        if q0.shape != (scenario.n_agents, 2):
            raise SynthError(f"initial positions must have shape ({scenario.n_agents}, 2), got {q0.shape}")
        return cls(scenario, q0, objective_for(scenario, backend), seed)

    # ---------------------------------------------------------------- the decision vector
    @property
    def shape(self) -> tuple[int, int, int]:
        """Controls (H, n_controlled, 2)."""
        return (self.scenario.horizon, self.scenario.n_controlled, 2)

    @property
    def dim(self) -> int:
        return int(np.prod(self.shape))

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper), each (dim,)."""
        lo, hi = search_box(self.scenario)
        return np.broadcast_to(lo, self.shape).ravel().copy(), np.broadcast_to(hi, self.shape).ravel().copy()


    # ---------------------------------------------------------------- evaluation
    def begin(self) -> None:
        """Start the clock (compile first with :meth:`compile`)."""
        self._t0 = time.perf_counter()
        self._c0 = time.process_time()
        self.evaluations = self.gradients = 0

    @property
    def elapsed(self) -> float:
        return 0.0 if self._t0 is None else time.perf_counter() - self._t0

    @property
    def cpu_elapsed(self) -> float:
        """CPU seconds of this process since ``begin()`` (all its threads): on a shared machine, what
        the run would take alone on one core, where ``elapsed`` counts the waiting too."""
        return 0.0 if self._t0 is None else time.process_time() - self._c0

    def compile(self, batch: int = 64) -> float:
        """Compile the batched (``batch`` rows) and gradient forms; seconds spent."""
        return self.objective.warm_up(batch, self.initial)

    def loss(self, X: np.ndarray) -> np.ndarray:
        """f = -J for each row of X (P, dim) -> (P,); one batched monitor call."""
        if self._t0 is None:
            self.begin()
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        self.evaluations += len(X)
        return -self.objective.values(self.controls(X), self.initial)

    def loss_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """f = -J and its exact gradient (dim,) at one decision vector."""
        if self._t0 is None:
            self.begin()
        self.evaluations += 1
        self.gradients += 1
        v, g = self.objective.value_and_grad(self.controls(x), self.initial)
        return -v, -g.ravel()

    @property
    def quadratic_cost(self) -> float:
        """gamma when the cost is exactly gamma ||x||^2 on the box (clip bounds or none), else 0 (SCP then
        linearises the whole objective)."""
        b = self.scenario.dynamics.bounds
        return self.scenario.gamma if b is None or b.mode == "clip" else 0.0

    def result(self, x: np.ndarray, method: str, history: list[float] | None = None, iterations: int = 0,
               **info: Any) -> Result:
        """The :class:`Result` of decision ``x``: exact robustness and verdict re-checked on NumPy."""
        from strelc.synth.result import evaluate

        seconds, cpu = self.elapsed, self.cpu_elapsed
        return evaluate(self, np.asarray(x, dtype=np.float64), method=method, history=list(history or []),
                        iterations=iterations, seconds=seconds, info=info | {"cpu_seconds": cpu})


def check_scenario(scenario: Scenario) -> None:
    """One-line errors for scenarios that cannot be synthesised for."""
    if scenario.spec_file is None:
        raise SynthError(f"{scenario._where()}: error: the scenario names no [spec] file")
    if scenario.n_controlled == 0:
        raise SynthError(f"{scenario._where()}: error: the scenario has no controlled agents")
    spec = scenario.monitor("numpy").spec
    hrz = spec.horizon
    if math.isinf(hrz):
        op = unbounded_future(spec.formula)
        at = f" ('{op.op}' at line {op.span.line}, column {op.span.column} of {scenario.spec_file})" \
            if op is not None and op.span.line else ""
        raise SynthError(f"{scenario._where()}: error: spec '{spec.name}' needs a bounded horizon: an interval to inf"
                         f"{at} reads to the end of the trace, so no plan length H covers it; give it an upper end")
    if scenario.horizon < hrz:
        raise SynthError(f"{scenario._where()}: error: horizon {scenario.horizon} is shorter than the spec's "
                         f"horizon hrz(phi) = {hrz}; the robustness at time 0 would read past the plan")


@dataclass
class FunctionProblem(Decisions):
    """A plain box-constrained minimisation with the interface the optimisers use, for trying an
    optimiser on a known function (tests, tuning): ``loss(X)`` rows -> values, ``grad(x)``.

    ``result`` returns a :class:`strelc.synth.result.Optimum` (no trajectory to re-check).
    """

    f: Any
    grad: Any
    lower: np.ndarray
    upper: np.ndarray
    quadratic_cost: float = 0.0
    evaluations: int = 0
    gradients: int = 0

    @property
    def dim(self) -> int:
        return len(self.lower)

    @property
    def shape(self) -> tuple[int, int, int]:
        return (1, 1, self.dim)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.lower, dtype=np.float64), np.asarray(self.upper, dtype=np.float64)

    def loss(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        self.evaluations += len(X)
        return np.asarray([self.f(x) for x in X], dtype=np.float64)

    def loss_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        self.evaluations += 1
        self.gradients += 1
        return float(self.f(x)), np.asarray(self.grad(x), dtype=np.float64)

    def result(self, x: np.ndarray, method: str, history: list[float] | None = None, iterations: int = 0,
               **info: Any) -> Any:
        from strelc.synth.result import Optimum

        x = np.asarray(x, dtype=np.float64)
        return Optimum(method, x, float(self.f(x)), list(history or []), iterations, self.evaluations, info)
