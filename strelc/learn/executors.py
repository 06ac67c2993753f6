"""Where dataset jobs run: this process, local worker processes, or a Dask cluster.

An executor is a context manager with ``imap(fn, spec, seeds)``: an iterator of
``fn(spec, seed)`` results in the order they finish.  All three run the same function on the
same (spec, seed) pairs, so they give the same records; only the place and order differ.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

from strelc.diagnostics import StrelError

Job = Callable[[Any, int], Any]
EXECUTORS: tuple[str, ...] = ("local", "dask", "serial")


class ExecutorError(StrelError):
    """An executor that cannot start or lost its workers."""


class Executor(Protocol):
    name: str

    def __enter__(self) -> Any: ...

    def __exit__(self, *exc: object) -> None: ...

    def imap(self, fn: Job, spec: Any, seeds: Sequence[int]) -> Iterator[Any]: ...


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


class SerialExecutor:
    """Every job in this process, one after another (debugging, plug-in optimisers, tests)."""

    name = "serial"

    def __enter__(self) -> SerialExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def imap(self, fn: Job, spec: Any, seeds: Sequence[int]) -> Iterator[Any]:
        for s in seeds:
            yield fn(spec, s)


#: Seconds a worker is given to end after SIGTERM before it is killed (on Ctrl-C or an error).
STOP_GRACE = 1.0


def _ignore_sigint() -> None:
    """Worker initializer: Ctrl-C reaches the whole process group, but only the parent decides (it
    stops the workers itself), so a worker busy compiling never holds the exit up."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalExecutor:
    """``workers`` spawned processes (``spawn``: no forked jax/torch threads); at most 2 jobs queued each.
    Leaving the context by an exception (Ctrl-C included) ends the workers at once: SIGTERM, then
    SIGKILL after :data:`STOP_GRACE` s; their running jobs are lost, the finished ones are kept."""

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or default_workers()
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> LocalExecutor:
        self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=_ignore_sigint)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._pool is None:
            return
        pool, self._pool = self._pool, None
        if not exc or exc[0] is None:
            pool.shutdown(wait=True)
            return
        procs = list((getattr(pool, "_processes", None) or {}).values())  # the workers, to stop them now
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.join(STOP_GRACE)
            if proc.is_alive():
                proc.kill()
                proc.join(STOP_GRACE)

    def imap(self, fn: Job, spec: Any, seeds: Sequence[int]) -> Iterator[Any]:
        assert self._pool is not None, "use the executor as a context manager"
        todo = list(seeds)[::-1]
        running: set[Future[Any]] = set()
        try:
            while todo or running:
                while todo and len(running) < 2 * self.workers:
                    running.add(self._pool.submit(fn, spec, todo.pop()))
                finished, running = wait(running, return_when=FIRST_COMPLETED)
                for f in finished:
                    yield f.result()
        except BrokenProcessPool as e:
            raise ExecutorError("a worker process died (killed, or out of memory); the finished jobs are stored, "
                                "run the same command again to continue") from e


class DaskExecutor:
    """The jobs on a Dask distributed cluster: ``address`` (tcp://host:8786), or a LocalCluster of
    ``workers`` single-threaded processes when no address is given."""

    name = "dask"

    def __init__(self, address: str | None = None, workers: int | None = None, processes: bool = True) -> None:
        self.address = address
        self.workers = workers or default_workers()
        self.processes = processes
        self._client: Any = None
        self._cluster: Any = None

    def __enter__(self) -> DaskExecutor:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as e:
            raise ExecutorError("--executor dask needs dask.distributed (pip install 'strelc[dask]')") from e
        try:
            if self.address:
                self._client = Client(self.address, timeout="20s")
            else:
                self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=self.processes,
                                             dashboard_address=None)
                self._client = Client(self._cluster)
        except (OSError, TimeoutError) as e:
            self.__exit__(None, None, None)
            raise ExecutorError(f"cannot reach the Dask scheduler at {self.address}: {e}") from e
        return self

    def __exit__(self, *exc: object) -> None:
        for thing in (self._client, self._cluster):
            if thing is not None:
                thing.close()
        self._client = self._cluster = None

    def imap(self, fn: Job, spec: Any, seeds: Sequence[int]) -> Iterator[Any]:
        from dask.distributed import as_completed

        assert self._client is not None, "use the executor as a context manager"
        seeds = list(seeds)
        if not seeds:
            return
        futures = self._client.map(fn, [spec] * len(seeds), seeds, pure=False)
        try:
            for f in as_completed(futures):
                try:
                    result = f.result()
                except Exception as e:  # run_job records its own failures: this is the cluster's (a killed worker)
                    raise ExecutorError(f"the Dask cluster lost a job ({type(e).__name__}: {e}); the finished jobs are "
                                        "stored, run the same command again to continue") from e
                yield result
        finally:
            self._client.cancel(futures)


def make_executor(name: str, workers: int | None = None, scheduler: str | None = None) -> Executor:
    if name == "local":
        return LocalExecutor(workers)
    if name == "dask":
        return DaskExecutor(scheduler, workers)
    if name == "serial":
        return SerialExecutor()
    raise ExecutorError(f"unknown executor '{name}' (expected one of: {', '.join(EXECUTORS)})")
