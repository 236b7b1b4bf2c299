"""Where independent calls run: in this process, a local process pool, or Dask distributed (the batch studies' samples, the report's stages and verification scenarios).

Every backend has the same small interface: used as a context manager (it starts its workers
on entry and stops them on exit), :meth:`Backend.map_unordered` takes a module-level function
and a sequence of items and yields ``(item, result, error)`` as each call finishes, in whatever
order they finish; ``error`` is ``None`` or the exception that the machinery (not the function)
raised, e.g. a worker process that died. At most ``window`` calls are in flight at once, so a
study of a million samples neither floods the workers' queues nor loses more than the samples in
flight when it is interrupted.

* :class:`InProcessBackend`: one call after another, here (debugging, profiling, the baseline).
* :class:`ProcessPoolBackend`: a local pool of worker processes, one per core by default,
  started by a fork server that has imported spherectl once (so workers start in milliseconds).
  A worker that dies takes down the pool: the pool is restarted, the calls that were in
  flight run again one at a time, and the one that kills its worker alone is yielded with the
  error.
* :class:`DaskBackend`: Dask distributed. Without an address it starts a ``LocalCluster`` on
  the loopback interface only (127.0.0.1, its HTTP server on a free loopback port) with one
  single-threaded worker process per requested worker, and closes it on exit; with an address (``tcp://host:8786``) it connects to
  that scheduler, and the same study runs on a cluster unchanged (the workers need spherectl
  installed). Connecting and starting are bounded by ``timeout`` seconds.
"""

from __future__ import annotations

import ctypes
import logging
import multiprocessing
import os
import signal
import socket
import sys
from abc import ABC, abstractmethod
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, Iterator, Sequence

from .bounds import check_bound
from .exceptions import ParameterError, did_you_mean

__all__ = [
    "Backend",
    "InProcessBackend",
    "ProcessPoolBackend",
    "DaskBackend",
    "BACKENDS",
    "make_backend",
    "default_workers",
    "die_with_parent",
    "check_scheduler_reachable",
]

BACKENDS: tuple[str, ...] = ("inprocess", "processes", "dask")


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class Backend(ABC):
    """Base class of the backends (see the module docstring).

    Attributes
    ----------
    name : str
        One of :data:`BACKENDS`.
    workers : int
        Calls that run at once.
    window : int
        Calls in flight at most.
    """

    name: str = ""

    def __init__(self, workers: int = 1, window: int | None = None):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ParameterError(f"workers = {workers!r} must be an integer >= 1")
        check_bound("workers", workers, "workers")
        self.workers = workers
        self.window = window if window is not None else 4 * workers
        if isinstance(self.window, bool) or not isinstance(self.window, int) or self.window < 1:
            raise ParameterError(f"window = {window!r} must be an integer >= 1")

    def __enter__(self) -> "Backend":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        """Start the workers (called on entering the context)."""

    def close(self) -> None:
        """Stop the workers; calls not yet finished are cancelled."""

    def describe(self) -> str:
        """One line: the backend and its workers."""
        return f"{self.name} with {self.workers} worker{'s' if self.workers != 1 else ''}"

    @abstractmethod
    def map_unordered(self, function: Callable[[Any], Any], items: Sequence) -> Iterator[tuple[Any, Any, BaseException | None]]:
        """Yield ``(item, function(item), None)`` (or ``(item, None, error)``) as calls finish."""


class InProcessBackend(Backend):
    """Run every call here, one after another (see the module docstring)."""

    name = "inprocess"

    def __init__(self, workers: int = 1, window: int | None = None):
        if workers != 1:
            raise ParameterError(f"workers = {workers!r}: the in-process backend runs one call at a time; "
                                 "use --backend processes or dask for more")
        super().__init__(1, window)

    def map_unordered(self, function, items):
        """Call *function* on each item in turn."""
        for item in items:
            yield item, function(item), None


