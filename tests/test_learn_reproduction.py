"""The full reproduction of the paper's learning experiment (minutes; run with -m slow).

1200 PSO+SQP runs, the LSTM trained on the kept ones (and fine-tuned), closed loop from 275
held-out initial states next to PSO+SQP on the same states; docs/results.md reports the numbers.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from strelc.cli import main

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = str(ROOT / "examples" / "manet" / "scenario.toml")


@pytest.mark.slow
def test_reproduce_the_learning_experiment(tmp_path: Path) -> None:
    t0 = time.perf_counter()
    assert main(["dataset", SCENARIO, "-n", "1200", "--out", str(tmp_path / "ds"), "--quiet"]) == 0
    dataset_seconds = time.perf_counter() - t0
    assert main(["train", str(tmp_path / "ds"), "--out", str(tmp_path / "m.pt"), "--finetune", "400", "--quiet"]) == 0
    assert main(["evaluate", str(tmp_path / "m.pt"), SCENARIO, "-n", "275", "--compare", "--quiet",
                 "--out", str(tmp_path / "eval")]) == 0
    s = json.loads((tmp_path / "eval" / "summary.json").read_text())
    print(json.dumps({"dataset_seconds": dataset_seconds, **s}, indent=1))
    assert s["held_out"] and s["n"] == 275
    assert s["success_rate"] >= s["compare"]["success_rate"]  # measured: 0.5 against 0.22 (docs/results.md)
    assert s["ms_per_step"] < 1.0 and s["batched"]["ms_per_team_step"] < 0.1
