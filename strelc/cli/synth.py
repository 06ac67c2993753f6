"""``strelc synth SCENARIO.toml``: solve the scenario's control-synthesis problem and write the run.

Writes DIR/summary.json, DIR/trace.npz (re-check it with ``strelc monitor SPEC DIR/trace.npz``),
DIR/controls.npz (``strelc plot SCENARIO --controls DIR/controls.npz``) and DIR/trajectory.png,
each atomically, only after the run has finished (Ctrl-C leaves no partial file).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from strelc.agents.ball import BallRequest

HELP = "synthesise controls that satisfy the scenario's spec (PSO, SQP, SCP, their chains, L-BFGS); write the run"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from strelc.synth import AUTO, METHODS
    from strelc.synth.auto import AUTO_MAX_DIM

    p.add_argument("scenario", metavar="SCENARIO", help="a scenario .toml file")
    p.add_argument("--method", default=AUTO, metavar="|".join((AUTO, *METHODS)),
                   help=f"optimiser (default: auto, which picks pso+sqp, the paper's two-stage method, up to "
                        f"{AUTO_MAX_DIM} decision variables and pso-knots+lbfgs above, and says which)")
    p.add_argument("--seed", type=int, default=None,
                   help="draw the initial state from the scenario's [initial.random] sampler with this seed, when it "
                        "has one (otherwise the fixed start is kept); also the optimiser's seed by default")
    p.add_argument("--optimizer-seed", type=int, default=None, metavar="N",
                   help="seed of the optimiser's randomness (PSO's swarm, --start random); default: --seed")
    p.add_argument("--start", choices=("zero", "heading", "random"), default=None,
                   help="where sqp, scp and lbfgs start: zero controls (default), straight lines towards the goal "
                        "region the spec states, or a draw from the search box")
    p.add_argument("--backend", choices=("jax", "torch"), default="jax", help="autodiff backend (default: jax)")
    p.add_argument("--ball", default=None, metavar="N|auto|dense",
                   help="capacity of the sparse spatial forms (agents within a reach's bound of one agent), 'auto' "
                        "to size it by the scenario, 'dense' for the dense forms (default: the scenario's "
                        "[semantics] ball)")
    p.add_argument("--particles", type=int, default=None,
                   help="PSO swarm size (default: 64; 32 below 32 decision variables)")
    p.add_argument("--iterations", type=int, default=None, help="iterations of the (first-stage) method")
    p.add_argument("--no-plot", action="store_true", help="skip DIR/trajectory.png")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--require-satisfied", action="store_true",
                   help="exit with status 3 when the run does not satisfy the spec (the files are written all the "
                        "same; without it an unsatisfied run exits 0)")
    p.add_argument("--verbose", action="store_true",
                   help="let the convex solvers of scp and pso+scp print (OSQP, Clarabel); silent without it")
    p.add_argument("--out", metavar="DIR", required=True, help="output directory (created if needed)")


def _ball(v: str) -> BallRequest:
    from strelc.agents.ball import AUTO
    from strelc.synth.problem import SynthError

    if v in (AUTO, "dense"):
        return None if v == "dense" else "auto"
    if not v.isdigit() or int(v) < 1:
        raise SynthError(f"--ball takes a positive whole number of agents, 'auto' or 'dense', got '{v}'")
    return int(v)


def _forms(form: str) -> str:
    return "dense spatial forms" if form == "dense" else f"sparse spatial forms ({form})"


def _options(args: argparse.Namespace, method: str) -> dict[str, Any]:
    from strelc.synth import PSO, SCP, SQP
    from strelc.synth.problem import SynthError

    if args.verbose and args.method not in ("scp", "pso+scp"):
        raise SynthError(f"--verbose applies to scp and pso+scp (their convex solvers), not to {args.method}")
    for name in ("particles", "iterations"):
        v = getattr(args, name)
        if v is not None and v < 1:
            raise SynthError(f"--{name} must be a positive integer, got {v}")
    pso: dict[str, Any] = {}
    if args.particles is not None:
        pso["particles"] = args.particles
    if args.iterations is not None:
        pso["iterations"] = args.iterations
    if method == "pso":
        return pso
    if method == "pso+sqp":
        return {"pso": PSO(**pso), "sqp": SQP()} if pso else {}
    if method == "pso+scp":
        return {"pso": PSO(**pso), "scp": SCP(verbose=args.verbose)} if pso or args.verbose else {}
    if method == "pso-knots+lbfgs":
        return {"pso": PSO(**pso)} if pso else {}
    if args.particles is not None:
        raise SynthError(f"--particles applies to pso, pso+sqp, pso+scp and pso-knots+lbfgs, not to {method}")
    out: dict[str, Any] = {"iterations": args.iterations} if args.iterations is not None else {}
    return out | ({"verbose": True} if args.verbose else {})


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from strelc.agents.scenario import load_scenario
    from strelc.synth import AUTO, METHODS, Problem, choose, get_method, solve
    from strelc.synth.problem import SynthError
    from strelc.synth.starts import start_point
    from strelc.traces import atomic_write, save_npz

    if args.method not in METHODS and args.method != AUTO:
        raise SynthError(f"unknown method '{args.method}' (expected one of: {', '.join((AUTO, *METHODS))})")
    if args.start is not None and args.method not in ("sqp", "scp", "lbfgs"):
        hint = "name one with --method" if args.method == AUTO else "PSO draws its own swarm"
        raise SynthError(f"--start applies to sqp, scp and lbfgs, not to {args.method} ({hint})")
    scenario = load_scenario(args.scenario)
    if args.ball is not None:
        import dataclasses

        scenario = dataclasses.replace(scenario, ball=_ball(args.ball), _monitors={})
    draw = args.seed is not None and scenario.sampler is not None
    problem = Problem.from_scenario(scenario, seed=args.seed if draw else None, backend=args.backend)
    opt_seed = args.optimizer_seed if args.optimizer_seed is not None else args.seed
    method, why = args.method, None
    if method == AUTO:
        method, why = choose(problem.dim)
    opt = get_method(method, **_options(args, method))
    x0 = None if args.start is None else start_point(problem, args.start, opt_seed)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SynthError(f"{out}: cannot create the output directory ({e.strerror})") from e

    quiet = args.quiet
    if not quiet:
        picked = f" (auto: {why})" if why else f", {problem.dim} decision variables"
        print(f"{scenario.name}: {opt.name}{picked}, backend {args.backend}, {_forms(problem.objective.form)} "
              "(compiling ...)", file=sys.stderr)
    bar, callback = _progress(opt, quiet)
    try:
        result = solve(problem, opt, seed=opt_seed, callback=callback, x0=x0)
    finally:
        if bar is not None:
            bar.close()

    verdict = "satisfied" if result.satisfied else "NOT satisfied"
    if scenario.limits:
        verdict += ("; constraints hold" if result.constraints_satisfied
                    else f"; constraints VIOLATED (by {result.constraint_violation:.3g})")
    start = "fixed start" if result.seed is None else f"seed {result.seed}"
    if opt_seed is not None and opt_seed != result.seed:
        start += f", optimiser seed {opt_seed}"
    name = result.method if why is None else f"auto: {result.method}"
    if result.info.get("spatial", "dense") != "dense":
        name += f", {result.info['spatial']}"
    print(f"{scenario.name} [{name}, {start}]: {verdict}; robustness {fixed(result.robustness)} "
          f"(smooth), {fixed(result.exact_robustness)} (exact); cost {fixed(result.cost)}; {result.seconds:.3f} s "
          f"(+ {result.compile_seconds:.1f} s compile)")
    summary = result.summary() | {"scenario": str(scenario.path), "backend": args.backend,
                                  "initial": problem.initial.tolist(), "optimizer_seed": opt_seed,
                                  "start": args.start or "zero"} | ({"auto": why} if why else {})
    atomic_write(out / "controls.npz", lambda f: np.savez(f, controls=result.controls, initial=problem.initial,
                                                          states=np.asarray(result.trace.states)))
    save_npz(out / "trace.npz", result.trace.as_trace())
    if not args.no_plot:
        _plot(scenario, result, problem.initial, out / "trajectory.png")
    atomic_write(out / "summary.json", lambda f: f.write(json.dumps(summary, indent=2) + "\n"), mode="w")
    print(f"wrote {out}/summary.json, trace.npz, controls.npz" + ("" if args.no_plot else ", trajectory.png"))
    if args.require_satisfied and not result.satisfied:
        from strelc.cli import ExitCode

        return ExitCode.NOT_SATISFIED
    return 0


def fixed(x: float, digits: int = 4) -> str:
    """``x`` with ``digits`` decimals; an exact zero (-0.0, e.g. -tanh(0)) prints without a sign."""
    return f"{float(x) + 0.0:.{digits}f}"


def _progress(opt: Any, quiet: bool) -> tuple[Any, Any]:
    """A tqdm bar over the method's iterations (best objective J in the postfix), or nothing."""
    if quiet:
        return None, None
    from tqdm import tqdm

    stages = (opt, getattr(opt, "pso", None), getattr(opt, "sqp", None), getattr(opt, "scp", None),
              getattr(opt, "lbfgs", None), *getattr(opt, "stages", ()))
    total = sum(getattr(m, "iterations", 0) for m in stages if m is not None) or None
    bar = tqdm(total=total, desc=opt.name, unit="it", file=sys.stderr, leave=False, dynamic_ncols=True,
               disable=None)  # None: off when stderr is not a terminal

    def callback(p: Any) -> None:
        bar.n = p.iteration
        bar.set_postfix_str(f"best J {p.best:.4f}, {p.evaluations} evals", refresh=False)
        bar.refresh()

    return bar, callback


def _plot(scenario: Any, result: Any, initial: Any, path: Path) -> None:
    from strelc.agents.plot import rollout_figures, save_figure

    H = scenario.horizon
    steps = sorted({0, H // 3, (2 * H) // 3, H})
    title = (f"{scenario.name}: {result.method}, robustness {fixed(result.robustness)} smooth, "
             f"{fixed(result.exact_robustness)} exact ({'satisfied' if result.satisfied else 'violated'})")
    save_figure(rollout_figures(scenario, result.controls, steps, initial=initial, title=title), path)
