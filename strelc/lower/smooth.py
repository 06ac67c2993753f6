"""Exact and smooth (log-sum-exp) max/min, the sigma functions of the counting semantics, team robustness.

Internal masking uses the finite sentinel :data:`BIG` (never ``inf``): an ``inf`` in an untaken
``where`` branch or in a log-sum-exp of masked values poisons torch/jax gradients with NaN.
"""

from __future__ import annotations

from typing import Any

from strelc.lower.config import Params

Array = Any

#: Finite stand-in for "infinitely far / no route" inside kernels (fits float32: 2*BIG*beta < 3e38).
BIG = 1e30
#: Anything above is "no route" / masked (lengths and bottlenecks are compared against it).
HALF = BIG / 2


def smax(B: Any, x: Array, axis: int, beta: float | None) -> Array:
    """max over ``axis``; (1/beta) ln sum e^{beta x} when beta is set (0 <= max - smax... <= ln(n)/beta)."""
    if beta is None:
        return B.max(x, axis)
    return B.logsumexp(x * beta, axis) / beta


def smin(B: Any, x: Array, axis: int, beta: float | None) -> Array:
    """min over ``axis``; -smax(-x) when beta is set."""
    if beta is None:
        return B.min(x, axis)
    return -B.logsumexp(x * (-beta), axis) / beta


def logaddexp(B: Any, a: Array, b: Array, beta: float = 1.0) -> Array:
    """(1/beta) ln(e^{beta a} + e^{beta b}), elementwise (see :func:`smax_all`)."""
    return smax_all(B, [a, b], beta)


def smax_all(B: Any, xs: list[Array], beta: float | None) -> Array:
    """Elementwise (smooth) max of a few arrays: m + ln(sum_i e^{beta (x_i - m)})/beta.

    No stacked short axis (XLA on CPU reduces those slowly): one elementwise expression.
    m = max_i x_i is held out of the gradient, so the backward pass is the softmax weights only
    (no max/min selects, which made long chains such as the until prefix slow to differentiate
    under jax); a non-finite m counts as 0, so infinities give +-inf (never NaN, never log(0)),
    as logsumexp does.
    """
    top = xs[0]
    for x in xs[1:]:
        top = B.maximum(top, x)
    if beta is None or len(xs) == 1:
        return top
    top = B.stop_gradient(top)
    m = B.where(B.isfinite(top), top, B.full_like(top, 0.0))
    total = B.exp((xs[0] - m) * beta)
    for x in xs[1:]:
        total = total + B.exp((x - m) * beta)
    some = total > 0.0  # false only when every x is -inf: the value is -inf, without log(0)
    return B.where(some, m + B.log(B.where(some, total, B.full_like(total, 1.0))) / beta, top)


def smin_all(B: Any, xs: list[Array], beta: float | None) -> Array:
    """Elementwise (smooth) min of a few arrays: -smax_all(-x)."""
    if beta is None:
        out = xs[0]
        for x in xs[1:]:
            out = B.minimum(out, x)
        return out
    return -smax_all(B, [-x for x in xs], beta)


def smax2(B: Any, a: Array, b: Array, beta: float | None) -> Array:
    """Binary (smooth) max of two broadcastable arrays."""
    if beta is None:
        return B.maximum(a, b)
    return logaddexp(B, a, b, beta)


def smin2(B: Any, a: Array, b: Array, beta: float | None) -> Array:
    """Binary (smooth) min of two broadcastable arrays."""
    if beta is None:
        return B.minimum(a, b)
    return -logaddexp(B, -a, -b, beta)


def masked_smax(B: Any, x: Array, mask: Array, axis: int, beta: float | None, empty: Array | None) -> Array:
    """(smooth) max of ``x`` over the entries of ``axis`` where ``mask`` holds; ``empty`` where none does
    (None: the caller fills those entries, which are finite here).

    The smooth form is a log-sum-exp written out with the mask applied to the exponentials, so
    masked entries (filled with the finite -BIG) contribute exactly 0 to value and gradient, and
    an all-masked row never takes log(0).  (A plain logsumexp over -BIG fillers returns -inf
    under jax.jit on CPU, and inf fillers give NaN gradients in torch.)
    """
    filled = B.where(mask, x, -BIG)
    top = B.max(filled, axis)
    if beta is None and empty is None:
        return top
    anyok = B.any(mask, axis)
    if beta is None:
        return B.where(anyok, top, empty)
    m = B.expand_dims(B.stop_gradient(top), axis)
    terms = B.where(mask, B.exp((filled - m) * beta), filled * 0.0)
    total = B.sum(terms, axis)
    total = B.where(anyok, total, total * 0.0 + 1.0)
    val = B.stop_gradient(top) + B.log(total) / beta
    return val if empty is None else B.where(anyok, val, empty)


