"""Agent dynamics, written once against a backend ``B`` and batched over leading dims.

Shapes: controls ``u`` are (*batch, H, n_controlled, 2); initial positions ``q0`` are
(N, 2) or (*batch, N, 2); the result is positions (*batch, H+1, N, 2).  Only the agents
listed in ``controlled`` move; the others keep their initial position (the paper's case
study controls agents 1 and 2 only).  The loop is over time steps only (a ``lax.scan`` under
jax, so the traced program does not grow with H); agents and batch are array dimensions.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Literal

import numpy as np

from strelc.diagnostics import StrelError

Array = Any
ModelName = str  # a registered model's name (the built-in ones: MODELS)
BoundMode = Literal["clip", "tanh"]
BOUND_MODES: tuple[str, ...] = ("clip", "tanh")


@dataclass(frozen=True)
class Bounds:
    """Per-component control bounds ``lo[c] <= u[..., c] <= hi[c]`` (c = 0, 1).

    ``mode="clip"`` clips (the paper: u in [-0.2, 0.2]; gradient zero outside the box);
    ``mode="tanh"`` squashes smoothly, ``mid + half * tanh((u - mid) / half)``, which is the
    identity to first order at the centre and keeps a non-zero gradient everywhere, so an
    optimiser can work on unconstrained controls.
    """

    lo: tuple[float, float] = (-0.2, -0.2)
    hi: tuple[float, float] = (0.2, 0.2)
    mode: BoundMode = "clip"

    def __post_init__(self) -> None:
        if self.mode not in BOUND_MODES:
            raise StrelError(f"bound mode must be one of {', '.join(BOUND_MODES)}, got {self.mode!r}")
        if len(self.lo) != 2 or len(self.hi) != 2 or any(not a < b for a, b in zip(self.lo, self.hi, strict=True)):
            raise StrelError(f"control bounds need lo < hi for both components, got lo={self.lo}, hi={self.hi}")

    @staticmethod
    def symmetric(limit: float, mode: BoundMode = "clip") -> Bounds:
        return Bounds((-limit, -limit), (limit, limit), mode)

    def apply(self, B: Any, u: Array) -> Array:
        """The admissible control for the raw control ``u`` (*..., 2)."""
        lo = B.asarray(np.asarray(self.lo, dtype=np.float64), like=u)
        hi = B.asarray(np.asarray(self.hi, dtype=np.float64), like=u)
        if self.mode == "clip":
            return B.maximum(B.minimum(u, hi), lo)
        mid = (lo + hi) * 0.5
        half = (hi - lo) * 0.5
        return mid + half * B.tanh((u - mid) / half)


StepFn = Callable[[Any, Array, Array, float], Array]


@dataclass(frozen=True)
class Model:
    """A dynamics model: what one controlled agent's state holds and how one step moves it.

    The state of the controlled agents is one array (*batch, n, state_size) whose first two
    components are the position (x, y); the rest is what the model carries (the velocity of the
    double integrator, the heading of the unicycle).  ``step(B, state, u, dt) -> state`` is
    written once against a backend ``B`` (NumPy, torch, jax: use ``B``'s operations, not
    ``np.``, so that gradients flow) for admissible controls ``u`` (*batch, n, 2).
    ``features(B, state)`` is what a learned controller observes beyond the positions
    (*batch, n, F), by default ``state[..., 2:]``; ``admissible(B, u, bounds)`` replaces the
    scenario's control box when given (e.g. a speed that is never negative); ``bounds`` is the
    box a scenario that names none gets.  ``track(state, plan_states, plan_controls, k, dt) -> u``
    (NumPy, (B, n, S), (B, H+1, n, S), (B, H, n, 2)) is the step back onto a plan that DAgger
    teaches; without one, the plan's own control u*[k] is the label.
    """

    name: str
    state_size: int
    step: StepFn
    features: Callable[[Any, Array], Array] | None = None
    admissible: Callable[[Any, Array, Bounds | None], Array] | None = None
    bounds: Bounds | None = Bounds()
    track: Callable[[np.ndarray, np.ndarray, np.ndarray, int, float], np.ndarray] | None = None
    doc: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.state_size, int) or self.state_size < 2:
            raise StrelError(f"dynamics model '{self.name}': state_size must be an integer >= 2 (x, y first), "
                             f"got {self.state_size!r}")
        if not callable(self.step):
            raise StrelError(f"dynamics model '{self.name}': step must be a function (B, state, u, dt) -> state")

    @cached_property
    def n_features(self) -> int:
        """How many numbers per agent :meth:`observe` adds to the positions (0 for the single integrator)."""
        if self.features is None:
            return self.state_size - 2
        from strelc.backends import get_backend

        return int(np.shape(self.features(get_backend("numpy"), np.zeros((1, self.state_size))))[-1])

    def observe(self, B: Any, state: Array) -> Array | None:
        """The extra observation (*batch, n, F) of ``state``, or None when the state is the position."""
        if self.features is not None:
            return self.features(B, state)
        return None if self.state_size == 2 else state[..., 2:]


def _single(B: Any, state: Array, u: Array, dt: float) -> Array:
    return state + dt * u


def _double(B: Any, state: Array, u: Array, dt: float) -> Array:
    q, v = state[..., :2], state[..., 2:]
    return B.concat([q + dt * v, v + dt * u], axis=-1)


def _unicycle(B: Any, state: Array, u: Array, dt: float) -> Array:
    q, theta = state[..., :2], state[..., 2]
    speed, omega = u[..., 0], u[..., 1]
    q = q + dt * B.stack([speed * B.cos(theta), speed * B.sin(theta)], axis=-1)
    return B.concat([q, B.expand_dims(theta + dt * omega, -1)], axis=-1)


def _track_single(state: np.ndarray, plan: np.ndarray, plan_u: np.ndarray, k: int, dt: float) -> np.ndarray:
    """The one step onto the plan: (q*[k+1] - q[k]) / dt."""
    return (plan[:, k + 1, :, :2] - state[..., :2]) / dt


def _track_double(state: np.ndarray, plan: np.ndarray, plan_u: np.ndarray, k: int, dt: float) -> np.ndarray:
    """Back onto the plan in two steps, q[k+2] = q*[k+2] (the control acts on positions one step late);
    at the last step, the plan's velocity."""
    q, v = state[..., :2], state[..., 2:]
    if k + 2 < plan.shape[1]:
        return (plan[:, k + 2, :, :2] - q - 2 * dt * v) / (dt * dt)
    return (plan[:, k + 1, :, 2:] - v) / dt


