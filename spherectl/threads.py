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
  on exit (``threadpoolctl``; about 10 us on entry and exit with the cached controller).
- :func:`prefer_one_blas_thread`: for the command line: sets ``OPENBLAS_NUM_THREADS`` and
  ``MKL_NUM_THREADS`` to 1 unless the user set them, read by the BLAS libraries loaded later and
  inherited by worker processes (the report's ``--workers``, a study's pool).
"""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager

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


@contextmanager
def one_blas_thread():
    """Run the block with every loaded BLAS library on one thread (module docstring)."""
    limiter = _thread_controller().limit(limits=1, user_api="blas")
    try:
        yield
    finally:
        limiter.restore_original_limits()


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
