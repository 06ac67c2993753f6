"""Closed loop of the learned controller: :class:`LSTMPolicy` in :func:`strelc.agents.simulate.simulate`.

``closed_loop(scenario, ctl, initial)`` runs B teams at once (B = 1 for one team): at each
step k the network reads z[k] (:meth:`strelc.learn.features.Normalizer.inputs`: the team's
positions at k, normalised, k / H, distances, the state's features) with its LSTM state
holding z[0..k-1], outputs u[k], the bounds clip it and the dynamics step the state.  The
connection graph at step k is a function of the positions at k only, so it is computed for
all steps after the loop; the monitors then score the whole trajectory.  The network, with
the input scaling and the fixed agents folded into it (:class:`Folded`), and its stepper are
made once per controller and kept on it, so a trajectory costs its steps only; on the single
integrator a registered fast form of the loop (:func:`_fast_loop`) runs it in preallocated
buffers, the same values bit for bit.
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
    from strelc.agents.separation import Projection, SeparationFilter
    from strelc.learn.controller import Controller


def check_fits(scenario: Scenario, ctl: Controller, model_name: str = "the model") -> None:
    """A one-line error when ``ctl`` was trained for a scenario of another shape."""
    want, got = ctl.scenario, scenario.fingerprint()
    keys = ("n_agents", "controlled", "horizon", "dynamics")
    diffs = [f"{k} {want.get(k)} there, {got[k]} here" for k in keys if want.get(k) != got[k]]
    if diffs:
        raise StrelError(f"{model_name} was trained for scenario '{want.get('name')}', not for "
                         f"{scenario._where()} ({'; '.join(diffs)})")


def closed_loop(scenario: Scenario, ctl: Controller, initial: np.ndarray, disturbance: np.ndarray | None = None,
                shield: SeparationFilter | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Positions (B, H+1, N, 2) and admissible controls (B, H, nc, 2) from ``initial`` (B, N, 2):
    :func:`strelc.agents.simulate.simulate` of the controller's :class:`LSTMPolicy`.

    ``disturbance`` (B, H, nc, 2) is added to the controlled agents' positions after each step,
    (B, H, nc, S) to their state (``strelc.synth.mpc.disturbance`` draws the one a start meets).
    ``shield``: the separation filter after the network (:mod:`strelc.agents.separation`); unset, the
    controller's own (``ctl.shield``, the filter it was trained behind), if any.
    BLAS runs on one thread: the products are small, and threads only add contention."""
    run = simulate_controller(scenario, ctl, initial, disturbance, shield=shield)
    return run.positions, run.controls


def controller_policy(scenario: Scenario, ctl: Controller, shield: SeparationFilter | None = None) -> Any:
    """The controller's :class:`LSTMPolicy` (:class:`strelc.learn.selection.Selection` where it has
    alternatives), behind the separation filter ``shield``, or where none is given the one the
    controller was trained behind (:meth:`Controller.bare` has none)."""
    shield = shield if shield is not None else ctl.shield
    if ctl.alternatives:
        from strelc.learn.selection import Selection, members

        policy: Any = Selection([LSTMPolicy(scenario, m) for m in members(ctl)],
                                lambda q0: predicted_robustness(scenario, ctl, q0, shield))
    else:
        policy = LSTMPolicy(scenario, ctl)
    if shield is None:
        return policy
    from strelc.agents.separation import Filtered

    return Filtered(scenario, policy, shield)


def predicted_robustness(scenario: Scenario, ctl: Controller, initial: np.ndarray,
                         shield: SeparationFilter | None) -> np.ndarray:
    """Exact robustness (K, B) of the simulated closed loop from ``initial`` (B, N, 2) of each network
    of a selection (:func:`strelc.learn.selection.members`), behind ``shield``."""
    from strelc.agents.rollout import trace_of
    from strelc.learn.selection import members

    runs = (simulate_controller(scenario, m, initial, shield=shield) for m in members(ctl))
    return np.stack([exact_robustness(scenario, trace_of(scenario, np.asarray(r.positions))) for r in runs])


def simulate_controller(scenario: Scenario, ctl: Controller, initial: np.ndarray,
                        disturbance: np.ndarray | None = None, fast: bool = True,
                        shield: SeparationFilter | None = None, policy: Any = None) -> Any:
    """The :class:`strelc.agents.simulate.Run` of the controller from ``initial`` (one BLAS thread);
    ``policy``: one made by :func:`controller_policy` (to read its filter's counts after)."""
    from strelc.agents.simulate import simulate

    with blas_threads(1):
        return simulate(scenario, policy or controller_policy(scenario, ctl, shield), initial, disturbance,
                        fast=fast)


