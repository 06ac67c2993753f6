"""The controlled agents' states as a function of the decision vector, and what is built on it:
the scenario's ``[constraints]`` as optimiser constraints and the exact quadratic of its cost.

For the single and double integrator under clip bounds or none, the states are affine in the
controls inside the box, s(x) = A x + b, so the map is measured once per problem (A column by
column from steps inside the box, exact for a linear map) and every constraint is affine: SCP's
linearisation is exact and its subproblem a QP (a cone for a speed bound).  Other models
(the unicycle, user models, tanh bounds) get their Jacobian from jax.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from strelc.agents.motion import velocity
from strelc.synth.errors import SynthError
from strelc.synth.optimize import Constraint

if TYPE_CHECKING:
    from strelc.synth.problem import Problem

AFFINE_MODELS = ("single_integrator", "double_integrator")


@dataclass(eq=False)
class StateMap:
    """x (dim,) -> the controlled agents' states (T, nc, S) of one problem (its scenario and initial state)."""

    problem: Problem
    _jac: Any = field(default=None, repr=False)

    @property
    def affine(self) -> bool:
        s = self.problem.scenario
        b = s.dynamics.bounds
        return s.dynamics.model in AFFINE_MODELS and (b is None or b.mode == "clip")

    def start(self, B: Any) -> Any:
        """The controlled agents' state (nc, S) the decision moves from: the problem's initial state."""
        p = self.problem
        return p.scenario.initial_state(B, B.asarray(p.initial))

    def states(self, X: np.ndarray) -> np.ndarray:
        """States (P, T, nc, S) of decision rows X (P, dim), on NumPy."""
        from strelc.backends import get_backend

        p = self.problem
        s = p.scenario
        B = get_backend("numpy")
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        return np.asarray(s.dynamics.states(B, self.start(B), p.controls(X)))

    @cached_property
    def linear(self) -> tuple[np.ndarray, np.ndarray]:
        """(A (T*nc*S, dim), b (T*nc*S,)) with states(x) = A x + b inside the box (affine maps only)."""
        p = self.problem
        lo, hi = p.bounds
        finite = np.isfinite(lo) & np.isfinite(hi)
        mid = np.clip(np.zeros(p.dim), lo, hi)
        mid[finite] = (lo[finite] + hi[finite]) / 2
        step = np.ones(p.dim)
        step[finite] = (hi[finite] - lo[finite]) / 4
        base = self.states(mid[None]).reshape(-1)
        cols = self.states(mid[None] + np.diag(step)).reshape(p.dim, -1) - base
        A = (cols / step[:, None]).T
        return A, base - A @ mid

    def values(self, X: np.ndarray) -> np.ndarray:
        """States (P, T, nc, S) of rows X (P, dim)."""
        X = np.atleast_2d(X)
        if self.affine:
            A, b = self.linear
            return (X @ A.T + b).reshape(len(X), *self.shape)
        return self.states(X)

    @cached_property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.states(np.zeros((1, self.problem.dim))).shape[1:])  # type: ignore[return-value]

    def jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States (T, nc, S) at x and their Jacobian (T, nc, S, dim)."""
        if self.affine:
            A, b = self.linear
            return (A @ x + b).reshape(self.shape), A.reshape(*self.shape, -1)
        return self._jax(x)

    def _jax(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        try:
            import jax
        except ImportError as e:
            raise SynthError("constraints on this model need jax for their Jacobian (pip install 'strelc[jax]')") from e
        from strelc.backends import get_backend

        B = get_backend("jax")
        p = self.problem
        s = p.scenario
        if self._jac is None:
            start = self.start(B)

            def fn(z: Any) -> Any:
                return s.dynamics.states(B, start, z.reshape(p.shape))

            self._jac = jax.jit(lambda z: (fn(z), jax.jacfwd(fn)(z)))
        with B.float64():
            v, J = self._jac(np.asarray(x, dtype=np.float64))
            return np.asarray(v), np.asarray(J)


def constraints(problem: Problem, states: StateMap) -> tuple[Constraint, ...]:
    """The scenario's ``[constraints]`` on every controlled agent at the steps the decision moves."""
    limits = problem.scenario.limits
    if not limits:
        return ()
    model = problem.scenario.dynamics.model
    out: list[Constraint] = []
    if limits.position is not None:
        rows = _moving(states, slice(0, 2))
        lo = np.array([[b[0] for b in limits.position]])
        hi = np.array([[b[1] for b in limits.position]])
        out.append(_constraint("position", states, rows, lambda v: v[..., :2], lo, hi, "box"))
    if limits.speed is not None:
        rows = _moving(states, slice(2, 4))
        up = np.full(len(rows), limits.speed)
        out.append(_constraint("speed", states, rows, lambda v: velocity(model, v), np.full(len(rows), -np.inf), up,
                               "norm"))
    return tuple(out)