class ProcessPoolBackend(Backend):
    """A local pool of worker processes (see the module docstring).

    Parameters
    ----------
    workers : int, optional
        Worker processes (default: one per core, :func:`default_workers`).
    window : int, optional
        Calls in flight at most (default ``4 * workers``).
    start_method : {"forkserver", "spawn", "fork"}
        How workers are started; the default fork server is safe next to threads.
    """

    name = "processes"

    def __init__(self, workers: int | None = None, window: int | None = None, *, start_method: str = "forkserver"):
        super().__init__(default_workers() if workers is None else workers, window)
        methods = multiprocessing.get_all_start_methods()
        if start_method not in methods:
            raise ParameterError(f"start_method = {start_method!r} is not available here"
                                 f"{did_you_mean(start_method, methods)}; available: {', '.join(methods)}")
        self.start_method = start_method
        self._pool = None

    def start(self) -> None:
        """Start the pool (workers are created on the first calls)."""
        context = multiprocessing.get_context(self.start_method)
        if self.start_method == "forkserver":
            # only the cheap package face: a preloaded module that imports numpy starts BLAS threads in
            # the server, and a process forked from one with threads can deadlock (a test run hung so
            # with spherectl.studies.run preloaded; the old name spherectl.study_run no longer existed)
            # spherectl._forkserver_guard: the forkserver dies with the command (PR_SET_PDEATHSIG)
            context.set_forkserver_preload(["spherectl", "spherectl._forkserver_guard"])
        self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=context, initializer=die_with_parent)

    def close(self) -> None:
        """Shut the pool down, cancelling calls not started."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def map_unordered(self, function, items):
        """Submit at most ``window`` calls at a time; yield each as it finishes.

        When a worker dies, every call in flight is a suspect: the pool is restarted and the
        suspects run again one at a time, so the call that kills a worker on its own is the one
        reported (with the error), and the others finish normally.
        """
        if self._pool is None:
            self.start()
        queue = deque(items)
        suspects: deque = deque()
        running: dict = {}
        while queue or suspects or running:
            if suspects:
                if not running:
                    item = suspects.popleft()
                    running[self._pool.submit(function, item)] = (item, True)
            else:
                while queue and len(running) < self.window:
                    item = queue.popleft()
                    running[self._pool.submit(function, item)] = (item, False)
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            broken = False
            for future in done:
                item, alone = running.pop(future)
                try:
                    result = future.result()
                except BrokenProcessPool as exc:
                    broken = True
                    if alone:
                        yield item, None, exc
                    else:
                        suspects.append(item)
                    continue
                except Exception as exc:  # the machinery failed (pickling, ...): report, go on
                    yield item, None, exc
                    continue
                yield item, result, None
            if broken:
                suspects.extend(item for item, _ in running.values())
                running.clear()
                self.close()
                self.start()


class DaskBackend(Backend):
    """Dask distributed: a loopback ``LocalCluster`` it starts, or a scheduler at an address.

    Parameters
    ----------
    workers : int, optional
        Worker processes of the local cluster (default: one per core); with an address, only
        the number of calls in flight scales with it (default: the cluster's thread count).
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:port``); ``None`` starts a local cluster.
    window : int, optional
        Calls in flight at most (default ``4 * workers``).
    timeout : float
        [s] bound on starting the cluster and connecting to it.
    """

    name = "dask"

    def __init__(self, workers: int | None = None, scheduler: str | None = None, window: int | None = None, *,
                 timeout: float = 60.0):
        super().__init__(default_workers() if workers is None else workers, window)
        if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
            raise ParameterError(f"scheduler = {scheduler!r} must be an address such as tcp://127.0.0.1:8786")
        if not timeout > 0:
            raise ParameterError(f"timeout = {timeout!r} s must be > 0")
        self.scheduler = scheduler
        self.timeout = float(timeout)
        self._window_given = window is not None
        self._cluster = None
        self._client = None

    def describe(self) -> str:
        """One line: the cluster and its workers."""
        where = self.scheduler or (self._cluster.scheduler_address if self._cluster is not None else "local cluster")
        return f"dask at {where} with {self.workers} worker{'s' if self.workers != 1 else ''}"

    def start(self) -> None:
        """Start the local cluster (loopback only) or connect to the scheduler."""
        from distributed import Client, LocalCluster  # heavy (0.3 s) and only for the dask backend

        try:
            if self.scheduler is None:
                self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                             host="127.0.0.1", scheduler_port=0, dashboard_address="127.0.0.1:0",
                                             silence_logs=logging.ERROR, protocol="tcp")
                self._client = Client(self._cluster, timeout=self.timeout)
            else:
                self._client = Client(self.scheduler, timeout=self.timeout)
                threads = sum(self._client.nthreads().values())
                if threads < 1:
                    raise ParameterError(f"the scheduler at {self.scheduler} has no workers")
                self.workers = threads
                if not self._window_given:
                    self.window = 4 * threads
        except (OSError, TimeoutError) as exc:
            self.close()
            raise ParameterError(f"could not start or reach the Dask scheduler"
                                 f"{' at ' + self.scheduler if self.scheduler else ''}: {exc}") from None

    def close(self) -> None:
        """Close the client and, if this backend started it, the cluster."""
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def map_unordered(self, function, items):
        """Submit at most ``window`` calls at a time; yield each as it finishes."""
        from distributed import as_completed  # heavy (0.3 s) and only for the dask backend

        if self._client is None:
            self.start()
        queue = deque(items)
        pending = as_completed()
        owner: dict = {}
        while queue or owner:
            while queue and len(owner) < self.window:
                item = queue.popleft()
                future = self._client.submit(function, item, pure=False)
                owner[future.key] = item
                pending.add(future)
            future = next(pending)
            item = owner.pop(future.key)
            try:
                result = future.result()
            except Exception as exc:  # KilledWorker and the like: report, go on
                yield item, None, exc
                continue
            finally:
                future.release()
            yield item, result, None


def die_with_parent() -> None:
    """Ask Linux to SIGKILL this process when its parent dies (``prctl(PR_SET_PDEATHSIG)``).

    The initializer of every pool worker: a worker's parent is the forkserver (or the command), which
    itself ends when the command dies, so a SIGKILLed ``spherectl batch`` leaves no worker behind
    (and the resource tracker, whose pipe the workers held, then ends too). Elsewhere a no-op.
    """
    if not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() == 1:  # the parent died before the call
        os._exit(1)


_PR_SET_PDEATHSIG = 1


def check_scheduler_reachable(address: str, timeout: float = 3.0) -> None:
    """Open (and close) a TCP connection to the Dask scheduler *address* (``tcp://host:port`` or
    ``host:port``) within *timeout* seconds, so an unreachable one fails at once, before any file is
    written; else :class:`ParameterError` with one line."""
    text = str(address)
    rest = text.split("://", 1)[1] if "://" in text else text
    host, _, port = rest.rpartition(":")
    host = host.strip("[]")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ParameterError(f"--scheduler {text!r} must look like tcp://HOST:PORT, e.g. tcp://10.0.0.5:8786")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as exc:
        raise ParameterError(f"--scheduler {text}: the Dask scheduler cannot be reached within {timeout:g} s "
                             f"({exc.strerror or exc}); start it or check the address") from None


def make_backend(name: str = "processes", *, workers: int | None = None, scheduler: str | None = None,
                 window: int | None = None) -> Backend:
    """The backend *name* (:data:`BACKENDS`) with *workers* workers.

    ``scheduler`` (an address) implies and needs the ``dask`` backend.
    """
    if name not in BACKENDS:
        raise ParameterError(f"backend {name!r} is not a backend{did_you_mean(str(name), BACKENDS)}; "
                             f"backends: {', '.join(BACKENDS)}")
    if scheduler is not None and name != "dask":
        raise ParameterError(f"a scheduler address ({scheduler}) needs the dask backend, not {name!r}")
    if name == "inprocess":
        return InProcessBackend(1 if workers is None else workers, window)
    if name == "processes":
        return ProcessPoolBackend(workers, window)
    if scheduler is not None:
        check_scheduler_reachable(scheduler)
    return DaskBackend(workers, scheduler, window)
