"""Fine-tuning through the closed loop: back-propagate the compiled torch robustness into the LSTM.

After imitation, the controller is rolled out in torch from a batch of initial states (the
same closed loop as :mod:`strelc.learn.closed_loop`, differentiable), the trajectory scored by
the scenario's monitor, and the weights moved to raise

    mean over teams of  R(team) - cost(team),   R = min(rho~, margin) by default

(the cost is the scenario's whole ``[cost]``, its state terms on the run's states:
:func:`tuning_objective`; the cap ``margin`` stops teams that already satisfy the spec with
room from dominating).  R is the :class:`Target`: the smooth robustness rho~ (the default), the
exact one (the value strict success is judged by, whose gradient goes to the one term that
decides it) or the mean of the two, each capped.
With ``explore`` > 0 a score-function term is added (:func:`exploration_objective`): the gradient
through the positions is zero wherever the robustness is set by which routes exist rather than
by their lengths (a lost router link on the hard layout), and noisy runs give one there.
Initial states are fresh draws from the scenario's sampler at every step (the training seeds
of :mod:`strelc.seeds`), or the dataset's own; the held-out evaluation states stay unseen.  The
weights kept are those with the highest strict success on a fixed set of validation starts,
scored every few steps.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import torch

from strelc import seeds as seeds_
from strelc.learn.features import Normalizer
from strelc.learn.settings import TuneSettings
from strelc.traces import atomic_write

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario
    from strelc.agents.separation import SeparationFilter
    from strelc.learn.model import LSTMController


class Loop(NamedTuple):
    """A torch closed loop: positions (B, T, N, 2), admissible controls (B, H, nc, 2), the network's
    inputs (B, H, F), the exploration noise added to its controls (B, H, nc, 2; zeros without) and the
    controlled agents' states (B, T, nc, S)."""

    positions: torch.Tensor
    controls: torch.Tensor
    inputs: torch.Tensor
    noise: torch.Tensor
    states: torch.Tensor


