"""A generic sequence trainer: model factory, loss, data, optimiser, schedule, callbacks.

    trainer = Trainer(model_factory=lambda: MyRNN(...), loss=mse_loss,
                      optimizer=lambda params: torch.optim.Adam(params, 1e-3),
                      schedule=lambda opt, epochs: torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs),
                      callbacks=[print_every(50)], config=TrainConfig(epochs=700, seed=0))
    history = trainer.fit(train, val, checkpoint="run.ckpt")

Any ``nn.Module`` whose forward maps (B, T, F) to (B, T, O) (or a tuple whose first item is
that) plugs in.  Training is seeded: the weights come from ``torch.manual_seed(seed)`` and
epoch e shuffles with ``default_rng([seed, e])``, so a run resumed from a checkpoint (model,
optimiser, schedule and history saved every ``checkpoint_every`` epochs, atomically) ends
with the same weights as one that was never interrupted.  With validation data the trainer
ends with the weights of the epoch of lowest validation loss (``keep_best``; early stopping
without stopping: the curves still show every epoch).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from strelc.diagnostics import StrelError
from strelc.learn.settings import FitSettings
from strelc.threads import torch_threads
from strelc.traces import atomic_write

Loss = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
Callback = Callable[["Trainer", int, dict[str, float]], None]


class TrainError(StrelError):
    """Training that cannot start or continue (empty data, a checkpoint of another run)."""


def mse_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The paper's sum over steps of ||u[k] - u^[k]||^2, averaged over sequences and steps."""
    return ((pred - target) ** 2).sum(dim=-1).mean()


def adam(lr: float = 3e-3) -> Callable[[Iterable[nn.Parameter]], torch.optim.Optimizer]:
    return lambda params: torch.optim.Adam(params, lr=lr)


def cosine(opt: torch.optim.Optimizer, epochs: int) -> Any:
    return torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(epochs, 1), eta_min=0.0)


@dataclass(frozen=True)
class SequenceData:
    """``inputs`` (M, T, F) and ``targets`` (M, T, O) float arrays; ``ids`` (M,) names each row (seeds)."""

    inputs: np.ndarray
    targets: np.ndarray
    ids: np.ndarray

    def __post_init__(self) -> None:
        if len(self.inputs) != len(self.targets) or len(self.ids) != len(self.inputs):
            raise TrainError(f"inputs, targets and ids differ in length: {len(self.inputs)}, {len(self.targets)}, "
                             f"{len(self.ids)}")

    def __len__(self) -> int:
        return len(self.inputs)

    def take(self, rows: np.ndarray) -> SequenceData:
        return SequenceData(self.inputs[rows], self.targets[rows], self.ids[rows])

    def split(self, val_fraction: float, seed: int) -> tuple[SequenceData, SequenceData]:
        """A seeded random split into (train, validation)."""
        perm = np.random.default_rng(seed).permutation(len(self))
        n_val = round(val_fraction * len(self))
        return self.take(np.sort(perm[n_val:])), self.take(np.sort(perm[:n_val]))


# the fitting loop's settings (epochs, batch_size, seed, checkpoint_every, grad_clip, threads: torch threads
# while fitting, restored after; keep_best: end with the weights of the epoch of lowest validation loss)
TrainConfig = FitSettings


