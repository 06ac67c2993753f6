"""Sequential convex programming with cvxpy: a trust-region method on convex subproblems.

At the iterate x_k the loss is split into the exact quadratic cost q(x) = ||L x + c||^2 (when the
problem states one, ``problem.quadratic``) and the rest, which is linearised with its gradient
g_k; every :class:`strelc.synth.optimize.Constraint` is linearised too (exact for an affine
one: a position box or a speed limit of a linear model) and kept convex (a box stays a box, a
norm bound a second-order cone).  Each step solves

    minimise  g_k . d + q(x_k + d) + mu sum(s)
    s.t.      lower <= x_k + d <= upper,   |d_i| <= r_k           (trust region, inf-norm)
              lo - s <= g(x_k) + J_k d <= hi + s,   ||.|| <= s_max + s,   s >= 0

with the slacks s at the exact-penalty weight mu = ``problem.penalty``, so the subproblem is
always feasible, and an infeasible start is pulled into the feasible set.  A step is accepted
when the actual decrease of the merit f + mu violation is at least ``accept`` x the predicted
one; the radius doubles after a good prediction (ratio > 0.75) at the region's edge and halves
after a poor one (ratio < 0.25).  ``constraints(u)`` adds the user's own convex constraints on
the decision reshaped to (H, n_controlled * 2) (agent l's components in columns 2l, 2l+1).

Nothing is carried from one solve to the next: the parametrised subproblem is built once per
problem structure (``prepare``, counted as compile time) and owned by this object, and the
first subproblem of every solve starts its solver cold, so repeated solves are bit-identical.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from strelc.synth.errors import SynthError
from strelc.synth.optimize import Callback, OptimizeResult, box_of, finite, report, result_at, violation


@dataclass
class SCP:
    """Trust-region SCP on cvxpy subproblems (see the module doc for the step and the radius rule)."""

    iterations: int = 100
    radius: float = 0.1  # initial trust radius, in the decision's units (the case study's box is 0.4 wide)
    min_radius: float = 1e-5
    accept: float = 0.1
    solver: str | None = None  # None: OSQP for a QP, Clarabel with cones (norm bounds, user constraints)
    start: str = "zeros"
    constraints: Callable[[Any], list[Any]] | None = None
    hessian: str = "bfgs"  # "bfgs": a damped BFGS model of the rest's curvature in each subproblem; "none": linear
    verbose: bool = False
    name: str = "scp"

    def __post_init__(self) -> None:
        self._built: tuple[Any, Any] | None = None  # (structure key, subproblem): not a field, so asdict skips it

    # ---------------------------------------------------------------- the parametrised subproblem
    def _key(self, problem: Any) -> Any:
        quad = getattr(problem, "quadratic", None)
        lo, hi = problem.bounds
        cons = tuple((c.kind, c.shape, np.shape(c.lower), np.shape(c.upper), np.isfinite(c.lower).tobytes(),
                      np.isfinite(c.upper).tobytes(), np.asarray(c.lower).tobytes(), np.asarray(c.upper).tobytes())
                     for c in problem.constraints)
        shape = getattr(problem, "shape", (1, 1, problem.dim))
        return (problem.dim, shape, np.isfinite(lo).tobytes(), np.isfinite(hi).tobytes(),
                None if quad is None else quad[0].tobytes(), cons, id(self.constraints))

    def _subproblem(self, problem: Any) -> Any:
        key = self._key(problem)
        if self._built is not None and self._built[0] == key:
            return self._built[1]
        try:
            import cvxpy as cp
        except ImportError as e:
            raise SynthError("the scp method needs cvxpy (pip install 'strelc[cvxpy]')") from e
        n = problem.dim
        mu = float(problem.penalty)
        d, xk, g, r = cp.Variable(n), cp.Parameter(n), cp.Parameter(n), cp.Parameter(nonneg=True)
        x = xk + d
        lo, hi = problem.bounds
        cons: list[Any] = [d <= r, d >= -r]
        a, b = np.flatnonzero(np.isfinite(lo)), np.flatnonzero(np.isfinite(hi))
        if len(a):
            cons.append(x[a] >= lo[a])
        if len(b):
            cons.append(x[b] <= hi[b])
        objective: Any = g @ d
        Lt = None
        if self.hessian == "bfgs":
            Lt = cp.Parameter((n, n))
            objective = objective + 0.5 * cp.sum_squares(Lt @ d)
        quad = getattr(problem, "quadratic", None)
        c_par = None
        if quad is not None:
            c_par = cp.Parameter(len(quad[1]))
            objective = objective + cp.sum_squares(quad[0] @ x + c_par)
        lin = []
        for con in problem.constraints:
            m, k = _rows(con)
            y0, J = cp.Parameter(m * k), cp.Parameter((m * k, n))
            y = y0 + J @ d
            if con.kind == "norm":
                s = cp.Variable(m, nonneg=True)
                cons.append(cp.norm(cp.reshape(y, (m, k), order="C"), 2, axis=1) <= np.broadcast_to(con.upper, (m,))
                            + s)
            else:
                lo_c = np.broadcast_to(con.lower, (m, k)).ravel()
                hi_c = np.broadcast_to(con.upper, (m, k)).ravel()
                s = cp.Variable(m * k, nonneg=True)
                fa, fb = np.flatnonzero(np.isfinite(lo_c)), np.flatnonzero(np.isfinite(hi_c))
                if len(fa):
                    cons.append(y[fa] >= lo_c[fa] - s[fa])
                if len(fb):
                    cons.append(y[fb] <= hi_c[fb] + s[fb])
            objective = objective + mu * cp.sum(s)
            lin.append((y0, J))
        if self.constraints is not None:
            H, nc, c = getattr(problem, "shape", (1, 1, n))
            cons += self.constraints(cp.reshape(x, (H, nc * c), order="C"))
        cones = any(c.kind == "norm" for c in problem.constraints) or self.constraints is not None
        built = (cp.Problem(cp.Minimize(objective), cons), d, xk, g, r, c_par, lin,
                 self.solver or ("CLARABEL" if cones else "OSQP"), Lt)
        self._built = (key, built)
        return built

    def prepare(self, problem: Any) -> None:
        """Build and canonicalise the parametrised subproblem now (``solve`` counts it as compile time)."""
        n = problem.dim
        self._solve(problem, np.clip(np.zeros(n), *problem.bounds), np.zeros(n), 0.0, np.zeros((n, n)), cold=True)

    def _solve(self, problem: Any, x: np.ndarray, grad_rest: np.ndarray, radius: float, hess: np.ndarray,
               cold: bool) -> tuple[np.ndarray, str]:
        """One subproblem at x with the curvature model ``hess``; (the step d, the solver's status)."""
        qp, d, xk, g, r, c_par, lin, solver, Lt = self._subproblem(problem)
        xk.value, g.value, r.value = x, grad_rest, radius
        if Lt is not None:
            Lt.value = _factor(hess)
        if c_par is not None:
            c_par.value = problem.quadratic[1]
        for (y0, J), con in zip(lin, problem.constraints, strict=True):
            gv, Jv = con.jacobian(x)
            y0.value, J.value = gv.ravel(), Jv.reshape(-1, len(x))
        for warm in ((False,) if cold else (True, False)):
            with _quiet(self.verbose):
                try:
                    qp.solve(solver=solver, warm_start=warm, verbose=self.verbose)
                except Exception as e:  # cvxpy's SolverError: a failed subproblem, reported as such
                    raise SynthError(f"{self.name}: the convex subproblem failed ({e})") from e
            step = None if d.value is None else np.asarray(d.value)
            if step is None or _inside(step, x, radius, problem.bounds):
                break
        return step, str(qp.status)  # type: ignore[return-value]

    # ---------------------------------------------------------------- the iteration
    def minimize(self, problem: Any, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> OptimizeResult:
        lo, hi = problem.bounds
        blo, bhi = box_of(problem)
        if x0 is None:
            x0 = np.random.default_rng(seed).uniform(blo, bhi) if self.start == "random" else np.zeros(problem.dim)
        mu = float(problem.penalty) if problem.constraints else 0.0
        quad = getattr(problem, "quadratic", None)

        def q(x: np.ndarray) -> float:
            return 0.0 if quad is None else float(np.sum((quad[0] @ x + quad[1]) ** 2))

        def merit(x: np.ndarray, f: float) -> float:
            return f + mu * float(violation(problem, x)[0]) if mu else f

        def rest_of(x: np.ndarray, grad: np.ndarray) -> np.ndarray:  # the gradient of the loss less its quadratic
            return grad if quad is None else grad - 2.0 * quad[0].T @ (quad[0] @ x + quad[1])

        x = np.clip(np.asarray(x0, dtype=np.float64), lo, hi)
        f, grad = problem.f_and_grad(x)
        phi = merit(x, f)
        hess = np.zeros((problem.dim, problem.dim)) if self.hessian != "bfgs" else np.eye(problem.dim)
        radius = self.radius
        history = [f]
        it = 0
        for it in range(1, self.iterations + 1):
            finite(np.append(grad, f), self.name, it, "objective value or gradient")
            rest = rest_of(x, grad)
            step, status = self._solve(problem, x, rest, radius, hess, cold=it == 1)
            if step is None:
                raise SynthError(f"{self.name}: the convex subproblem failed at iteration {it} ({status})")
            xn = np.clip(x + step, lo, hi)
            dx = xn - x
            model = f + float(rest @ dx) + 0.5 * float(dx @ hess @ dx) + q(xn) - q(x)
            predicted = phi - (model + mu * _linear_violation(problem, x, xn))
            if predicted <= 1e-12:
                break
            fn, gn = problem.f_and_grad(xn)
            phin = merit(xn, fn)
            ratio = (phi - phin) / predicted
            if self.hessian == "bfgs":
                hess = _bfgs(hess, dx, rest_of(xn, gn) - rest)
            if ratio >= self.accept:
                x, f, grad, phi = xn, fn, gn, phin
                if ratio > 0.75 and np.max(np.abs(step)) >= 0.99 * radius:
                    radius *= 2.0
            if ratio < 0.25:
                radius *= 0.5
            history.append(f)
            report(callback, self.name, it, f, problem)
            if radius < self.min_radius:
                break
        return result_at(problem, self.name, x, f, history, it)


def _inside(step: np.ndarray, x: np.ndarray, radius: float, bounds: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether a subproblem's step keeps to the trust region and the bounds: a warm-started OSQP re-solve
    (through cvxpy 1.9, OSQP 1.1) has been seen to return a step of the previous, larger radius after the
    curvature model changed, so a step outside them is solved again cold."""
    tol = 1e-6 * max(radius, 1e-9) + 1e-9
    lo, hi = bounds
    return bool(np.max(np.abs(step), initial=0.0) <= radius + tol and np.all(x + step >= lo - 1e-7)
                and np.all(x + step <= hi + 1e-7))


def _bfgs(B: np.ndarray, s: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Powell's damped BFGS update of the curvature model B (the identity at the start, as SLSQP's) with the
    step s and the gradient change y; B stays positive definite, so the subproblem stays convex."""
    if not np.any(B):
        sy, yy = float(s @ y), float(y @ y)
        if sy <= 0 or yy <= 0:
            return B
        B = (yy / sy) * np.eye(len(s))
    Bs = B @ s
    sBs = float(s @ Bs)
    if sBs <= 1e-16:
        return B
    sy = float(s @ y)
    if sy < 0.2 * sBs:
        theta = 0.8 * sBs / (sBs - sy)
        y = theta * y + (1 - theta) * Bs
        sy = float(s @ y)
    return B + np.outer(y, y) / sy - np.outer(Bs, Bs) / sBs


def _factor(B: np.ndarray) -> np.ndarray:
    """L^T with B = L L^T (B positive semidefinite; zeros for B = 0), for the subproblem's ||L^T d||^2."""
    if not np.any(B):
        return np.zeros_like(B)
    w, V = np.linalg.eigh(0.5 * (B + B.T))
    return (V * np.sqrt(np.clip(w, 0.0, None))).T


def _rows(con: Any) -> tuple[int, int]:
    """(m, k): the shape of a constraint's map value."""
    return int(con.shape[0]), int(con.shape[1])


def _linear_violation(problem: Any, x: np.ndarray, xn: np.ndarray) -> float:
    """The violation of the constraints linearised at x, at xn (what the subproblem's slacks measure)."""
    total = 0.0
    for con in problem.constraints:
        g, J = con.jacobian(x)
        total += float(np.sum(con.violations(g + J @ (xn - x))))
    return total


@contextlib.contextmanager
def _quiet(verbose: bool) -> Iterator[None]:
    """Silence the solver's own printing (OSQP prints "Polishing not needed" from C) unless verbose."""
    if verbose:
        yield
        return
    try:
        fd = os.dup(1)
    except OSError:  # no real stdout (captured): nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            import sys

            sys.stdout.flush()
            os.dup2(null.fileno(), 1)
            try:
                yield
            finally:
                sys.stdout.flush()
                os.dup2(fd, 1)
    finally:
        os.close(fd)
