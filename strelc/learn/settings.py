"""Training settings as data: nested frozen dataclasses, each validated once when it is made; the
flags of ``strelc train`` and the keys of a recipe file are generated from them, so a default is
written once, here.

    TrainSettings
      model     ModelSettings    the network: LSTM width and depth, distance inputs
      fit       FitSettings      imitation: epochs, batch, Adam, the split, which runs, seed, threads
      finetune  TuneSettings     closed-loop fine-tuning (steps = 0: off)
      dagger    DaggerSettings   DAgger rounds (rounds = 0: off)
      filter    FilterSettings   the separation filter the controller runs behind (separation unset: none)

A field's flag is ``--NAME`` for model and fit and ``--SECTION-NAME`` for the others (``_`` as
``-``); the switch of a stage is the section's own name (``--finetune STEPS``, ``--dagger
ROUNDS``).  A recipe is a TOML file with a table per section::

    [fit]
    epochs = 700
    [finetune]
    steps = 300

``strelc train DIR --recipe FILE.toml`` reads it, and flags given as well override it.  This
module imports neither torch nor the trainer, so the command line is built without them.
"""

from __future__ import annotations

import argparse
import re
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import MISSING, Field, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar

from strelc.diagnostics import Diagnostic, StrelError
from strelc.source import Source, Span
from strelc.suggest import did_you_mean
from strelc.tomlspan import locate


class SettingsError(StrelError):
    """A training setting out of its range, of the wrong type, or unknown (flag or recipe key)."""

    def __init__(self, message: str, key: str = "", diagnostics: Any = ()) -> None:
        super().__init__(message, diagnostics)
        self.key = key


CHECKS: dict[str, tuple[Callable[[Any], bool], str]] = {
    ">0": (lambda v: v > 0, "> 0"),
    ">=0": (lambda v: v >= 0, ">= 0"),
    ">=1": (lambda v: v >= 1, ">= 1"),
    ">=2": (lambda v: v >= 2, ">= 2"),
    "[0,1)": (lambda v: 0 <= v < 1, "in [0, 1)"),
    "[0,1]": (lambda v: 0 <= v <= 1, "in [0, 1]"),
}


def setting(default: Any, help: str, check: str | None = None, choices: tuple[str, ...] | None = None,
            flag: str | None = None, metavar: str | None = None) -> Any:
    """A field with what its validation and its flag need (``flag``: the flag's name if not the rule's)."""
    return field(default=default, metadata={"help": help, "check": check, "choices": choices, "flag": flag,
                                            "metavar": metavar})


class _Section:
    """Validation of a section's fields from their metadata and types (ints given for floats become floats)."""

    SECTION: ClassVar[str]

    def __post_init__(self) -> None:
        for f in fields(self):  # type: ignore[arg-type]
            object.__setattr__(self, f.name, _valid(self.SECTION, f, getattr(self, f.name)))


def _valid(section: str, f: Field[Any], v: Any) -> Any:
    key = f"{section}.{f.name}" if section else f.name
    where = f"{key} ({flag_of(section, f)})"
    kinds = [k.strip() for k in str(f.type).split("|")]
    if v is None and "None" in kinds:
        return v
    base = kinds[0]
    ok = {"bool": isinstance(v, bool), "str": isinstance(v, str),
          "int": isinstance(v, int) and not isinstance(v, bool),
          "float": isinstance(v, int | float) and not isinstance(v, bool)}[base]
    if not ok:
        noun = {"bool": "true or false", "str": "a string", "int": "an integer", "float": "a number"}[base]
        raise SettingsError(f"{where} must be {noun}, got {v!r}", key)
    if base == "float":
        v = float(v)
    choices, check = f.metadata.get("choices"), f.metadata.get("check")
    if choices and v not in choices:
        raise SettingsError(f"{where} must be one of {', '.join(choices)}, got {v!r}", key)
    if check and not CHECKS[check][0](v):
        raise SettingsError(f"{where} must be {CHECKS[check][1]}, got {v!r}", key)
    return v


@dataclass(frozen=True)
class ModelSettings(_Section):
    """The network (the paper's LSTM, 4 x 64)."""

    SECTION: ClassVar[str] = "model"
    hidden: int = setting(64, "LSTM width", ">=1")
    layers: int = setting(4, "LSTM layers", ">=1")
    distances: bool = setting(True, "inputs include the distances from each controlled agent to every other agent")


