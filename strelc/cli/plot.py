"""``strelc plot SCENARIO.toml``: snapshots of a rollout (or its robustness over time) to PNG/SVG."""

from __future__ import annotations

import argparse
from typing import Any

HELP = "plot a scenario rollout: team snapshots with graphs and trajectories, or robustness over time"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", metavar="SCENARIO", help="a scenario .toml file")
    p.add_argument("--controls", metavar="FILE.npz", default=None,
                   help="controls to roll out: key 'controls' of shape (H, n_controlled, 2) (default: zeros), and "
                   "optionally 'initial' (N, 2), the initial positions (as `strelc synth` writes)")
    p.add_argument("--steps", metavar="K,K,...", default=None, help="time steps to draw (default: 4 evenly spaced)")
    p.add_argument("--robustness", action="store_true", help="plot robustness per agent over time instead")
    p.add_argument("-o", "--output", metavar="OUT", required=True, help="output file (.png, .svg or .pdf)")


def run(args: argparse.Namespace) -> int:
    from strelc.agents.plot import rollout_figures, save_figure
    from strelc.agents.scenario import load_scenario
    from strelc.diagnostics import StrelError

    scenario = load_scenario(args.scenario)
    controls, initial = (None, None) if args.controls is None else _controls(args.controls, scenario)
    steps = None
    if args.steps:
        try:
            steps = [int(s) for s in args.steps.split(",") if s.strip()]
        except ValueError as e:
            raise StrelError(f"--steps expects comma-separated integers, got '{args.steps}'") from e
    fig = rollout_figures(scenario, controls, steps, robustness=args.robustness, initial=initial)
    save_figure(fig, args.output)
    print(f"wrote {args.output}")
    return 0


def _controls(path: str, scenario: Any) -> tuple[Any, Any]:
    """The arrays ``controls``, exactly (horizon, n_controlled, 2), and ``initial`` (N, 2) or None, of ``path``."""
    import numpy as np

    from strelc.diagnostics import StrelError
    from strelc.traces import check_archive

    check_archive(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            if "controls" not in z:
                raise StrelError(f"{path}: error: no array 'controls' (keys: {', '.join(z.files)})")
            controls = np.asarray(z["controls"], dtype=np.float64)
            initial = np.asarray(z["initial"], dtype=np.float64) if "initial" in z else None
    except (OSError, ValueError, EOFError) as e:
        raise StrelError(f"{path}: error: cannot read the controls ({e})") from e
    expected = (scenario.horizon, scenario.n_controlled, 2)
    if controls.shape != expected:
        raise StrelError(f"{path}: error: controls has shape {controls.shape}, expected {expected} "
                         f"(horizon {scenario.horizon}, {scenario.n_controlled} controlled agents, 2 components)")
    if initial is not None and initial.shape != (scenario.n_agents, 2):
        raise StrelError(f"{path}: error: initial has shape {initial.shape}, expected ({scenario.n_agents}, 2)")
    return controls, initial
