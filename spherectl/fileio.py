"""Atomic file writes and the one JSON convention.

Results are written to a temporary name beside the target and renamed into place
(:func:`atomic_path`), so a reader -- or a run interrupted mid-write -- never sees a half-written
file. Every JSON file spherectl writes goes through :func:`to_json` (files: :func:`atomic_write_json`):
standard JSON only (never the ``NaN``/``Infinity`` tokens), with numpy values, tuples, complex numbers
and paths converted by :func:`to_jsonable` (NaN becomes ``null``, +-inf the strings
``"inf"``/``"-inf"``), and a dict says so in its ``conventions`` field (:data:`JSON_CONVENTIONS`,
``docs/json.md``). :func:`json_text` and :func:`write_json` are the same two functions under the
names the interop work (issue 21) gave them.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import itertools
import json
import math
import os
import tomllib
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from .exceptions import EnvironmentFailure, ParameterError

__all__ = ["JSON_CONVENTIONS", "atomic_path", "atomic_write_bytes", "atomic_write_text", "atomic_write_json",
           "write_json_atomic", "write_json", "to_json", "json_text", "to_jsonable", "read_toml", "flatten",
           "check_out_dir", "DirLock", "MAX_TOML_INTEGER"]

JSON_CONVENTIONS = ("spherectl-json-1, docs/json.md: SI units, angles in rad; NaN as null; +-infinity as the strings "
                    "\"inf\"/\"-inf\"; a complex number as [real, imag]; arrays as nested lists, first index outermost")
"""The ``conventions`` field of every JSON file spherectl writes: the name and page of the conventions."""

MAX_TOML_INTEGER = 2**53
"""Largest integer magnitude a spherectl TOML file may hold (every such number is a float in the
model; a larger one, such as a 400-digit integer, cannot become one exactly)."""

_serial = itertools.count()


@contextlib.contextmanager
def atomic_path(path: str | Path, *, durable: bool = False) -> Iterator[Path]:
    """A temporary path beside *path* to write to; renamed onto *path* when the block ends
    without an exception, removed otherwise. Parent folders are created.

    The temporary name keeps *path*'s suffix (``.a.<pid>-<n>.tmp.png`` for ``a.png``), so a writer
    that picks its format from the file name (matplotlib, an animation writer, a compiler) works.
    With *durable* the file's data is flushed to the disk (``fsync``) before the rename, for files
    a resumed run relies on.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "out.txt"
    >>> with atomic_path(target) as tmp:
    ...     _ = tmp.write_text("done")
    >>> target.read_text()
    'done'
    """
    path = Path(path)
    if path.exists() and not path.is_file():
        # a rename onto a folder fails late, and onto a device (/dev/null) or a pipe replaces it
        kind = "a folder" if path.is_dir() else "not a regular file (a device, pipe or socket)"
        raise ParameterError(f"output file {str(path)!r} exists and is {kind}; give the path of a new or "
                             "regular file")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}-{next(_serial)}.tmp{path.suffix}")
    try:
        yield tmp
        if durable:
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_bytes(path: str | Path, data: bytes, *, durable: bool = False) -> Path:
    """Write *data* to *path* atomically (parent folders are created); return the path."""
    path = Path(path)
    with atomic_path(path, durable=durable) as tmp:
        tmp.write_bytes(data)
    return path


def atomic_write_text(path: str | Path, text: str, *, durable: bool = False) -> Path:
    """Write *text* (UTF-8) to *path* atomically; return the path."""
    return atomic_write_bytes(path, text.encode("utf-8"), durable=durable)


def to_json(data, *, indent: int | None = None, sort_keys: bool = False,
            default: Callable | None = None, conventions: bool = True) -> str:
    """*data* as standard JSON text (:func:`to_jsonable` first; ``allow_nan=False``).

    A dict without a ``conventions`` key gets one (:data:`JSON_CONVENTIONS`) after its
    ``format_version`` or ``format`` entry, else first; *conventions* False leaves *data* as it is.
    *default* turns an object JSON does not know into one it does (``repr`` for free-form
    metadata); without it such an object raises ``TypeError``.

    Examples
    --------
    >>> to_json({"format": "x", "a": float("nan")})  # doctest: +ELLIPSIS
    '{"format": "x", "conventions": "spherectl-json-1, docs/json.md: ...", "a": null}'
    >>> to_json({"a": 1.5}, conventions=False)
    '{"a": 1.5}'
    """
    if conventions and isinstance(data, dict) and "conventions" not in data:
        items = list(data.items())
        keys = [k for k, _ in items]
        at = keys.index("format_version") + 1 if "format_version" in keys else (
            keys.index("format") + 1 if "format" in keys else 0)
        data = dict(items[:at] + [("conventions", JSON_CONVENTIONS)] + items[at:])
    return json.dumps(to_jsonable(data, default=default), indent=indent, sort_keys=sort_keys, allow_nan=False)


def json_text(data, *, indent: int | None = 1, conventions: bool = True, default: Callable | None = None) -> str:
    """:func:`to_json` with ``indent=1`` by default (the interop work's name for it)."""
    return to_json(data, indent=indent, default=default, conventions=conventions)


def atomic_write_json(path: str | Path, data, *, indent: int | None = 1, sort_keys: bool = False,
                      default: Callable | None = None, durable: bool = False, conventions: bool = True) -> Path:
    """Write *data* as standard JSON (:func:`to_json`, with the ``conventions`` field, a final
    newline) to *path* atomically; return the path."""
    text = to_json(data, indent=indent, sort_keys=sort_keys, default=default, conventions=conventions)
    return atomic_write_text(path, text + "\n", durable=durable)


write_json = atomic_write_json
"""``write_json(path, data, indent=1, conventions=True)``: the interop work's name for :func:`atomic_write_json`."""


def write_json_atomic(data: dict, path: str | Path) -> Path:
    """``atomic_write_json(path, data, indent=2)`` with *data* first (the mobility analyses' public name).

    Parameters
    ----------
    data : dict
        Content (numpy values, non-finite numbers converted by :func:`to_jsonable`).
    path : str or Path
        Destination; its folder is created.

    Returns
    -------
    Path
        The written path.
    """
    return atomic_write_json(path, data, indent=2)


def read_toml(path: str | Path, what: str, error: type[Exception] = ValueError) -> dict:
    """Parse the TOML file *path*; every way it can be wrong raises *error* with one line.

    ``"<what> '<path>' does not exist"``, ``"... is a directory, not a file"``, ``"... is not UTF-8
    text"`` (random bytes, UTF-16), ``"... is not valid TOML: <reason>"``, or, for an integer of
    magnitude above :data:`MAX_TOML_INTEGER` (a 400-digit number), the key holding it.
    """
    path = Path(path)
    if path.is_dir():
        raise error(f"{what} {str(path)!r} is a directory, not a file; give the path of a .toml file")
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise error(f"{what} {str(path)!r} does not exist") from None
    except OSError as exc:
        raise error(f"{what} {str(path)!r} cannot be read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{what} {str(path)!r} is not UTF-8 text (byte {exc.start}); save it as UTF-8 TOML") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} {str(path)!r} is not valid TOML: {exc}") from None
    except ValueError as exc:  # an integer beyond Python's digit limit
        raise error(f"{what} {str(path)!r} is not valid TOML: {exc}".splitlines()[0]) from None
    _check_integers(data, f"{what} {str(path)!r}", error)
    return data


