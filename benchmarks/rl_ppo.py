"""PPO (stable-baselines3) on strelc.env, scored on the learned controllers' evaluation starts.

    python benchmarks/rl_ppo.py examples/manet/hard.toml                       # dense reward, 1M steps
    python benchmarks/rl_ppo.py examples/manet/hard.toml --reward sparse --steps 1000000
    python benchmarks/rl_ppo.py examples/manet/hard.toml --load          # score and time the saved policy again

The budget is a number of environment steps (one team's step each; reproducible, unlike a
clock), on one core (torch and BLAS on one thread).  Training draws its starts from the training
seeds 0.. (``make_vector(...).reset(seed=0)``, then the next ones), 64 teams per vector step.
The policy is SB3's MLP (64 x 64, tanh) on the env's observation, normalised by a running mean
and std (VecNormalize), with actions in [-1, 1] scaled to the control box.  Afterwards the
deterministic policy runs from the 275 held-out starts of ``strelc evaluate -n 275`` (seeds
1000000..) and from 2000 more (3000000..), rated as ``strelc evaluate`` rates its runs
(``strelc.learn.closed_loop.rates``: strict success is exact robustness > 0).  Prints a table
and writes benchmarks/results/rl_ppo-SCENARIO-REWARD-STEPS.json (and the policy beside it).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

import strelc.env
from strelc.learn.closed_loop import rates
from strelc.seeds import HELD_OUT, HELD_OUT_2, TRAINING


class Teams(VecEnv):  # type: ignore[misc]
    """strelc.env's vector env in SB3's VecEnv interface (one NumPy step for all teams), with the
    actions in [-1, 1] scaled to the control box."""

    def __init__(self, scenario: str, n: int, reward: str, first_seed: int) -> None:
        self.env = strelc.env.make_vector(scenario, n, reward)
        lo, hi = self.env.teams.bounds
        self.mid, self.half = (lo + hi) / 2, (hi - lo) / 2
        self.nc = self.env.teams.nc
        self.first_seed: int | None = first_seed
        self.actions = np.zeros((n, self.nc, 2))
        box = spaces.Box(-1.0, 1.0, shape=(2 * self.nc,), dtype=np.float32)
        super().__init__(n, self.env.single_observation_space, box)

    def reset(self) -> np.ndarray:
        obs, _ = self.env.reset(seed=self.first_seed)
        self.first_seed = None  # later resets go on with the next seeds
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self.actions = self.mid + self.half * np.asarray(actions, dtype=np.float64).reshape(-1, self.nc, 2)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, reward, term, trunc, info = self.env.step(self.actions)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if "final_obs" in info:
            for j, d in enumerate(infos):
                d.update(terminal_observation=info["final_obs"][j], exact_robustness=info["exact_robustness"][j])
        return obs, reward.astype(np.float32), term | trunc, infos

    def close(self) -> None:
        pass

    def get_attr(self, name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.env, name)] * self.num_envs

    def set_attr(self, name: str, value: Any, indices: Any = None) -> None:
        setattr(self.env, name, value)

    def env_method(self, name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        return [getattr(self.env, name)(*args, **kwargs)] * self.num_envs

    def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
        return [False] * self.num_envs


def score(model: PPO, norm: VecNormalize, scenario: str, first: int, n: int) -> dict[str, Any]:
    """The deterministic policy from starts first..first+n-1: strelc evaluate's rates."""
    env = strelc.env.make_vector(scenario, n)
    obs, _ = env.reset(seed=first)
    t = env.teams
    for _ in range(t.H):
        a, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
        lo, hi = t.bounds
        obs, _, _, _, info = env.step((lo + hi) / 2 + (hi - lo) / 2 * np.asarray(a).reshape(n, t.nc, 2))
    return rates(info["robustness"], info["exact_robustness"], info["satisfied"])


