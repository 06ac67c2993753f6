"""PSO+SQP's repair: when the cost has bought an unsatisfying end, SQP again with satisfaction as a constraint.

The objective J = rho~ - cost trades robustness against cost, so with a large cost its best point
can miss the spec: on stlpy's either-or problem (control weight R = 1) an end with J = -0.865 has
exact robustness -0.070, above a satisfying end's -0.879.  The strict goal is satisfaction, the
cost second, so when the end x* is not satisfied (the exact verdict) but its robustness shortfall
is at most the cost it pays,

    -rho~(x*) <= cost(x*),

SQP runs once more from x* on

    minimise  cost(x) - rho~(x)   subject to   rho~(x) >= m   (and the problem's own constraints),

the cheapest plan satisfied with margin m on the smooth robustness (m > 0 leaves room for the gap
between the smooth and the exact max/min).  Its end replaces x* only when it satisfies the spec
(exact verdict) and the problem's constraints.  A shortfall larger than the whole cost paid is a
search failure rather than a trade, which a local repair from the same point seldom fixes, so it
is left alone (the case study's misses are of that kind: shortfalls of 0.45 to 1 against costs
below 0.02), as is an end that satisfies the spec (its controls do not change).  The problem must
say whether a point satisfies (``satisfied(x)``) and give the constraint
(``robustness_constraint(m)``, None where the cost does not split off); otherwise nothing runs.
"""

from __future__ import annotations

from typing import Any

from strelc.synth.optimize import Callback, Constrained, OptimizeResult, result_at

TRADE = 10.0  # the repair runs where the shortfall is at most this many times the cost (see the module doc)
REPAIR_MARGIN = 0.05  # m: the smooth robustness the repair asks for (beta = 50: a gap of about 0.02 on either-or)


def repaired(problem: Any, end: OptimizeResult, sqp: Any, margin: float | None, callback: Callback | None = None,
             method: str | None = None) -> OptimizeResult:
    """``end``, or the end of ``sqp.refine`` with rho~ >= ``margin`` from it where that satisfies the spec and
    ``end`` does not (see the module doc); ``info["repair"]`` says what happened when it was tried."""
    name = method or end.method
    check = getattr(problem, "satisfied", None)
    if margin is None or check is None or check(end.x):
        return end
    cost = getattr(problem, "cost", None)
    build = getattr(problem, "robustness_constraint", None)
    if cost is None or build is None:
        return end
    c = float(cost(end.x[None])[0])
    if end.fun - c > TRADE * c:  # the shortfall -rho~ = loss - cost: far above the cost, a search failure
        return _with(end, "skipped")
    con = build(margin)
    if con is None:
        return _with(end, "skipped")
    x, f, history, it = sqp.refine(Constrained(problem, (con,)), end.x, callback, name, first_iteration=end.nit)
    if not check(x):
        return _with(end, "failed", it)
    r = result_at(problem, name, x, f, end.history + [-h for h in history], end.nit + it,
                  **(end.info | {"repair": "satisfied", "repair_iterations": it}))
    if not r.feasible and end.feasible:
        return _with(end, "failed", it)
    return r


def _with(end: OptimizeResult, what: str, iterations: int = 0) -> OptimizeResult:
    end.info = end.info | {"repair": what, "repair_iterations": iterations}
    return end