@dataclass(frozen=True)
class FitSettings(_Section):
    """Imitation of the dataset's runs, and the fitting loop of :class:`strelc.learn.trainer.Trainer`
    (which reads epochs, batch_size, seed, checkpoint_every, grad_clip, threads, keep_best).  The
    defaults are the paper's: 700 epochs, a quarter of the kept runs held out (850 / 275 of 1125)."""

    SECTION: ClassVar[str] = "fit"
    epochs: int = setting(700, "imitation epochs", ">=1", metavar="E")
    batch_size: int = setting(64, "sequences per step", ">=1")
    lr: float = setting(3e-3, "Adam learning rate, cosine-annealed", ">0")
    val_fraction: float = setting(0.245, "held-out share of the runs", "[0,1)")
    keep: str = setting("smooth", "learn from runs with smooth robustness >= 0.001 (smooth, the paper's) or "
                        "exact robustness > 0 (strict)", choices=("smooth", "strict"))
    seed: int = setting(0, "split, training, fine-tuning and DAgger seed", ">=0", metavar="S")
    threads: int = setting(1, "torch threads (1: fastest for this small net; 0: leave as they are)", ">=0")
    checkpoint_every: int = setting(25, "epochs between checkpoints (MODEL.pt.ckpt)", ">=1")
    grad_clip: float = setting(1.0, "gradient norm clip (0: none)", ">=0")
    keep_best: bool = setting(True, "end with the weights of the epoch of lowest validation loss")


@dataclass(frozen=True)
class TuneSettings(_Section):
    """Fine-tuning through the closed-loop robustness (docs/learning.md, "Fine-tuning")."""

    SECTION: ClassVar[str] = "finetune"
    steps: int = setting(0, "then fine-tune through the closed-loop robustness for STEPS batches (0: off)", ">=0",
                         flag="finetune", metavar="STEPS")
    batch: int = setting(64, "teams rolled out per fine-tuning step", ">=1", metavar="B")
    lr: float = setting(1e-3, "Adam learning rate of the fine-tuning, cosine-annealed to 0 over the steps", ">0")
    margin: float = setting(0.05, "cap on each team's robustness in the fine-tuning objective", ">0", metavar="M")
    target: str = setting("smooth", "the robustness the objective raises: the smooth monitor's (smooth), the exact "
                          "one's (exact: beta unset, whose sign strict success is judged by; its subgradient goes to "
                          "the deciding term), or the mean of the two capped (mix); the exploration term's reward too",
                          choices=("smooth", "exact", "mix"))
    exact_margin: float | None = setting(None, "cap on the exact robustness with target exact or mix; unset: margin",
                                         ">0", metavar="M")
    starts: str = setting("fresh", "fine-tune from new sampler draws at every step (fresh) or from the dataset's "
                          "starts (dataset)", choices=("fresh", "dataset"))
    validate: int = setting(256, "score the closed loop on M fixed validation starts every EVERY steps and keep the "
                            "best weights (0: keep the last)", ">=0", metavar="M")
    every: int = setting(25, "validation and checkpoint period, in steps", ">=1", metavar="EVERY")
    explore: float = setting(0.0, "add a score-function term from noisy runs (noise std SIGMA on each control) that "
                             "gives a gradient where the robustness is flat in the positions (0: off; 0.03 on the "
                             "hard layout)", ">=0", metavar="SIGMA")
    explore_weight: float = setting(0.3, "that term's weight in the objective", ">=0", metavar="W")
    explore_starts: int = setting(128, "fresh starts per step for that term", ">=1")
    explore_runs: int = setting(4, "noisy runs from each of those starts", ">=2")


