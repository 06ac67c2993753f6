"""The PyTorch backend: follows the dtype and device of the arrays it is given (float64 by default).

Only what differs from NumPy is overridden; autograd flows through every primitive except
``stop_gradient`` and the integer/boolean ones.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from strelc.backends.numpy import NumpyBackend

Array = Any


def _device(like: Any) -> Any:
    """``like``'s device (None: torch's default) for arrays built from scratch."""
    return like.device if isinstance(like, torch.Tensor) else None


class TorchBackend(NumpyBackend):
    name = "torch"
    host_arrays = False
    sliding_windows = True

    def sliding_max(self, x: Array, width: int) -> Array:
        """max of x[..., t:t+width, :] along axis -2 for t = 0..T-width: max_pool1d over (rows, N, T)."""
        shape = tuple(x.shape)
        rows = x.transpose(-1, -2).reshape(-1, shape[-1], shape[-2])
        out = torch.nn.functional.max_pool1d(rows, kernel_size=width, stride=1)
        return out.reshape(*shape[:-2], shape[-1], out.shape[-1]).transpose(-1, -2)

    def concrete(self, x: Array) -> bool:
        return not (isinstance(x, torch.Tensor) and x.device.type == "meta")  # meta tensors: shapes only

    def may_need_grad(self, x: Array) -> bool:
        return isinstance(x, torch.Tensor) and x.requires_grad

    def _t(self, x: Any, like: Array | None = None) -> Array:
        """A tensor for ``x`` (scalars take ``like``'s dtype and device)."""
        if isinstance(x, torch.Tensor):
            return x
        if like is not None and isinstance(like, torch.Tensor):
            return torch.as_tensor(x, dtype=like.dtype if like.is_floating_point() else torch.float64,
                                   device=like.device)
        return torch.as_tensor(x)

    # -- construction
    def asarray(self, x: Any, like: Array | None = None) -> Array:
        """A float tensor: ``like``'s dtype (float64 if it is not floating) and device; converted
        straight to that dtype (a Python list never passes through float32: 0.2 stays 0.2)."""
        if like is not None and isinstance(like, torch.Tensor):
            dtype = like.dtype if like.is_floating_point() else torch.float64
            if isinstance(x, torch.Tensor):
                return x.to(device=like.device, dtype=dtype)
            return torch.as_tensor(np.asarray(x, dtype=np.float64), device=like.device).to(dtype)
        if isinstance(x, torch.Tensor):
            return x if x.is_floating_point() else x.to(torch.float64)
        return torch.as_tensor(np.asarray(x, dtype=np.float64))

    def asbool(self, x: Any) -> Array:
        return torch.as_tensor(x).to(torch.bool)

    def full_like(self, x: Array, value: float) -> Array:
        x = self._t(x)
        return torch.full_like(x, value, dtype=x.dtype if x.is_floating_point() else torch.float64)

    # -- elementwise
    def abs(self, x: Array) -> Array:
        return torch.abs(x)

    def sqrt(self, x: Array) -> Array:
        return torch.sqrt(x)

    def exp(self, x: Array) -> Array:
        return torch.exp(x)

    def log(self, x: Array) -> Array:
        return torch.log(x)

    def tanh(self, x: Array) -> Array:
        return torch.tanh(x)

    def cos(self, x: Array) -> Array:
        return torch.cos(x)

    def sin(self, x: Array) -> Array:
        return torch.sin(x)

    def arctan2(self, y: Array, x: Array) -> Array:
        y, x = self._pair(y, x)
        return torch.atan2(y, x)

    def sigmoid(self, x: Array) -> Array:
        return torch.sigmoid(self._t(x))

    def power(self, x: Array, y: Array) -> Array:
        return torch.pow(x, y)

    def maximum(self, a: Array, b: Array) -> Array:
        a, b = self._pair(a, b)
        return torch.maximum(a, b)

    def minimum(self, a: Array, b: Array) -> Array:
        a, b = self._pair(a, b)
        return torch.minimum(a, b)

    def _pair(self, a: Any, b: Any) -> tuple[Array, Array]:
        if not isinstance(a, torch.Tensor):
            a = self._t(a, b)
        if not isinstance(b, torch.Tensor):
            b = self._t(b, a)
        return a, b

    def where(self, cond: Array, a: Array, b: Array) -> Array:
        cond = self._t(cond)
        if not isinstance(a, torch.Tensor) and not isinstance(b, torch.Tensor):
            a = torch.as_tensor(a, dtype=torch.float64, device=cond.device)
        a, b = self._pair(a, b)
        return torch.where(cond.to(a.device), a, b)

    def isfinite(self, x: Array) -> Array:
        return torch.isfinite(x)

    def logical_and(self, a: Array, b: Array) -> Array:
        return torch.logical_and(self._t(a), self._t(b))

    def logical_or(self, a: Array, b: Array) -> Array:
        return torch.logical_or(self._t(a), self._t(b))

    def logical_not(self, a: Array) -> Array:
        return torch.logical_not(self._t(a))

    # -- reductions
    def max(self, x: Array, axis: int) -> Array:
        return torch.amax(x, dim=axis)

    def min(self, x: Array, axis: int) -> Array:
        return torch.amin(x, dim=axis)

    def sum(self, x: Array, axis: int) -> Array:
        return torch.sum(x, dim=axis)

    def any(self, x: Array, axis: int) -> Array:
        return torch.any(self._t(x), dim=axis)

    def logsumexp(self, x: Array, axis: int) -> Array:
        return torch.logsumexp(x, dim=axis)

    def argsort(self, x: Array, axis: int, descending: bool = False) -> Array:
        return torch.argsort(x, dim=axis, descending=descending, stable=True)

    # -- shaping and indexing
    def stack(self, xs: Sequence[Array], axis: int) -> Array:
        return torch.stack(list(xs), dim=axis)

    def concat(self, xs: Sequence[Array], axis: int) -> Array:
        return torch.cat(list(xs), dim=axis)

    def expand_dims(self, x: Array, axis: int) -> Array:
        return torch.unsqueeze(x, axis)

    def broadcast_to(self, x: Array, shape: tuple[int, ...]) -> Array:
        return torch.broadcast_to(self._t(x), shape)

    def swapaxes(self, x: Array, a: int, b: int) -> Array:
        return torch.transpose(x, a, b)

    def transpose(self, x: Array, axes: tuple[int, ...]) -> Array:
        return x.permute(*axes)

    def take(self, x: Array, index: Array, axis: int) -> Array:
        """numpy.take semantics: ``index`` of any shape replaces axis ``axis``."""
        idx = self._t(index).to(device=x.device, dtype=torch.long)
        ax = axis % x.dim()
        out = torch.index_select(x, ax, idx.reshape(-1))
        return out.reshape(tuple(x.shape[:ax]) + tuple(idx.shape) + tuple(x.shape[ax + 1:]))

    def take_along_axis(self, x: Array, index: Array, axis: int) -> Array:
        return torch.take_along_dim(x, index.to(device=x.device, dtype=torch.long), dim=axis)

    def arange(self, n: int, like: Array | None = None) -> Array:
        return torch.arange(n, device=_device(like))

    def eye(self, n: int, like: Array | None = None) -> Array:
        return torch.eye(n, dtype=torch.bool, device=_device(like))

    def clip(self, x: Array, lo: float, hi: float) -> Array:
        return torch.clamp(x, lo, hi)

    def set_at(self, x: Array, index: tuple[Array, ...], values: Array) -> Array:
        return x.index_put(tuple(self._t(i).to(x.device) for i in index), values)

    def dynamic_size(self, count: Array, fallback: int) -> int:
        if isinstance(count, torch.Tensor) and count.device.type == "meta":
            return fallback  # shapes only, no data: keep the static (dense) shapes
        return int(count.max()) if count.numel() else 0

    # -- control
    def update_at(self, x: Array, index: tuple[Array, ...], values: Array) -> Array:
        return self.set_at(x, index, values)

    def reshape(self, x: Array, shape: tuple[int, ...]) -> Array:
        return torch.reshape(x, shape)

    def argmax(self, x: Array, axis: int) -> Array:
        x = self._t(x)
        return torch.argmax(x.to(torch.uint8) if x.dtype == torch.bool else x, dim=axis)

    def stop_gradient(self, x: Array) -> Array:
        return x.detach()

    def matmul(self, a: Array, b: Array) -> Array:
        return torch.matmul(a, b)

    def tiny(self, x: Array) -> float:
        return float(torch.finfo(x.dtype).tiny)

    def linearized(self, value: Callable[..., Array], lin: Callable[..., Array], *args: Array) -> Array:
        needs = any(isinstance(a, torch.Tensor) and a.requires_grad for a in args)
        return lin(*args) if needs and torch.is_grad_enabled() else value(*args)

    def guarded(self, fast: Callable[[], tuple[Array, Array]], slow: Callable[[], Array]) -> Array:
        value, ok = fast()
        if ok.device.type == "meta":
            return value  # shapes only: both branches have the same
        return value if bool(torch.all(ok)) else slow()

    def host(self, fn: Callable[..., tuple[np.ndarray, ...]], *args: Array | None,
             shapes: Sequence[tuple[tuple[int, ...], Any]] = ()) -> tuple[Array, ...]:
        device = next(a.device for a in args if isinstance(a, torch.Tensor))
        out = fn(*[None if a is None else self.to_numpy(a) for a in args])
        return tuple(torch.as_tensor(o, device=device) for o in out)

    def to_numpy(self, x: Array) -> np.ndarray:
        return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)