def _track_unicycle(state: np.ndarray, plan: np.ndarray, plan_u: np.ndarray, k: int, dt: float) -> np.ndarray:
    """Speed: the step to q*[k+1] along the heading; turn: to face q*[k+2] from where that step ends (or
    away from it, where the plan drives backwards there), the plan's heading at k+1 where q*[k+2]
    is that point and at the last step.  On the plan, this is the plan's control."""
    q, theta = state[..., :2], state[..., 2]
    ahead = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    speed = np.sum((plan[:, k + 1, :, :2] - q) * ahead, axis=-1) / dt
    want = plan[:, k + 1, :, 2]
    if k + 2 < plan.shape[1]:
        to = plan[:, k + 2, :, :2] - (q + dt * speed[..., None] * ahead)
        back = np.sum(to * np.stack([np.cos(want), np.sin(want)], axis=-1), axis=-1) < 0
        to = np.where(back[..., None], -to, to)
        far = np.hypot(to[..., 0], to[..., 1]) > 1e-9
        want = np.where(far, np.arctan2(to[..., 1], to[..., 0]), want)
    turn = (want - theta + np.pi) % (2 * np.pi) - np.pi
    return np.stack([speed, turn / dt], axis=-1)


def _heading_features(B: Any, state: Array) -> Array:
    """cos and sin of the heading: continuous where the angle wraps."""
    return B.stack([B.cos(state[..., 2]), B.sin(state[..., 2])], axis=-1)


_REGISTRY: dict[str, Model] = {}


def register_dynamics(model: Model, replace: bool = False) -> Model:
    """Make ``model`` known by its name to scenarios (``[dynamics] model = "NAME"``), synthesis, the
    receding horizon, datasets, training, evaluation and plots (docs/agents.md, "Dynamics of your
    own").  Worker processes import the scenario's model anew: name it ``"module:NAME"`` in the
    scenario file, where importing ``module`` registers it, and every process finds it."""
    if not isinstance(model, Model):
        raise StrelError(f"register_dynamics takes a strelc.agents.dynamics.Model, not {type(model).__name__}")
    if model.name in _REGISTRY and not replace and _REGISTRY[model.name] is not model:
        raise StrelError(f"a dynamics model named '{model.name}' is registered already (pass replace=True)")
    _REGISTRY[model.name] = model
    return model