@dataclass(frozen=True)
class DaggerSettings(_Section):
    """DAgger's rounds (docs/learning.md, "DAgger"; :mod:`strelc.learn.dagger`)."""

    SECTION: ClassVar[str] = "dagger"
    rounds: int = setting(0, "then ROUNDS rounds of relabelling the controller's own runs by SQP and retraining "
                          "(0: off); MODEL.pt is the round that validates best, MODEL.pt.dagger/ holds each", ">=0",
                          flag="dagger", metavar="ROUNDS")
    starts: int = setting(2000, "fresh starts relabelled per round", ">=1", metavar="M")
    epochs: int = setting(100, "imitation epochs per round, from the current weights", ">=1", metavar="E")
    lr: float = setting(1e-3, "Adam learning rate of a round's imitation", ">0")
    copies: int = setting(2, "noisy tracking runs learnt per relabelled start", ">=0", metavar="C")
    noise: float = setting(0.03, "std of the noise on each step of those runs", ">=0", metavar="SIGMA")
    iterations: int = setting(100, "SQP iterations of the relabelling", ">=1")
    fallback: str = setting("pso+sqp", "the method where SQP from the controller fails (none: drop the start)")
    window: int = setting(0, "each round's imitation learns the last W rounds' relabelled starts (0: every round so "
                          "far); caps a round's cost as the rounds add up", ">=0", metavar="W")
    focus: int = setting(1, "learn each relabelled start where the controller failed K times, each with fresh "
                         "noisy runs", ">=1", metavar="K")
    successes: float = setting(1.0, "share of the starts the controller satisfies that are relabelled too (1: all, "
                               "DAgger's; 0: only the failures); the others cost one batched closed loop", "[0,1]",
                               metavar="P")
    batch_size: int | None = setting(None, "sequences per step of a round's imitation; unset: [fit] batch_size",
                                     ">=1")
    finetune_steps: int | None = setting(None, "fine-tuning steps of each round; unset: [finetune] steps (which "
                                         "round 0's training runs)", ">=0", metavar="STEPS")
    select: int = setting(1, "MODEL.pt keeps the K rounds that validate best and, at each start, runs the one whose "
                          "simulated run has the highest robustness (1: the best round alone)", ">=1", metavar="K")


@dataclass(frozen=True)
class FilterSettings(_Section):
    """The separation filter (:mod:`strelc.agents.separation`) as part of the controller: with
    ``separation`` set, fine-tuning, its exploration and validation, DAgger's screening and its
    relabelling run the filtered closed loop, and the model file records the filter, so every
    closed loop of the model applies it (docs/learning.md, "Training through the filter")."""

    SECTION: ClassVar[str] = "filter"
    separation: float | None = setting(None, "train and run the controller behind the separation filter: every "
                                       "controlled agent kept D + slack from every other at the next step (single "
                                       "integrator; unset: no filter)", ">0", metavar="D")
    slack: float = setting(1e-3, "the filter's margin kept beyond the separation", ">=0", metavar="S")
    sweeps: int = setting(3, "the filter's projection sweeps per step", ">=1", metavar="K")

    def shield(self) -> Any:
        """The :class:`strelc.agents.separation.SeparationFilter` of these settings (None: no filter)."""
        if self.separation is None:
            return None
        from strelc.agents.separation import SeparationFilter

        return SeparationFilter(self.separation, self.slack, self.sweeps)


SECTIONS: dict[str, type[Any]] = {"model": ModelSettings, "fit": FitSettings, "finetune": TuneSettings,
                                  "dagger": DaggerSettings, "filter": FilterSettings}


