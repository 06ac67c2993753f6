"""The JAX backend: jax.numpy; loops become ``lax.fori_loop`` so kernels jit.

The precision is the user's: float64 where ``jax_enable_x64`` is on, else float32 (jax's default).
Importing strelc never changes a jax setting; code of strelc that needs float64 (synthesis, the
command line) asks for it inside its own calls with :meth:`JaxBackend.float64`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from strelc.backends.numpy import NumpyBackend

Array = Any


class JaxBackend(NumpyBackend):
    name = "jax"
    xp = jnp  # the primitives NumpyBackend writes as self.xp.f(...) need no override
    host_arrays = False
    agents_first = True  # XLA vectorises along the innermost axis: the batch, not the team
    traced_loops = True

    def jit(self, fn: Callable[..., Any], static_argnames: tuple[str, ...] = ()) -> Callable[..., Any]:
        return jax.jit(fn, static_argnames=static_argnames)  # eager jax re-traces every lax loop per call

    def concrete(self, x: Array) -> bool:
        return False  # traced under jit: shapes stay static

    def may_need_grad(self, x: Array) -> bool:
        return True  # a tracer may be differentiated

    def asarray(self, x: Any, like: Array | None = None) -> Array:
        dtype = _float()
        if like is not None and jnp.issubdtype(jnp.result_type(like), jnp.floating):
            dtype = jnp.result_type(like)
        return jnp.asarray(x).astype(dtype)

    def full_like(self, x: Array, value: float) -> Array:
        dt = jnp.result_type(x)
        return jnp.full_like(x, value, dtype=dt if jnp.issubdtype(dt, jnp.floating) else _float())

    def sigmoid(self, x: Array) -> Array:
        return jax.nn.sigmoid(x)

    def logsumexp(self, x: Array, axis: int) -> Array:
        return jax.nn.logsumexp(x, axis=axis)

    def argsort(self, x: Array, axis: int, descending: bool = False) -> Array:
        return jnp.argsort(-x if descending else x, axis=axis, stable=True).astype(jnp.int32)

    def argmax(self, x: Array, axis: int) -> Array:
        return jnp.argmax(x, axis=axis).astype(jnp.int32)

    def take(self, x: Array, index: Array, axis: int) -> Array:
        # Kernel indices are in bounds by construction (NumPy, which raises otherwise, runs the same
        # kernels in the tests): no wrap-around of negative indices, no bounds check per element.
        return jnp.take(x, index, axis=axis, mode="clip")

    def take_along_axis(self, x: Array, index: Array, axis: int) -> Array:
        return jnp.take_along_axis(x, index, axis=axis, mode="promise_in_bounds")

    def arange(self, n: int, like: Array | None = None) -> Array:
        return jnp.arange(n, dtype=jnp.int32)  # int32 indices (not x64's int64): half the bytes in the sweeps

    def eye(self, n: int, like: Array | None = None) -> Array:
        return jnp.eye(n, dtype=bool)

    def clip(self, x: Array, lo: float, hi: float) -> Array:
        return jnp.clip(x, lo, hi)

    def set_at(self, x: Array, index: tuple[Array, ...], values: Array) -> Array:
        return x.at[index].set(values)

    def dynamic_size(self, count: Array, fallback: int) -> int:
        return fallback

    def loop(self, n: int, body: Callable[[int, Any], Any], init: Any) -> Any:
        return lax.fori_loop(0, n, body, init)

    def scan(self, step: Callable[[Any, Array], Any], init: Any, xs: Array, axis: int) -> Array:
        def body(carry: Any, x: Array) -> tuple[Any, Any]:
            new = step(carry, x)
            return new, new

        return jnp.moveaxis(lax.scan(body, init, jnp.moveaxis(xs, axis, 0))[1], 0, axis)

    def update_at(self, x: Array, index: tuple[Array, ...], values: Array) -> Array:
        return self.set_at(x, index, values)

    def stop_gradient(self, x: Array) -> Array:
        return lax.stop_gradient(x)

    def linearized(self, value: Callable[..., Array], lin: Callable[..., Array], *args: Array) -> Array:
        f = jax.custom_jvp(value)
        f.defjvp(lambda primals, tangents: jax.jvp(lin, primals, tangents))  # lin's own primal: value is not rerun
        return f(*args)

    def guarded(self, fast: Callable[[], tuple[Array, Array]], slow: Callable[[], Array]) -> Array:
        value, ok = fast()
        return lax.cond(jnp.all(ok), lambda: value, slow)

    def host(self, fn: Callable[..., tuple[np.ndarray, ...]], *args: Array | None,
             shapes: Sequence[tuple[tuple[int, ...], Any]] = ()) -> tuple[Array, ...]:
        """float64 crosses as its bits (uint32 pairs): the callback may run on one of XLA's threads, where
        a ``jax.enable_x64`` context of the caller is off, and jax would hand it (and check its results
        as) float32."""
        wide_in = [a is not None and a.dtype == jnp.float64 for a in args]
        wide_out = [np.dtype(d) == np.float64 for _, d in shapes]
        specs = tuple(jax.ShapeDtypeStruct((*s, 2), jnp.uint32) if w else jax.ShapeDtypeStruct(s, d)  # static
                      for (s, d), w in zip(shapes, wide_out, strict=True))

        def call(*xs: Any) -> tuple[np.ndarray, ...]:
            got = fn(*(_from_bits(x) if w else x for x, w in zip(xs, wide_in, strict=True)))
            return tuple(_to_bits(o) if w else o for o, w in zip(got, wide_out, strict=True))

        sent = (lax.bitcast_convert_type(a, jnp.uint32) if a is not None and w else a
                for a, w in zip(args, wide_in, strict=True))
        out = jax.pure_callback(call, specs, *sent, vmap_method="broadcast_all")
        return tuple(lax.bitcast_convert_type(o, jnp.float64) if w else o for o, w in zip(out, wide_out, strict=True))

    def to_numpy(self, x: Array) -> np.ndarray:
        return np.asarray(x)

    def float64(self) -> Any:
        return jax.enable_x64(True)


def _from_bits(x: Any) -> np.ndarray:
    """float64 (...) from its bits (..., 2) uint32."""
    return np.ascontiguousarray(np.asarray(x, dtype=np.uint32)).view(np.float64)[..., 0]


def _to_bits(x: Any) -> np.ndarray:
    """The bits (..., 2) uint32 of float64 ``x`` (...)."""
    a = np.ascontiguousarray(np.asarray(x, dtype=np.float64))
    return a.view(np.uint32).reshape(*a.shape, 2)


def _float() -> Any:
    """jax's default float dtype now: float64 under ``jax_enable_x64``, else float32 (no warning)."""
    return jax.dtypes.canonicalize_dtype(jnp.float64)
