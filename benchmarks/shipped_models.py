"""The shipped controllers (examples/manet/*.pt) on the held-out starts, with the feasible share.

    python benchmarks/shipped_models.py                      # the 275 held-out starts and 2000 more

For each shipped model: strict success (exact robustness > 0, as ``strelc evaluate`` rates it)
on the 275 held-out starts of ``strelc evaluate -n 275`` (seeds 1000000..) and on 2000 further
ones (seeds 3000000..), and the same among the starts that are not *certainly infeasible*
(``table1.certainly_infeasible``: an endDevice more than 2 + 3 x 0.2 x sqrt(2) from every router,
or too far from the goal disc).  Prints a table and writes benchmarks/results/shipped_models.json.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from table1 import certainly_infeasible

from strelc.agents import load_scenario
from strelc.learn.closed_loop import check_fits, closed_loop, initial_states, rates, score
from strelc.learn.controller import load_controller
from strelc.seeds import HELD_OUT, HELD_OUT_2

ROOT = Path(__file__).resolve().parents[1]
# the filtered models (hard-filter.pt, filter.pt) run behind the separation filter they were trained behind;
# the selections (hard-select.pt, select.pt) run the most robust of their three networks' simulated runs
MODELS = {"hard-rnn.pt": "hard.toml", "rnn.pt": "scenario.toml",
          "hard-filter.pt": "hard.toml", "filter.pt": "scenario.toml",
          "hard-select.pt": "hard.toml", "select.pt": "scenario.toml"}


def main() -> None:
    out: dict[str, dict[str, object]] = {}
    print(f"{'model':14} {'starts':>22} {'strict':>8} {'smooth':>8} {'feasible':>9} {'strict, feasible':>17}")
    for model, scen in MODELS.items():
        path = ROOT / "examples" / "manet" / model
        s = load_scenario(ROOT / "examples" / "manet" / scen)
        ctl = load_controller(path)
        check_fits(s, ctl, str(path))
        out[model] = {}
        for name, first, n in (("held-out", HELD_OUT.first, 275), ("further", HELD_OUT_2.first, 2000)):
            q0 = initial_states(s, range(first, first + n))
            sc = score(s, closed_loop(s, ctl, q0)[0])
            feasible = np.array([not certainly_infeasible(s, q) for q in q0])
            r = rates(sc["robustness"], sc["exact_robustness"], sc["satisfied"])
            r_feasible = float(np.mean(sc["exact_robustness"][feasible] > 0))
            out[model][name] = {**r, "seeds": [first, first + n - 1], "feasible": int(feasible.sum()),
                                "success_rate_feasible": r_feasible}
            print(f"{model:14} {f'{n} from {first}':>22} {r['success_rate']:8.2%} {r['success_rate_smooth']:8.2%} "
                  f"{int(feasible.sum()):9d} {r_feasible:17.2%}")
    path = Path(__file__).parent / "results" / "shipped_models.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
