"""Preloaded by the process pool's forkserver: make the forkserver die with the command that started it.

:class:`spherectl.studies.backends.ProcessPoolBackend` names this module in
``set_forkserver_preload``. Imported there -- and only there: the guard below checks that the
importing process is a forkserver (``multiprocessing.forkserver.main`` on the stack, started with
``python -c``) -- it asks Linux for ``SIGKILL`` when the parent dies (``prctl(PR_SET_PDEATHSIG)``).
The pool's workers, forked from the forkserver, ask the same of it in their initializer
(:func:`spherectl.studies.backends.die_with_parent`), so a SIGKILLed ``spherectl batch`` takes the
forkserver, the workers and then (its pipe closed) the resource tracker with it. Imported anywhere
else it does nothing. Without it a killed command left the forkserver and its workers running.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

__all__: list[str] = []

_PR_SET_PDEATHSIG = 1


def _in_forkserver() -> bool:
    if sys.argv[:1] != ["-c"] or "multiprocessing.forkserver" not in sys.modules:
        return False
    frame = sys._getframe()
    while frame is not None:
        if frame.f_code.co_name == "main" and frame.f_globals.get("__name__") == "multiprocessing.forkserver":
            return True
        frame = frame.f_back
    return False


if sys.platform.startswith("linux") and _in_forkserver():
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() == 1:  # the command died before the call
        os._exit(1)