def time_single(model: PPO, norm: VecNormalize, scenario: str, first: int, n: int = 100) -> dict[str, float]:
    """Milliseconds per control step of one team: SB3's predict with the normalisation, the policy's MLP
    alone (torch, no grad), and the env step (dynamics, features; the monitor only at the end)."""
    env = strelc.env.make(scenario)
    t = env.teams
    predict = forward = stepping = 0.0
    c0 = time.process_time()
    net = model.policy
    for j in range(n):
        obs, _ = env.reset(seed=first + j)
        for _ in range(t.H):
            t0 = time.perf_counter()
            a, _ = model.predict(norm.normalize_obs(obs[None]), deterministic=True)
            t1 = time.perf_counter()
            with torch.no_grad():
                x = torch.as_tensor(norm.normalize_obs(obs[None]), dtype=torch.float32)
                net.action_net(net.mlp_extractor.forward_actor(net.extract_features(x, net.pi_features_extractor)))
            t2 = time.perf_counter()
            lo, hi = t.bounds
            obs, *_ = env.step((lo + hi) / 2 + (hi - lo) / 2 * np.asarray(a).reshape(t.nc, 2))
            t3 = time.perf_counter()
            predict, forward, stepping = predict + t1 - t0, forward + t2 - t1, stepping + t3 - t2
    steps = n * t.H
    return {"ms_per_step_predict": 1e3 * predict / steps, "ms_per_step_mlp": 1e3 * forward / steps,
            "ms_per_step_env": 1e3 * stepping / steps, "cpu_ms_per_step_all": 1e3 * (time.process_time() - c0) / steps}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--reward", choices=strelc.env.REWARDS, default="dense")
    ap.add_argument("--steps", type=int, default=1_000_000, help="environment steps (team steps) of training")
    ap.add_argument("--teams", type=int, default=64, help="teams per vector step")
    ap.add_argument("--seed", type=int, default=0, help="PPO's seed")
    ap.add_argument("-n", type=int, default=275, help="held-out starts scored (seeds 1000000..)")
    ap.add_argument("--more", type=int, default=2000, help="further held-out starts scored (seeds 3000000..)")
    ap.add_argument("--load", action="store_true", help="score and time the policy a run with these settings saved")
    args = ap.parse_args()
    torch.set_num_threads(1)
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    H = strelc.env.make(args.scenario).teams.H
    venv = VecNormalize(Teams(args.scenario, args.teams, args.reward, TRAINING.first), norm_obs=True, norm_reward=True,
                        gamma=0.99)
    model = PPO("MlpPolicy", venv, n_steps=4 * H, batch_size=32 * H, n_epochs=10, learning_rate=3e-4, gamma=0.99,
                gae_lambda=0.95, ent_coef=0.0, policy_kwargs={"log_std_init": -1.0}, seed=args.seed, verbose=0,
                device="cpu")
    stem = f"rl_ppo-{Path(args.scenario).stem}-{args.reward}-{args.steps}"
    path = Path(__file__).parent / "results" / f"{stem}.json"
    if args.load:
        model = PPO.load(path.with_suffix(".zip"), device="cpu")
        venv = VecNormalize.load(str(path.with_suffix(".vecnormalize.pkl")), venv.venv)
        wall, cpu = (json.loads(path.read_text())[k] for k in ("train_seconds", "train_cpu_seconds"))
    else:
        t0, c0 = time.perf_counter(), time.process_time()
        model.learn(total_timesteps=args.steps)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    venv.training = False
    held = score(model, venv, args.scenario, HELD_OUT.first, args.n)
    more = score(model, venv, args.scenario, HELD_OUT_2.first, args.more) if args.more else None
    timing = time_single(model, venv, args.scenario, HELD_OUT.first)
    out = {"scenario": args.scenario, "reward": args.reward, "steps": args.steps, "teams": args.teams,
           "seed": args.seed, "train_seconds": wall, "train_cpu_seconds": cpu, "held_out": held,
           "held_out_seeds": [HELD_OUT.first, HELD_OUT.first + args.n - 1], "more": more,
           "more_seeds": [HELD_OUT_2.first, HELD_OUT_2.first + args.more - 1], **timing,
           "torch_threads": torch.get_num_threads()}
    print(f"{'':34} {'strict':>8} {'smooth':>8} {'mean rho~':>10} {'mean rho':>9}")
    for name, r in (("held-out 275 (1000000..)", held), (f"further {args.more} (3000000..)", more)):
        if r:
            print(f"{name:34} {r['success_rate']:8.1%} {r['success_rate_smooth']:8.1%} {r['mean_robustness']:10.3f} "
                  f"{r['mean_exact_robustness']:9.3f}")
    print(f"training: {args.steps} steps in {wall:.0f} s wall, {cpu:.0f} s CPU; per control step (one team): "
          f"predict {timing['ms_per_step_predict']:.3f} ms, MLP {timing['ms_per_step_mlp']:.3f} ms, "
          f"env {timing['ms_per_step_env']:.3f} ms (wall); all three {timing['cpu_ms_per_step_all']:.3f} ms CPU")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.with_suffix(".load.json" if args.load else ".json").write_text(json.dumps(out, indent=1) + "\n")
    if not args.load:
        model.save(path.with_suffix(".zip"))
        venv.save(str(path.with_suffix(".vecnormalize.pkl")))


if __name__ == "__main__":
    main()
