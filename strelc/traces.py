"""Spatio-temporal traces: the arrays a monitor reads.

Shapes (``*batch`` are optional leading batch dimensions, shared by all arrays):

* ``signals[name]``: (*batch, T, N) float — per-agent real signals;
* ``attributes[name]``: (N,) label strings — static agent attributes (plain NumPy);
* ``adjacency``: (*batch, T, N, N) bool — the graph of each step (no self loops needed);
* ``edges[name]``: (*batch, T, N, N) float — edge attributes; ignored where there is no edge;
* ``time`` (optional): (T,) float, strictly increasing — the sampling times; intervals are then
  read in its units (None: in steps).

File format (``.npz``, :func:`save_npz` / :func:`load_npz`): one array per key —
``signal/<name>`` (*batch, T, N) float64, ``attribute/<name>`` (N,) unicode labels,
``adjacency`` (*batch, T, N, N) bool, ``edge/<name>`` (*batch, T, N, N) float64, and optionally
``time`` (T,) float64 or the sampling period ``dt`` (a scalar: time = dt * (0, 1, ..., T - 1)).  No other
kind of key, no pickled objects.  Only what a spec reads is required (more is allowed);
weights on absent edges are ignored (any value); on present edges they must be finite and
>= 0.  Signals must be finite (:func:`validate` checks those a spec reads; :func:`load_npz`
without declarations checks every one in the file).  docs/traces.md documents the format with an example.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import zipfile
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from strelc.diagnostics import Diagnostic, TraceError
from strelc.source import Source


@dataclass(frozen=True)
class Trace:
    """What a monitor reads: per-agent signals, static agent labels and a graph per time step.

    ``signals[name]`` (*batch, T, N) float; ``attributes[name]`` (N,) label strings;
    ``adjacency`` (*batch, T, N, N) bool (``adjacency[..., t, i, j]``: an edge i -> j at step
    t); ``edges[name]`` (*batch, T, N, N) float, read only where ``adjacency`` is true.  Arrays
    are NumPy, torch or jax, one library per trace; leading ``*batch`` dimensions broadcast.
    A trace may hold more than a spec reads.  The .npz form is in docs/traces.md.
    """

    signals: Mapping[str, Any]
    attributes: Mapping[str, Any]
    adjacency: Any
    edges: Mapping[str, Any]
    time: Any = None  # (T,) sampling times, strictly increasing; None: intervals count steps

    def __repr__(self) -> str:
        """Shapes and dtypes, never the arrays: ``Trace(signals={x: float64 (14, 7)}, ...)``."""
        from dataclasses import fields

        parts = [f"{f.name}={describe_arrays(getattr(self, f.name))}" for f in fields(self)
                 if f.name != "time" or self.time is not None]
        return f"{type(self).__name__}({', '.join(parts)})"


def describe_arrays(x: Any) -> str:
    """``float64 (14, 7)`` for an array, ``{name: ...}`` for a mapping of them, ``repr`` otherwise."""
    if isinstance(x, Mapping):
        return "{" + ", ".join(f"{k}: {describe_arrays(v)}" for k, v in x.items()) + "}"
    shape = getattr(x, "shape", None)
    if shape is None:
        return repr(x)
    kind = getattr(getattr(x, "dtype", None), "kind", "")
    return f"{'str' if kind in ('U', 'S') else dtype_name(x)} {tuple(int(s) for s in shape)}"


# ------------------------------------------------------------------ validation

def trace_error(path: str | os.PathLike[str], message: str) -> TraceError:
    """A TraceError rendered as ``PATH: error: message``."""
    d = Diagnostic(message, source=Source(os.fspath(path), ""))
    return TraceError(d.render(), [d])


def dtype_name(x: Any) -> str:
    return str(getattr(x, "dtype", type(x).__name__)).replace("torch.", "")


def array_shape(x: Any) -> tuple[int, ...]:
    shape = getattr(x, "shape", None)
    if shape is None:
        raise TraceError(f"expected an array, got {type(x).__name__}")
    return tuple(int(s) for s in shape)


def _fmt(shape: tuple[Any, ...]) -> str:
    return str(tuple(shape))


def check_structure(B: Any, signals: Mapping[str, Any], attributes: Mapping[str, Any], adjacency: Any,
                    edges: Mapping[str, Any], need_signals: Sequence[str],
                    need_attributes: Mapping[str, Sequence[str] | None], need_edges: Sequence[str]) -> tuple[int, ...]:
    """Check names, shapes and dtypes (no values, so it runs on jax tracers); returns the
    broadcast edge shape (*batch, T, N, N).  Errors name the array and its expected shape."""
    del B  # shapes and dtypes are read the same way on every backend
    ashape = array_shape(adjacency)
    if len(ashape) < 3 or ashape[-1] != ashape[-2]:
        raise TraceError(f"adjacency has shape {_fmt(ashape)}, expected (*batch, T, N, N)")
    if dtype_name(adjacency) != "bool":
        raise TraceError(f"adjacency has dtype {dtype_name(adjacency)}, expected bool")
    T, N = ashape[-3], ashape[-1]
    batches = [ashape[:-3]]
    for name in need_signals:
        if name not in signals:
            raise TraceError(f"missing signal/{name} (expected shape (*batch, {T}, {N}))")
        s = array_shape(signals[name])
        if len(s) < 2 or s[-2:] != (T, N):
            raise TraceError(f"signal/{name} has shape {_fmt(s)}, expected (*batch, {T}, {N})")
        if "float" not in dtype_name(signals[name]):
            raise TraceError(f"signal/{name} has dtype {dtype_name(signals[name])}, expected a float dtype")
        batches.append(s[:-2])
    for name in need_edges:
        if name not in edges:
            raise TraceError(f"missing edge/{name} (expected shape (*batch, {T}, {N}, {N}))")
        s = array_shape(edges[name])
        if len(s) < 3 or s[-3:] != (T, N, N):
            raise TraceError(f"edge/{name} has shape {_fmt(s)}, expected (*batch, {T}, {N}, {N})")
        if "float" not in dtype_name(edges[name]):
            raise TraceError(f"edge/{name} has dtype {dtype_name(edges[name])}, expected a float dtype")
        batches.append(s[:-3])
    for name, labels in need_attributes.items():
        if name not in attributes:
            raise TraceError(f"missing attribute/{name} (expected shape ({N},) of label strings)")
        a = np.asarray(attributes[name])
        if a.shape != (N,) or a.dtype.kind not in "US":
            raise TraceError(f"attribute/{name} has shape {_fmt(a.shape)} and dtype {a.dtype}, "
                             f"expected ({N},) label strings")
        if labels is not None:
            bad = sorted({str(v) for v in a.tolist()} - set(labels))
            if bad:
                raise TraceError(f"attribute/{name} has unknown label(s) {', '.join(bad)} "
                                 f"(declared: {', '.join(labels)})")
    try:
        batch = np.broadcast_shapes(*batches)
    except ValueError:
        raise TraceError("batch dimensions do not agree: " + ", ".join(_fmt(b) for b in batches)) from None
    return (*batch, T, N, N)


def check_time(time: Any, T: int) -> np.ndarray:
    """The sampling times as a float64 (T,) NumPy array: finite and strictly increasing, or a
    TraceError naming what is wrong (times are host data: they choose windows, never values)."""
    try:
        t = np.asarray(time, dtype=np.float64)
    except (TypeError, ValueError, RuntimeError):
        raise TraceError(f"time must be a (T,) = ({T},) array of numbers, got {type(time).__name__}") from None
    if t.shape != (T,):
        raise TraceError(f"time has shape {_fmt(t.shape)}, expected ({T},) (one time per step)")
    if not np.all(np.isfinite(t)):
        raise TraceError(f"time has a non-finite value at index {int(np.argwhere(~np.isfinite(t))[0][0])}")
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.argwhere(steps <= 0)[0][0])
        raise TraceError(f"time must be strictly increasing: time[{i}] = {t[i]:g}, time[{i + 1}] = {t[i + 1]:g}")
    return t


def validate(trace: Trace, decls: Any, reads: Any | None = None) -> Trace:
    """Check a trace against a program's declarations (``decls`` has ``signals``,
    ``attributes`` (name -> labels) and ``edges``) and return it.

    Required: every array the spec reads (``reads``, with ``signals``, ``attributes`` and
    ``edges``, e.g. a monitor's ``requirements``; without it, everything ``decls`` declares),
    with the right shape and dtype; the signals read are finite, and the weights read are
    finite and >= 0 on *present* edges (weights on absent edges are ignored).  Extra signals,
    attributes and edges (a logged trace carries more than one spec reads) are allowed and
    never looked at.  Value checks run on NumPy arrays only (tracers and tensors are checked
    for shape)."""
    need_a: dict[str, tuple[str, ...] | None]
    if reads is None:
        need_s, need_e = tuple(decls.signals), tuple(decls.edges)
        need_a = {k: tuple(v) for k, v in decls.attributes.items()}
    else:
        need_s, need_e = tuple(reads.signals), tuple(reads.edges)
        need_a = {k: tuple(decls.attributes[k]) if k in decls.attributes else None for k in reads.attributes}
    shape = check_structure(None, trace.signals, trace.attributes, trace.adjacency, trace.edges, need_s, need_a,
                            need_e)
    if trace.time is not None:
        check_time(trace.time, shape[-3])
    if not isinstance(trace.adjacency, np.ndarray):
        return trace
    check_values(trace, need_s, need_e)
    return trace


def check_no_nan(signals: Any, names: Any) -> None:
    """The named NumPy signals of an in-memory trace hold no NaN (a monitor would return NaN unsaid); inf,
    which some builtin signals take (no neighbour), and tensors (a check would sync them) pass."""
    for name in names:
        s = signals.get(name)
        if isinstance(s, np.ndarray) and s.dtype.kind in "fc" and np.isnan(s).any():
            where = tuple(int(i) for i in np.argwhere(np.isnan(s))[0])
            raise TraceError(f"signal/{name} has a non-finite value (NaN) at index {where}")


def check_values(trace: Trace, signals: Any, edges: Any) -> None:
    """The named signals are finite, the named weights finite and >= 0 on present edges (NumPy arrays
    only; an edge array whose shape does not broadcast with the adjacency is left to the structure
    check, which names the shapes)."""
    for name in signals:
        s = trace.signals[name]
        if isinstance(s, np.ndarray) and s.dtype.kind in "fc" and not np.all(np.isfinite(s)):
            where = tuple(int(i) for i in np.argwhere(~np.isfinite(s))[0])
            raise TraceError(f"signal/{name} has a non-finite value (NaN or inf) at index {where}")
    adj = trace.adjacency
    for name in edges:
        w = trace.edges[name]
        if not isinstance(w, np.ndarray) or not isinstance(adj, np.ndarray):
            continue
        try:
            shape = np.broadcast_shapes(adj.shape, w.shape)
        except ValueError:
            continue
        with np.errstate(invalid="ignore"):
            bad = np.broadcast_to(adj.astype(bool), shape) & ~(np.isfinite(w) & (w >= 0))
        if np.any(bad):
            where = tuple(int(i) for i in np.argwhere(bad)[0])
            raise TraceError(f"edge/{name} is NaN, infinite or negative on a present edge at index {where} "
                             "(weights must be finite and >= 0 where adjacency is true)")


# ------------------------------------------------------------------ .npz files

def load_npz(path: str | os.PathLike[str], decls: Any | None = None, reads: Any | None = None,
             check_all: bool = True) -> Trace:
    """Read a trace written by :func:`save_npz` (keys ``signal/<name>``, ``attribute/<name>``,
    ``adjacency``, ``edge/<name>``; any other key is an error).  With ``decls``, :func:`validate` it
    (against ``reads``, what one spec reads, when given: unread arrays may hold anything); without,
    every signal must be finite and every weight finite and >= 0 on present edges
    (:func:`check_values`), unless ``check_all`` is False (a caller that validates per spec)."""
    check_archive(path)
    try:
        data = np.load(os.fspath(path), allow_pickle=False)
    except FileNotFoundError:
        raise trace_error(path, "no such file") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise trace_error(path, f"not a readable .npz trace ({e})") from None
    signals: dict[str, Any] = {}
    attributes: dict[str, Any] = {}
    edges: dict[str, Any] = {}
    adjacency = None
    timing: dict[str, Any] = {}
    with data:
        for key in data.files:
            try:
                arr = data[key]
            except ValueError as e:
                if "pickle" in str(e):  # object arrays need pickle: refuse them
                    raise trace_error(path, f"{key} cannot be read without pickle ({e})") from None
                raise trace_error(path, f"array '{key}' is damaged ({e})") from None
            except (OSError, EOFError, zipfile.BadZipFile, zlib.error) as e:
                raise trace_error(path, f"array '{key}' is damaged ({e})") from None
            kind, _, name = key.partition("/")
            if key == "adjacency":
                adjacency = arr
            elif key in ("time", "dt"):
                timing[key] = arr
            elif kind == "signal" and name:
                signals[name] = arr
            elif kind == "attribute" and name:
                attributes[name] = arr
            elif kind == "edge" and name:
                edges[name] = arr
            else:
                raise trace_error(path, f"unknown key '{key}' (expected signal/<name>, "
                                 "attribute/<name>, adjacency, edge/<name>, time or dt)")
    if adjacency is None:
        raise trace_error(path, "missing key 'adjacency' (expected (*batch, T, N, N) bool)")
    try:
        time = _sampling_times(timing, int(np.shape(adjacency)[-3]) if np.ndim(adjacency) >= 3 else 0)
    except TraceError as e:
        raise trace_error(path, e.message) from None
    trace = Trace(signals, attributes, adjacency, edges, time)
    try:
        if decls is not None:
            validate(trace, decls, reads)
        elif check_all:  # what no spec is known to read: every value, so no NaN reaches a monitor unsaid
            check_values(trace, signals, edges)
    except TraceError as e:
        raise trace_error(path, e.message) from None
    return trace


def _sampling_times(timing: Mapping[str, Any], T: int) -> np.ndarray | None:
    """The trace's times from its ``time`` (T,) or ``dt`` () array (not both), or None (steps)."""
    if "time" in timing and "dt" in timing:
        raise TraceError("both 'time' and 'dt' are given; keep one (dt means time = dt * (0, 1, ..., T - 1))")
    if "dt" in timing:
        dt = np.asarray(timing["dt"])
        if dt.shape != () or dt.dtype.kind not in "fiu" or not np.isfinite(dt) or dt <= 0:
            raise TraceError(f"dt must be one positive number (shape ()), got shape {_fmt(dt.shape)}: {dt!r}")
        return check_time(float(dt) * np.arange(T), T)
    if "time" in timing:
        return check_time(timing["time"], T)
    return None


_ZIP_MAGIC = b"PK\x03\x04"
_NPY_MAGIC = b"\x93NUMPY"


def check_archive(path: str | os.PathLike[str]) -> None:
    """Refuse, in words, what is not a whole .npz (zip) archive before NumPy reads it.

    Without this NumPy calls random bytes "pickled data", and a truncated archive escapes
    as ``zipfile.BadZipFile`` or ``EOFError``.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(len(_NPY_MAGIC))
    except FileNotFoundError:
        raise trace_error(path, "no such file") from None
    except OSError as e:
        raise trace_error(path, f"cannot read the file: {e.strerror or e}") from None
    if not head:
        raise trace_error(path, "the file is empty, not a .npz trace")
    if head.startswith(_NPY_MAGIC):
        raise trace_error(path, "this is a single .npy array, not a .npz trace (write one with "
                          "strelc.traces.save_npz or numpy.savez)")
    if not head.startswith(_ZIP_MAGIC):
        raise trace_error(path, "not a .npz trace (a .npz file is a zip archive of .npy arrays)")
    if not zipfile.is_zipfile(path):
        raise trace_error(path, "truncated or damaged .npz archive (its zip directory is missing)")


def save_npz(path: str | os.PathLike[str], trace: Trace) -> None:
    """Write ``trace`` as .npz, atomically (a temporary file renamed over ``path``)."""
    arrays: dict[str, np.ndarray] = {"adjacency": np.asarray(trace.adjacency, dtype=bool)}
    arrays.update({f"signal/{k}": np.asarray(v, dtype=np.float64) for k, v in trace.signals.items()})
    arrays.update({f"attribute/{k}": np.asarray(v, dtype=str) for k, v in trace.attributes.items()})
    arrays.update({f"edge/{k}": np.asarray(v, dtype=np.float64) for k, v in trace.edges.items()})
    if trace.time is not None:
        arrays["time"] = np.asarray(trace.time, dtype=np.float64)
    atomic_write(path, lambda f: np.savez(f, **arrays))  # type: ignore[arg-type]  # (the stubs read a name as allow_pickle)


def atomic_write(path: str | os.PathLike[str], write: Callable[[Any], None], mode: str = "wb") -> None:
    """Write through ``write(file)`` to a temporary file next to ``path``, then rename it over.

    The result keeps the permissions of the file it replaces (a new file gets the usual
    0666 & ~umask, not mkstemp's 0600); text modes write UTF-8 without newline translation.
    """
    target = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(target))
    fd, tmp = tempfile.mkstemp(prefix=".strelc-", dir=directory)
    try:
        with (os.fdopen(fd, mode) if "b" in mode else os.fdopen(fd, mode, encoding="utf-8", newline="")) as f:
            write(f)
        try:
            perms = os.stat(target).st_mode & 0o7777
        except OSError:
            umask = os.umask(0)
            os.umask(umask)
            perms = 0o666 & ~umask
        os.chmod(tmp, perms)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
