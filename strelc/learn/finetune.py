"""Fine-tuning through the closed loop: back-propagate the compiled torch robustness into the LSTM.

After imitation, the controller is rolled out in torch from a batch of initial states (the
same closed loop as :mod:`strelc.learn.closed_loop`, differentiable), the trajectory scored by
the scenario's smooth monitor, and the weights moved to raise

    mean over teams of  min(rho~(team), margin) - gamma * sum ||u||^2

(the cap ``margin`` stops teams that already satisfy the spec with room from dominating).
Initial states are fresh draws from the scenario's sampler at every step (seeds below
TRAIN_SEEDS), or the dataset's own; the held-out evaluation states (seeds 1000000..) stay
unseen.  The weights kept are those with the highest strict success on a fixed validation
set of starts (seeds VAL_FIRST_SEED..), scored every few steps.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from strelc.learn.features import Normalizer, pair_distances
from strelc.traces import atomic_write

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario
    from strelc.learn.model import LSTMController


def torch_closed_loop(scenario: Scenario, model: LSTMController, norm: Normalizer,
                      q0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Positions (B, T, N, 2) and admissible controls (B, H, nc, 2) of the closed loop, differentiable
    (single-integrator steps q += dt u; the network reads the normalised z[k] of
    :mod:`strelc.learn.features`, unfolded)."""
    from strelc.backends import get_backend

    B = get_backend("torch")
    ctrl = list(scenario.controlled)
    n, nc = scenario.n_agents, len(ctrl)
    place = torch.zeros(n, nc, dtype=q0.dtype)
    place[ctrl, range(nc)] = 1.0
    mean = torch.as_tensor(norm.mean, dtype=q0.dtype)
    std = torch.as_tensor(norm.std, dtype=q0.dtype)
    scale = torch.as_tensor(norm.u_scale, dtype=q0.dtype)
    q, state, qs, us = q0, None, [q0], []
    reads_distances = norm.controlled is not None and norm.d_mean is not None and norm.d_std is not None
    if reads_distances:  # the distance features' pairs and scaling, made once
        pairs = norm.pairs
        d_mean, d_std = (torch.as_tensor(a, dtype=q0.dtype) for a in (norm.d_mean, norm.d_std))
    for k in range(scenario.horizon):
        parts = [((q - mean) / std).reshape(len(q), -1), torch.full((len(q), 1), k / norm.horizon, dtype=q0.dtype)]
        if reads_distances:
            parts.append((pair_distances(q, pairs) - d_mean) / d_std)
        z = torch.cat(parts, dim=1)
        y, state = model(z[:, None].float(), state)
        u = scenario.dynamics.admissible(B, y[:, 0].double().reshape(len(q), nc, 2) * scale)
        q = q + scenario.dynamics.dt * torch.einsum("nc,bcd->bnd", place, u)
        qs.append(q)
        us.append(u)
    return torch.stack(qs, dim=1), torch.stack(us, dim=1)


TRAIN_SEEDS = 900_000  # fresh fine-tuning starts are drawn from seeds [0, TRAIN_SEEDS)
VAL_FIRST_SEED = 900_000  # validation starts: seeds 900000.. (the evaluation's are 1000000..)


@dataclass(frozen=True)
class TuneSettings:
    """Fine-tuning's parameters (docs/learning.md, "Fine-tuning")."""

    steps: int = 200
    batch: int = 64
    lr: float = 1e-3  # Adam, cosine-annealed to 0 over ``steps``
    margin: float = 0.05  # the cap on each team's robustness in the objective
    starts: str = "fresh"  # "fresh": new sampler draws every step; "dataset": the dataset's own starts
    validate: int = 256  # starts scored (strict, exact > 0) every ``every`` steps; the best weights are kept
    every: int = 25  # validation and checkpoint period, in steps
    seed: int = 0