@dataclass
class Trainer:
    """See the module doc; ``fit`` returns the history (loss per epoch, seconds)."""

    model_factory: Callable[[], nn.Module]
    loss: Loss = mse_loss
    optimizer: Callable[[Iterable[nn.Parameter]], torch.optim.Optimizer] = field(default_factory=adam)
    schedule: Callable[[torch.optim.Optimizer, int], Any] | None = cosine
    callbacks: Sequence[Callback] = ()
    config: TrainConfig = field(default_factory=TrainConfig)
    model: nn.Module | None = None
    history: dict[str, Any] = field(default_factory=dict)

    def fit(self, train: SequenceData, val: SequenceData | None = None,
            checkpoint: str | os.PathLike[str] | None = None, meta: dict[str, Any] | None = None) -> dict[str, Any]:
        if len(train) == 0:
            raise TrainError("no training sequences")
        with torch_threads(self.config.threads):
            return self._fit(train, val, checkpoint, meta)

    def _fit(self, train: SequenceData, val: SequenceData | None, checkpoint: str | os.PathLike[str] | None,
             meta: dict[str, Any] | None) -> dict[str, Any]:
        cfg = self.config
        torch.manual_seed(cfg.seed)
        model = self.model = self.model_factory()
        opt = self.optimizer(model.parameters())
        sched = self.schedule(opt, cfg.epochs) if self.schedule else None
        self.history = {"train": [], "val": [], "seconds": 0.0, "best_epoch": None}
        self.best: dict[str, torch.Tensor] | None = None
        start = 0
        ckpt = Path(checkpoint) if checkpoint else None
        if ckpt is not None and ckpt.exists():
            start = self._resume(ckpt, opt, sched, meta)
        X, Y = _tensor(train.inputs), _tensor(train.targets)
        Xv, Yv = (_tensor(val.inputs), _tensor(val.targets)) if val is not None and len(val) else (None, None)
        for epoch in range(start, cfg.epochs):
            t0 = time.perf_counter()
            model.train()
            total = 0.0
            for rows in np.array_split(np.random.default_rng([cfg.seed, epoch]).permutation(len(train)),
                                       max(1, -(-len(train) // cfg.batch_size))):
                idx = torch.as_tensor(rows)
                opt.zero_grad()
                loss = self.loss(_out(model(X[idx])), Y[idx])
                if not torch.isfinite(loss):
                    raise TrainError(f"non-finite training loss at epoch {epoch + 1}; lower the learning rate")
                loss.backward()
                if cfg.grad_clip:
                    nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
                opt.step()
                total += float(loss.detach()) * len(rows)
            if sched is not None:
                sched.step()
            logs = {"epoch": epoch + 1, "train": total / len(train)}
            if Xv is not None and Yv is not None:
                model.eval()
                with torch.no_grad():
                    logs["val"] = float(self.loss(_out(model(Xv)), Yv))
            self.history["train"].append(logs["train"])
            self.history["val"].append(logs.get("val", float("nan")))
            self.history["seconds"] += time.perf_counter() - t0
            if "val" in logs and cfg.keep_best and (self.best is None or logs["val"] < self._best_val()):
                self.best = {k: v.detach().clone() for k, v in model.state_dict().items()}
                self.history["best_epoch"] = epoch + 1
            for cb in self.callbacks:
                cb(self, epoch + 1, logs)
            if ckpt is not None and ((epoch + 1) % cfg.checkpoint_every == 0 or epoch + 1 == cfg.epochs):
                self._save(ckpt, epoch + 1, opt, sched, meta)
        if self.best is not None:
            model.load_state_dict(self.best)
        model.eval()
        return self.history

    def _best_val(self) -> float:
        return float(self.history["val"][self.history["best_epoch"] - 1])

    def _state(self, epoch: int, opt: torch.optim.Optimizer, sched: Any, meta: dict[str, Any] | None) -> dict[str, Any]:
        assert self.model is not None
        return {"epoch": epoch, "model": self.model.state_dict(), "optimizer": opt.state_dict(),
                "schedule": sched.state_dict() if sched is not None else None, "history": self.history,
                "best": self.best,
                "config": asdict(self.config), "meta": meta or {}}

    def _save(self, path: Path, epoch: int, opt: torch.optim.Optimizer, sched: Any,
              meta: dict[str, Any] | None) -> None:
        state = self._state(epoch, opt, sched, meta)
        atomic_write(path, lambda f: torch.save(state, f))

    def _resume(self, path: Path, opt: torch.optim.Optimizer, sched: Any, meta: dict[str, Any] | None) -> int:
        try:
            state = torch.load(path, weights_only=True)
        except Exception as e:
            raise TrainError(f"{path}: cannot read the checkpoint ({type(e).__name__}); delete it to restart") from e
        same_config = _comparable(state.get("config")) == _comparable(asdict(self.config))
        if not same_config or state.get("meta", {}) != (meta or {}):
            raise TrainError(f"{path}: the checkpoint is of a run with other settings or data; delete it (or pass "
                             "--restart) to start again")
        assert self.model is not None
        self.model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        if sched is not None and state["schedule"] is not None:
            sched.load_state_dict(state["schedule"])
        self.history = state["history"]
        self.best = state.get("best")
        return int(state["epoch"])


def _comparable(config: Any) -> Any:
    """A config without the fields that do not change the result (threads)."""
    return {k: v for k, v in config.items() if k != "threads"} if isinstance(config, dict) else config


def _tensor(a: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(np.asarray(a, dtype=np.float32))


def _out(y: Any) -> torch.Tensor:
    return y[0] if isinstance(y, tuple) else y


def print_every(n: int, write: Callable[[str], None] = print) -> Callback:
    """A callback printing the losses every ``n`` epochs."""
    def cb(trainer: Trainer, epoch: int, logs: dict[str, float]) -> None:
        if epoch % n == 0 or epoch == trainer.config.epochs:
            val = f", validation {logs['val']:.5f}" if "val" in logs else ""
            write(f"epoch {epoch}/{trainer.config.epochs}: train {logs['train']:.5f}{val}")
    return cb


def plot_history(history: dict[str, Any], path: str | os.PathLike[str]) -> None:
    """The loss curves (log scale) to a PNG/SVG; with a fine-tuning stage, a second panel with its
    validation strict success and batch objective per step."""
    from strelc.agents.plot import pyplot, save_figure

    plt = pyplot()
    tune = history.get("finetune")
    fig, axes = plt.subplots(1, 2 if tune else 1, figsize=(11 if tune else 6, 4), squeeze=False)
    ax = axes[0, 0]
    epochs = np.arange(1, len(history["train"]) + 1)
    ax.semilogy(epochs, history["train"], label="training", gid="train")
    val = np.asarray(history["val"], dtype=np.float64)
    if np.isfinite(val).any():
        ax.semilogy(epochs, val, label="validation", gid="val")
    if history.get("best_epoch"):
        ax.axvline(history["best_epoch"], color="grey", ls=":", gid="best",
                   label=f"kept weights (epoch {history['best_epoch']})")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss (mean squared control error, scaled)")
    ax.set_title("imitation")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    if tune:
        _plot_finetune(axes[0, 1], tune)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def _plot_finetune(ax: Any, tune: dict[str, Any]) -> None:
    steps = np.arange(1, len(tune["objective"]) + 1)
    ax.plot(steps, tune["objective"], color="lightgrey", lw=0.8, label="batch objective", gid="objective")
    ax.set_xlabel("fine-tuning step")
    ax.set_ylabel("objective: mean min(rho~, margin) - cost")
    ax.set_title("closed-loop fine-tuning")
    ax.grid(True, alpha=0.3)
    if tune.get("val_step"):
        right = ax.twinx()
        right.plot(tune["val_step"], tune["val_success"], "o-", ms=3, color="tab:green", gid="val_success",
                   label="validation strict success")
        right.set_ylabel("validation strict success", color="tab:green")
        right.set_ylim(0, 1)
        if tune.get("best_step") is not None:
            right.axvline(tune["best_step"], color="grey", ls=":", gid="best_step",
                          label=f"kept weights (step {tune['best_step']})")
        lines = ax.get_legend_handles_labels()
        more = right.get_legend_handles_labels()
        right.legend(lines[0] + more[0], lines[1] + more[1], loc="lower right", fontsize=8)
