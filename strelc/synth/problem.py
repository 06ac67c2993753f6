"""The synthesis problem (the paper's Problem 1) for one scenario and one initial state.

    maximise  J(u) = rho~_c(x(u), phi, 0) - gamma * sum_k sum_l ||u_l[k]||^2
    subject to the scenario's dynamics and u in the control box,

where rho~_c is the team robustness of the scenario's semantics (smooth counting in the case
study).  Optimisers see a flat decision vector x in [lower, upper]^dim (dim = H x
n_controlled x 2, the controls of the controlled agents) and *minimise* the loss f = -J:
``f(X)`` is batched over rows (one monitor call for a whole swarm), ``f_and_grad(x)``
gives the exact gradient through the rollout (jax or torch).  A Problem is the optimiser
protocol of :mod:`strelc.synth.optimize`; :func:`strelc.synth.result.lift` turns an
optimiser's end into a Result, re-evaluated with the exact (beta unset) semantics and the
boolean verdict on NumPy.
"""

from __future__ import annotations

import math
import time
import weakref
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from strelc.agents.ball import regrowing
from strelc.checker.horizon import unbounded_future
from strelc.synth.errors import SynthError, non_finite
from strelc.synth.optimize import Constraint, Decisions, FunctionProblem, OptimizeResult, result_at
from strelc.synth.states import StateMap
from strelc.synth.states import constraints as state_constraints
from strelc.synth.states import quadratic as state_quadratic

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario

__all__ = ["SYNTH_BACKENDS", "FunctionProblem", "Objective", "Problem", "SynthError", "non_finite"]

SYNTH_BACKENDS: tuple[str, ...] = ("jax", "torch")
PENALTY = 100.0


class Objective:
    """J(u) compiled once per (scenario, backend): batched value and single value+gradient.

    The initial state is an argument, not a constant, so one compilation serves every initial
    configuration of a benchmark (jax recompiles only for a new batch size).  With a ball capacity
    (``[semantics] ball``), a plan whose graph needs more slots than it gives raises
    :class:`~strelc.lower.spatial_sparse.BallOverflow` inside the call: the capacity grows to what
    that plan needs (:func:`strelc.agents.ball.grown`), the objective compiles again and the call is
    repeated, so a capacity too small costs a compilation, never a wrong value (``regrown`` counts them;
    :func:`strelc.agents.ball.regrowing`).
    """

    def __init__(self, scenario: Scenario, backend: str) -> None:
        if backend not in SYNTH_BACKENDS:
            raise SynthError(f"unknown synthesis backend '{backend}' (expected one of: {', '.join(SYNTH_BACKENDS)})")
        from strelc.memory import keep_freed_memory

        keep_freed_memory()  # the batched calls' temporaries stay in the process (torch: half its CPU time)
        self.scenario = scenario
        self.backend = backend
        if backend == "jax":
            from strelc.backends.jax_cache import inline_dispatch

            inline_dispatch()  # before the monitor's first jax computation creates jax's CPU client
        self.ball = scenario.ball_capacity
        self.regrown = 0
        self.compile_seconds = 0.0
        self._build()

    def _build(self) -> None:
        """The monitor at the current ball capacity, and (jax) the jitted batch and gradient forms."""
        s = self.scenario
        self.monitor = s.monitor(self.backend, ball=self.ball)
        self._compiled: set[tuple[str, int]] = set()
        self._B = self.monitor._B
        if self.backend == "jax":
            import jax

            from strelc.backends.jax_cache import jit_cached
            from strelc.cache import digest

            self._batch = jit_cached(self._value, digest("objective", s, "batch", self.ball))
            self._single = jit_cached(jax.value_and_grad(self._value), digest("objective", s, "grad", self.ball))

    @property
    def form(self) -> str:
        """The spatial forms compiled: ``ball K`` (the sparse forms at capacity K) or ``dense``."""
        return "dense" if self.ball is None else f"ball {self.ball}"

    def _value(self, u: Any, q0: Any) -> Any:
        s = self.scenario
        r = s.rollout(u, backend=self._B, initial=q0)
        team = self.monitor.robustness(r.signals, s.attribute_arrays, r.adjacency, r.edges, at=0).team
        return team[..., 0] - s.cost(u, backend=self._B, states=r.states)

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
        return regrowing(self, lambda: self._values(U, q0))  # type: ignore[no-any-return]

    def _values(self, U: np.ndarray, q0: np.ndarray) -> np.ndarray:
        if self.backend == "jax":
            with self._B.float64():  # synthesis runs in float64 whatever the user's jax setting
                return self._timed("batch", len(U), lambda: np.asarray(self._batch(U, q0)))
        import torch

        with torch.no_grad():
            out = self._value(torch.as_tensor(U, dtype=torch.float64), torch.as_tensor(q0, dtype=torch.float64))
        return out.numpy()

    def value_and_grad(self, u: np.ndarray, q0: np.ndarray) -> tuple[float, np.ndarray]:
        """J and dJ/du of one control sequence (H, n_controlled, 2)."""
        return regrowing(self, lambda: self._value_and_grad(u, q0))  # type: ignore[no-any-return]

    def _value_and_grad(self, u: np.ndarray, q0: np.ndarray) -> tuple[float, np.ndarray]:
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


