"""``[semantics] ball``: the capacity of the sparse (ball) forms a scenario's torch and jax monitors take.

The ball forms of reach, somewhere and everywhere hold, per agent and step, the agents within the
reach's distance bound (``Params.ball`` slots, docs/lowering.md) instead of the whole team, and move
the sorted-pivot sweep to the host: a jax program that does not grow with the cube of the team.  A
row that needs more slots than the capacity is an error naming the capacity it needs
(:class:`strelc.lower.spatial_sparse.BallOverflow`), never a truncated value; synthesis's objective
catches it, grows the capacity and compiles again (:mod:`strelc.synth.problem`).

``ball = K`` fixes the capacity; ``ball = "auto"`` keeps the dense forms below
:data:`AUTO_MIN_AGENTS` agents and above sizes the capacity by probing the scenario: the largest
ball over rollouts from its start (and a few sampled starts) with zero controls and with every
controlled agent steered in a straight line to the team's centroid (the tightest plausible
gathering), plus a quarter, at most the team.  Unset, jax keeps the dense forms and eager torch sizes
the ball by the data from 200 agents (``BALL_MIN_N``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, Literal, Protocol

import numpy as np

if TYPE_CHECKING:
    from strelc.agents.scenario import Scenario

AUTO = "auto"
BallRequest = int | Literal["auto"] | None
#: ``ball = "auto"`` keeps the dense forms below this many agents (benchmarks/synth_scale.py --ball).
AUTO_MIN_AGENTS = 64
MARGIN = 1.25  # the capacity over the largest ball seen (probe or overflow)
PROBE_STARTS = 4  # sampled starts probed besides the fixed one, when the scenario has a sampler


def grown(need: int, n_agents: int) -> int:
    """The capacity for a largest ball of ``need``: a quarter more, at most the team."""
    return min(n_agents, max(need, math.ceil(MARGIN * need)))


class Regrowable(Protocol):
    """A compiled consumer of a scenario's monitor that can compile again at another capacity."""

    scenario: Scenario
    ball: int | None
    regrown: int

    def _build(self) -> None: ...


def regrowing(owner: Regrowable, call: Callable[[], Any]) -> Any:
    """``call()``; after a ball overflow inside it, ``owner.ball`` grows to what the failing call needs
    (:func:`grown`), ``owner._build()`` compiles again and the call is repeated: a capacity too small
    costs a compilation, never a wrong value.  Any other error, or an overflow with the dense forms,
    propagates."""
    from strelc.lower.spatial_sparse import ball_overflow_need

    while True:
        try:
            with _quiet_overflow():
                return call()
        except Exception as e:
            need = ball_overflow_need(e)
            if need is None or owner.ball is None or need <= owner.ball:
                raise
            owner.ball = grown(need, owner.scenario.n_agents)
            owner.regrown += 1
            owner._build()


class _DropOverflow(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        from strelc.lower.spatial_sparse import BallOverflow

        return not (record.exc_info and isinstance(record.exc_info[1], BallOverflow))


@contextmanager
def _quiet_overflow() -> Iterator[None]:
    """jax logs every exception of a host callback with its traceback before re-raising it: not a ball
    overflow, which :func:`regrowing` handles."""
    log, drop = logging.getLogger("jax._src.callback"), _DropOverflow()
    log.addFilter(drop)
    try:
        yield
    finally:
        log.removeFilter(drop)


def capacity(scenario: Scenario, request: BallRequest) -> int | None:
    """The ``Params.ball`` a torch or jax monitor of ``scenario`` takes for ``request`` (None: the dense
    forms, or torch's own sizing)."""
    if request is None or isinstance(request, int):
        return request
    if scenario.n_agents < AUTO_MIN_AGENTS:
        return None
    return grown(probe(scenario), scenario.n_agents)


def probe(scenario: Scenario) -> int:
    """The largest ball the scenario's reaches need over the probe rollouts (module doc): eager torch
    (or jax) with a capacity of the whole team, which every row fits, each call recording its need."""
    from strelc.agents.rollout import heading_controls
    from strelc.lower.spatial_sparse import ball_needs

    starts = [np.asarray(scenario.initial, dtype=np.float64)]
    if scenario.sampler is not None:
        starts += list(scenario.sample_initial(PROBE_STARTS, seed=0))
    backend = _eager()
    monitor = scenario.monitor(backend, ball=scenario.n_agents)
    c = list(scenario.controlled)
    limit = float(np.max(np.abs(scenario.dynamics.bounds.hi))) if scenario.dynamics.bounds is not None else 1.0
    from strelc.backends import get_backend

    B = get_backend(backend)
    with ball_needs() as needs, B.float64():
        for q0 in starts:
            centre = np.broadcast_to(q0.mean(axis=0), (len(c), 2))
            lines = heading_controls(scenario, centre, scenario.horizon, limit=limit, initial=q0)
            for u in (scenario.zero_controls(), lines):
                monitor(scenario.rollout(B.asarray(u), initial=B.asarray(q0)))  # float64 arrays of the backend
    return max(needs, default=1)


def _eager() -> str:
    """torch where installed (eager: no compilation for a probe), else jax."""
    try:
        import torch  # noqa: F401
    except ImportError:
        return "jax"
    return "torch"

