"""The compile cache on jax: jax's persistent compilation cache in strelc's cache directory, and
jitted functions whose compiled executables are kept there too (:mod:`strelc.cache`).

Not part of :class:`strelc.backends.jax.JaxBackend` (whose source ``strelc compile`` copies into
standalone modules): the compile points of strelc (synthesis objectives, the receding-horizon
controller) call :func:`jit_cached`.  A cache directory the user gave jax is left as it is.
"""

from __future__ import annotations

import os
import pickle
import platform
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import lru_cache
from typing import Any

import jax
import jax.numpy as jnp
import jaxlib
import numpy as np

from strelc import cache

#: jax's persistent cache keeps programs that took at least this long to compile (smaller ones
#: compile about as fast as a look-up), and at most this many bytes (least recently used first out).
MIN_COMPILE_SECONDS = 0.05
MAX_BYTES = 1 << 30

_OURS: list[str | None] = [None]  # the directory strelc gave jax, if any


def inline_dispatch() -> None:
    """Run jax's CPU computations on the calling thread (``jax_cpu_enable_async_dispatch`` off), unless
    the environment sets it: strelc's optimisers make many small calls (an SQP step is one gradient of a
    few hundred operations), where handing each to XLA's dispatch thread and waiting for it costs more
    than the computation (a reach-avoid gradient: 75 -> 29 us of CPU; `benchmarks/stl_benchmarks.py`).
    jax reads the flag when it creates its CPU client, so this acts only before the first jax computation
    of the process; numbers are the same either way."""
    if "JAX_CPU_ENABLE_ASYNC_DISPATCH" not in os.environ:
        jax.config.update("jax_cpu_enable_async_dispatch", False)


def use_compile_cache() -> None:
    """Point jax's persistent compilation cache at ``<strelc cache>/jax``, or take ours away when the
    cache is off; a directory the user configured is never touched."""
    root = cache.directory()
    want = None if root is None else str(root / "jax")
    have = jax.config.values.get("jax_compilation_cache_dir")
    if (have is not None and have != _OURS[0]) or want == have:
        return
    jax.config.update("jax_compilation_cache_dir", want)
    if want is not None:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
        try:  # with a size cap jax locks the directory around each read and write: safe for many processes
            import filelock  # noqa: F401

            jax.config.update("jax_compilation_cache_max_size", MAX_BYTES)
        except ImportError:
            pass
    _OURS[0] = want
    from jax._src import compilation_cache

    compilation_cache.reset_cache()  # jax decides once per process whether a cache is in use


def jit_cached(fn: Callable[..., Any], key: str | None) -> Callable[..., Any]:
    """``jax.jit(fn)`` whose executable is kept in the cache under ``key`` (a :func:`strelc.cache.digest`
    of everything ``fn`` depends on) and the argument shapes, so a later process loads it instead of
    tracing and compiling again; ``key`` None or the cache off: a plain jit."""
    inline_dispatch()
    use_compile_cache()
    jitted = jax.jit(fn)
    if key is None or cache.directory() is None:
        return jitted
    programs: dict[tuple[Any, ...], Callable[..., Any]] = {}
    seen: dict[tuple[Any, ...], Callable[..., Any]] = {}  # by the arrays' own shapes and dtypes: no canonicalising

    def run(*args: Any) -> Any:
        x64 = _x64()
        if all(isinstance(a, np.ndarray) for a in args):  # the common case (an optimiser's numpy arrays), a
            fast = (x64, *((a.shape, a.dtype) for a in args))  # few microseconds cheaper per call
            f = seen.get(fast)
            if f is None:
                f = seen[fast] = program(x64, args)
            return f(*args)
        return program(x64, args)(*args)

    def program(x64: bool, args: tuple[Any, ...]) -> Callable[..., Any]:
        sig = (x64, *((np.shape(a), _dtype(a)) for a in args))
        f = programs.get(sig)
        if f is None:
            f = programs[sig] = _executable(jitted, key, sig)
        return f

    return run


def _x64() -> bool:
    return bool(jax.dtypes.canonicalize_dtype(jnp.float64) == jnp.float64)


def _dtype(a: Any) -> str:
    d = a.dtype if hasattr(a, "dtype") else np.asarray(a).dtype
    return str(jax.dtypes.canonicalize_dtype(d).name)


