"""Semantics configuration: one frozen value picked at lowering time, never threaded as kwargs."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

from strelc.diagnostics import StrelError

SemanticsName = Literal["boolean", "robust", "counting"]
RouteCount = Literal["targets", "simple"]
EmptySet = Literal["definition", "finite"]
SEMANTICS: tuple[str, ...] = ("boolean", "robust", "counting")
#: The edge attribute holding each pair's signed link margin (> 0 exactly on the edges of the step),
#: read by the counting reach when ``Params.k_link`` is set (strelc.agents.graphs computes it).
LINK_EDGE = "margin"


@dataclass(frozen=True)
class Params:
    """Parameters of the semantics (docs/semantics.md gives the equation of each).

    * ``semantics``: ``boolean`` (verdicts), ``robust`` (the original STREL robustness,
      paper eq. (2)) or ``counting`` (the paper's counting robustness, eqs. (9)-(13)).
    * ``beta``: temperature of the smooth max/min (log-sum-exp); ``None`` means exact
      max/min.  Error of one smooth max over n values is at most ln(n)/beta.
    * ``rho_max``: robustness of an attribute atom, iota(p) = +-rho_max.
    * ``k_d``, ``k_R``, ``k_ag``: slopes of sigma_dist, sigma_routes, sigma_ag.
    * ``route_count``: what R+ / R- count — ``targets`` (one best route per reachable
      agent, polynomial, the default) or ``simple`` (every simple route, exponential,
      for small teams only).
    * ``empty``: the value of a spatial max over no admissible route — ``definition`` (-inf, and
      +inf for the min of ``everywhere``, as in docs/semantics.md) or ``finite`` (the finite,
      negative E of docs/semantics.md, "Empty sets", which keeps a gradient for optimisation).
      ``None`` picks per semantics (:func:`default_empty`): ``definition`` for the exact boolean
      and robust semantics, ``finite`` for smooth (beta set) and counting.
    * ``k_link``: weight of the link-margin term of the counting reach (beyond the paper,
      docs/semantics.md, "Link margins"): a violated reach is lifted to its best route over the
      pairs of agents, a missing link scoring k_link times its rule's signed margin; ``None``
      (the default) is the paper's counting reach.  The trace then carries the edge attribute
      :data:`LINK_EDGE`.
    * ``ball``: not semantics but a form's size: the most agents within a reach's distance bound
      of one agent at one step (itself included).  Given, a traced backend (jax) takes the ball
      form of reach, somewhere and everywhere, whose memory grows with this capacity instead of
      with the team squared (docs/lowering.md); a row that needs more is an error naming the
      capacity it needs.  None: jax keeps the dense forms (eager torch sizes the ball by the data).
    """

    semantics: SemanticsName = "robust"
    beta: float | None = None
    rho_max: float = 1.0
    k_d: float = 2.0
    k_R: float = 1.0
    k_ag: float = 1.0
    route_count: RouteCount = "targets"
    empty: EmptySet | None = None
    k_link: float | None = None
    ball: int | None = None

    def __post_init__(self) -> None:
        if self.semantics not in SEMANTICS:
            raise StrelError(f"unknown semantics '{self.semantics}' (expected one of: {', '.join(SEMANTICS)})")
        if self.beta is not None and not self.beta > 0:
            raise StrelError(f"beta must be a positive number or None, got {self.beta!r}")
        if not self.rho_max > 0:
            raise StrelError(f"rho_max must be positive, got {self.rho_max!r}")
        for k in ("k_d", "k_R", "k_ag"):
            if not getattr(self, k) > 0:
                raise StrelError(f"{k} must be positive, got {getattr(self, k)!r}")
        if self.route_count not in ("targets", "simple"):
            raise StrelError(f"route_count must be 'targets' or 'simple', got {self.route_count!r}")
        if self.k_link is not None:
            if not self.k_link > 0:
                raise StrelError(f"k_link must be a positive number or None, got {self.k_link!r}")
            if self.semantics != "counting":
                raise StrelError(f"k_link is an option of the counting semantics, not of '{self.semantics}'")
        if self.ball is not None and (isinstance(self.ball, bool) or not isinstance(self.ball, int) or self.ball < 1):
            raise StrelError(f"ball must be a positive whole number of agents or None, got {self.ball!r}")
        if self.empty not in (None, "definition", "finite"):
            raise StrelError(f"empty must be 'definition' or 'finite', got {self.empty!r}")

    def with_(self, **changes: object) -> Params:
        return replace(self, **changes)  # type: ignore[arg-type]

