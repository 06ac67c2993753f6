"""The per-user compile cache: what one process compiled, the next one loads instead.

It holds jax's persistent compilation cache (XLA executables, keyed by jax on the program), the
traced programs of synthesis objectives (keyed here on the scenario, the argument shapes and
strelc's own source, so a second process skips tracing too) and the parser tables of the grammar.
The directory is ``$STRELC_CACHE_DIR``, else the platform's per-user cache folder (``~/.cache/strelc``
on Linux, ``$XDG_CACHE_HOME/strelc`` where that is set).  ``STRELC_NO_CACHE=1`` (the commands'
``--no-cache``, inherited by worker processes) turns it off: nothing is then read or written.

The cache is an accelerator, never a source of truth: a directory that cannot be created or
written, or an entry that cannot be read back, costs one warning line and a fresh compile.
Entries are written to a temporary file and renamed into place, so processes filling the cache at
once never see a partial entry.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import os
import sys
import tempfile
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

ENV_DIR = "STRELC_CACHE_DIR"
ENV_OFF = "STRELC_NO_CACHE"

_warned: set[str] = set()


def warn(message: str) -> None:
    """One line on stderr, once per message and process."""
    if message not in _warned:
        _warned.add(message)
        print(f"strelc: warning: {message}", file=sys.stderr)


def disable() -> None:
    """Turn the cache off for this process and the processes it starts (``--no-cache``)."""
    os.environ[ENV_OFF] = "1"


def enabled() -> bool:
    return os.environ.get(ENV_OFF, "").strip().lower() in ("", "0", "false", "no")


def default_dir() -> Path:
    """The platform's per-user cache folder for strelc."""
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
        return base / "strelc" / "Cache"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "strelc"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "strelc"


def directory() -> Path | None:
    """The usable cache directory (created if needed), or None when it is off or unusable (warned once)."""
    if not enabled():
        return None
    root = Path(os.environ.get(ENV_DIR) or default_dir()).expanduser()
    return _usable(str(root))


@lru_cache(maxsize=8)
def _usable(root: str) -> Path | None:
    path = Path(root)
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        warn(f"cache directory {path} is not usable ({e.strerror or e}); compiling without a cache "
             f"(set {ENV_DIR} or pass --no-cache)")
        return None
    return path


_SUM = 32  # bytes of the sha256 each entry starts with: a damaged entry is never taken for a good one


def load(kind: str, key: str) -> bytes | None:
    """The entry ``kind/key``, or None (absent, off, unreadable or damaged: warned and removed)."""
    root = directory()
    if root is None:
        return None
    try:
        blob = (root / kind / key).read_bytes()
    except FileNotFoundError:
        return None
    except OSError as e:
        warn(f"cache entry {root / kind / key} cannot be read ({e.strerror or e}); compiling afresh")
        return None
    if len(blob) < _SUM or hashlib.sha256(blob[_SUM:]).digest() != blob[:_SUM]:
        bad_entry(kind, key, ValueError("checksum mismatch"))
        return None
    return blob[_SUM:]


def store(kind: str, key: str, data: bytes) -> None:
    """Write ``kind/key`` atomically (a temporary file renamed into place); failures only warn."""
    root = directory()
    if root is None:
        return
    folder = root / kind
    tmp = None
    try:
        folder.mkdir(exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{key[:16]}-")
        with os.fdopen(fd, "wb") as f:
            f.write(hashlib.sha256(data).digest())
            f.write(data)
        os.replace(tmp, folder / key)
    except OSError as e:
        warn(f"cannot write to the cache directory {folder} ({e.strerror or e}); the next process compiles again")
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)


def bad_entry(kind: str, key: str, error: BaseException) -> None:
    """Warn about an entry that did not load, and remove it so the next process writes it anew."""
    root = directory()
    where = f"{kind}/{key[:16]}" if root is None else str(root / kind / key)
    warn(f"cache entry {where} is corrupt ({type(error).__name__}: {error}); compiling afresh")
    if root is not None:
        (root / kind / key).unlink(missing_ok=True)


class Unkeyable(Exception):
    """A value :func:`digest` cannot reduce to bytes faithfully (a function, an opaque object)."""


def digest(*parts: Any) -> str | None:
    """A sha256 of ``parts`` and of strelc's code and versions, or None when a part cannot be keyed.

    Dataclasses (their compared fields), arrays (dtype, shape, bytes), numbers, strings, paths (with
    the file's contents), enums and containers of these are keyed by value; anything else (a function,
    an object with hidden state) makes the whole key None, so it is never cached rather than cached
    under a key that misses what it depends on.
    """
    h = hashlib.sha256(code_digest().encode())
    try:
        for p in parts:
            _feed(h, p)
    except Unkeyable:
        return None
    return h.hexdigest()


def _feed(h: Any, x: Any) -> None:
    if x is None or isinstance(x, bool | int | float | complex | str | bytes):
        h.update(f"{type(x).__name__}:{x!r};".encode())
    elif isinstance(x, enum.Enum):
        h.update(f"enum:{type(x).__qualname__}.{x.name};".encode())
    elif isinstance(x, np.generic):
        _feed(h, x.item())
    elif isinstance(x, np.ndarray):
        if x.dtype == object:
            raise Unkeyable(type(x))
        h.update(f"array:{x.dtype.str}:{x.shape};".encode())
        h.update(np.ascontiguousarray(x).tobytes())
    elif isinstance(x, Path):
        h.update(f"path:{x};".encode())
        if x.is_file():
            h.update(hashlib.sha256(x.read_bytes()).digest())
    elif dataclasses.is_dataclass(x) and not isinstance(x, type):
        h.update(f"dc:{type(x).__module__}.{type(x).__qualname__}(".encode())
        for f in dataclasses.fields(x):
            if f.compare:
                h.update(f"{f.name}=".encode())
                _feed(h, getattr(x, f.name))
        h.update(b")")
    elif isinstance(x, Mapping):
        h.update(b"{")
        for k in sorted(x, key=repr):
            _feed(h, k)
            _feed(h, x[k])
        h.update(b"}")
    elif isinstance(x, list | tuple):
        h.update(f"{type(x).__name__}[".encode())
        for v in x:
            _feed(h, v)
        h.update(b"]")
    elif isinstance(x, set | frozenset):
        _feed(h, sorted(x, key=repr))
    else:
        raise Unkeyable(type(x))


@lru_cache(maxsize=1)
def code_digest() -> str:
    """sha256 of strelc's sources (grammar and backends included), Python's and NumPy's versions: a
    changed strelc never loads another's entries (callers add the versions of their own libraries)."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for folder, dirs, files in os.walk(root, followlinks=True):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith((".py", ".lark")):
                p = Path(folder, name)
                h.update(str(p.relative_to(root)).encode())
                h.update(p.read_bytes())
    h.update(f"python {sys.version_info[:3]}; numpy {np.__version__}".encode())
    return h.hexdigest()
