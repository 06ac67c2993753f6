"""Closed loop: the controller picks u[k] from the states so far, the dynamics move the team, repeat.

``closed_loop(scenario, ctl, initial)`` runs B teams at once (B = 1 for one team): at each
step k the network reads z[k] (the team's positions at k, normalised, and k / H) with its
LSTM state holding z[0..k-1], outputs u[k], the bounds clip it and the dynamics apply it.
The connection graph at step k is a function of the positions at k only, so it is computed
for all steps after the loop, vectorised (the same graphs a step-by-step recomputation
gives); the monitors then score the whole trajectory.  The network, with the input scaling and
the fixed agents folded into it, and its stepper are made once per controller and kept on it,
so a trajectory costs its steps only.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from strelc.diagnostics import StrelError
from strelc.threads import blas_threads

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario
    from strelc.learn.controller import Controller


def check_fits(scenario: Scenario, ctl: Controller, model_name: str = "the model") -> None:
    """A one-line error when ``ctl`` was trained for a scenario of another shape."""
    want, got = ctl.scenario, scenario.fingerprint()
    keys = ("n_agents", "controlled", "horizon", "dynamics")
    diffs = [f"{k} {want.get(k)} there, {got[k]} here" for k in keys if want.get(k) != got[k]]
    if diffs:
        raise StrelError(f"{model_name} was trained for scenario '{want.get('name')}', not for "
                         f"{scenario._where()} ({'; '.join(diffs)})")


def closed_loop(scenario: Scenario, ctl: Controller, initial: np.ndarray,
                disturbance: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Positions (B, H+1, N, 2) and admissible controls (B, H, nc, 2) from ``initial`` (B, N, 2).

    ``disturbance`` (B, H, nc, 2), single integrator only, is added to the controlled agents'
    positions after each step (``strelc.synth.mpc.disturbance`` draws the one a start meets).
    BLAS runs on one thread: the products are small, and threads only add contention."""
    with blas_threads(1):
        return _closed_loop(scenario, ctl, initial, disturbance)