def _moving(states: StateMap, part: slice) -> np.ndarray:
    """Indices (into T*nc) of the (step, agent) rows where the decision moves that part of the state: for an
    affine map the rows with a non-zero Jacobian (q_0, and q_1 of a double integrator, are facts); else k >= 1."""
    T, nc, S = states.shape
    if states.affine:
        A, _ = states.linear
        J = A.reshape(T * nc, S, -1)[:, part]
        return np.flatnonzero(np.any(J != 0, axis=(1, 2)))
    return np.arange(nc, T * nc)


def _constraint(name: str, states: StateMap, rows: np.ndarray, part: Any, lo: np.ndarray, hi: np.ndarray,
                kind: Any) -> Constraint:
    T, nc, S = states.shape

    def values(X: np.ndarray) -> np.ndarray:
        v = states.values(X).reshape(len(np.atleast_2d(X)), T * nc, S)
        return np.asarray(part(v))[:, rows]

    def jacobian(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v, J = states.jacobian(x)
        g = np.asarray(part(v.reshape(T * nc, S)))[rows]
        Jr = np.moveaxis(np.asarray(part(np.moveaxis(J.reshape(T * nc, S, -1), -1, 0))), 0, -1)  # (T*nc, k, dim)
        return g, Jr[rows]

    return Constraint(name, (len(rows), 2), values, jacobian, lo, hi, kind=kind, affine=states.affine)


def quadratic(problem: Problem, states: StateMap) -> tuple[np.ndarray, np.ndarray] | None:
    """(L, c) with the scenario's cost exactly ||L x + c||^2 inside the box, or None (tanh bounds, or state
    terms on a model whose states are not affine in the controls)."""
    s = problem.scenario
    cost = s.costs
    b = s.dynamics.bounds
    if b is not None and b.mode != "clip":
        return None
    if cost.needs_states and not states.affine:
        return None
    H = s.horizon
    Ls: list[np.ndarray] = []
    cs: list[np.ndarray] = []
    if cost.control > 0:
        Ls.append(math.sqrt(cost.control) * np.eye(problem.dim))
        cs.append(np.zeros(problem.dim))
    if cost.needs_states:
        T, nc, S = states.shape
        A, b0 = states.linear
        A4, b4 = A.reshape(T, nc, S, -1), b0.reshape(T, nc, S)
        terms = [(cost.velocity, slice(0, H), slice(2, 4), np.zeros(2))]
        for t, steps in ((cost.position, slice(0, H)), (cost.terminal, slice(H, H + 1))):
            if t is not None:
                terms.append((t.weight, steps, slice(0, 2), np.asarray(t.target, dtype=np.float64)))
        for w, steps, part, target in terms:
            if w > 0:
                Ls.append(math.sqrt(w) * A4[steps, :, part].reshape(-1, problem.dim))
                cs.append(math.sqrt(w) * (b4[steps, :, part] - target).reshape(-1))
    if not Ls:
        return None
    return np.concatenate(Ls), np.concatenate(cs)
