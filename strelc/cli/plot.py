"""``strelc plot SCENARIO.toml | TRACE.npz --spec SPEC``: snapshots, robustness over time, or an animation.

A scenario is rolled out (zero controls, or ``--controls``); a recorded trace is drawn as it is,
each agent coloured by the spec's verdict at t = 0 (docs/agents.md).
"""

from __future__ import annotations

import argparse
from typing import Any

from strelc.cli._semantics import add_param_argument

HELP = "plot a scenario rollout or a recorded trace: team snapshots, robustness over time, or an animation"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="SCENARIO|TRACE", help="a scenario .toml file, or a recorded trace .npz "
                   "(with --spec)")
    p.add_argument("--controls", metavar="FILE.npz", default=None,
                   help="controls to roll out: key 'controls' of shape (H, n_controlled, 2) (default: zeros), and "
                   "optionally 'initial' (N, 2), the initial positions (as `strelc synth` writes)")
    p.add_argument("--spec", metavar="SPEC", default=None, help="the .strel file whose verdict colours a trace's "
                   "agents (needed for a trace)")
    p.add_argument("--spec-name", metavar="NAME", default=None, help="which spec of the file (default: the last)")
    add_param_argument(p)
    p.add_argument("--xy", metavar="A,B", default="x,y", help="the two signals of a trace that give the positions "
                   "(default x,y)")
    p.add_argument("--steps", metavar="K,K,...", default=None, help="time steps to draw (default: 4 evenly spaced)")
    p.add_argument("--robustness", action="store_true", help="plot robustness per agent over time instead")
    p.add_argument("--animate", metavar="OUT.gif", default=None, help="also write an animation, one frame per step")
    p.add_argument("-o", "--output", metavar="OUT", default=None, help="output file (.png, .svg or .pdf)")


def run(args: argparse.Namespace) -> int:
    from strelc.agents.plot import check_animation_path, save_animation, save_figure
    from strelc.diagnostics import StrelError

    if args.output is None and args.animate is None:
        raise StrelError("nothing to write: give -o OUT (.png, .svg, .pdf) and/or --animate OUT.gif")
    if args.animate is not None:
        check_animation_path(args.animate)
    steps = None
    if args.steps:
        try:
            steps = [int(s) for s in args.steps.split(",") if s.strip()]
        except ValueError as e:
            raise StrelError(f"--steps expects comma-separated integers, got '{args.steps}'") from e
    if args.input.endswith(".npz"):
        figure, animation = _trace(args, steps)
    else:
        figure, animation = _scenario(args, steps)
    if args.output is not None:
        save_figure(figure(), args.output)
        print(f"wrote {args.output}")
    if args.animate is not None:
        save_animation(animation(), args.animate)
        print(f"wrote {args.animate}")
    return 0


def _scenario(args: argparse.Namespace, steps: list[int] | None) -> tuple[Any, Any]:
    from strelc.agents.plot import rollout_animation, rollout_figures
    from strelc.agents.scenario import load_scenario
    from strelc.diagnostics import StrelError

    if args.spec is not None or args.params:
        raise StrelError(f"{'--spec' if args.spec is not None else '--param'} is for a recorded trace; a scenario "
                         "names its spec and the spec's parameters in [spec]")
    scenario = load_scenario(args.input)
    controls, initial = (None, None) if args.controls is None else _controls(args.controls, scenario)
    return (lambda: rollout_figures(scenario, controls, steps, robustness=args.robustness, initial=initial),
            lambda: rollout_animation(scenario, controls, initial))


def _trace(args: argparse.Namespace, steps: list[int] | None) -> tuple[Any, Any]:
    from strelc.agents.trace_plot import trace_animation, trace_figures
    from strelc.checker import load
    from strelc.cli._semantics import chosen_specs
    from strelc.diagnostics import StrelError
    from strelc.lower.monitor import compile_monitor
    from strelc.traces import load_npz, trace_error

    if args.spec is None:
        raise StrelError(f"plotting the trace {args.input} needs --spec SPEC.strel (whose verdict colours the agents)")
    if args.controls is not None:
        raise StrelError("--controls is for a scenario; a recorded trace already holds its positions")
    xy = tuple(s.strip() for s in args.xy.split(","))
    if len(xy) != 2 or not all(xy):
        raise StrelError(f"--xy expects two signal names, A,B, got '{args.xy}'")
    program = load(args.spec)
    spec = chosen_specs(program, args, every=False)[0]
    monitor = compile_monitor(program, spec=spec.name, params=dict(spec.args) if spec.params else None)
    trace = load_npz(args.input, program.decls, monitor.requirements)
    try:
        monitor(trace)
    except StrelError as e:
        raise trace_error(args.input, e.message) from None
    pair = (xy[0], xy[1])
    return (lambda: trace_figures(trace, monitor, steps, robustness=args.robustness, xy=pair),
            lambda: trace_animation(trace, monitor, pair))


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