def unregister_dynamics(name: str) -> None:
    """Forget a model registered with :func:`register_dynamics` (the built-in ones stay)."""
    if name in BUILTIN:
        raise StrelError(f"'{name}' is a built-in dynamics model")
    _REGISTRY.pop(name, None)


def get_model(name: str) -> Model:
    """The registered model ``name``; ``"module:NAME"`` imports ``module`` first (which registers NAME)."""
    if name not in _REGISTRY and ":" in name:
        import importlib

        module, short = name.split(":", 1)
        try:
            importlib.import_module(module)
        except ImportError as e:
            raise StrelError(f"dynamics '{name}': cannot import module '{module}' ({e})") from e
        if short in _REGISTRY:
            return _REGISTRY[short]
    if name not in _REGISTRY:
        raise StrelError(f"unknown dynamics '{name}' (expected one of: {', '.join(_REGISTRY)}, "
                         "or a model registered with strelc.agents.register_dynamics)")
    return _REGISTRY[name]


def known_models() -> tuple[str, ...]:
    """The names of the registered dynamics models, built-in first."""
    return tuple(_REGISTRY)


BUILTIN: tuple[Model, ...] = (
    Model("single_integrator", 2, _single, track=_track_single,
          doc="q[k+1] = q[k] + dt u[k] (the paper's, with dt = 1)"),
    Model("double_integrator", 4, _double, track=_track_double,
          doc="q[k+1] = q[k] + dt v[k], v[k+1] = v[k] + dt u[k]; state (x, y, vx, vy)"),
    Model("unicycle", 3, _unicycle, features=_heading_features, track=_track_unicycle,
          doc="u = (speed, turn rate); x += dt v cos(theta), y += dt v sin(theta), theta += dt omega; "
              "state (x, y, theta)"),
)
for _m in BUILTIN:
    register_dynamics(_m)
MODELS: tuple[str, ...] = tuple(m.name for m in BUILTIN)  # the built-in models (known_models() adds the user's)


@dataclass(frozen=True)
class Dynamics:
    """A scenario's dynamics: a registered :class:`Model`, the control bounds and the time step.

    * ``single_integrator``: q[k+1] = q[k] + dt u[k] (the paper's, with dt = 1); state (x, y);
    * ``double_integrator``: q[k+1] = q[k] + dt v[k], v[k+1] = v[k] + dt u[k], v[0] = 0
      (u is an acceleration; positions lag the control by one step); state (x, y, vx, vy);
    * ``unicycle``: u = (speed, turn rate); x += dt v cos(theta), y += dt v sin(theta),
      theta += dt omega, with initial headings (radians, default 0); state (x, y, theta);
    * any model registered with :func:`register_dynamics`.
    """

    model: ModelName = "single_integrator"
    bounds: Bounds | None = Bounds()
    dt: float = 1.0

    def __post_init__(self) -> None:
        get_model(self.model)  # one line for an unknown name
        if not self.dt > 0:
            raise StrelError(f"dt must be positive, got {self.dt!r}")

    @property
    def spec(self) -> Model:
        """The registered :class:`Model` this names."""
        return get_model(self.model)

    @property
    def state_size(self) -> int:
        return self.spec.state_size

    def admissible(self, B: Any, u: Array) -> Array:
        """Controls after the bounds (what the agents actually apply)."""
        own = self.spec.admissible
        if own is not None:
            return own(B, u, self.bounds)
        return u if self.bounds is None else self.bounds.apply(B, u)

    def initial_state(self, B: Any, q0: Array, rest: Array | None = None) -> Array:
        """The state (*batch, n, S) of agents at positions ``q0`` (*batch, n, 2); ``rest`` (n, S - 2) or
        (*batch, n, S - 2) is the rest of the state (the unicycle's headings as (n, 1)); zeros without."""
        S = self.state_size
        if S == 2:
            return q0
        if rest is None:
            return B.concat([q0, B.concat([0.0 * q0[..., :1]] * (S - 2), axis=-1)], axis=-1)
        if B.shape(rest)[-1] != S - 2:
            raise StrelError(f"dynamics '{self.model}': the rest of the initial state must have shape (*batch, n, "
                             f"{S - 2}), got {tuple(B.shape(rest))}")
        return B.concat([q0, rest + 0.0 * q0[..., :1]], axis=-1)

    def step(self, B: Any, state: Array, u: Array) -> Array:
        """The state after one step of the admissible controls ``u`` (*batch, n, 2) from ``state`` (*batch, n, S)."""
        new = self.spec.step(B, state, u, self.dt)
        if tuple(B.shape(new)) != tuple(B.shape(state)):
            raise StrelError(f"dynamics '{self.model}': step returned shape {tuple(B.shape(new))} for a state of "
                             f"shape {tuple(B.shape(state))} (it must return the same shape, (*batch, n, "
                             f"{self.state_size}))")
        return new

    def positions(self, state: Array) -> Array:
        """The positions (*batch, n, 2) of a state."""
        return state if self.state_size == 2 else state[..., :2]

    def states(self, B: Any, s0: Array, u: Array, applied: bool = False) -> Array:
        """States (*batch, H+1, n, S) from ``s0`` (*batch, n, S) under raw controls u (*batch, H, n, 2)
        (``applied``: u is admissible already, as stored runs' controls are)."""
        u = u if applied else self.admissible(B, u)
        s = s0 + 0.0 * (u[..., 0, :, :] if self.state_size == 2 else u[..., 0, :, :1])  # s0 to u's batch
        steps = B.scan(lambda state, uk: self.step(B, state, uk), s, u, axis=-3)  # (*batch, H, n, S)
        return B.concat([B.expand_dims(s, -3), steps], axis=-3)

    def integrate(self, B: Any, q0: Array, u: Array, rest: Array | None = None) -> Array:
        """Positions (*batch, H+1, n, 2) of agents starting at q0 (*batch, n, 2) under u (*batch, H, n, 2);
        ``rest``: the rest of their initial state (:meth:`initial_state`)."""
        return self.positions(self.states(B, self.initial_state(B, q0, rest), u))


