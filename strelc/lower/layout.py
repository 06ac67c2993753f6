"""The agents-first layout the jax evaluator runs in: node arrays (N, T, K), pair arrays (N, N, T, K),
K the batch axes flattened (1 without a batch).

Why: XLA on the CPU vectorises a fusion along its innermost axis.  In the user's layout
(*batch, T, N) that axis is the team, 7 agents in the case study, so every elementwise pass over
the node values runs mostly scalar (about 2x slower in float64 and 5x in float32 than along a long
axis).  Agents first puts the batch last (64 particles), keeps time at axis -2 (so the temporal
kernels run unchanged: they never look at the agent axis), and makes the nodes-first form of the
dense reach, (N, N, M) with M = T * K, a plain reshape.  Kernels that read the agent axis take an
``agents_first`` flag; the ones written batch-first get their inputs moved back (:func:`to_batch`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

Array = Any


def to_agents(B: Any, x: Array, pair: bool) -> Array:
    """(*batch, T, N) -> (N, T, K), or (*batch, T, N, N) -> (N, N, T, K)."""
    shape = B.shape(x)
    tail = 3 if pair else 2
    head = shape[:-tail]
    K = int(np.prod(head, dtype=np.int64))
    x = B.reshape(x, (K, *shape[-tail:]))
    return B.transpose(x, (2, 3, 1, 0) if pair else (2, 1, 0))


def to_batch(B: Any, x: Array | None, pair: bool) -> Array | None:
    """(N, T, K) -> (K, T, N), or (N, N, T, K) -> (K, T, N, N): the batch-first order the batch-first
    kernels read (None stays None); :func:`from_batch` moves their node results back."""
    if x is None:
        return None
    return B.transpose(x, (3, 2, 0, 1) if pair else (2, 1, 0))


def from_batch(B: Any, x: Array) -> Array:
    """(K, T, N) -> (N, T, K)."""
    return B.transpose(x, (2, 1, 0))


def from_agents(B: Any, x: Array, head: tuple[int, ...]) -> Array:
    """(N, T, K) -> (*head, T, N), the inverse of :func:`to_agents` for node arrays."""
    n, T, _ = B.shape(x)
    return B.reshape(B.transpose(x, (2, 1, 0)), (*head, T, n))


def restore(B: Any, values: Array, team: Array, head: tuple[int, ...]) -> tuple[Array, Array]:
    """Agents-first values (N, T, K) and team (T, K) back to the user's (*head, T, N) and (*head, T)."""
    T = B.shape(team)[0]
    return from_agents(B, values, head), B.reshape(B.transpose(team, (1, 0)), (*head, T))
