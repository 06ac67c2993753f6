"""Train a controller on a dataset directory and store it as one ``MODEL.pt`` (docs/learning.md;
the file format: :mod:`strelc.learn.modelfile`)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from strelc.learn.features import Normalizer, state_features
from strelc.learn.model import LSTMController, NumpyLSTM, build_model, lstm_factory
from strelc.learn.modelfile import FORMAT, VERSION, read_model, write_model
from strelc.learn.settings import TrainSettings
from strelc.learn.store import DatasetError, load_dataset
from strelc.learn.trainer import SequenceData, Trainer, TrainError, adam, cosine, plot_history
from strelc.threads import torch_threads

if TYPE_CHECKING:
    from strelc.agents.separation import SeparationFilter


def sequences(dataset_dir: str | os.PathLike[str], keep: str = "smooth") -> tuple[Any, dict[str, np.ndarray]]:
    """The dataset and the stacked arrays of the runs it keeps."""
    data = load_dataset(dataset_dir)
    arrays = data.arrays(kept_only=keep == "smooth")
    if keep == "strict":
        rows = arrays["exact_robustness"] > 0
        arrays = {k: v[rows] for k, v in arrays.items()}
    elif keep != "smooth":
        raise TrainError(f"unknown keep rule '{keep}' (expected smooth or strict)")
    if len(arrays["seed"]) < 2:
        raise DatasetError(f"{dataset_dir}: only {len(arrays['seed'])} usable runs; generate more with strelc dataset")
    return data, arrays


def train_controller(dataset_dir: str | os.PathLike[str], out: str | os.PathLike[str],
                     settings: TrainSettings | None = None, callbacks: tuple[Any, ...] = (),
                     restart: bool = False, finetune_callback: Any = None,
                     start: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """Train on the kept runs of ``dataset_dir``; write ``out`` (and ``out``.ckpt while training,
    ``out``.tune.ckpt while fine-tuning).  ``start``: a model trained on this dataset before, whose
    imitation is reused (only the fine-tuning runs)."""
    settings = settings or TrainSettings()
    if start is not None:
        return _retune(dataset_dir, out, settings, start, restart, finetune_callback)
    data, arrays = sequences(dataset_dir, settings.fit.keep)
    scenario = data.manifest["scenario"]
    u_scale = np.asarray(data.manifest["u_scale"], dtype=np.float64)
    horizon = int(scenario["horizon"])
    all_rows = SequenceData(np.zeros((len(arrays["seed"]), 0)), np.zeros((len(arrays["seed"]), 0)), arrays["seed"])
    train_ids, val_ids = (d.ids for d in all_rows.split(settings.fit.val_fraction, settings.fit.seed))
    pick = {int(s): i for i, s in enumerate(arrays["seed"])}
    tr = np.array([pick[int(s)] for s in train_ids])
    va = np.array([pick[int(s)] for s in val_ids], dtype=np.int64)
    # the fingerprint's labels are 1-based, as in scenario files
    controlled = tuple(int(c) - 1 for c in scenario["controlled"]) if settings.model.distances else None
    features = state_features(data.scenario(), arrays["positions"], arrays["controls"])  # None: single integrator
    norm = Normalizer.fit(arrays["positions"][tr], u_scale, horizon, controlled,
                          None if features is None else features[tr])

    def rows(idx: np.ndarray) -> SequenceData:
        return SequenceData(norm.sequence(arrays["positions"][idx], None if features is None else features[idx]),
                            norm.targets(arrays["controls"][idx]), arrays["seed"][idx])

    train, val = rows(tr), rows(va)
    n_out = int(train.targets.shape[-1])
    trainer = Trainer(lambda: lstm_factory(norm.n_inputs, n_out, settings.model.hidden, settings.model.layers),
                      optimizer=adam(settings.fit.lr), schedule=cosine, callbacks=callbacks,
                      config=settings.fit)
    same = settings.to_dict()
    same["fit"].pop("threads")  # threads do not change the result
    meta = {"settings": same, "dataset": data.manifest["settings"],
            "train_seeds": [int(s) for s in train.ids]}
    out = Path(out)
    ckpt = out.with_name(out.name + ".ckpt")
    if restart:
        ckpt.unlink(missing_ok=True)
    history = trainer.fit(train, val, checkpoint=ckpt, meta=meta)
    model = trainer.model
    assert isinstance(model, LSTMController)
    tuned = None
    if settings.finetune.steps:
        tuned = history["finetune"] = _tune(data, model, norm, settings, out, restart, finetune_callback, meta)
    file = {"format": FORMAT, "version": VERSION, "model": model.config, "state_dict": model.state_dict(),
            "normalizer": norm.to_dict(), "scenario": scenario,
            "dataset": {"dir": str(dataset_dir), "settings": data.manifest["settings"],
                        "train_seeds": [int(s) for s in train.ids], "val_seeds": [int(s) for s in val.ids],
                        "seeds": [int(min(data.manifest["seeds"])), int(max(data.manifest["seeds"]))]},
            "train": settings.to_dict(), "history": history, "filter": filter_entry(settings.filter.shield())}
    write_model(out, file)
    plot_history(history, out.with_suffix(".loss.png"))
    ckpt.unlink(missing_ok=True)
    out.with_name(out.name + ".tune.ckpt").unlink(missing_ok=True)
    return {"train_runs": len(train), "val_runs": len(val), "epochs": settings.fit.epochs,
            "final_train_loss": history["train"][-1], "final_val_loss": history["val"][-1],
            "best_epoch": history.get("best_epoch"), "seconds": history["seconds"],
            **({"finetune_objective": tuned["objective"][-1], "best_step": tuned["best_step"],
                "val_success": max(tuned["val_success"], default=None)} if tuned else {})}


def _tune(data: Any, model: LSTMController, norm: Normalizer, settings: TrainSettings, out: Path, restart: bool,
          callback: Any, meta: dict[str, Any]) -> dict[str, Any]:
    """The fine-tuning stage, checkpointed to ``out``.tune.ckpt."""
    if restart:
        out.with_name(out.name + ".tune.ckpt").unlink(missing_ok=True)
    with torch_threads(settings.fit.threads):
        return tune_model(data.scenario(), model, norm, settings, out, callback, meta,
                           np.asarray(sorted(data.manifest["seeds"])))


def tune_model(scenario: Any, model: LSTMController, norm: Normalizer, settings: TrainSettings, out: Path,
                callback: Any, meta: dict[str, Any], seeds: np.ndarray | None = None) -> dict[str, Any]:
    """:func:`strelc.learn.finetune.finetune` with ``settings.finetune``, seeded by ``settings.fit.seed``,
    checkpointed to ``out``.tune.ckpt (``seeds``: the dataset's starts, for ``starts = "dataset"``), behind
    ``settings.filter``'s separation filter where one is set."""
    from strelc.learn.finetune import finetune

    return finetune(scenario, model, norm, seeds, settings.finetune, callback=callback,
                    checkpoint=out.with_name(out.name + ".tune.ckpt"), meta=meta, seed=settings.fit.seed,
                    shield=settings.filter.shield())


def _retune(dataset_dir: str | os.PathLike[str], out: str | os.PathLike[str], settings: TrainSettings,
            start: str | os.PathLike[str], restart: bool, callback: Any) -> dict[str, Any]:
    """Fine-tune a stored model again (its imitation kept) and store the result as ``out``."""
    data = load_dataset(dataset_dir)
    d = start_model(start, data)
    base = controller_from_dict(d)
    model = base.torch_model
    assert isinstance(model, LSTMController)
    out = Path(out)
    meta = {"start": str(start), "dataset": data.manifest["settings"]}
    history = dict(d.get("history", {}))
    tuned = None
    if settings.finetune.steps:
        tuned = history["finetune"] = _tune(data, model, base.normalizer, settings, out, restart, callback, meta)
    file = {**d, "state_dict": model.state_dict(), "history": history,
            "train": tuned_train_settings(d, settings), "start": str(start),
            "filter": filter_entry(settings.filter.shield())}
    write_model(out, file)
    if history.get("train"):
        plot_history(history, out.with_suffix(".loss.png"))
    out.with_name(out.name + ".tune.ckpt").unlink(missing_ok=True)
    return {"start": str(start), "finetune_steps": settings.finetune.steps,
            **({"finetune_objective": tuned["objective"][-1], "best_step": tuned["best_step"],
                "val_success": max(tuned["val_success"], default=None)} if tuned else {})}


def tuned_train_settings(d: dict[str, Any], settings: TrainSettings) -> dict[str, Any]:
    """A stored model's ``train`` settings with the fine-tuning and filter ones of ``settings``: what a
    model fine-tuned again (``--start``, or a DAgger round) was last trained with (a model stored before
    the settings were nested keeps its flat keys, less the ``finetune_*`` ones)."""
    kept = {k: v for k, v in d.get("train", {}).items() if not k.startswith("finetune")}
    new = settings.to_dict()
    return kept | {"finetune": new["finetune"], "filter": new["filter"]}


def start_model(start: str | os.PathLike[str], data: Any) -> dict[str, Any]:
    """The stored dict of the model ``--start`` names, checked to be made for ``data``'s scenario
    (one-line errors for a missing, foreign or mismatched file).  Of a selection, its first (best)
    network: training goes on from one network."""
    d = read_model(start)
    d.pop("alternatives", None)
    if d["scenario"] != data.manifest["scenario"]:
        raise TrainError(f"{start} was trained for scenario '{d['scenario'].get('name')}', not for the dataset "
                         f"{data.root} ('{data.manifest['scenario'].get('name')}')")
    return d


@dataclass(frozen=True)
class Controller:
    """A trained controller ready for closed loop: the NumPy network, its scaling, what it was trained for."""

    net: NumpyLSTM
    normalizer: Normalizer
    scenario: dict[str, Any]
    info: dict[str, Any]
    torch_model: torch.nn.Module
    shield: SeparationFilter | None = None  # the separation filter it was trained behind, applied in every closed loop
    cache: dict[Any, Any] = field(default_factory=dict, repr=False, compare=False)  # closed loop's folded network
    alternatives: tuple[Controller, ...] = ()  # more networks to choose among per start (strelc.learn.selection)

    def bare(self) -> Controller:
        """The same network(s) without the filter (what ``strelc evaluate --no-filter`` scores)."""
        return replace(self, shield=None, alternatives=tuple(a.bare() for a in self.alternatives))


def load_controller(path: str | os.PathLike[str]) -> Controller:
    """Read ``MODEL.pt`` (one-line errors for a missing or foreign file)."""
    return controller_from_dict(read_model(path))


def controller_from_dict(d: dict[str, Any]) -> Controller:
    """The controller of a MODEL.pt dict (as :func:`torch.load` reads it)."""
    model = build_model(d["model"])
    model.load_state_dict(d["state_dict"])
    model.eval()
    assert isinstance(model, LSTMController)
    info: dict[str, Any] = {k: d[k] for k in ("dataset", "train", "history") if k in d}
    shield = shield_of(d)
    alternatives = tuple(controller_from_dict({**d, **m, "alternatives": [], "filter": d.get("filter")})
                         for m in d.get("alternatives", []))
    return Controller(NumpyLSTM(model), Normalizer.from_dict(d["normalizer"]), d["scenario"], info, model,
                      shield, alternatives=alternatives)


MEMBER_KEYS = ("model", "state_dict", "normalizer")  # what MODEL.pt keeps of each alternative network


def member_entry(d: dict[str, Any]) -> dict[str, Any]:
    """What MODEL.pt's ``alternatives`` keeps of another model's dict: its network and input scaling."""
    return {k: d[k] for k in MEMBER_KEYS}


def filter_entry(shield: SeparationFilter | None) -> dict[str, Any] | None:
    """What MODEL.pt keeps as ``filter``: the separation filter's settings, or None."""
    return None if shield is None else shield.to_dict()


def shield_of(d: dict[str, Any]) -> SeparationFilter | None:
    """The separation filter a MODEL.pt dict records (None: a bare network)."""
    f = d.get("filter")
    if f is None:
        return None
    from strelc.agents.separation import SeparationFilter

    if not isinstance(f, dict) or f.get("kind") != "separation":
        raise TrainError(f"the model's filter is not one strelc knows: {f!r}")
    return SeparationFilter(f["separation"], f["slack"], f["sweeps"])
