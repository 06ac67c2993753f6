"""Learning a controller from synthesis runs (the paper's Sec. IV): datasets, training, closed loop.

>>> from strelc.learn import JobSpec, generate, LocalExecutor
>>> spec = JobSpec.from_file("examples/manet/scenario.toml")
>>> generate(spec, "data/manet", range(1200), LocalExecutor())
>>> # strelc train data/manet --out manet.pt ; strelc evaluate manet.pt examples/manet/scenario.toml

The torch parts (:mod:`strelc.learn.model`, :mod:`strelc.learn.trainer`) are imported on
use, so ``import strelc.learn`` stays light; the training settings and recipes are
:mod:`strelc.learn.settings`.  See docs/learning.md.
"""

from __future__ import annotations

from strelc.learn.executors import DaskExecutor, Executor, LocalExecutor, SerialExecutor, make_executor
from strelc.learn.generate import Report, generate, summarize
from strelc.learn.jobs import KINDS, JobSpec, Solve, run_job
from strelc.learn.settings import DaggerSettings, FitSettings, ModelSettings, TrainSettings, TuneSettings, load_recipe
from strelc.learn.store import Dataset, DatasetError, load_dataset, open_dataset

__all__ = ["KINDS", "DaggerSettings", "DaskExecutor", "Dataset", "DatasetError", "Executor", "FitSettings", "JobSpec",
           "LocalExecutor", "ModelSettings", "Report", "SerialExecutor", "Solve", "TrainSettings", "TuneSettings",
           "generate", "load_dataset", "load_recipe", "make_executor", "open_dataset", "run_job", "summarize"]
