"""What a value at time t reads: the samples a monitor asked for t = 0..at must compute.

A node's value at t depends on its operands at t + [lo, hi] (future temporal operators and
until), at t - [lo, hi] (past ones) or at t itself (everything else, the spatial operators
included).  So the value of the whole formula at t = 0..at depends on the trace's first
``at + 1 + lookahead`` samples only, ``lookahead`` the longest chain of future windows from the
root to a signal (``hrz`` of the formula, read on the lowered graph).  A monitor asked for
``at`` cuts its trace there: ``G[0,10] (x > 0)`` at t = 0 over 1000 samples computes 11 of them.
The values are those of the whole trace: every window that a value at t <= at reads lies
inside the cut, and the cut is never shorter than the longest window (a smooth window clipped by the
end of a trace has fewer terms).
"""

from __future__ import annotations

import math

from strelc.lower import ir


def lookahead(graph: ir.Graph) -> float:
    """How many samples past t the root's value at t reads (math.inf: to the end of the trace)."""
    key = ("lookahead",)
    if key not in graph.cache:
        ext: dict[int, float] = {}
        for i in graph.live():
            n = graph[i]
            reads = max((ext[a] for a in ir.operands(n)), default=0.0)
            ahead = n.hi if isinstance(n, ir.Temporal | ir.Until) and not n.past else 0.0
            ext[i] = reads + ahead
        graph.cache[key] = ext[graph.root]
    return graph.cache[key]  # type: ignore[return-value]


def longest_window(graph: ir.Graph) -> float:
    """The largest ``hi`` of the live temporal nodes: a trace shorter than hi + 1 samples clips that
    window, which changes a smooth value (fewer repeated end samples), so a cut keeps it whole."""
    return max((n.hi for n in map(graph.__getitem__, graph.live()) if isinstance(n, ir.Temporal | ir.Until)),
               default=0.0)


def samples_needed(graph: ir.Graph, at: int, T: int) -> int:
    """The length of the trace prefix the values at t = 0..at read (at most T)."""
    ahead = lookahead(graph)
    if math.isinf(ahead) or math.isinf(longest_window(graph)):
        return T
    return min(T, max(at + 1 + math.ceil(ahead), 1 + math.ceil(longest_window(graph))))
