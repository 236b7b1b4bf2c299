"""Verification runs of the report's stages: in turn here, or on the process pool, and a run's memo.

**Verification scenarios in parallel.** The LQR, MPC and estimation stages run their verification
scenarios through :func:`run_scenarios` (:func:`run_jobs` for any module-level function): one after
the other here, or -- when the progress handle carries ``scenario_workers`` > 1
(``run_report(scenario_workers=N)``, ``spherectl report --scenario-workers N``) -- at once on the
project's process pool (:class:`~spherectl.backends.ProcessPoolBackend`), each scenario with its own
copy of the controller, as it is when run in turn: every scenario starts from the controller's reset,
so the outcomes are the same either way (``report.json`` equal, ``tools/compare_reports.py``). The
progress handle counts each scenario as it finishes.

**The run's memo.** The stages one report run computes in one process share a memo of verification
outcomes (``progress.memo``, a dict; :func:`spherectl.report.run_report` makes one per run): a
scenario whose :func:`scenario_key` -- scenario, parameters, the controller as pickled after its
reset -- is already there is taken from it instead of being run again. So the ``estimation`` stage's
full-state runs (``controllers/lqr_cruise_imu.toml`` has the gains of ``lqr_cruise.toml``) are the
``lqr`` stage's. The stages computed at once on the stage pool share one too (:class:`SharedMemo`, a
folder of pickled outcomes): before it runs a scenario a stage *claims* its key there; a scenario
another stage has claimed is taken up after the stage's own runs, waiting for the other's outcome (and
run here after all if that stage failed or its process is gone). So each run is made once per report,
on whichever worker gets to it first.

**Steps of the stages on the pool.** :class:`StepRelay` (the command's side) and :class:`RemoteBar`
(a worker's) carry each stage's progress steps from its worker process to its bar, so that a stage
on the pool counts its steps as one computed here does.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import queue
import threading
import time
from multiprocessing.connection import Client, Listener
from pathlib import Path

from ..backends import make_backend
from ..control.verification import run_scenario_named
from ..fileio import atomic_write_bytes
from ..model.params import RobotParams
from .plots import solve_time_histogram

__all__ = ["run_jobs", "run_scenarios", "scenario_key", "SharedMemo"]


def _scenario_job(item):
    """One verification scenario (in a worker or here): ``(outcome, solver statistics, solve-time
    histogram)``, the last two None for a controller without a solve log."""
    name, controller, params = item
    outcome = run_scenario_named(name, controller, params)
    log = getattr(controller, "log", None)
    return outcome, (None if log is None else log.statistics()), (None if log is None else solve_time_histogram(log))


def scenario_key(name: str, controller, params: RobotParams) -> str | None:
    """The key of one verification scenario's outcome in a run's memo (module docstring): the SHA-256
    of the scenario, the parameters and the controller as pickled after its reset. Every scenario
    resets its controller first, so two controllers that pickle alike after a reset give the same
    outcome (a controller that ran before may pickle otherwise, e.g. with a stale trim cache: then
    the key differs and the scenario is run again, never reused wrongly). None (no memo) for a
    controller with a solve log (the MPC: its statistics are measured, not reproduced) or one that
    does not pickle (an output-feedback loop)."""
    if getattr(controller, "log", None) is not None:
        return None
    try:
        controller.reset()
        state = pickle.dumps(controller, protocol=4)
    except (pickle.PicklingError, AttributeError, TypeError):
        return None
    payload = json.dumps([name, params.to_dict()], sort_keys=True, default=str).encode()
    return hashlib.sha256(payload + state).hexdigest()


def run_jobs(function, items, labels, progress) -> list:
    """``[function(item) for item in items]`` in their order: in turn here (one progress step per item,
    named by *labels*), or on ``progress.scenario_workers`` worker processes when that is > 1 (each
    step as its item finishes). *function* is a module-level function (it is pickled to the workers)."""
    items, labels = list(items), list(labels)
    workers = min(int(getattr(progress, "scenario_workers", 1) or 1), len(items))
    if workers <= 1:
        out = []
        for item, label in zip(items, labels):
            out.append(function(item))
            progress.step(label)
        return out
    results: dict = {}
    with make_backend("processes", workers=workers, window=len(items)) as backend:
        for (index, item), result, error in backend.map_unordered(_indexed, [(i, (function, it))
                                                                             for i, it in enumerate(items)]):
            if error is not None:  # the machinery failed (a worker died): the stage fails with it
                raise RuntimeError(f"{labels[index]!r}: {type(error).__name__}: {error}") from error
            results[index] = result
            progress.step(labels[index])
    return [results[i] for i in range(len(items))]


def _indexed(item):
    _, (function, argument) = item
    return function(argument)


def run_scenarios(controller, params: RobotParams, names, progress) -> list:
    """``[(outcome, statistics, histogram)]`` of the scenarios *names* in their order (module docstring):
    in turn here, or on ``progress.scenario_workers`` worker processes when that is > 1. A scenario
    already in the run's memo (``progress.memo``, keyed by :func:`scenario_key`: a dict, or the
    :class:`SharedMemo` of the stages on the pool) is taken from it; with a shared memo, a scenario
    another stage has claimed is taken from it once that stage has run it (after this stage's own)."""
    names = list(names)
    memo = getattr(progress, "memo", None)
    # every key before any run: the controller as it came, fresh (it pickles otherwise once it has run)
    keys = [scenario_key(n, controller, params) if memo is not None else None for n in names]
    results, later = {}, []

    def reused(i, result):
        results[i] = result
        progress.step(f"{names[i]} (the same run as an earlier stage's)")

    def compute(indices):
        done = run_jobs(_scenario_job, [(names[i], controller, params) for i in indices],
                        [names[i] for i in indices], progress)
        for i, r in zip(indices, done):
            results[i] = r
            if keys[i] is not None:
                memo[keys[i]] = r

    mine = []
    for i, k in enumerate(keys):
        if k is not None and k in memo:
            reused(i, memo[k])
        elif k is None or _claim(memo, k):
            mine.append(i)
        else:
            later.append(i)  # another stage of this run is making it
    try:
        if int(getattr(progress, "scenario_workers", 1) or 1) > 1:
            compute(mine)
        else:  # one at a time, so that a stage waiting on the other's runs finds more of them done
            for i in mine:
                compute([i])
    except BaseException:  # the claims this stage cannot keep: a stage waiting for them runs them
        for i in mine:
            if i not in results and keys[i] is not None:
                _release(memo, keys[i])
        raise
    for i in later:
        result = memo.wait(keys[i])
        if result is None:  # that stage failed, or its process is gone: run here
            compute([i])
        else:
            reused(i, result)
    return [results[i] for i in range(len(names))]


def _claim(memo, key: str) -> bool:
    return memo.claim(key) if isinstance(memo, SharedMemo) else True


def _release(memo, key: str) -> None:
    if isinstance(memo, SharedMemo):
        memo.release(key)


class SharedMemo:
    """The run's memo of verification outcomes shared by the stages computed at once on the stage pool
    (module docstring): one file per key in *folder* (made and removed by
    :func:`spherectl.report.run_report`). ``key in memo``, ``memo[key]`` and ``memo[key] = result``
    as a dict's (the outcome pickled, written atomically); :meth:`claim` before running a key,
    :meth:`release` when that run failed, :meth:`wait` for a key another process claimed."""

    def __init__(self, folder, *, poll: float = 0.05):
        self.folder, self.poll = Path(folder), float(poll)

    def _file(self, key: str, kind: str) -> Path:
        return self.folder / f"{key}.{kind}"

    def __contains__(self, key: str) -> bool:
        return self._file(key, "outcome").exists()

    def __getitem__(self, key: str):
        try:
            return pickle.loads(self._file(key, "outcome").read_bytes())
        except FileNotFoundError:
            raise KeyError(key) from None

    def __setitem__(self, key: str, result) -> None:
        atomic_write_bytes(self._file(key, "outcome"), pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))

    def claim(self, key: str) -> bool:
        """True when this process may run *key* (no other has claimed it); the claim names this process."""
        try:
            fd = os.open(self._file(key, "claim"), os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        return True

    def release(self, key: str) -> None:
        """Give up the claim of *key* (its run failed here): a process waiting for it runs it itself."""
        atomic_write_bytes(self._file(key, "released"), b"")

    def wait(self, key: str):
        """The result of *key*, claimed by another process, once it is there; None when that process
        released it or is gone (then the caller runs it)."""
        while True:
            if key in self:
                return self[key]
            if self._file(key, "released").exists() or not self._claimant_alive(key):
                return self[key] if key in self else None
            time.sleep(self.poll)

    def _claimant_alive(self, key: str) -> bool:
        try:
            pid = int(self._file(key, "claim").read_text() or 0)
        except (OSError, ValueError):
            return True  # being written: the claim was just made
        if pid <= 0:
            return True
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True


# ---------------------------------------------------------------------- the steps of stages on the pool
class RemoteBar:
    """A stage's bar as seen from a worker process: each call is sent to the parent's
    :class:`StepRelay` (a lost connection only loses the steps: the stage goes on)."""

    def __init__(self, steps: tuple, index: int):
        self._index = index
        try:
            self._conn = Client(steps[0], authkey=steps[1])
        except OSError:
            self._conn = None

    def _send(self, what: str, value) -> None:
        if self._conn is not None:
            try:
                self._conn.send((self._index, what, value))
            except OSError:
                self._conn = None

    def reset(self, total=None) -> None:
        """The bar's ``reset(total)``, in the parent."""
        self._send("reset", total)

    def set_postfix_str(self, text: str = "") -> None:
        """The bar's ``set_postfix_str(text)``, in the parent."""
        self._send("postfix", text)

    def update(self, n=1) -> None:
        """The bar's ``update(n)``, in the parent."""
        self._send("update", n)

    def close(self) -> None:
        """End the connection (the bar itself is ended by the parent, :meth:`StepRelay.done`)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None


class StepRelay:
    """The parent's side of the steps of the stages computed on the pool, so that each stage's bar
    counts its steps as it does in turn: a local listener (:mod:`multiprocessing.connection`, a Unix
    socket with an authentication key) that each worker's :class:`RemoteBar` connects to, a thread
    per connection that reads its messages, and one thread that owns the bars and applies them in
    order. :meth:`done` ends a stage's bar (later steps of that stage are dropped). With *bars* None
    (no progress shown) nothing is started and :attr:`address` is None."""

    def __init__(self, bars: dict | None):
        self._bars, self.address = bars, None
        self._messages: queue.Queue = queue.Queue()
        self._listener = None
        self._threads: list = []

    def __enter__(self):
        if self._bars:
            key = os.urandom(32)
            self._listener = Listener(authkey=key)
            self.address = (self._listener.address, key)
            for target in (self._accept, self._apply):
                self._threads.append(threading.Thread(target=target, daemon=True, name="spherectl-report-steps"))
                self._threads[-1].start()
        return self

    def done(self, index: int, text: str) -> None:
        """End the bar of stage *index* with *text* (directly when no progress is relayed)."""
        if self._listener is not None:
            self._messages.put((index, "done", text))
        elif self._bars and index in self._bars:
            _finish(self._bars[index], text)

    def _accept(self) -> None:
        while True:
            try:
                conn = self._listener.accept()
            except (OSError, EOFError):  # closed (the pool is done), or a bad key
                return
            threading.Thread(target=self._read, args=(conn,), daemon=True).start()

    def _read(self, conn) -> None:
        with conn:
            while True:
                try:
                    self._messages.put(conn.recv())
                except (EOFError, OSError):
                    return

    def _apply(self) -> None:
        ended: set = set()
        while True:
            message = self._messages.get()
            if message is None:
                return
            index, what, value = message
            bar = self._bars.get(index)
            if bar is None or index in ended:
                continue
            if what == "reset":
                bar.reset(total=value)
            elif what == "postfix":
                bar.set_postfix_str(value)
            elif what == "update":
                bar.update(value)
            else:
                ended.add(index)
                _finish(bar, value)

    def __exit__(self, *exc):
        if self._listener is not None:
            self._listener.close()
            self._messages.put(None)
            self._threads[-1].join(timeout=30)
        for bar in (self._bars or {}).values():  # a stage whose result never came (interrupted): closed too
            bar.close()
        return False


def _finish(bar, text: str) -> None:
    bar.set_postfix_str(text)
    bar.update(max((bar.total or 1) - bar.n, 0))
    bar.close()
