"""Fine-tuning through the closed loop: back-propagate the compiled torch robustness into the LSTM.

After imitation, the controller is rolled out in torch from a batch of initial states (the
same closed loop as :mod:`strelc.learn.closed_loop`, differentiable), the trajectory scored by
the scenario's smooth monitor, and the weights moved to raise

    mean over teams of  min(rho~(team), margin) - gamma * sum ||u||^2

(the cap ``margin`` stops teams that already satisfy the spec with room from dominating).
Initial states are drawn from the scenario's sampler with seeds of the training range, so
the held-out evaluation states stay unseen.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from strelc.learn.features import Normalizer

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario
    from strelc.learn.model import LSTMController


def torch_closed_loop(scenario: Scenario, model: LSTMController, norm: Normalizer,
                      q0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Positions (B, T, N, 2) and admissible controls (B, H, nc, 2) of the closed loop, differentiable
    (single-integrator steps q += dt u; the network reads every agent's normalised z[k], unfolded)."""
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
    for k in range(scenario.horizon):
        z = torch.cat([((q - mean) / std).reshape(len(q), -1), torch.full((len(q), 1), k / norm.horizon,
                                                                       dtype=q0.dtype)], dim=1)
        y, state = model(z[:, None].float(), state)
        u = scenario.dynamics.admissible(B, y[:, 0].double().reshape(len(q), nc, 2) * scale)
        q = q + scenario.dynamics.dt * torch.einsum("nc,bcd->bnd", place, u)
        qs.append(q)
        us.append(u)
    return torch.stack(qs, dim=1), torch.stack(us, dim=1)


def finetune(scenario: Scenario, model: LSTMController, norm: Normalizer, seeds: np.ndarray, steps: int = 200,
             batch: int = 64, lr: float = 3e-4, margin: float = 0.05, seed: int = 0,
             callback: Callable[[int, dict[str, float]], None] | None = None) -> dict[str, Any]:
    """Fine-tune ``model`` in place on initial states of ``seeds``; the history of the objective."""
    from strelc.agents.rollout import trace_of
    from strelc.learn.closed_loop import initial_states
    from strelc.learn.trainer import TrainError
    from strelc.synth import EPS_MIN

    if scenario.dynamics.model != "single_integrator":
        raise TrainError(f"fine-tuning steps the single integrator only, not {scenario.dynamics.model} dynamics")
    monitor = scenario.monitor("torch")
    states = torch.as_tensor(initial_states(scenario, seeds), dtype=torch.float64)
    rng = np.random.default_rng(seed)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    history: dict[str, list[float]] = {"objective": [], "smooth_success": []}
    model.train()
    for step in range(steps):
        rows = torch.as_tensor(rng.choice(len(states), size=min(batch, len(states)), replace=False))
        positions, u = torch_closed_loop(scenario, model, norm, states[rows])
        rob = monitor(trace_of(scenario, positions, "torch")).team[..., 0]
        cost = scenario.cost(u, backend="torch")
        objective = (torch.clamp(rob, max=margin) - cost).mean()
        opt.zero_grad()
        (-objective).backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        logs = {"objective": float(objective.detach()), "smooth_success": float((rob >= EPS_MIN).double().mean())}
        for k, v in logs.items():
            history[k].append(v)
        if callback is not None:
            callback(step + 1, logs)
    model.eval()
    return history