def team_positions(B: Any, dynamics: Dynamics, q0: Array, controls: Array, controlled: Sequence[int],
                   rest: Array | None = None) -> Array:
    """Positions (*batch, H+1, N, 2) of the whole team; agents not in ``controlled`` (0-based) stay put.

    ``controls`` is (*batch, H, len(controlled), 2); ``q0`` is (N, 2) or (*batch, N, 2); ``rest``
    the rest of the controlled agents' initial state (:meth:`Dynamics.initial_state`).
    The controlled agents are picked and put back with a one-hot selection matrix (plain
    products and sums: exact, differentiable, and no scatter primitive needed).
    """
    ctrl = list(controlled)
    cshape = B.shape(controls)
    if len(cshape) < 3 or cshape[-1] != 2 or cshape[-2] != len(ctrl):
        raise StrelError(f"controls must have shape (*batch, H, {len(ctrl)}, 2), got {cshape}")
    q0c = pick_controlled(B, q0, ctrl)  # (*qb, nc, 2)
    return place_controlled(B, q0, dynamics.integrate(B, q0c, controls, rest), ctrl)


def _selection(B: Any, n: int, controlled: Sequence[int], like: Array) -> tuple[Array, Array]:
    """The one-hot (N, nc) matrix of the controlled agents and the (N, 1) mask of the others."""
    ctrl = list(controlled)
    onehot = [[1.0 if i == c else 0.0 for c in ctrl] for i in range(n)]
    S = B.asarray(np.asarray(onehot, dtype=np.float64), like=like)
    free = B.asarray(np.asarray([[0.0 if i in ctrl else 1.0] for i in range(n)]), like=like)
    return S, free


def pick_controlled(B: Any, values: Array, controlled: Sequence[int]) -> Array:
    """The controlled agents' rows (*batch, nc, k) of per-agent values (*batch, N, k)."""
    S, _ = _selection(B, B.shape(values)[-2], controlled, values)
    St = B.expand_dims(B.swapaxes(S, 0, 1), -1)  # (nc, N, 1)
    return B.sum(B.expand_dims(values, -3) * St, axis=-2)


def place_controlled(B: Any, fixed: Array, moving: Array, controlled: Sequence[int]) -> Array:
    """Team values (*batch, T, N, k): the controlled agents' ``moving`` (*batch, T, nc, k) put back among the
    others' ``fixed`` (N, k) or (*batch, N, k), held over time."""
    S, free = _selection(B, B.shape(fixed)[-2], controlled, fixed)
    placed = B.sum(B.expand_dims(moving, -3) * B.expand_dims(S, -1), axis=-2)  # (*batch, T, N, k)
    return placed + B.expand_dims(fixed * free, -3)