def masked_smax_smin2(B: Any, a: Array, b: Array, mask: Array, beta: float | None, empty: Array | None,
                      axis: int = -1) -> Array:
    """Smooth max over ``axis``, of the entries where ``mask`` holds, of smin2(a, b); two exponentials
    per entry, where the smooth max of separately computed smooth mins takes four.

    e^{beta smin2(a, b)} = e^{beta min(a, b)} / (1 + e^{-beta |a - b|}), so the outer log-sum-exp
    takes the inner soft-min's terms directly: value = M + ln sum e^{beta (min - M)} / (1 + e^{-beta gap})
    / beta, with M the largest admissible min(a, b) (held out of the gradient; the value does not
    depend on it).  Every exponent is <= 0: nothing overflows.  ``a`` may hold the sentinels: +BIG
    (an empty route) gives b exactly, -BIG entries must be masked out.  ``empty`` where no entry is
    admissible (None: the caller masks; those entries are finite).
    """
    a, b = _broadcast_pair(B, a, b)
    lo = B.minimum(a, b)
    filled = B.where(mask, lo, -BIG)
    top = B.max(filled, axis)
    if beta is None and empty is None:
        return top
    anyok = B.any(mask, axis)
    if beta is None:
        return B.where(anyok, top, empty)
    finite = B.abs(a) < HALF
    gap = B.where(finite, B.abs(a - B.where(finite, b, a)), a * 0.0 + BIG)
    m = B.expand_dims(B.stop_gradient(top), axis)
    terms = B.where(mask, B.exp((filled - m) * beta) / (B.exp(gap * (-beta)) + 1.0), filled * 0.0)
    total = B.sum(terms, axis)
    total = B.where(anyok, total, total * 0.0 + 1.0)
    val = B.stop_gradient(top) + B.log(total) / beta
    return val if empty is None else B.where(anyok, val, empty)


def sigma_dist_le(B: Any, d_norm: Array, k_d: float) -> Array:
    """Paper eq. (5): sigma_dist^{<=}(d_norm) = -tanh(k_d (d_norm - 1))."""
    return -B.tanh((d_norm - 1.0) * k_d)


def sigma_dist_gt(B: Any, d_norm: Array, k_d: float) -> Array:
    """Paper eq. (6): sigma_dist^{>}(d_norm) = tanh(k_d (d_norm - 1))."""
    return B.tanh((d_norm - 1.0) * k_d)


def route_counts(B: Any, exact: Array, mask: Array, eye: Array, axis: int) -> tuple[Array, Array]:
    """(R+, R-) of the 'targets' route count: admissible targets l' != l (``eye`` masks l' = l) by the
    sign of their best value ``exact``, summed over ``axis``; counts carry no gradient."""
    other = mask & B.logical_not(eye)
    zero = exact * 0.0
    r_plus = B.stop_gradient(B.sum(B.where(other & (exact > 0), zero + 1.0, zero), axis))
    r_minus = B.stop_gradient(B.sum(B.where(other & (exact <= 0), zero + 1.0, zero), axis))
    return r_plus, r_minus


def sigma_routes(B: Any, r_plus: Array, r_minus: Array, k_R: float) -> Array:
    """Paper eq. (7): max(1/(1+e^{k_R R-}), 1/(1+e^{-k_R (R+ - R-)})), in (0, 1)."""
    return B.maximum(B.sigmoid(r_minus * (-k_R)), B.sigmoid((r_plus - r_minus) * k_R))


def sigma_ag(B: Any, ag_plus: Array, ag_minus: Array, k_ag: float) -> Array:
    """Paper eq. (8), literally as printed: max(1/(1+e^{-k_ag Ag-}), 1/(1+e^{k_ag (Ag- - Ag+)}))."""
    return B.maximum(B.sigmoid(ag_minus * k_ag), B.sigmoid((ag_plus - ag_minus) * k_ag))


def team(B: Any, values: Array, params: Params, axis: int = -1) -> Array:
    """Team robustness (*batch, T): (smooth) min over agents; times sigma_ag(Ag+, Ag-) for counting.

    Ag+ / Ag- count agents with value > 0 / <= 0 (exact signs, no gradient through the counts).
    ``axis``: the agent axis (0 in the agents-first layout of :mod:`strelc.lower.layout`).
    """
    beta = None if params.semantics == "boolean" else params.beta
    worst = smin(B, values, axis, beta)
    if params.semantics != "counting":
        return worst
    pos = B.stop_gradient(B.where(values > 0, B.full_like(values, 1.0), B.full_like(values, 0.0)))
    ag_plus = B.sum(pos, axis)
    ag_minus = B.sum(1.0 - pos, axis)
    return sigma_ag(B, ag_plus, ag_minus, params.k_ag) * worst


def _broadcast_pair(B: Any, a: Array, b: Array) -> tuple[Array, Array]:
    shape = broadcast_shapes(B.shape(a) if hasattr(a, "shape") else (), B.shape(b) if hasattr(b, "shape") else ())
    a = a if hasattr(a, "shape") else B.full_like(b, a)
    b = b if hasattr(b, "shape") else B.full_like(a, b)
    return B.broadcast_to(a, shape), B.broadcast_to(b, shape)


def broadcast_shapes(*shapes: tuple[int, ...]) -> tuple[int, ...]:
    """NumPy broadcasting of shapes, in plain Python (static under jit)."""
    n = max((len(s) for s in shapes), default=0)
    out = []
    for i in range(n):
        dims = {s[len(s) - n + i] for s in shapes if len(s) - n + i >= 0} - {1}
        if len(dims) > 1:
            raise ValueError(f"shapes {shapes} do not broadcast")
        out.append(dims.pop() if dims else 1)
    return tuple(out)