class LSTMPolicy:
    """A trained controller as a :class:`strelc.agents.simulate.Policy` on NumPy.

    ``folded=True`` (the default) runs the network with the encoder folded into its first layer
    (:class:`Folded`) in float32; ``folded=False`` encodes each observation with
    :meth:`strelc.learn.features.Normalizer.inputs` and runs the plain network in float64 (the
    reference the folded form is tested against).  One team or many: ``reset(batch, ...)``."""

    def __init__(self, scenario: Scenario, ctl: Controller, folded: bool = True) -> None:
        self.scenario, self.ctl, self.is_folded = scenario, ctl, folded
        ctrl = list(scenario.controlled)
        self.ctrl, self.nc = ctrl, len(ctrl)
        self.model = scenario.dynamics.spec
        if ctl.normalizer.n_features != self.model.n_features * self.nc:
            from strelc.diagnostics import StrelError

            raise StrelError(f"the controller reads {ctl.normalizer.n_features} state features, the scenario's "
                             f"{scenario.dynamics.model} dynamics give {self.model.n_features * self.nc}")
        self.folded = _prepared(ctl, ctrl, scenario.horizon) if folded else None

    def reset(self, batch: int, initial: Any) -> None:
        q0 = np.asarray(initial.positions, dtype=np.float64)
        if self.folded is None:
            self.step = self.ctl.net.stepper(batch, dtype=np.float64)
            self.step.reset()
            return
        f = self.folded
        self.biases = f.biases(q0)
        self.step = f.stepper(batch)
        self.pairs = None if f.pair_matrix is None else (f.pair_matrix, f.pair_offsets(q0))
        self.x = np.empty((batch, f.n_inputs))

    def act(self, observation: Any, k: int) -> np.ndarray:
        state = np.asarray(observation.state, dtype=np.float64)
        batch = len(state)
        features = self.model.observe(_np(), state)
        if self.folded is None:
            z = self.ctl.normalizer.inputs(np.asarray(observation.positions), k, features)
            return self.ctl.normalizer.controls(self.step(z), self.nc).astype(np.float64).reshape(batch, self.nc, 2)
        x, n2 = self.x, 2 * self.nc
        x[:, :n2] = state[..., :2].reshape(batch, n2)
        nd = self.folded.n_distances
        if self.pairs is not None:
            diff = np.matmul(self.pairs[0], state[..., :2])
            diff += self.pairs[1]
            np.hypot(diff[..., 0], diff[..., 1], out=x[:, n2: n2 + nd])
        if features is not None:
            x[:, n2 + nd:] = np.asarray(features).reshape(batch, -1)
        return self.step(x, self.biases[:, k]).reshape(batch, self.nc, 2).astype(np.float64)


def _fast_applies(scenario: Scenario, policy: Any) -> bool:
    dyn = scenario.dynamics
    return bool(policy.is_folded and dyn.model == "single_integrator" and dyn.spec.admissible is None
                and (dyn.bounds is None or dyn.bounds.mode == "clip"))


def _filtered_applies(scenario: Scenario, policy: Any) -> bool:
    return isinstance(policy.policy, LSTMPolicy) and _fast_applies(scenario, policy.policy)