def _check_integers(value, where: str, error: type[Exception], key: str = "") -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _check_integers(v, where, error, f"{key}.{k}" if key else str(k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_integers(v, where, error, f"{key}[{i}]")
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > MAX_TOML_INTEGER:
        digits = len(str(abs(value)))
        raise error(f"{where}: {key} = an integer of {digits} digits is not allowed: integers must lie within "
                    f"+-2**53 ({MAX_TOML_INTEGER})")


def check_out_dir(path: str | Path, *, what: str = "--out", error: type[Exception] = ValueError) -> Path:
    """Make sure the output folder *path* exists (it is created) and a file can be written in it,
    before any work. An existing file at *path* raises *error* (bad input); a folder that cannot be
    created or written (permissions, a read-only or full file system) raises
    :class:`~spherectl.exceptions.EnvironmentFailure`; both with one line naming *path*."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise error(f"{what} {str(path)!r} is an existing file, not a folder; give a folder path (it is created)")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise EnvironmentFailure(f"{what} {str(path)!r} cannot be created: {exc.strerror or exc}") from None
    probe = path / f".write-test.{os.getpid()}-{next(_serial)}.tmp"
    try:
        with open(probe, "wb") as f:
            f.write(b"x")
    except OSError as exc:
        raise EnvironmentFailure(f"{what} {str(path)!r} is not writable: {exc.strerror or exc}") from None
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()
    return path


class DirLock:
    """An exclusive, non-blocking ``flock`` on ``<folder>/.lock``, held for a block.

    The operating system releases it when the process dies (a SIGKILLed run never leaves the folder
    locked). On a clean exit the lock file is removed; a run that finds the file replaced while it
    waited retries on the new one, so removing it never lets two runs in.
    """

    def __init__(self, folder: str | Path, *, error: type[Exception] = ValueError, who: str = "another run"):
        self.path = Path(folder) / ".lock"
        self.error = error
        self.who = who
        self._fd = None

    def __enter__(self) -> "DirLock":
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                    raise self.error(f"{self.path.parent} is in use by {self.who}; wait for it to end or use "
                                     "another --out folder") from None
                raise
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._fd = fd
                return self
            os.close(fd)

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                self.path.unlink()
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


def to_jsonable(value, *, default: Callable | None = None):
    """*value* with numpy arrays and scalars, tuples, complex numbers and paths turned into plain
    JSON types: NaN becomes ``None``, +-inf the strings ``"inf"``/``"-inf"``, a complex number
    ``[real, imag]``, dict keys strings. Any other object is left as it is, or, with *default*,
    replaced by ``default(object)`` (``repr`` for free-form metadata)."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v, default=default) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v, default=default) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist(), default=default)
    if isinstance(value, (np.floating, np.integer, np.bool_, np.complexfloating)):
        value = value.item()
    if isinstance(value, complex):
        return [to_jsonable(value.real), to_jsonable(value.imag)]
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, Path):
        return str(value)
    if default is not None and not isinstance(value, (str, int, float, bool, type(None))):
        return default(value)
    return value


def flatten(mapping: dict, prefix: str = ""):
    """Yield ``(dotted key, value)`` for every leaf of the nested dict *mapping*."""
    for key, value in mapping.items():
        if isinstance(value, dict):
            yield from flatten(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value