def _executable(jitted: Any, key: str, sig: tuple[Any, ...]) -> Callable[..., Any]:
    """The compiled program of ``jitted`` at argument shapes ``sig``: loaded, or traced, compiled and stored.

    What is kept is XLA's executable itself (``jax.experimental.serialize_executable``), so a later
    process neither traces nor lowers nor looks the program up in jax's cache: it reads one file
    and loads the executable.  A program that calls back into Python (``jax.pure_callback``: a
    pointer into this process) or that jax cannot serialise stays the compiled one, not kept; a
    compile error surfaces from the plain jit, at the caller."""
    from jax.experimental import serialize_executable

    name = cache.digest("jax-executable", key, sig, jax.__version__, jaxlib.__version__, _machine())
    if name is None:
        return jitted  # type: ignore[no-any-return]
    specs = tuple(jax.ShapeDtypeStruct(shape, dtype) for shape, dtype in sig[1:])
    blob = cache.load("exec", name)
    if blob is not None:
        try:
            data, out_tree = pickle.loads(zlib.decompress(blob))
            return serialize_executable.deserialize_and_load(  # type: ignore[no-any-return]
                data, jax.tree_util.tree_structure((specs, {})), out_tree)
        except Exception as e:  # a foreign or damaged entry that passed the checksum: compile afresh
            cache.bad_entry("exec", name, e)
    try:
        with _fresh_compile():
            compiled = jitted.lower(*specs).compile()
    except Exception:
        return jitted  # type: ignore[no-any-return]
    if getattr(getattr(compiled._executable, "_unloaded_executable", None), "host_callbacks", ()):
        return compiled  # type: ignore[no-any-return]  # calls back into this process (jax.pure_callback)
    try:
        data, _, out_tree = serialize_executable.serialize(compiled)
        blob = zlib.compress(pickle.dumps((data, out_tree)), 1)  # a quarter of the size, for 5 ms
    except Exception:  # e.g. a program with constants jax does not serialise: compiled, not kept
        return compiled  # type: ignore[no-any-return]
    cache.store("exec", name, blob)
    return compiled  # type: ignore[no-any-return]


@contextmanager
def _fresh_compile() -> Iterator[None]:
    """jax's persistent cache off for one compile: on XLA:CPU (jaxlib 0.10) an executable jax loaded
    from its cache serialises without its kernels ('Function ... not found' when the copy runs), so what
    strelc keeps is always compiled here; nor is it kept twice."""
    if not jax.config.values.get("jax_enable_compilation_cache", True):
        yield
        return
    from jax._src import compilation_cache

    jax.config.update("jax_enable_compilation_cache", False)
    compilation_cache.reset_cache()
    try:
        yield
    finally:
        jax.config.update("jax_enable_compilation_cache", True)
        compilation_cache.reset_cache()


@lru_cache(maxsize=1)
def _machine() -> tuple[str, ...]:
    """What an executable is built for besides jax's version: the backend (platform, version, device
    kind), XLA's flags, and the host CPU's instruction sets (a cache directory shared between machines
    must not hand one an executable with instructions it lacks)."""
    dev = jax.devices()[0]
    flags = ""
    try:
        with open("/proc/cpuinfo") as f:
            flags = next((line.split(":", 1)[1].strip() for line in f if line.startswith(("flags", "Features"))), "")
    except OSError:
        pass
    return (dev.platform, dev.client.platform_version, dev.device_kind, os.environ.get("XLA_FLAGS", ""),
            platform.machine(), platform.processor(), flags)


def prune_damaged() -> int:
    """Remove the entries of jax's cache that do not decompress (jax warns about one and compiles
    afresh, but never overwrites it, so it would warn in every later process); under jax's own
    lock, so a half-written entry of another process is never taken for a damaged one.  The number
    removed."""
    root = cache.directory()
    if root is None or not (root / "jax").is_dir():
        return 0
    try:
        import filelock
        from jax._src.compilation_cache import decompress_executable
    except ImportError:
        return 0
    gone = 0
    try:
        with filelock.FileLock(str(root / "jax" / ".lockfile"), timeout=10):
            for entry in (root / "jax").glob("*-cache"):
                try:
                    decompress_executable(entry.read_bytes())
                except OSError:
                    continue
                except Exception:
                    entry.unlink(missing_ok=True)
                    gone += 1
    except (OSError, filelock.Timeout):
        return gone
    return gone