@dataclass(frozen=True)
class TrainSettings:
    """Everything ``strelc train`` runs with (see the module doc)."""

    model: ModelSettings = field(default_factory=ModelSettings)
    fit: FitSettings = field(default_factory=FitSettings)
    finetune: TuneSettings = field(default_factory=TuneSettings)
    dagger: DaggerSettings = field(default_factory=DaggerSettings)
    filter: FilterSettings = field(default_factory=FilterSettings)

    def __post_init__(self) -> None:
        for name, cls in SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise SettingsError(f"TrainSettings.{name} must be a {cls.__name__}, got {getattr(self, name)!r}", name)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The nested dict (what MODEL.pt keeps as ``train``, and a recipe file's tables)."""
        return asdict(self)

    def but(self, **changes: Mapping[str, Any]) -> TrainSettings:
        """These settings with some fields of some sections changed: ``s.but(fit={"epochs": 5})``."""
        return from_dict({**{k: dict(v) for k, v in self.to_dict().items()},
                          **{k: {**asdict(getattr(self, k)), **v} for k, v in changes.items()}})


def flag_of(section: str, f: Field[Any]) -> str:
    """The command-line flag of a field (see the module doc)."""
    name = f.metadata.get("flag") or (f.name if section in ("", "model", "fit") else f"{section}_{f.name}")
    return "--" + name.replace("_", "-")


def from_dict(data: Mapping[str, Any], file: str = "", text: str = "") -> TrainSettings:
    """Settings from a nested dict (a parsed recipe: ``file`` and ``text`` locate its errors); a missing
    key keeps its default, an unknown one is an error naming it."""
    sections = {}
    for name, value in data.items():
        if name not in SECTIONS:
            raise _located(SettingsError(f"unknown section '{name}' (expected one of {', '.join(SECTIONS)})"
                                         f"{did_you_mean(name, SECTIONS)}", name), file, text)
        cls = SECTIONS[name]
        if not isinstance(value, Mapping):
            raise _located(SettingsError(f"'{name}' must be a table [{name}], got {value!r}", name), file, text)
        known = {f.name for f in fields(cls)}
        for k in value:
            if k not in known:
                raise _located(SettingsError(f"unknown key '{name}.{k}' (the keys of [{name}]: "
                                             f"{', '.join(sorted(known))}){did_you_mean(k, known)}", f"{name}.{k}"),
                               file, text)
        try:
            sections[name] = cls(**value)
        except SettingsError as e:
            raise _located(e, file, text) from None
    return TrainSettings(**sections)


def _located(e: SettingsError, file: str, text: str) -> SettingsError:
    """``e`` at the line and column of its key in the recipe ``file`` (as is, without one)."""
    if not file:
        return e
    d = Diagnostic(e.message, (locate(text, e.key) or _header(text, e.key)) if text else None,
                   source=Source(file, text))
    return SettingsError(d.render(), e.key, [d])


def _header(text: str, name: str) -> Span | None:
    """Where the table ``[name]`` begins."""
    for i, line in enumerate(text.splitlines()):
        m = re.match(r"\s*\[\s*(" + re.escape(name) + r")\s*\]", line)
        if m:
            return Span(i + 1, m.start(1) + 1, i + 1, m.end(1) + 1)
    return None


def load_recipe(path: str | Path) -> TrainSettings:
    """The settings of a recipe file (one-line errors at FILE:LINE:COL)."""
    data, text = read_recipe(path)
    return from_dict(data, str(path), text)


def read_recipe(path: str | Path) -> tuple[dict[str, Any], str]:
    """A recipe's parsed tables and its text."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise SettingsError(f"{path}: error: cannot read the recipe ({e.strerror})") from e
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as e:
        from strelc.agents.scenario import toml_error  # at its line and column, as a scenario file's

        err = toml_error(str(path), text, e)
        raise SettingsError(err.message, "", err.diagnostics) from None


def recipe_text(settings: TrainSettings, only_changed: bool = True) -> str:
    """A recipe file for ``settings`` (the fields that differ from the defaults, or all; an unset one is left
    out, TOML having no null)."""
    default = TrainSettings().to_dict()
    out: list[str] = []
    for name, values in settings.to_dict().items():
        rows = [(k, v) for k, v in values.items() if v is not None and (not only_changed or v != default[name][k])]
        if rows:
            out += [*([""] if out else []), f"[{name}]", *(f"{k} = {_toml(v)}" for k, v in rows)]
    return "\n".join(out) + "\n"


def _toml(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(v)


# ----------------------------------------------------------------------------- the command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """One flag per field, grouped by section; a flag not given is absent from the namespace (so that
    a recipe's value stands), and its help shows the one default."""
    titles = {"model": "the network", "fit": "imitation", "finetune": "fine-tuning (docs/learning.md, \"Fine-tuning\")",
              "dagger": "DAgger rounds (docs/learning.md, \"DAgger\")",
              "filter": "the separation filter (docs/learning.md, \"Training through the filter\")"}
    for name, cls in SECTIONS.items():
        group = parser.add_argument_group(titles[name])
        for f in fields(cls):
            kw: dict[str, Any] = {"dest": f"{name}.{f.name}", "default": argparse.SUPPRESS,
                                  "help": f"{f.metadata['help']} (default {_shown(f.default)})"}
            base = str(f.type).split("|")[0].strip()
            if base == "bool":
                kw["action"] = argparse.BooleanOptionalAction
            else:
                kw["type"] = {"int": int, "float": float, "str": str}[base]
                if f.metadata.get("choices"):
                    kw["choices"] = f.metadata["choices"]
                else:
                    kw["metavar"] = f.metadata.get("metavar") or {"int": "N", "float": "X", "str": "NAME"}[base]
            group.add_argument(flag_of(name, f), **kw)


def _shown(v: Any) -> str:
    return "on" if v is True else "off" if v is False else "unset" if v is None else str(v)


def from_arguments(args: argparse.Namespace, recipe: str | Path | None = None) -> TrainSettings:
    """The recipe's settings (or the defaults), with every flag given on the command line over them."""
    data, text = read_recipe(recipe) if recipe is not None else ({}, "")
    base = from_dict(data, str(recipe or ""), text)
    given: dict[str, dict[str, Any]] = {}
    for dest, v in vars(args).items():
        section, _, key = dest.partition(".")
        if section in SECTIONS and key:
            given.setdefault(section, {})[key] = v
    return base.but(**given) if given else base


def defaults_of(cls: type[Any]) -> dict[str, Any]:
    """A section's defaults (for documentation and tests)."""
    return {f.name: f.default for f in fields(cls) if f.default is not MISSING}