def control_box(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(lower, upper, search lower, search upper) per component: the dynamics' clip bounds (both), mid +- 3
    half-widths of tanh bounds (both), or, for unbounded controls, -inf/+inf and the scenario's
    ``[synth] search_box`` (where PSO draws and clamps)."""
    b = scenario.dynamics.bounds
    if b is None:
        slo, shi = (np.asarray(v, dtype=np.float64) for v in scenario.search_box)
        return np.full(2, -np.inf), np.full(2, np.inf), slo, shi
    lo, hi = np.asarray(b.lo, dtype=np.float64), np.asarray(b.hi, dtype=np.float64)
    if b.mode == "tanh":
        mid, half = (lo + hi) / 2, (hi - lo) / 2
        lo, hi = mid - 3 * half, mid + 3 * half
    return lo, hi, lo, hi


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
    _last: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)  # (X, loss), with min_robustness
    _last_grad: tuple[np.ndarray, float, np.ndarray] | None = field(default=None, repr=False)  # (x, loss, gradient)
    _track: bool = field(default=False, repr=False)  # keep _last and _last_grad (a robustness constraint reads them)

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
        return cls(scenario, q0, objective_for(scenario, backend), seed, _track=scenario.min_robustness is not None)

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
        """(lower, upper), each (dim,); infinite for unbounded controls."""
        return self._box(0), self._box(1)

    @property
    def search_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Where population methods draw and clamp: the bounds, or ``[synth] search_box`` when unbounded."""
        return self._box(2), self._box(3)

    def _box(self, i: int) -> np.ndarray:
        return np.broadcast_to(control_box(self.scenario)[i], self.shape).ravel().copy()

    @cached_property
    def state_map(self) -> StateMap:
        """Decision -> the controlled agents' states (affine for linear models, else through jax)."""
        return StateMap(self)

    @cached_property
    def constraints(self) -> tuple[Constraint, ...]:
        """The scenario's ``[constraints]`` on the controlled agents' trajectory (:mod:`strelc.synth.states`)."""
        cons = state_constraints(self, self.state_map)
        margin = self.scenario.min_robustness
        if margin is not None:
            self._track = True
        return cons if margin is None else (*cons, self._robustness_constraint(margin))

    def _robustness_constraint(self, margin: float) -> Constraint:
        """``[synth] min_robustness``: rho~(x) = J(x) + cost(x) >= margin, a hard constraint (SQP, SCP, L-BFGS)
        or an exact penalty (PSO), so that the cost cannot buy an unsatisfying end."""
        con = self.robustness_constraint(margin)
        if con is None:
            raise SynthError(f"{self.scenario._where()}: error: synth.min_robustness needs a cost that is quadratic "
                             "in the controls (clip bounds or none, and state costs only on the integrators)")
        return con

    @property
    def splits_cost(self) -> bool:
        """Whether ``cost(X)`` is the whole cost of the loss (the exact quadratic, or no cost at all), so that
        -loss + cost is the smooth robustness."""
        s = self.scenario
        return self.quadratic is not None or not (s.costs.control > 0 or s.costs.needs_states)

    def robustness_constraint(self, margin: float) -> Constraint | None:
        """The constraint rho~(x) = J(x) + cost(x) >= margin on the smooth robustness (its gradient is the
        objective's plus the cost's, so nothing new is compiled); None where the cost does not split off."""
        if not self.splits_cost:
            return None
        self._track = True  # the loss of the last X, which the constraint asks for next, is kept

        def values(X: np.ndarray) -> np.ndarray:
            X = np.atleast_2d(X)
            hit, one = self._last, self._last_grad  # the methods ask the loss, then the violation, of the same X
            if hit is not None and hit[0].shape == X.shape and np.array_equal(hit[0], X):
                loss = hit[1]
            elif one is not None and len(X) == 1 and np.array_equal(one[0], X[0]):
                loss = np.array([one[1]])
            elif len(X) == 1 and self.scenario.min_robustness is None:  # the gradient form: compiled already
                loss = np.array([self.f_and_grad(X[0])[0]])
            else:
                loss = self.f(X)
            return (-loss + self.cost(X))[:, None, None]  # type: ignore[no-any-return]

        def jacobian(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            one = self._last_grad  # SLSQP asks the constraint and its Jacobian where it asked the loss
            loss, g = (one[1], one[2]) if one is not None and np.array_equal(one[0], x) else self.f_and_grad(x)
            q = self.quadratic
            dc = np.zeros_like(g) if q is None else 2.0 * q[0].T @ (q[0] @ x + q[1])
            return np.array([[-loss + float(self.cost(x[None])[0])]]), (dc - g)[None, None, :]

        return Constraint("robustness", (1, 1), values, jacobian, np.array(margin), np.array(np.inf))

    def satisfied(self, x: np.ndarray) -> bool:
        """The boolean verdict (exact semantics, on NumPy) of decision ``x``'s trajectory: what ``Result.satisfied``
        reports, for methods that act on it (PSO+SQP's repair)."""
        from strelc.synth.result import verdict

        s = self.scenario
        u = s.dynamics.admissible(_numpy(), self.controls(x))
        return verdict(s, s.rollout(u, backend="numpy", initial=self.initial))

    def cost(self, X: np.ndarray) -> np.ndarray:
        """The scenario's cost of each row of X (P, dim) -> (P,) where it is ||L x + c||^2 (``quadratic``),
        else zeros: J = robustness - cost, so -loss + cost is the robustness (PSO's stop test reads it)."""
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        q = self.quadratic
        if q is None:
            return np.zeros(len(X))
        r = X @ q[0].T + q[1]
        return np.sum(r * r, axis=1)  # type: ignore[no-any-return]

    @property
    def penalty(self) -> float:
        """The exact-penalty weight for methods without constraint handling (PSO): a unit of violation
        (a distance) costs more than any robustness gain."""
        return PENALTY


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
        """Compile the batched (``batch`` rows) and gradient forms (and one row, which the robustness
        constraint of ``min_robustness`` scores an end by); seconds spent."""
        self.scenario.monitor("numpy", semantics="boolean", beta=None)  # the verdict (satisfied) reads it
        one = self.objective.warm_up(1, self.initial) if self.scenario.min_robustness is not None else 0.0
        return one + self.objective.warm_up(batch, self.initial)

    def f(self, X: np.ndarray) -> np.ndarray:
        """The loss -J for each row of X (P, dim) -> (P,); one batched monitor call."""
        if self._t0 is None:
            self.begin()
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        self.evaluations += len(X)
        loss = -self.objective.values(self.controls(X), self.initial)
        if self._track:
            self._last = (X.copy(), loss)
        return loss

    def f_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """The loss -J and its exact gradient (dim,) at one decision vector."""
        if self._t0 is None:
            self.begin()
        self.evaluations += 1
        self.gradients += 1
        v, g = self.objective.value_and_grad(self.controls(x), self.initial)
        if self._track:
            self._last_grad = (np.array(x, dtype=np.float64), -v, -g.ravel())
        return -v, -g.ravel()

    def straight_lines(self, w: np.ndarray) -> np.ndarray:
        """The controls (..., H, nc, 2) that make the controlled agents move with velocity w (..., H, nc, 2)
        at every step (PSO's straight-line particles): w itself for the single integrator and the others,
        the accelerations w_k - w_k-1 (from the initial velocity) for the double integrator."""
        s = self.scenario
        if s.dynamics.model != "double_integrator":
            return w
        v0 = np.zeros((s.n_controlled, 2)) if s.velocities is None else np.asarray(s.velocities)
        prev = np.concatenate([np.broadcast_to(v0, (*w.shape[:-3], 1, *w.shape[-2:])), w[..., :-1, :, :]], axis=-3)
        return (w - prev) / s.dynamics.dt

    loss = f  # the names of the loss before the optimiser protocol
    loss_and_grad = f_and_grad

    def result(self, x: np.ndarray, method: str, history: list[float] | None = None, iterations: int = 0,
               **info: Any) -> OptimizeResult:
        """The end of a run at decision ``x`` with ``history`` the best J per iteration (what ``solve``
        lifts to a Result): a shorthand for user optimisers."""
        x = np.asarray(x, dtype=np.float64)
        return result_at(self, method, x, float("nan"), [-h for h in history or []], iterations, **info)

    @cached_property
    def quadratic(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(L, c) with the loss's cost term exactly ||L x + c||^2 inside the box, or None (SCP then
        linearises the whole loss); see :func:`strelc.synth.states.quadratic`."""
        return state_quadratic(self, self.state_map)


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
        raise SynthError(f"{scenario._where()}: error: horizon {scenario.horizon} is shorter than the horizon of "
                         f"spec '{spec.name}', hrz({spec.name}) = {hrz}; the robustness at time 0 would read past "
                         "the plan")


def _numpy() -> Any:
    from strelc.backends import get_backend

    return get_backend("numpy")