def _closed_loop(scenario: Scenario, ctl: Controller, initial: np.ndarray,
                 disturbance: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    q = np.array(initial, dtype=np.float64)
    if q.ndim == 2:
        q = q[None]
    B, H, ctrl = len(q), scenario.horizon, list(scenario.controlled)
    nc, dyn = len(ctrl), scenario.dynamics
    simple = dyn.model == "single_integrator"
    if disturbance is not None and (not simple or np.shape(disturbance) != (B, H, nc, 2)):
        raise StrelError(f"a disturbance needs single_integrator dynamics and shape {(B, H, nc, 2)}, "
                         f"not {dyn.model} and {np.shape(disturbance)}")
    lo, hi = (np.asarray(-np.inf), np.asarray(np.inf)) if dyn.bounds is None else \
        (np.asarray(dyn.bounds.lo), np.asarray(dyn.bounds.hi))
    prep = _prepared(ctl, ctrl, H)
    biases = prep.biases(q)
    step = prep.stepper(B)
    qc = q[:, ctrl]
    moving = np.empty((B, H + 1, nc, 2))
    controls = np.empty((B, H, nc, 2))
    moving[:, 0] = qc
    pairs = None if prep.pair_matrix is None else (prep.pair_matrix, prep.pair_offsets(q))
    x = np.empty((B, 2 * nc + ctl.normalizer.n_distances))  # what the folded first layer reads
    clip = dyn.bounds is not None and dyn.bounds.mode == "clip"
    for k in range(H):
        x[:, : 2 * nc] = qc.reshape(B, 2 * nc)
        if pairs is not None:  # pair_distances of the team now, as one small product on the moving agents
            diff = np.matmul(pairs[0], qc)
            diff += pairs[1]
            np.hypot(diff[..., 0], diff[..., 1], out=x[:, 2 * nc:])
        y = step(x, biases[:, k]).reshape(B, nc, 2)
        if clip:  # the usual case, in as few calls as the step allows (two ufuncs: np.clip's wrapper costs more)
            np.minimum(np.maximum(y, lo, out=controls[:, k]), hi, out=controls[:, k])
        else:
            controls[:, k] = y if dyn.bounds is None else _admissible(dyn, y.astype(np.float64))
        if simple:
            np.add(qc, controls[:, k] if dyn.dt == 1 else dyn.dt * controls[:, k], out=moving[:, k + 1])
        else:
            moving[:, k + 1] = _integrate(scenario, q, controls[:, : k + 1])[:, ctrl]
        if disturbance is not None:
            moving[:, k + 1] += disturbance[:, k]
        qc = moving[:, k + 1]
    positions = np.repeat(q[:, None], H + 1, axis=1)
    positions[:, :, ctrl] = moving
    return positions, controls


class _Prepared:
    """A controller's network with its input and output scaling folded into the weights (the same
    function), for one set of moving agents and horizon; made once per controller (and thread).

    The first layer reads z = ((q - mean) / std, k / H); the agents that do not move and the
    clock enter it only through its bias, so per team and step it becomes a bias
    (:meth:`biases`), and the layer reads the controlled agents' raw positions only.  The head
    absorbs the control scale.  The distance features' scaling is folded the same way; the
    layer then reads [controlled positions, raw distances], and the pair differences
    q[src] - q[dst] of :func:`strelc.learn.features.pair_distances` are ``pair_matrix @ q_c``
    plus the fixed agents' part (:meth:`pair_offsets`).
    """

    def __init__(self, ctl: Controller, ctrl: list[int], H: int) -> None:
        net, norm = ctl.net, ctl.normalizer
        w0, b0 = net.layers[0]
        n2 = norm.mean.size
        inv = 1.0 / norm.std.reshape(-1)
        wq = w0[:n2] * inv[:, None]
        const = b0 - (norm.mean.reshape(-1) * inv) @ w0[:n2]
        nd = norm.n_distances
        rows_d = slice(n2 + 1, n2 + 1 + nd)  # the distance features (none for a model without them)
        wd = w0[rows_d]
        if nd:
            assert norm.d_mean is not None and norm.d_std is not None
            wd = wd / norm.d_std[:, None]
            const = const - (norm.d_mean / norm.d_std) @ w0[rows_d]
        cols = np.array([2 * i + c for i in ctrl for c in (0, 1)])
        self.fixed = np.setdiff1d(np.arange(n2), cols)
        self.w_fixed, self.const, self.n2 = wq[self.fixed], const, n2
        self.clock = (np.arange(H) / norm.horizon)[:, None] * w0[n2]  # (H, 4h)
        scale = np.tile(norm.u_scale, len(ctrl))
        self.first = (np.concatenate([wq[cols], wd, w0[n2 + 1 + nd:]]), const)
        self.head = (net.head_w * scale, net.head_b * scale)
        self.net = net
        self._steppers: dict[int, Any] = {}
        self.pair_matrix: np.ndarray | None = None
        if norm.controlled is not None:
            src, dst = norm.pairs
            where = {a: i for i, a in enumerate(ctrl)}
            self.pair_matrix = np.zeros((len(src), len(ctrl)))
            self.fixed_signs = np.zeros((len(src), norm.n_agents))
            for p, (a, b) in enumerate(zip(src, dst, strict=True)):
                for agent, sign in ((a, 1.0), (b, -1.0)):
                    if agent in where:
                        self.pair_matrix[p, where[agent]] += sign
                    else:
                        self.fixed_signs[p, agent] += sign

    def biases(self, q0: np.ndarray) -> np.ndarray:
        """The first layer's bias (B, H, 4h) per team and step: the fixed agents and the clock."""
        team = self.const + q0.reshape(len(q0), self.n2)[:, self.fixed] @ self.w_fixed
        return team[:, None] + self.clock

    def pair_offsets(self, q0: np.ndarray) -> np.ndarray:
        """The fixed agents' part (B, P, 2) of the pair differences (they never move in closed loop)."""
        return np.matmul(self.fixed_signs, q0)

    def stepper(self, batch: int) -> Any:
        """The stepper for ``batch`` teams, its state zeroed (made once per batch size)."""
        if batch not in self._steppers:
            self._steppers[batch] = self.net.stepper(batch, self.first, self.head)
        step = self._steppers[batch]
        step.reset()
        return step


def _prepared(ctl: Controller, ctrl: list[int], H: int) -> _Prepared:
    key = (tuple(ctrl), H, threading.get_ident())  # a stepper's buffers are its own: one per thread
    if key not in ctl.cache:
        ctl.cache[key] = _Prepared(ctl, ctrl, H)
    return ctl.cache[key]


def _admissible(dyn: Any, u: np.ndarray) -> np.ndarray:
    from strelc.backends import get_backend

    return np.asarray(dyn.admissible(get_backend("numpy"), u))


def _integrate(scenario: Scenario, initial: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Positions after the controls u (B, k, nc, 2): the prefix re-integrated (any dynamics model)."""
    from strelc.agents.dynamics import team_positions
    from strelc.backends import get_backend

    B = get_backend("numpy")
    return np.asarray(team_positions(B, scenario.dynamics, np.asarray(initial, dtype=np.float64), u,
                                     scenario.controlled, scenario.initial_rest))[:, -1]


def initial_states(scenario: Scenario, seeds: Any) -> np.ndarray:
    """One initial state per seed, as the dataset draws them (``sample_initial(1, seed=i)[0]``)."""
    return np.stack([scenario.sample_initial(1, seed=int(i))[0] for i in seeds])


def score(scenario: Scenario, positions: np.ndarray) -> dict[str, np.ndarray]:
    """Smooth and exact team robustness at t = 0 and the boolean verdict, per team (B,)."""
    from strelc.agents.rollout import trace_of

    tr = trace_of(scenario, positions)
    smooth = np.asarray(scenario.monitor("numpy")(tr).team[..., 0], dtype=np.float64)
    exact = np.asarray(scenario.monitor("numpy", beta=None)(tr).team[..., 0], dtype=np.float64)
    verdict = np.asarray(scenario.monitor("numpy", semantics="boolean", beta=None)(tr).team[..., 0], dtype=bool)
    return {"robustness": smooth, "exact_robustness": exact, "satisfied": verdict}


def rates(robustness: np.ndarray, exact: np.ndarray, satisfied: np.ndarray) -> dict[str, float]:
    """success_rate (strict: exact > 0, equal to the boolean verdict), success_rate_smooth (>= eps_min)."""
    from strelc.synth import EPS_MIN

    return {"success_rate": float(np.mean(exact > 0)), "success_rate_boolean": float(np.mean(satisfied)),
            "success_rate_smooth": float(np.mean(robustness >= EPS_MIN)),
            "mean_robustness": float(np.mean(robustness)), "mean_exact_robustness": float(np.mean(exact))}


def time_single(scenario: Scenario, ctl: Controller, initial: np.ndarray, repeat: int = 3) -> tuple[float, float]:
    """Seconds per closed-loop trajectory of one team, wall clock and CPU time of this process
    (each the best of ``repeat`` passes over ``initial``; CPU time is what a shared machine's load
    does not inflate)."""
    wall, cpu = np.inf, np.inf
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        for q0 in initial:
            closed_loop(scenario, ctl, q0[None])
        wall = min(wall, (time.perf_counter() - t0) / len(initial))
        cpu = min(cpu, (time.process_time() - c0) / len(initial))
    return float(wall), float(cpu)


def time_batched(scenario: Scenario, ctl: Controller, initial: np.ndarray, repeat: int = 3) -> tuple[float, float]:
    """Seconds (wall, CPU) for one closed-loop pass of all teams in ``initial`` at once (best of ``repeat``)."""
    wall, cpu = np.inf, np.inf
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        closed_loop(scenario, ctl, initial)
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return float(wall), float(cpu)
