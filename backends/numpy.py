"""The NumPy backend: float64 reference primitives.  Other backends subclass and override.

A backend is a small set of array primitives; every piece of STREL meaning lives in
:mod:`strelc.lower` and is written once against these primitives.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager, nullcontext
from typing import Any

import numpy as np

Array = Any


class NumpyBackend:
    """Capabilities the kernels choose their forms by (strelc/lower/forms.py), never the name:

    * ``host_arrays``: the arrays are NumPy ndarrays (the SciPy / exact-size-block forms apply);
    * :meth:`concrete`: the data of an array can be read during the call (data-sized blocks);
    * :meth:`may_need_grad`: could an array carry a gradient?
    * ``traced_loops``: :meth:`loop` is traced once (jax's fori_loop), so a loop keeps the program
      small (the until form ``loop``);
    * ``sliding_windows``: :meth:`sliding_max` is one library kernel (torch's max_pool1d), so exact
      temporal windows take it instead of gathering every window;

    and two the monitor reads: ``agents_first`` (evaluate in the layout of strelc/lower/layout.py,
    (N, T, K), which XLA vectorises better) and :meth:`jit` (compile the evaluation once).
    """

    name = "numpy"
    xp: Any = np  # subclasses whose library mirrors NumPy (jax.numpy) swap this and inherit the methods
    host_arrays = True
    agents_first = False
    sliding_windows = False
    traced_loops = False

    def jit(self, fn: Callable[..., Any], static_argnames: tuple[str, ...] = ()) -> Callable[..., Any]:
        """``fn`` compiled for repeated calls (the arguments ``static_argnames`` are hashable
        constants); eager libraries return it as it is."""
        return fn

    def concrete(self, x: Array) -> bool:
        """Can ``x``'s values be read during the call (to size blocks by the data)?"""
        return True

    def may_need_grad(self, x: Array) -> bool:
        """Could ``x`` carry a gradient?  (NumPy: never.)"""
        return False

    # -- construction -------------------------------------------------------------
    def asarray(self, x: Any, like: Array | None = None) -> Array:
        """A float array (float64 here; torch/jax follow ``like``'s dtype and device)."""
        return np.asarray(x, dtype=np.float64)

    def asbool(self, x: Any) -> Array:
        return self.xp.asarray(x, dtype=bool)

    def full_like(self, x: Array, value: float) -> Array:
        return np.full_like(x, value, dtype=np.float64)

    def shape(self, x: Array) -> tuple[int, ...]:
        return tuple(x.shape)

    # -- elementwise ----------------------------------------------------------------
    def abs(self, x: Array) -> Array:
        return self.xp.abs(x)

    def sqrt(self, x: Array) -> Array:
        return self.xp.sqrt(x)

    def exp(self, x: Array) -> Array:
        return self.xp.exp(x)

    def log(self, x: Array) -> Array:
        return self.xp.log(x)

    def tanh(self, x: Array) -> Array:
        return self.xp.tanh(x)

    def cos(self, x: Array) -> Array:
        return self.xp.cos(x)

    def sin(self, x: Array) -> Array:
        return self.xp.sin(x)

    def arctan2(self, y: Array, x: Array) -> Array:
        return self.xp.arctan2(y, x)

    def sigmoid(self, x: Array) -> Array:
        # e^{-|x|} form: never overflows, and stays > 0 for x < -37 (0.5 (1 + tanh(x/2)) rounds to 0
        # there, which turned a counting value sigma_routes * rho into an exact 0 and lost its sign)
        e = np.exp(-np.abs(x))
        return np.where(x >= 0, 1.0 / (1.0 + e), e / (1.0 + e))

    def power(self, x: Array, y: Array) -> Array:
        return self.xp.power(x, y)

    def maximum(self, a: Array, b: Array) -> Array:
        return self.xp.maximum(a, b)

    def minimum(self, a: Array, b: Array) -> Array:
        return self.xp.minimum(a, b)

    def where(self, cond: Array, a: Array, b: Array) -> Array:
        return self.xp.where(cond, a, b)

    def isfinite(self, x: Array) -> Array:
        return self.xp.isfinite(x)

    def logical_and(self, a: Array, b: Array) -> Array:
        return self.xp.logical_and(a, b)

    def logical_or(self, a: Array, b: Array) -> Array:
        return self.xp.logical_or(a, b)

    def logical_not(self, a: Array) -> Array:
        return self.xp.logical_not(a)

    # -- reductions -------------------------------------------------------------------
    def max(self, x: Array, axis: int) -> Array:
        return self.xp.max(x, axis=axis)

    def min(self, x: Array, axis: int) -> Array:
        return self.xp.min(x, axis=axis)

    def sum(self, x: Array, axis: int) -> Array:
        return self.xp.sum(x, axis=axis)

    def any(self, x: Array, axis: int) -> Array:
        return self.xp.any(x, axis=axis)

    def logsumexp(self, x: Array, axis: int) -> Array:
        m = np.max(x, axis=axis, keepdims=True)
        m = np.where(np.isfinite(m), m, 0.0)
        with np.errstate(divide="ignore"):
            out = np.log(np.sum(np.exp(x - m), axis=axis)) + np.squeeze(m, axis=axis)
        return out

    def argmax(self, x: Array, axis: int) -> Array:
        return self.xp.argmax(x, axis=axis)

    def argsort(self, x: Array, axis: int, descending: bool = False) -> Array:
        return np.argsort(-x if descending else x, axis=axis, kind="stable")

    # -- shaping and indexing -------------------------------------------------------------
    def stack(self, xs: Sequence[Array], axis: int) -> Array:
        return self.xp.stack(list(xs), axis=axis)

    def concat(self, xs: Sequence[Array], axis: int) -> Array:
        return self.xp.concatenate(list(xs), axis=axis)

    def expand_dims(self, x: Array, axis: int) -> Array:
        return self.xp.expand_dims(x, axis)

    def broadcast_to(self, x: Array, shape: tuple[int, ...]) -> Array:
        """``x`` seen with ``shape``: a read-only view, or ``x`` itself when it has that shape already
        (the kernels never write into either)."""
        if getattr(x, "shape", None) == shape:
            return x
        return self.xp.broadcast_to(x, shape)

    def swapaxes(self, x: Array, a: int, b: int) -> Array:
        return self.xp.swapaxes(x, a, b)

    def transpose(self, x: Array, axes: tuple[int, ...]) -> Array:
        return self.xp.transpose(x, axes)

    def take(self, x: Array, index: Array, axis: int) -> Array:
        return self.xp.take(x, index, axis=axis)

    def take_along_axis(self, x: Array, index: Array, axis: int) -> Array:
        return self.xp.take_along_axis(x, index, axis=axis)

    def arange(self, n: int, like: Array | None = None) -> Array:
        """0..n-1 (integers) on ``like``'s device (torch)."""
        return np.arange(n)

    def eye(self, n: int, like: Array | None = None) -> Array:
        """Boolean identity on ``like``'s device (torch)."""
        return np.eye(n, dtype=bool)

    # -- control ------------------------------------------------------------------------------
    def loop(self, n: int, body: Callable[[int, Any], Any], init: Any) -> Any:
        """``for i in range(n): init = body(i, init)`` (jax overrides with lax.fori_loop)."""
        for i in range(n):
            init = body(i, init)
        return init

    def scan(self, step: Callable[[Any, Array], Any], init: Any, xs: Array, axis: int) -> Array:
        """The carries ``init = step(init, x)`` after each slice ``x`` of ``xs`` along ``axis`` (negative),
        stacked along that axis (jax overrides with lax.scan: traced once, so a rollout over H steps is
        one step of program, not H)."""
        n = self.shape(xs)[axis]
        at = (Ellipsis,) + (slice(None),) * (-axis - 1)
        out = []
        for k in range(n):
            init = step(init, xs[(*at[:1], k, *at[1:])])
            out.append(init)
        return self.stack(out, axis=axis)

    # -- added for the kernels (strelc.lower.spatial / temporal) ---------------------------
    def clip(self, x: Array, lo: float, hi: float) -> Array:
        """Clamp ``x`` (integer index arrays included) into [lo, hi]."""
        return np.clip(x, lo, hi)

    def set_at(self, x: Array, index: tuple[Array, ...], values: Array) -> Array:
        """A copy of ``x`` with ``x[index] = values`` (functional: jax ``.at[].set``, torch ``index_put``)."""
        out = x.copy()
        out[index] = values
        return out

    def dynamic_size(self, count: Array, fallback: int) -> int:
        """``max(count)`` as a Python int where the data is concrete (numpy, eager torch), else ``fallback``.

        Lets kernels shrink gathered blocks to what the data needs; jax returns ``fallback`` so
        shapes stay static under ``jit``.
        """
        return int(np.max(count)) if np.size(count) else 0

    def update_at(self, x: Array, index: tuple[Array, ...], values: Array) -> Array:
        """Like :meth:`set_at` but may write into ``x`` (numpy does); only for arrays a kernel owns."""
        x[index] = values
        return x

    def reshape(self, x: Array, shape: tuple[int, ...]) -> Array:
        return self.xp.reshape(x, shape)

    def stop_gradient(self, x: Array) -> Array:
        return x

    def matmul(self, a: Array, b: Array) -> Array:
        return self.xp.matmul(a, b)

    def tiny(self, x: Array) -> float:
        """Smallest positive normal number of ``x``'s floating dtype."""
        return _tiny(x.dtype)

    def linearized(self, value: Callable[..., Array], lin: Callable[..., Array], *args: Array) -> Array:
        """``value(*args)``, differentiated as ``lin(*args)`` (same value, dearer, carries the gradient).

        jax: a custom JVP, so ``lin`` runs only under differentiation (and gives the value there, so
        ``value`` is not run twice); torch: ``lin`` when an argument requires grad; NumPy has no
        gradients."""
        return value(*args)

    def guarded(self, fast: Callable[[], tuple[Array, Array]], slow: Callable[[], Array]) -> Array:
        """``fast()`` gives (value, ok): the value where ``ok`` holds everywhere, else ``slow()``.

        For a cheap formula that is exact except in rare inputs it can detect (jax: ``lax.cond``,
        so only the branch taken runs)."""
        with np.errstate(all="ignore"):  # a failing fast form may overflow or meet inf - inf: it is checked
            value, ok = fast()
        return value if bool(self.xp.all(ok)) else slow()

    def host(self, fn: Callable[..., tuple[np.ndarray, ...]], *args: Array | None,
             shapes: Sequence[tuple[tuple[int, ...], Any]] = ()) -> tuple[Array, ...]:
        """``fn(*args)`` on host ndarrays, outside any gradient: integer structure a form reads (the
        ball reach's pairs), as this backend's arrays.  ``shapes``: the (shape, dtype) of each
        result, which a traced backend (jax) must know before the call; the arguments must not
        need a gradient (pass them through :meth:`stop_gradient`)."""
        return fn(*args)

    def to_numpy(self, x: Array) -> np.ndarray:
        return np.asarray(x)

    def float64(self) -> AbstractContextManager[Any]:
        """A context inside which float64 data stays float64 (jax: ``jax_enable_x64`` on inside it
        only); for strelc's own entry points that need float64, never entered at import."""
        return nullcontext()


@functools.lru_cache(maxsize=16)
def _tiny(dtype: Any) -> float:
    """:meth:`NumpyBackend.tiny` per dtype (NumPy, torch and jax dtypes all hash)."""
    return float(np.finfo(np.dtype(str(dtype))).tiny)