def finetune(scenario: Scenario, model: LSTMController, norm: Normalizer, seeds: np.ndarray | None = None,
             settings: TuneSettings = TuneSettings(), callback: Callable[[int, dict[str, float]], None] | None = None,
             checkpoint: str | os.PathLike[str] | None = None, meta: dict[str, Any] | None = None) -> dict[str, Any]:
    """Fine-tune ``model`` in place (see the module doc); the history of the objective and of the
    validation success.  ``seeds``: the dataset's starts (used when ``settings.starts == "dataset"``).
    Every ``settings.every`` steps the closed loop is scored on ``settings.validate`` fixed starts
    (seeds VAL_FIRST_SEED..) and the weights with the highest strict success are the ones returned;
    the state is saved to ``checkpoint`` then, so an interrupted run resumes where it was."""
    from strelc.agents.rollout import trace_of
    from strelc.learn.closed_loop import initial_states
    from strelc.learn.trainer import TrainError
    from strelc.synth import EPS_MIN

    cfg = settings
    if scenario.dynamics.model != "single_integrator":
        raise TrainError(f"fine-tuning steps the single integrator only, not {scenario.dynamics.model} dynamics")
    if cfg.starts not in ("fresh", "dataset") or (cfg.starts == "dataset" and seeds is None):
        raise TrainError(f"fine-tuning starts must be 'fresh' or 'dataset' (with the dataset's seeds), "
                         f"not {cfg.starts!r}")
    monitor = scenario.monitor("torch")
    pool = None if cfg.starts == "fresh" else torch.as_tensor(initial_states(scenario, seeds), dtype=torch.float64)
    val = initial_states(scenario, np.arange(VAL_FIRST_SEED, VAL_FIRST_SEED + cfg.validate)) if cfg.validate else None
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.LambdaLR(opt,
        lambda i: 0.5 * (1 + math.cos(math.pi * min(i, cfg.steps) / cfg.steps)))
    history: dict[str, Any] = {"objective": [], "smooth_success": [], "val_step": [], "val_success": [],
                               "best_step": None, "settings": asdict(cfg)}
    best: dict[str, torch.Tensor] | None = None
    ckpt = Path(checkpoint) if checkpoint else None
    begin = 0
    if ckpt is not None and ckpt.exists():
        begin, history, best = _resume(ckpt, model, opt, sched, {"settings": asdict(cfg), **(meta or {})})

    def validate(step: int) -> None:
        nonlocal best
        if val is None or (history["val_step"] and history["val_step"][-1] == step):
            return
        rate = validation_success(scenario, model, norm, val)
        history["val_step"].append(step)
        history["val_success"].append(rate)
        if best is None or rate > max(history["val_success"][:-1], default=-1.0):
            best = {k: v.detach().clone() for k, v in model.state_dict().items()}
            history["best_step"] = step

    if begin == 0:
        validate(0)  # the imitation weights are a candidate too
    model.train()
    for step in range(begin, cfg.steps):
        rng = np.random.default_rng([cfg.seed, step])
        if pool is None:
            q0 = torch.as_tensor(initial_states(scenario, rng.integers(0, TRAIN_SEEDS, cfg.batch)), dtype=torch.float64)
        else:
            q0 = pool[torch.as_tensor(rng.choice(len(pool), size=min(cfg.batch, len(pool)), replace=False))]
        positions, u = torch_closed_loop(scenario, model, norm, q0)
        rob = monitor(trace_of(scenario, positions, "torch")).team[..., 0]
        cost = scenario.cost(u, backend="torch")
        objective = (torch.clamp(rob, max=cfg.margin) - cost).mean()
        opt.zero_grad()
        (-objective).backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        sched.step()
        logs = {"objective": float(objective.detach()), "smooth_success": float((rob >= EPS_MIN).double().mean())}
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
                         "meta": {"settings": asdict(cfg), **(meta or {})}}
                atomic_write(ckpt, functools.partial(torch.save, state))
        if callback is not None:
            callback(done, logs)
    if best is not None:
        model.load_state_dict(best)
    model.eval()
    return history


def validation_success(scenario: Scenario, model: LSTMController, norm: Normalizer, starts: np.ndarray) -> float:
    """Strict success (the boolean verdict) of the closed loop from ``starts`` (M, N, 2)."""
    from strelc.learn.closed_loop import score

    with torch.no_grad():
        positions, _ = torch_closed_loop(scenario, model, norm, torch.as_tensor(starts, dtype=torch.float64))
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
