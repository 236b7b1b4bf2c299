"""Progress output that fits where it goes: a tqdm bar on a terminal, plain lines in a log.

A tqdm bar redraws itself with carriage returns; written to a file or a CI log it leaves every
redraw behind (about 10 KB for ``spherectl report``). :func:`progress_bar` therefore returns a
tqdm bar only when its stream (standard error by default) is a terminal, and otherwise a
:class:`LineProgress` with the same methods that writes one plain line per named step, at most
one line per ``interval`` seconds of unnamed progress, and one line when it closes::

    lqr       LQR design and closed-loop verification: 1/6 step design
    lqr       LQR design and closed-loop verification: 2/6 step stability
    ...
    lqr       LQR design and closed-loop verification: done 6/6 step in 30.7 s

``SPHERECTL_PROGRESS`` overrides the choice: ``bar`` (tqdm even without a terminal), ``lines``
(plain lines even on a terminal) or ``none`` (nothing at all).
"""

from __future__ import annotations

import os
import sys
import time

__all__ = ["PROGRESS_MODES", "progress_bar", "progress_iter", "progress_mode", "LineProgress"]

PROGRESS_MODES: tuple[str, ...] = ("bar", "lines", "none")
"""Values of ``SPHERECTL_PROGRESS`` (module docstring)."""


def progress_mode(stream=None) -> str:
    """``"bar"`` when *stream* (default ``sys.stderr``) is a terminal, else ``"lines"``, unless
    ``SPHERECTL_PROGRESS`` names one of :data:`PROGRESS_MODES`."""
    forced = os.environ.get("SPHERECTL_PROGRESS", "").strip().lower()
    if forced in PROGRESS_MODES:
        return forced
    stream = sys.stderr if stream is None else stream
    try:
        return "bar" if stream.isatty() else "lines"
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return "lines"


def progress_bar(total=None, *, desc: str = "", unit: str = "it", disable: bool = False, stream=None,
                 interval: float = 30.0, delay: float = 0.0, initial=0, **tqdm_options):
    """A progress indicator: a ``tqdm`` bar on a terminal, else a :class:`LineProgress`.

    Parameters
    ----------
    total : float, optional
        Units of work in all.
    desc, unit : str
        What is progressing, in what unit.
    disable : bool
        No output at all (a do-nothing :class:`LineProgress`).
    stream : file, optional
        Where to write (default ``sys.stderr``).
    interval : float
        [s] plain lines only: the least time between two lines of unnamed progress.
    delay : float
        [s] nothing is shown for runs shorter than this (tqdm's ``delay``).
    initial : float
        Units already done (a resumed run).
    **tqdm_options
        Passed to ``tqdm`` (ignored by the plain lines).
    """
    mode = "none" if disable else progress_mode(stream)
    if mode == "bar":
        from tqdm import tqdm  # only where a bar is drawn

        return tqdm(total=total, desc=desc, unit=unit, file=stream, delay=delay, initial=initial, **tqdm_options)
    bar = LineProgress(total, desc=desc, unit=unit, stream=stream, interval=interval, delay=delay,
                       enabled=mode == "lines")
    bar.n = initial
    return bar


def progress_iter(iterable, *, total=None, **options):
    """Iterate over *iterable* with a :func:`progress_bar` (one update per item)."""
    if total is None and hasattr(iterable, "__len__"):
        total = len(iterable)
    bar = progress_bar(total, **options)
    try:
        for item in iterable:
            yield item
            bar.update(1)
    finally:
        bar.close()


class LineProgress:
    """Plain-line progress with tqdm's methods (module docstring): ``update``, ``set_postfix_str``,
    ``set_postfix``, ``reset``, ``close``; a context manager."""

    def __init__(self, total=None, *, desc: str = "", unit: str = "it", stream=None, interval: float = 30.0,
                 delay: float = 0.0, enabled: bool = True):
        self.total, self.desc, self.unit = total, desc, unit
        self.n = 0
        self.postfix = ""
        self.enabled = enabled
        self._stream, self._interval, self._delay = stream, float(interval), float(delay)
        self._start = self._last = time.monotonic()
        self._named = False  # a step label was set since the last line
        self._closed = False

    # ------------------------------------------------------------------ tqdm's interface
    def update(self, n=1) -> None:
        """Advance by *n*; write a line for a named step (not the last) or after ``interval`` seconds."""
        self.n += n
        now = time.monotonic()
        if now - self._start < self._delay:
            return
        last = self.total is not None and self.n >= self.total
        if (self._named and not last) or (not self._named and now - self._last >= self._interval and not last):
            self._write(self._count() + (f" {self.postfix}" if self.postfix else ""))
        self._named = False

    def set_postfix_str(self, text: str = "", refresh: bool = True) -> None:
        """Name the step in progress (the next :meth:`update` writes it)."""
        self.postfix = str(text)
        self._named = bool(text)

    def set_postfix(self, ordered_dict=None, refresh: bool = True, **kwargs) -> None:
        """Set the trailing figures (``name=value``), shown with the next line."""
        items = dict(ordered_dict or {}, **kwargs)
        self.postfix = ", ".join(f"{k}={v}" for k, v in items.items())

    def reset(self, total=None) -> None:
        """Start over with a new *total*."""
        self.n, self.total = 0, total

    def close(self) -> None:
        """Write the final line (once)."""
        if self._closed:
            return
        self._closed = True
        elapsed = time.monotonic() - self._start
        if elapsed < self._delay:
            return
        note = f" ({self.postfix})" if self.postfix and self.postfix != "done" else ""
        self._write(f"done {self._count()} in {elapsed:.1f} s{note}")

    def refresh(self) -> None:
        """Nothing to redraw (tqdm's method)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    # ------------------------------------------------------------------ helpers
    def _count(self) -> str:
        n = f"{self.n:g}" if isinstance(self.n, float) else str(self.n)
        if self.total is None:
            return f"{n} {self.unit}"
        total = f"{self.total:g}" if isinstance(self.total, float) else str(self.total)
        return f"{n}/{total} {self.unit}"

    def _write(self, text: str) -> None:
        self._last = time.monotonic()
        if not self.enabled:
            return
        stream = sys.stderr if self._stream is None else self._stream
        stream.write(f"{self.desc}: {text}\n" if self.desc else f"{text}\n")
        stream.flush()