def _filtered_loop(scenario: Scenario, policy: Any, q: np.ndarray,
                   disturbance: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_fast_loop` of a :class:`strelc.agents.separation.Filtered` LSTM policy."""
    return _fast_loop(scenario, policy.policy, q, disturbance, policy.projection)


def _fast_loop(scenario: Scenario, policy: LSTMPolicy, q: np.ndarray, disturbance: np.ndarray | None,
               projection: Projection | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`strelc.agents.simulate.simulate` of a folded :class:`LSTMPolicy` on the single integrator
    with clipped (or no) bounds, in preallocated buffers: the same values, bit for bit (tests);
    ``projection``: the separation filter after the clip."""
    B, H, ctrl = len(q), scenario.horizon, policy.ctrl
    nc, dyn = len(ctrl), scenario.dynamics
    lo, hi = (np.asarray(-np.inf), np.asarray(np.inf)) if dyn.bounds is None else \
        (np.asarray(dyn.bounds.lo), np.asarray(dyn.bounds.hi))
    prep = policy.folded
    assert prep is not None
    biases = prep.biases(q)
    step = prep.stepper(B)
    qc = q[:, ctrl]
    moving = np.empty((B, H + 1, nc, 2))
    controls = np.empty((B, H, nc, 2))
    moving[:, 0] = qc
    pairs = None if prep.pair_matrix is None else (prep.pair_matrix, prep.pair_offsets(q))
    x = np.empty((B, prep.n_inputs))  # what the folded first layer reads
    team, numpy = q.copy(), _np()  # the whole team now, for the filter
    for k in range(H):
        x[:, : 2 * nc] = qc.reshape(B, 2 * nc)
        if pairs is not None:  # pair_distances of the team now, as one small product on the moving agents
            diff = np.matmul(pairs[0], qc)
            diff += pairs[1]
            np.hypot(diff[..., 0], diff[..., 1], out=x[:, 2 * nc:])
        y = step(x, biases[:, k]).reshape(B, nc, 2)
        # the clip in as few calls as the step allows (two ufuncs: np.clip's wrapper costs more)
        np.minimum(np.maximum(y, lo, out=controls[:, k]), hi, out=controls[:, k])
        if projection is not None:
            team[:, ctrl] = qc
            controls[:, k] = projection(numpy, team, controls[:, k])
        np.add(qc, controls[:, k] if dyn.dt == 1 else dyn.dt * controls[:, k], out=moving[:, k + 1])
        if disturbance is not None:
            moving[:, k + 1] += disturbance[:, k]
        qc = moving[:, k + 1]
    positions = np.repeat(q[:, None], H + 1, axis=1)
    positions[:, :, ctrl] = moving
    return positions, moving, controls


class Folded:
    """A controller's network with its input and output scaling folded into the weights (the same
    function as :meth:`strelc.learn.features.Normalizer.inputs` then the network), for one set of
    moving agents and horizon; made once per controller (and thread).

    The first layer reads z = ((q - mean) / std, k / H, ...); the agents that do not move and the
    clock enter it only through its bias, so per team and step it becomes a bias
    (:meth:`biases`), and the layer reads the controlled agents' raw positions only.  The head
    absorbs the control scale.  The distance and state features' scaling is folded the same
    way; the layer then reads [controlled positions, raw distances, raw state features], and the
    pair differences q[src] - q[dst] of :func:`strelc.learn.features.pair_distances` are
    ``pair_matrix @ q_c`` plus the fixed agents' part (:meth:`pair_offsets`).
    """

    def __init__(self, ctl: Controller, ctrl: list[int], H: int) -> None:
        net, norm = ctl.net, ctl.normalizer
        w0, b0 = net.layers[0]
        n2 = norm.mean.size
        inv = 1.0 / norm.std.reshape(-1)
        wq = w0[:n2] * inv[:, None]
        const = b0 - (norm.mean.reshape(-1) * inv) @ w0[:n2]
        nd, ne = norm.n_distances, norm.n_features
        rows_d = slice(n2 + 1, n2 + 1 + nd)  # the distance features (none for a model without them)
        wd = w0[rows_d]
        if nd:
            assert norm.d_mean is not None and norm.d_std is not None
            wd = wd / norm.d_std[:, None]
            const = const - (norm.d_mean / norm.d_std) @ w0[rows_d]
        rows_e = slice(n2 + 1 + nd, n2 + 1 + nd + ne)  # the state features (none for the single integrator)
        we = w0[rows_e]
        if ne:
            assert norm.e_mean is not None and norm.e_std is not None
            we = we / norm.e_std[:, None]
            const = const - (norm.e_mean / norm.e_std) @ w0[rows_e]
        cols = np.array([2 * i + c for i in ctrl for c in (0, 1)])
        self.fixed = np.setdiff1d(np.arange(n2), cols)
        self.w_fixed, self.const, self.n2 = wq[self.fixed], const, n2
        self.clock = (np.arange(H) / norm.horizon)[:, None] * w0[n2]  # (H, 4h)
        scale = np.tile(norm.u_scale, len(ctrl))
        self.first = (np.concatenate([wq[cols], wd, we, w0[n2 + 1 + nd + ne:]]), const) if ne else \
            (np.concatenate([wq[cols], wd, w0[n2 + 1 + nd:]]), const)
        self.head = (net.head_w * scale, net.head_b * scale)
        self.net = net
        self.n_distances = nd
        self.n_inputs = 2 * len(ctrl) + nd + ne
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


def _prepared(ctl: Controller, ctrl: list[int], H: int) -> Folded:
    key = (tuple(ctrl), H, threading.get_ident())  # a stepper's buffers are its own: one per thread
    if key not in ctl.cache:
        ctl.cache[key] = Folded(ctl, ctrl, H)
    return ctl.cache[key]  # type: ignore[no-any-return]


def _np() -> Any:
    from strelc.backends import get_backend

    return get_backend("numpy")


def _register() -> None:
    from strelc.agents.separation import Filtered
    from strelc.agents.simulate import register_fast_form

    register_fast_form(LSTMPolicy, _fast_applies, _fast_loop)  # type: ignore[arg-type]
    register_fast_form(Filtered, _filtered_applies, _filtered_loop)


_register()


def initial_states(scenario: Scenario, seeds: Any) -> np.ndarray:
    """One initial state per seed, as the dataset draws them (``sample_initial(1, seed=i)[0]``)."""
    return np.stack([scenario.sample_initial(1, seed=int(i))[0] for i in seeds])


def score(scenario: Scenario, positions: np.ndarray) -> dict[str, np.ndarray]:
    """Smooth and exact team robustness at t = 0 and the boolean verdict, per team (B,)."""
    from strelc.agents.rollout import trace_of

    tr = trace_of(scenario, positions)
    smooth = np.asarray(scenario.monitor("numpy")(tr).team[..., 0], dtype=np.float64)
    exact = exact_robustness(scenario, tr)
    verdict = np.asarray(scenario.monitor("numpy", semantics="boolean", beta=None)(tr).team[..., 0], dtype=bool)
    return {"robustness": smooth, "exact_robustness": exact, "satisfied": verdict}


def exact_robustness(scenario: Scenario, trace: Any) -> np.ndarray:
    """The exact (beta = None) team robustness at t = 0 of a trace, per team (B,)."""
    return np.asarray(scenario.monitor("numpy", beta=None)(trace).team[..., 0], dtype=np.float64)


def rates(robustness: np.ndarray, exact: np.ndarray, satisfied: np.ndarray, failed: int = 0) -> dict[str, float]:
    """The one definition of success, for dataset summaries, evaluation and comparisons: over every run
    attempted, the ``failed`` ones (no finite result) counting as failures,

    * ``success_rate`` (strict): exact robustness > 0, which is the boolean verdict
      (``success_rate_boolean`` says so);
    * ``success_rate_smooth``: smooth robustness >= eps_min (the paper's, what a dataset keeps).

    The mean robustness values are of the runs that gave one."""
    from strelc.synth import EPS_MIN

    rob, ex, sat = (np.asarray(a) for a in (robustness, exact, satisfied))
    n = len(rob) + int(failed)
    if n == 0:
        return {}
    return {"success_rate": float(np.sum(ex > 0)) / n, "success_rate_boolean": float(np.sum(sat)) / n,
            "success_rate_smooth": float(np.sum(rob >= EPS_MIN)) / n,
            "mean_robustness": float(np.mean(rob)) if len(rob) else float("nan"),
            "mean_exact_robustness": float(np.mean(ex)) if len(ex) else float("nan")}


def time_single(scenario: Scenario, ctl: Controller, initial: np.ndarray, repeat: int = 3,
                shield: SeparationFilter | None = None) -> tuple[float, float]:
    """Seconds per closed-loop trajectory of one team, wall clock and CPU time of this process
    (each the best of ``repeat`` passes over ``initial``; CPU time is what a shared machine's load
    does not inflate)."""
    wall, cpu = np.inf, np.inf
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        for q0 in initial:
            closed_loop(scenario, ctl, q0[None], shield=shield)
        wall = min(wall, (time.perf_counter() - t0) / len(initial))
        cpu = min(cpu, (time.process_time() - c0) / len(initial))
    return float(wall), float(cpu)


def time_batched(scenario: Scenario, ctl: Controller, initial: np.ndarray, repeat: int = 3,
                 shield: SeparationFilter | None = None) -> tuple[float, float]:
    """Seconds (wall, CPU) for one closed-loop pass of all teams in ``initial`` at once (best of ``repeat``)."""
    wall, cpu = np.inf, np.inf
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        closed_loop(scenario, ctl, initial, shield=shield)
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return float(wall), float(cpu)
