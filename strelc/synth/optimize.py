"""The optimisers' side of synthesis, as scipy.optimize is: a problem protocol, constraints, a result.

Nothing here knows about scenarios, robustness or controls.  An optimiser takes any object with

* ``dim``: the number of decision variables;
* ``bounds``: (lower, upper), each (dim,), entries possibly -inf / +inf;
* ``search_box``: a finite (lower, upper) inside which population methods draw and clamp
  (the bounds where they are finite);
* ``f(X)``: the loss of each row of X (P, dim) -> (P,), one batched call;
* ``f_and_grad(x)``: the loss and its exact gradient (dim,) at one point;
* ``constraints``: a tuple of :class:`Constraint`; ``penalty``: the weight of the exact (l1)
  penalty that methods without constraint handling add (PSO);
* optionally ``quadratic``: (L, c) when the loss contains the exact term ||L x + c||^2 (SCP keeps it
  exact in its subproblems and linearises the rest), ``shape``: a (H, n, c) view of x (PSO's
  straight-line initialisation), ``evaluations``: a counter the optimiser reports, ``cost(X)``: the
  cost part of each row's loss (loss = cost - robustness; PSO's early stop reads the robustness);

and returns an :class:`OptimizeResult`.  ``strelc.synth.solve`` lifts it to a synthesis
``Result`` (the trajectory, the exact robustness, the verdict); :class:`FunctionProblem` is the
protocol on a plain function.  :class:`Chain` runs optimisers one after another, each from the
previous one's end: ``Chain(PSO(), SQP())`` is the paper's PSO+SQP, ``Chain(PSO(), SCP())`` its
convex variant.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

from strelc.synth.errors import non_finite

TOL = 1e-6  # a constraint holds when violated by at most this much (an absolute distance)


@dataclass(frozen=True)
class Progress:
    """Reported to a callback once per iteration: ``best`` is the best objective J (= -loss) so far."""

    method: str
    iteration: int
    best: float
    evaluations: int


Callback = Callable[[Progress], object]


@dataclass(frozen=True, eq=False)
class Constraint:
    """A constraint on a map g of the decision: ``lower <= g(x) <= upper`` entry by entry (``kind="box"``,
    lower/upper broadcast to g's (m, k) value, infinite entries unconstrained), or ``||g(x)[i]|| <= upper[i]``
    for each row i (``kind="norm"``, upper (m,)).

    ``values(X)`` is batched, (P, dim) -> (P, m, k); ``jacobian(x)`` gives g (m, k) and its Jacobian
    (m, k, dim) at one point; ``shape`` is (m, k); ``affine`` says g is affine in x, so a linearisation
    of it is exact.
    """

    name: str
    shape: tuple[int, int]
    values: Callable[[np.ndarray], np.ndarray]
    jacobian: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    lower: np.ndarray
    upper: np.ndarray
    kind: Literal["box", "norm"] = "box"
    affine: bool = False

    def violations(self, G: np.ndarray) -> np.ndarray:
        """The amount by which each entry (box) or row (norm) of g values G (..., m, k) is violated (..., m, k)
        or (..., m); zero where it holds."""
        if self.kind == "norm":
            return np.maximum(np.linalg.norm(G, axis=-1) - self.upper, 0.0)
        return np.maximum(self.lower - G, 0.0) + np.maximum(G - self.upper, 0.0)

    def violation(self, X: np.ndarray) -> np.ndarray:
        """Total violation of each row of X (P, dim) -> (P,) (the exact penalty's l1 measure)."""
        v = self.violations(self.values(np.atleast_2d(X)))
        return v.reshape(len(v), -1).sum(axis=1)

    def smooth(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The constraint as c(x) >= 0 with a smooth c and its Jacobian (what SLSQP takes): the finite sides
        g - lower and upper - g of a box; upper^2 - ||g_i||^2 of a norm."""
        g, J = self.jacobian(x)
        if self.kind == "norm":
            c = self.upper**2 - np.sum(g * g, axis=-1)
            return c, -2.0 * np.einsum("mk,mkd->md", g, J)
        lo, hi = np.broadcast_to(self.lower, g.shape), np.broadcast_to(self.upper, g.shape)
        a, b = np.isfinite(lo), np.isfinite(hi)
        return (np.concatenate([(g - lo)[a], (hi - g)[b]]),
                np.concatenate([J[a], -J[b]]).reshape(-1, J.shape[-1]))


@runtime_checkable
class Minimizable(Protocol):
    """What an optimiser takes (see the module doc)."""

    @property
    def dim(self) -> int: ...

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]: ...

    @property
    def search_box(self) -> tuple[np.ndarray, np.ndarray]: ...

    @property
    def constraints(self) -> tuple[Constraint, ...]: ...

    @property
    def penalty(self) -> float: ...

    def f(self, X: np.ndarray) -> np.ndarray: ...

    def f_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]: ...


@dataclass
class OptimizeResult:
    """What an optimiser returns: the point, its loss, and how it got there.

    ``history`` is the best loss per iteration; ``violation`` the total constraint violation at x.
    """

    method: str
    x: np.ndarray
    fun: float
    history: list[float] = field(default_factory=list)
    nit: int = 0
    nfev: int = 0
    violation: float = 0.0
    penalty: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        return self.violation <= TOL

    @property
    def merit(self) -> float:
        """The exact-penalty value the methods compare points by (the loss when feasible)."""
        return self.fun + self.penalty * self.violation

    @property
    def loss(self) -> float:  # the name the synthesis layer has used
        return self.fun


@runtime_checkable
class Optimizer(Protocol):
    """Minimises ``problem.f`` inside ``problem.bounds`` and subject to ``problem.constraints``."""

    name: str

    def minimize(self, problem: Any, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> OptimizeResult: ...


# ----------------------------------------------------------------------------- helpers for optimisers

def violation(problem: Any, X: np.ndarray) -> np.ndarray:
    """Total constraint violation of each row of X (P, dim) -> (P,) (zeros without constraints)."""
    X = np.atleast_2d(X)
    out = np.zeros(len(X))
    for c in getattr(problem, "constraints", ()):
        out += c.violation(X)
    return out


def penalised(problem: Any, X: np.ndarray) -> np.ndarray:
    """The loss plus ``problem.penalty`` x the violation, row by row (the loss itself without constraints)."""
    f = problem.f(X)
    if not getattr(problem, "constraints", ()):
        return f  # type: ignore[no-any-return]
    return f + problem.penalty * violation(problem, X)  # type: ignore[no-any-return]


def box_of(problem: Any) -> tuple[np.ndarray, np.ndarray]:
    """``problem.search_box`` where the problem has one, else its bounds (which must then be finite)."""
    box = getattr(problem, "search_box", None)
    lo, hi = box if box is not None else problem.bounds
    return np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)


def result_at(problem: Any, method: str, x: np.ndarray, fun: float, history: Sequence[float], nit: int,
              **info: Any) -> OptimizeResult:
    """The OptimizeResult of point x (its violation measured on the problem's constraints)."""
    x = np.asarray(x, dtype=np.float64)
    return OptimizeResult(method, x, float(fun), [float(h) for h in history], nit,
                          int(getattr(problem, "evaluations", 0)), float(violation(problem, x)[0]),
                          float(getattr(problem, "penalty", 0.0)), info)


def report(callback: Callback | None, method: str, iteration: int, best_loss: float, problem: Any) -> None:
    """Tell the callback (progress bars) how far a run is; J = -loss."""
    if callback is not None:
        callback(Progress(method, iteration, -float(best_loss), int(getattr(problem, "evaluations", 0))))


def finite(values: np.ndarray, method: str, iteration: int, what: str) -> np.ndarray:
    """``values`` if all finite; otherwise a SynthError naming method, iteration and what."""
    if not np.all(np.isfinite(values)):
        raise non_finite(method, iteration, what)
    return values


# ----------------------------------------------------------------------------- composition

@dataclass
class Chain:
    """Optimisers run one after another, each from the end of the one before; the best end is kept
    (by the exact-penalty merit, i.e. the loss when every end is feasible).

    ``Chain(PSO(), SQP())`` is the paper's two stages; its name is the stages' names joined by '+'.
    Progress is reported under the chain's name with the iterations counted across the stages; the
    result's info has ``<stage>_iterations`` and ``<stage>_objective`` (-loss at its end) per stage.
    """

    stages: tuple[Any, ...]
    name: str = ""

    def __init__(self, *stages: Any, name: str = "") -> None:
        if not stages:
            raise ValueError("Chain needs at least one optimiser")
        self.stages = tuple(stages)
        self.name = name or "+".join(s.name for s in stages)

    def minimize(self, problem: Any, seed: int | None = None, callback: Callback | None = None,
                 x0: np.ndarray | None = None) -> OptimizeResult:
        best: OptimizeResult | None = None
        history: list[float] = []
        info: dict[str, Any] = {}
        done = 0
        x = x0
        for stage in self.stages:
            r = stage.minimize(problem, seed=seed, callback=_offset(callback, self.name, done), x0=x)
            done += r.nit
            info[f"{stage.name}_iterations"] = r.nit
            info[f"{stage.name}_objective"] = -r.fun
            history += r.history if not history else [min(h, history[-1]) for h in r.history]
            best = r if best is None or r.merit <= best.merit else best
            x = r.x
        assert best is not None
        return OptimizeResult(self.name, best.x, best.fun, history, done, int(getattr(problem, "evaluations", 0)),
                              best.violation, best.penalty, best.info | info)


class Constrained:
    """``problem`` with ``extra`` constraints after its own; everything else is the problem's (its counters
    included), so an optimiser run on it is a run on the problem."""

    def __init__(self, problem: Any, extra: Sequence[Constraint]) -> None:
        self.problem = problem
        self.constraints = (*getattr(problem, "constraints", ()), *extra)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.problem, name)


def _offset(callback: Callback | None, name: str, done: int) -> Callback | None:
    if callback is None:
        return None
    return lambda p: callback(Progress(name, done + p.iteration, p.best, p.evaluations))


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


# ----------------------------------------------------------------------------- a plain function

@dataclass
class FunctionProblem(Decisions):
    """The protocol on a plain function ``fun(x) -> float`` with gradient ``grad(x)``, for trying an
    optimiser on a known landscape (tests, tuning).  ``lower``/``upper`` may hold infinities (then give
    ``box``, the finite box population methods draw from)."""

    fun: Callable[[np.ndarray], float]
    grad: Callable[[np.ndarray], np.ndarray]
    lower: np.ndarray
    upper: np.ndarray
    box: tuple[np.ndarray, np.ndarray] | None = None
    constraints: tuple[Constraint, ...] = ()
    penalty: float = 100.0
    quadratic: tuple[np.ndarray, np.ndarray] | None = None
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

    @property
    def search_box(self) -> tuple[np.ndarray, np.ndarray]:
        return self.box if self.box is not None else self.bounds

    def f(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        self.evaluations += len(X)
        return np.asarray([self.fun(x) for x in X], dtype=np.float64)

    def f_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        self.evaluations += 1
        self.gradients += 1
        return float(self.fun(x)), np.asarray(self.grad(x), dtype=np.float64)