def torch_closed_loop(scenario: Scenario, model: LSTMController, norm: Normalizer, q0: torch.Tensor,
                      shield: SeparationFilter | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Positions (B, T, N, 2) and admissible controls (B, H, nc, 2) of the closed loop, differentiable
    (:func:`run_loop`)."""
    loop = run_loop(scenario, model, norm, q0, shield=shield)
    return loop.positions, loop.controls


class TorchLSTMPolicy:
    """The network in torch as a :class:`strelc.agents.simulate.Policy` (differentiable): it reads
    :meth:`strelc.learn.features.Normalizer.inputs` of each observation, unfolded; with ``sigma`` > 0,
    N(0, sigma^2) noise is added to each control before the bounds apply.  It keeps the inputs it
    read and the noise it drew (for the exploration term)."""

    def __init__(self, scenario: Scenario, model: LSTMController, norm: Normalizer, sigma: float = 0.0,
                 generator: torch.Generator | None = None) -> None:
        self.scenario, self.model, self.norm, self.sigma, self.generator = scenario, model, norm, sigma, generator
        self.spec = scenario.dynamics.spec
        self.nc = scenario.n_controlled
        self.dtype = next(model.parameters()).dtype  # float32 as trained (float64: the tests' exact reference)

    def reset(self, batch: int, initial: Any) -> None:
        self.state: Any = None
        self.inputs: list[torch.Tensor] = []
        self.noise: list[torch.Tensor] = []
        self.scale = torch.as_tensor(self.norm.u_scale, dtype=initial.positions.dtype)

    def act(self, observation: Any, k: int) -> torch.Tensor:
        from strelc.backends import get_backend

        q = observation.positions
        z = self.norm.inputs(q, k, self.spec.observe(get_backend("torch"), observation.state))
        y, self.state = self.model(z[:, None].to(self.dtype), self.state)
        wanted = y[:, 0].double().reshape(len(q), self.nc, 2) * self.scale
        self.inputs.append(z)
        if self.sigma > 0:  # only then: the plain loop (fine-tuning's and validation's) adds nothing
            self.noise.append(torch.randn(len(q), self.nc, 2, generator=self.generator, dtype=q.dtype) * self.sigma)
            wanted = wanted + self.noise[-1]
        return wanted


def run_loop(scenario: Scenario, model: LSTMController, norm: Normalizer, q0: torch.Tensor, sigma: float = 0.0,
             generator: torch.Generator | None = None, shield: SeparationFilter | None = None) -> Loop:
    """:func:`strelc.agents.simulate.simulate` of :class:`TorchLSTMPolicy` from ``q0`` (B, N, 2) on torch,
    any dynamics model; with ``sigma`` > 0 the exploration noise of :func:`exploration_objective`.
    ``shield``: the network's (noisy) controls pass the separation filter, and the gradient through its
    projection (the loop's controls are the filtered ones; ``inputs`` and ``noise`` the network's)."""
    from strelc.agents.separation import Filtered
    from strelc.agents.simulate import simulate

    policy = TorchLSTMPolicy(scenario, model, norm, sigma, generator)
    acting = policy if shield is None else Filtered(scenario, policy, shield)
    run = simulate(scenario, acting, q0, backend="torch")
    noise = torch.stack(policy.noise, dim=1) if policy.noise else torch.zeros_like(run.controls)
    return Loop(run.positions, run.controls, torch.stack(policy.inputs, dim=1), noise, run.states)


def score_function_objective(rewards: torch.Tensor, noise: torch.Tensor, mean: torch.Tensor,
                             sigma: float) -> torch.Tensor:
    """A surrogate whose gradient is the score-function (REINFORCE) estimate of the gradient of the
    expected reward, for controls drawn as N(mean, sigma^2) around the network's (Williams, 1992).

    ``rewards`` (S, K): K noisy runs from each of S starts; ``noise`` (S, K, ...) the draws and
    ``mean`` (S, K, ...) the network's controls (with gradient) on those runs.  Each run's baseline
    is the mean reward of the other K - 1 runs from its start, so a start whose runs all score
    the same adds nothing.  The gradient of log N(mean_old + noise; mean, sigma^2) at mean =
    mean_old is noise / sigma^2, hence the product below."""
    S, K = rewards.shape
    if K < 2:
        raise ValueError("the leave-one-out baseline needs at least two runs per start")
    advantage = (rewards - (rewards.sum(1, keepdim=True) - rewards) / (K - 1)).detach()
    inner = (noise.detach() * mean).reshape(S, K, -1).sum(-1) / sigma ** 2
    return (advantage * inner).mean()


class Target:
    """R, the capped robustness the fine-tuning raises (``[finetune] target``), of positions (B, T, N, 2):

    * ``smooth``: min(rho~, margin), rho~ the scenario's smooth monitor (its beta);
    * ``exact``: min(rho, exact_margin), rho the exact monitor (beta unset), whose sign is the
      verdict; torch's gradient of its min and max is the subgradient, through the deciding term;
    * ``mix``: the mean of the two.

    ``exact_margin`` unset is ``margin``.  Calling it gives R (B,) and each robustness it computed
    (``{"smooth": rho~, "exact": rho}``, (B,) each)."""

    def __init__(self, scenario: Scenario, kind: str = "smooth", margin: float = 0.05,
                 exact_margin: float | None = None) -> None:
        if kind not in ("smooth", "exact", "mix"):
            raise ValueError(f"the fine-tuning target must be smooth, exact or mix, got {kind!r}")
        self.scenario, self.kind, self.margin = scenario, kind, margin
        self.exact_margin = margin if exact_margin is None else exact_margin
        self.monitors = {name: scenario.monitor("torch", **({"beta": None} if name == "exact" else {}))
                         for name in (("smooth", "exact") if kind == "mix" else (kind,))}

    @classmethod
    def of(cls, scenario: Scenario, cfg: TuneSettings) -> Target:
        """The target of a fine-tuning's settings."""
        return cls(scenario, cfg.target, cfg.margin, cfg.exact_margin)

    def __call__(self, positions: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        from strelc.agents.rollout import trace_of

        tr = trace_of(self.scenario, positions, "torch")
        rob = {name: m(tr).team[..., 0] for name, m in self.monitors.items()}
        capped = [torch.clamp(r, max=self.margin if name == "smooth" else self.exact_margin) for name, r in rob.items()]
        return sum(capped[1:], capped[0]) / len(capped), rob


def exploration_objective(scenario: Scenario, model: LSTMController, norm: Normalizer, target: Target,
                          q0: torch.Tensor, cfg: TuneSettings, generator: torch.Generator,
                          shield: SeparationFilter | None = None) -> torch.Tensor:
    """The exploration term of the fine-tuning objective: ``cfg.explore_runs`` noisy closed loops from
    each start of ``q0`` (std ``cfg.explore``), each rewarded with its ``target`` R, and
    :func:`score_function_objective` of them.  Where the robustness is flat in the positions (a
    route that is missing, not short) the pathwise gradient is zero; this one is not.  ``shield``: each
    noisy control passes the separation filter (part of the environment: the score is of the noise
    drawn around the network's output)."""
    runs = cfg.explore_runs
    with torch.no_grad():
        loop = run_loop(scenario, model, norm, q0.repeat_interleave(runs, 0), cfg.explore, generator, shield)
        rewards = target(loop.positions)[0].reshape(len(q0), runs)
    y, _ = model(loop.inputs.to(next(model.parameters()).dtype))  # the same inputs, now with gradient
    scale = torch.as_tensor(norm.u_scale, dtype=torch.float64)
    mean = y.double().reshape(loop.noise.shape) * scale
    shape = (len(q0), runs, *loop.noise.shape[1:])
    return score_function_objective(rewards, loop.noise.reshape(shape), mean.reshape(shape), cfg.explore)


def finetune(scenario: Scenario, model: LSTMController, norm: Normalizer, seeds: np.ndarray | None = None,
             settings: TuneSettings | None = None, callback: Callable[[int, dict[str, float]], None] | None = None,
             checkpoint: str | os.PathLike[str] | None = None, meta: dict[str, Any] | None = None,
             seed: int = 0, shield: SeparationFilter | None = None) -> dict[str, Any]:
    """Fine-tune ``model`` in place (see the module doc); the history of the objective and of the
    validation success.  ``seeds``: the dataset's starts (used when ``settings.starts == "dataset"``);
    ``seed`` draws each step's starts and noise.
    Every ``settings.every`` steps the closed loop is scored on ``settings.validate`` fixed starts
    (the validation seeds 900000..) and the weights with the highest strict success are the ones returned;
    the state is saved to ``checkpoint`` then, so an interrupted run resumes where it was.  ``shield``:
    every closed loop here (the objective's, the exploration's, the validation's) runs behind that
    separation filter."""
    from strelc.learn.closed_loop import initial_states
    from strelc.learn.trainer import TrainError

    cfg = settings or TuneSettings()
    if cfg.starts == "dataset" and seeds is None:  # (the settings themselves are valid: strelc.learn.settings)
        raise TrainError("fine-tuning from the dataset's starts needs the dataset's seeds")
    target = Target.of(scenario, cfg)
    pool = None if cfg.starts == "fresh" else torch.as_tensor(initial_states(scenario, seeds), dtype=torch.float64)
    val = initial_states(scenario, seeds_.validation_starts(cfg.validate)) if cfg.validate else None
    meta = {**(meta or {}), **({"filter": shield.to_dict()} if shield is not None else {})}
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.LambdaLR(opt,
        lambda i: 0.5 * (1 + math.cos(math.pi * min(i, cfg.steps) / cfg.steps)))
    history: dict[str, Any] = {"objective": [], **{f"{k}_success": [] for k in target.monitors}, "val_step": [],
                               "val_success": [], "best_step": None, "settings": asdict(cfg) | {"seed": seed},
                               "filter": None if shield is None else shield.to_dict()}
    best: dict[str, torch.Tensor] | None = None
    ckpt = Path(checkpoint) if checkpoint else None
    begin = 0
    if ckpt is not None and ckpt.exists():
        begin, history, best = _resume(ckpt, model, opt, sched,
                                       {"settings": asdict(cfg) | {"seed": seed}, **(meta or {})})

    def validate(step: int) -> None:
        nonlocal best
        if val is None or (history["val_step"] and history["val_step"][-1] == step):
            return
        rate = validation_success(scenario, model, norm, val, shield)
        history["val_step"].append(step)
        history["val_success"].append(rate)
        if best is None or rate > max(history["val_success"][:-1], default=-1.0):
            best = {k: v.detach().clone() for k, v in model.state_dict().items()}
            history["best_step"] = step

    if begin == 0:
        validate(0)  # the imitation weights are a candidate too
    model.train()

    def draw(rng: np.random.Generator, m: int) -> torch.Tensor:
        if pool is None:
            fresh = rng.integers(seeds_.TRAINING.first, seeds_.TRAINING.stop, m)
            return torch.as_tensor(initial_states(scenario, fresh), dtype=torch.float64)
        return pool[torch.as_tensor(rng.choice(len(pool), size=min(m, len(pool)), replace=False))]

    for step in range(begin, cfg.steps):
        rng = np.random.default_rng([seed, step])
        objective, rob = tuning_objective(scenario, model, norm, target, draw(rng, cfg.batch), shield)
        total = objective
        if cfg.explore > 0:
            noise = torch.Generator().manual_seed(int(rng.integers(2 ** 62)))
            total = total + cfg.explore_weight * exploration_objective(
                scenario, model, norm, target, draw(rng, cfg.explore_starts), cfg, noise, shield)
        opt.zero_grad()
        (-total).backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        sched.step()
        logs = {"objective": float(objective.detach()), **batch_success(rob)}
        for k, v in logs.items():
            history[k].append(v)
        done = step + 1
        if done % cfg.every == 0 or done == cfg.steps:
            model.eval()
            validate(done)
            model.train()
            if history["val_success"]:
                logs["val_success"] = history["val_success"][-1]
            if ckpt is not None:
                state = {"step": done, "model": model.state_dict(), "optimizer": opt.state_dict(),
                         "schedule": sched.state_dict(), "history": history, "best": best,
                         "meta": {"settings": asdict(cfg) | {"seed": seed}, **(meta or {})}}
                atomic_write(ckpt, functools.partial(torch.save, state))
        if callback is not None:
            callback(done, logs)
    if best is not None:
        model.load_state_dict(best)
    model.eval()
    return history


def tuning_objective(scenario: Scenario, model: LSTMController, norm: Normalizer, target: Target,
                     q0: torch.Tensor, shield: SeparationFilter | None = None
                     ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The fine-tuning objective (differentiable) of the closed loop from ``q0`` (B, N, 2): the mean of the
    ``target``'s R minus the scenario's ``[cost]`` of each run (its controls and, for the state terms,
    its states), and the robustness values (B,) the target computed; ``shield``: behind that filter."""
    loop = run_loop(scenario, model, norm, q0, shield=shield)
    reward, rob = target(loop.positions)
    cost = scenario.cost(loop.controls, backend="torch", states=loop.states)
    return (reward - cost).mean(), rob


def batch_success(rob: dict[str, torch.Tensor]) -> dict[str, float]:
    """The shares of a batch that succeed by each robustness computed: smooth >= eps_min (the
    paper's), exact > 0 (strict)."""
    from strelc.synth import EPS_MIN

    out = {}
    if "smooth" in rob:
        out["smooth_success"] = float((rob["smooth"] >= EPS_MIN).double().mean())
    if "exact" in rob:
        out["exact_success"] = float((rob["exact"] > 0).double().mean())
    return out


def validation_success(scenario: Scenario, model: LSTMController, norm: Normalizer, starts: np.ndarray,
                       shield: SeparationFilter | None = None) -> float:
    """Strict success (the boolean verdict) of the closed loop from ``starts`` (M, N, 2), behind the
    separation filter ``shield`` if given."""
    from strelc.learn.closed_loop import score

    with torch.no_grad():
        positions, _ = torch_closed_loop(scenario, model, norm, torch.as_tensor(starts, dtype=torch.float64),
                                         shield)
    return float(np.mean(score(scenario, positions.numpy())["satisfied"]))


def _resume(path: Path, model: LSTMController, opt: Any, sched: Any,
            meta: dict[str, Any]) -> tuple[int, dict[str, Any], dict[str, torch.Tensor] | None]:
    from strelc.learn.trainer import TrainError

    try:
        state = torch.load(path, weights_only=True)
    except Exception as e:
        raise TrainError(f"{path}: cannot read the fine-tuning checkpoint ({type(e).__name__}); delete it") from e
    if state.get("meta") != meta:
        raise TrainError(f"{path}: the fine-tuning checkpoint is of a run with other settings; delete it (or pass "
                         "--restart) to start again")
    model.load_state_dict(state["model"])
    opt.load_state_dict(state["optimizer"])
    sched.load_state_dict(state["schedule"])
    return int(state["step"]), state["history"], state["best"]
