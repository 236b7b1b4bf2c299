"""BLAS threads: the small dense linear algebra of a control step runs on one.

OpenBLAS (numpy's and scipy's) splits a matrix product over every core once it is larger than a
few thousand multiply-adds. The condensed MPC's products (``G`` at horizon 30 is 310 x 60, ``R^T R``
60 x 60) are past that threshold but far too small to gain from it, and when the cores are busy
the split waits on threads that are not scheduled: on this project's 2-core machine at load 15.7
the condensed horizon-30 step took a median 41.5 ms with OpenBLAS's two threads (and the stage
recursion) against 7.2 ms with one (and the block-Toeplitz condensing, worth about 1.1x on its own
in CPU time): ``python benchmarks/bench_step.py``, the two alternating in one process. Processes
that run many such steps side by side (the report's verification scenarios, a study's workers)
each want one thread.

- :func:`one_blas_thread`: a context in which the loaded BLAS libraries use one thread, restored
  on exit (``threadpoolctl``'s library controllers, only the count of each BLAS library read and, if not 1, set and restored).
- :func:`prefer_one_blas_thread`: for the command line: sets ``OPENBLAS_NUM_THREADS`` and
  ``MKL_NUM_THREADS`` to 1 unless the user set them, read by the BLAS libraries loaded later and
  inherited by worker processes (the report's ``--workers``, a study's pool).
"""

from __future__ import annotations

import os
import sys

from threadpoolctl import ThreadpoolController

__all__ = ["BLAS_THREAD_VARIABLES", "one_blas_thread", "prefer_one_blas_thread"]

BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
"""Environment variables that fix the thread count of a BLAS library when it loads."""

_controller = {"libraries": None, "controller": None}


def _thread_controller() -> ThreadpoolController:
    """threadpoolctl's controller, made again when modules were imported since (one may have loaded
    another BLAS library: scipy's, say)."""
    loaded = len(sys.modules)
    if _controller["controller"] is None or _controller["libraries"] != loaded:
        _controller["controller"] = ThreadpoolController()
        _controller["libraries"] = loaded
    return _controller["controller"]


def _blas_libraries() -> list:
    """The BLAS libraries' controllers of :func:`_thread_controller` (made again with it)."""
    controller = _thread_controller()
    if _controller.get("blas_of") is not controller:
        _controller["blas"] = [lib for lib in controller.lib_controllers if lib.user_api == "blas"]
        _controller["blas_of"] = controller
    return _controller["blas"]


class _OneBlasThread:
    """The context of :func:`one_blas_thread`: each BLAS library not on one thread already is set to
    one on entry and back to its count on exit (threadpoolctl's limit and restore, without its scan of
    every library's information: one such context a control step)."""

    __slots__ = ("_changed",)

    def __enter__(self):
        changed = []
        for lib in _blas_libraries():
            count = lib.get_num_threads()
            if count is not None and count != 1:
                lib.set_num_threads(1)
                changed.append((lib, count))
        self._changed = changed
        return self

    def __exit__(self, *exc) -> bool:
        for lib, count in self._changed:
            lib.set_num_threads(count)
        return False


def one_blas_thread() -> _OneBlasThread:
    """Run the block with every loaded BLAS library on one thread (module docstring)."""
    return _OneBlasThread()


def prefer_one_blas_thread() -> None:
    """One BLAS thread for the BLAS libraries loaded from now on, in this process and in its worker
    processes, unless the user chose a number in one of :data:`BLAS_THREAD_VARIABLES` (module
    docstring). A library loaded already keeps its threads (the MPC step limits them itself,
    :func:`one_blas_thread`); limiting them here would cost every command a scan of the loaded
    libraries."""
    if any(name in os.environ for name in BLAS_THREAD_VARIABLES):
        return
    for name in BLAS_THREAD_VARIABLES:
        os.environ[name] = "1"
