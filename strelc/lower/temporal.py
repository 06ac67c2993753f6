"""Temporal kernels: windowed (smooth) max/min, until and since along the time axis (-2).

A finite trace is extended by holding its last sample (future operators) or its first sample
(past operators), so every window is full; values are exact whenever the window lies inside
the trace, i.e. for t + hi <= T - 1 (future) or t - hi >= 0 (past).  ``hrz(phi)`` says how
many steps a trace needs for the value at t = 0 to be exact.  An unbounded ``hi`` is clipped to
the last index that can still change the value (T - 1 offsets).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from strelc.lower.forms import Form, always, select
from strelc.lower.smooth import logaddexp, smax, smin

Array = Any


def _offsets(T: int, lo: int, hi: float) -> tuple[int, int]:
    """The window [lo, hi] with an infinite or over-long ``hi`` clipped to what the trace can show."""
    if lo < 0 or hi < lo:
        raise ValueError(f"bad time window [{lo}, {hi}]")
    top = max(lo, T - 1)
    h = top if (math.isinf(hi) or hi > top) else int(hi)
    return int(lo), h


def _index(T: int, lo: int, hi: int, past: bool) -> np.ndarray:
    """(T, W) indices t +- k, k in [lo, hi], clipped into [0, T-1] (holds the edge sample); static."""
    t = np.arange(T)[:, None]
    k = np.arange(lo, hi + 1)[None, :]
    return np.clip(t - k if past else t + k, 0, T - 1)


@dataclass(frozen=True)
class WindowProblem:
    """What the window forms choose by: the trace length, the window, smooth or exact."""

    T: int
    lo: int
    hi: int
    beta: float | None


def temporal(B: Any, x: Array, lo: int, hi: float, *, past: bool, reduce: str, beta: float | None,
             force_form: str | None = None) -> Array:
    """Windowed ``reduce`` ('max' for F/O, 'min' for G/H) over t+[lo,hi] (future) or t-[lo,hi] (past).

    The meaning is :func:`strelc.lower.definitions.temporal_definition`; the forms are ``TEMPORAL_FORMS``.
    """
    if reduce not in ("max", "min"):
        raise ValueError(f"unknown reduce {reduce!r}")
    T = B.shape(x)[-2]
    lo, hi = _offsets(T, lo, hi)
    form = select(TEMPORAL_FORMS, WindowProblem(T, lo, hi, beta), B, force_form)
    return form.run(B, x, lo, hi, past, reduce, beta)


def _one_sample(B: Any, x: Array, lo: int, hi: int, past: bool, reduce: str, beta: float | None) -> Array:
    """A window of one offset: a shifted copy."""
    return B.take(x, _index(B.shape(x)[-2], lo, hi, past)[:, 0], -2)


def _windows(B: Any, x: Array, lo: int, hi: int, past: bool, reduce: str, beta: float | None) -> Array:
    """Every window gathered, (..., T, W, N), and reduced (smooth: W exponentials per window)."""
    win = B.take(x, _index(B.shape(x)[-2], lo, hi, past), -2)
    return smax(B, win, -2, beta) if reduce == "max" else smin(B, win, -2, beta)


def _sliding(B: Any, x: Array, lo: int, hi: int, past: bool, reduce: str, beta: float | None) -> Array:
    """Exact windows as one sliding max (``B.sliding_max``, torch's max_pool1d) over the trace with its
    edge sample held (one gather of T + hi - lo samples): no (T, W) window array."""
    T = B.shape(x)[-2]
    held = B.take(x, np.clip(np.arange(-hi, T - lo) if past else np.arange(lo, T + hi), 0, T - 1), -2)
    if reduce == "max":
        return B.sliding_max(held, hi - lo + 1)
    return -B.sliding_max(-held, hi - lo + 1)


def _count_matrix(B: Any, x: Array, lo: int, hi: int, past: bool, reduce: str, beta: float | None) -> Array:
    """Smooth windows as one (T, T) count-matrix product (:func:`_window_lse`), guarded: where a
    window's largest term is not a normal number the dense windows run instead (``B.guarded``)."""
    assert beta is not None
    return B.guarded(lambda: _window_lse(B, x, lo, hi, past, reduce, beta),
                     lambda: _windows(B, x, lo, hi, past, reduce, beta))


#: The window forms, first match wins.
TEMPORAL_FORMS: tuple[Form, ...] = (
    Form("one_sample", lambda p, B: p.lo == p.hi, _one_sample),
    Form("count_matrix", lambda p, B: p.beta is not None, _count_matrix),
    Form("sliding", lambda p, B: p.beta is None and B.sliding_windows, _sliding),
    Form("windows", always, _windows),
)


def _window_lse(B: Any, x: Array, lo: int, hi: int, past: bool, reduce: str, beta: float) -> tuple[Array, Array]:
    """The smooth window as one exponential per sample: (value, ok).

    With c the largest beta*(+-x) of each agent's trace (out of the gradient), the window sums
    S_t = sum_k e^{beta (+-x(t+-k)) - c} are one (T, T) count-matrix product, so a window costs no
    exponential of its own (W per window in :func:`temporal`'s dense form).  Exact while the
    largest term of every window is a normal number (S_t well above the dtype's tiny); ``ok``
    says so, else the caller takes the dense form (far-apart values, e.g. spread > 700/beta in
    float64, or non-finite samples).
    """
    T = B.shape(x)[-2]
    sign = 1.0 if reduce == "max" else -1.0
    y = x * (sign * beta)
    c = B.stop_gradient(B.expand_dims(B.max(y, -2), -2))
    e = B.exp(y - c)
    S = B.matmul(B.asarray(_counts(T, lo, hi, past), like=x), e)
    ok = S > B.tiny(x) ** 0.9
    S = B.where(ok, S, S * 0.0 + 1.0)  # the unused entries stay finite (no NaN gradient)
    return (B.log(S) + c) * (sign / beta), ok


def _counts(T: int, lo: int, hi: int, past: bool) -> np.ndarray:
    """C[t, s]: how many k in [lo, hi] have clip(t +- k) = s (the held end samples count repeatedly)."""
    s = _index(T, lo, hi, past)
    C = np.zeros((T, T))
    np.add.at(C, (np.broadcast_to(np.arange(T)[:, None], s.shape), s), 1.0)
    return C


def until(B: Any, x1: Array, x2: Array, lo: int, hi: float, *, past: bool, beta: float | None,
          force_form: str | None = None) -> Array:
    """x1 U[lo,hi] x2 at t = max_{k in [lo,hi]} min(x2(t+k), min_{0<=j<k} x1(t+j)) (phi1 on [t, t'));
    since mirrors it with t-k, t-j (phi1 on (t', t]).  The smooth min over the growing prefix is
    kept exactly as one log-sum-exp over the set (running logaddexp), so the error bound is that
    of one smin and one smax.  The forms are ``UNTIL_FORMS``.
    """
    T = B.shape(x1)[-2]
    lo, hi = _offsets(T, lo, hi)
    form = select(UNTIL_FORMS, WindowProblem(T, lo, hi, beta), B, force_form)
    return form.run(B, x1, x2, lo, hi, past, beta)


def _until_unrolled(B: Any, x1: Array, x2: Array, lo: int, hi: int, past: bool, beta: float | None) -> Array:
    """Python loop over the window length; the candidates stacked and reduced once."""
    T = B.shape(x1)[-2]
    t = B.arange(T, like=x1)
    cands = []
    pref = None  # exact: running min of x1; smooth: running log-sum-exp of -beta x1
    for k in range(hi + 1):
        x2k = B.take(x2, B.clip(t - k if past else t + k, 0, T - 1), -2)
        if k >= lo:
            if pref is None:
                cands.append(x2k)
            elif beta is None:
                cands.append(B.minimum(x2k, pref))
            else:
                cands.append(-logaddexp(B, pref, x2k * (-beta)) / beta)
        x1k = B.take(x1, B.clip(t - k if past else t + k, 0, T - 1), -2)
        if pref is None:
            pref = x1k if beta is None else x1k * (-beta)
        elif beta is None:
            pref = B.minimum(pref, x1k)
        else:
            pref = logaddexp(B, pref, x1k * (-beta))
    if len(cands) == 1:
        return cands[0]
    return smax(B, B.stack(cands, -1), -1, beta)


def _until_loop(B: Any, x1: Array, x2: Array, lo: int, hi: int, past: bool, beta: float | None) -> Array:
    """The same terms folded in ``B.loop`` (jax: one fori_loop body), so the traced program does not
    grow with the window: the prefix as a running min (smooth: log-sum-exp of -beta x1), the
    candidates as a running max (smooth: log-sum-exp of beta c)."""
    T = B.shape(x1)[-2]
    t = B.arange(T, like=x1)

    def at(x: Array, k: Any) -> Array:
        return B.take(x, B.clip(t - k if past else t + k, 0, T - 1), -2)

    def scaled(v: Array) -> Array:  # a prefix term
        return v if beta is None else v * (-beta)

    def fold(p: Array, v: Array) -> Array:
        return B.minimum(p, v) if beta is None else logaddexp(B, p, v)

    def cand(p: Array, v: Array) -> Array:  # min(x2k, prefix), in beta units when smooth
        return B.minimum(v, p) if beta is None else -logaddexp(B, p, v * (-beta))

    def best(a: Array, c: Array) -> Array:
        return B.maximum(a, c) if beta is None else logaddexp(B, a, c)

    pref = scaled(at(x1, 0))
    if lo == 0:
        acc = at(x2, 0) if beta is None else at(x2, 0) * beta
        first = 1
    else:
        if lo > 1:
            pref = B.loop(lo - 1, lambda i, p: fold(p, scaled(at(x1, i + 1))), pref)
        acc = cand(pref, at(x2, lo))
        pref = fold(pref, scaled(at(x1, lo)))
        first = lo + 1

    def step(i: Any, carry: tuple[Array, Array]) -> tuple[Array, Array]:
        p, a = carry
        k = i + first
        return fold(p, scaled(at(x1, k))), best(a, cand(p, at(x2, k)))

    if hi >= first:
        pref, acc = B.loop(hi - first + 1, step, (pref, acc))
    return acc if beta is None else acc / beta


#: From this window length a backend whose ``loop`` is traced once (``B.traced_loops``) folds until
#: in a loop: the unrolled form's program (and compile) grows with the window.
UNTIL_LOOP_MIN = 8

#: The until forms, first match wins.
UNTIL_FORMS: tuple[Form, ...] = (
    Form("loop", lambda p, B: B.traced_loops and p.hi >= UNTIL_LOOP_MIN, _until_loop),
    Form("unrolled", always, _until_unrolled),
)
