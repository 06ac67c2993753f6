"""Temporal windows in time units, for a trace that carries its sampling times (docs/semantics.md,
"Time in units").

A sample j is in effect from its time until the next sample's (the last one for ever after, the
first one also before it).  The window [a, b] of a future operator at sample t holds the samples
in effect at some instant of [time[t] + a, time[t] + b] (past operators: [time[t] - b, time[t] - a]):
a contiguous, never empty range i0[t]..i1[t], computed on the host by :func:`sample_windows`.  With
time = 0, 1, 2, ... it is the step window t+[a, b] with the trace's ends held, so these kernels agree
with :mod:`strelc.lower.temporal` there; they run only when a trace has times (steps never come here).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from strelc.lower.smooth import logaddexp, masked_smax

Array = Any

#: Two times closer than this (relative to the largest |time|, at least 1) are the same instant, so
#: that time = 0.1 k reads [0, 0.3] as samples 0..3 despite 0.1 * 3 = 0.30000000000000004.
TIME_TOLERANCE = 1e-9


def sample_windows(time: np.ndarray, lo: float, hi: float, past: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(i0, i1, early), each (T,): window [lo, hi] at sample t is samples i0[t]..i1[t]; ``early[t]``
    (future windows): sample i0[t] took effect before the window opened, so until's phi1 must hold
    there too (it is in effect between t and the first instant of the window)."""
    time = np.asarray(time, dtype=np.float64)
    T = time.shape[0]
    tol = TIME_TOLERANCE * max(1.0, float(np.max(np.abs(time))))

    def in_effect(tau: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(time, tau + tol, side="right") - 1, 0, T - 1)

    with np.errstate(invalid="ignore"):  # time - inf
        if past:
            i0, i1 = in_effect(time - hi), in_effect(time - lo)
            return i0, i1, np.zeros(T, dtype=bool)
        i0, i1 = in_effect(time + lo), in_effect(time + hi)
    return i0, i1, time[i0] < time + lo - tol


def temporal_sampled(B: Any, x: Array, i0: Any, i1: Any, early: Any, *, reduce: str, beta: float | None) -> Array:
    """F/O ('max') and G/H ('min') over the samples i0[t]..i1[t] of each t: one gather (..., T, W, N),
    a masked (smooth) reduce; ``early`` is unused (the window's samples do not depend on it)."""
    del early
    i0, i1 = np.asarray(i0), np.asarray(i1)
    T = B.shape(x)[-2]
    W = int(np.max(i1 - i0)) + 1
    idx = i0[:, None] + np.arange(W)[None, :]
    mask = B.asbool((idx <= i1[:, None])[:, :, None])
    win = B.take(x, np.minimum(idx, T - 1), -2)
    if reduce == "max":
        return masked_smax(B, win, mask, -2, beta, None)
    return -masked_smax(B, -win, mask, -2, beta, None)


def until_sampled(B: Any, x1: Array, x2: Array, i0: Any, i1: Any, early: Any, *, past: bool,
                  beta: float | None) -> Array:
    """x1 U x2 (past: x1 S x2) over sampled windows: the max over witness samples s in i0[t]..i1[t] of
    min(x2(s), x1 at the samples between): t..s-1 for until (and s itself when ``early`` at s = i0[t]),
    s+1..t for since.  The smooth prefix-min is one running log-sum-exp, as in
    :func:`strelc.lower.temporal.until`; Python loop over the longest window's reach only."""
    i0, i1, early = np.asarray(i0), np.asarray(i1), np.asarray(early, dtype=bool)
    T = B.shape(x1)[-2]
    t = np.arange(T)
    reach = int(np.max(t - i0 if past else i1 - t))
    cands, valid = [], []
    pref = None  # exact: min of x1 over offsets 0..d-1; smooth: log-sum-exp of -beta x1 over them

    def joined(p: Array | None, x: Array) -> Array:
        if p is None:
            return x if beta is None else x * (-beta)
        return B.minimum(p, x) if beta is None else logaddexp(B, p, x * (-beta))

    def value(p: Array | None, x: Array) -> Array:
        if p is None:
            return x
        return B.minimum(p, x) if beta is None else -logaddexp(B, p, x * (-beta)) / beta

    for d in range(reach + 1):
        s = t - d if past else t + d
        at = np.clip(s, 0, T - 1)
        x1d, x2d = B.take(x1, at, -2), B.take(x2, at, -2)
        nxt = joined(pref, x1d)
        cand = value(pref, x2d)
        incl = (s == i0) & early
        if not past and incl.any():
            cand = B.where(B.asbool(incl[:, None]), value(nxt, x2d), cand)
        cands.append(cand)
        valid.append((s >= i0) & (s <= i1))
        pref = nxt
    mask = B.asbool(np.stack(valid, -1)[:, None, :])
    return masked_smax(B, B.stack(cands, -1), mask, -1, beta, None)
