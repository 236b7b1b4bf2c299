"""Atomic file writes and the JSON conventions.

Results are written to a temporary name beside the target and renamed into place, so a reader (or
a run interrupted mid-write) never sees a half-written file. Every JSON file spherectl writes
follows one set of conventions (:func:`to_jsonable`; ``docs/json.md``) and says so in its
``conventions`` field (:data:`JSON_CONVENTIONS`); :func:`write_json` does both.""" 

from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ["JSON_CONVENTIONS", "atomic_write_bytes", "atomic_write_text", "read_toml", "to_jsonable", "json_text",
           "write_json", "flatten"]

JSON_CONVENTIONS = ("spherectl-json-1, docs/json.md: SI units, angles in rad; NaN as null; +-infinity as the strings "
                    "\"inf\"/\"-inf\"; a complex number as [real, imag]; arrays as nested lists, first index outermost")
"""The ``conventions`` field of every JSON file spherectl writes: the name and page of the conventions."""


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write *data* to *path* atomically (parent folders are created); return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write *text* (UTF-8) to *path* atomically; return the path."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def read_toml(path: str | Path, what: str, error: type[Exception] = ValueError) -> dict:
    """Parse the TOML file *path*; a missing or malformed file raises *error* with the message
    ``"<what> '<path>' does not exist"`` or ``"<what> '<path>' is not valid TOML: <reason>"``."""
    import tomllib

    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except (FileNotFoundError, IsADirectoryError):
        raise error(f"{what} {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} {str(path)!r} is not valid TOML: {exc}") from None


def to_jsonable(value):
    """*value* with numpy arrays and scalars, tuples, complex numbers and paths turned into plain
    JSON types: NaN becomes ``None``, +-inf the strings ``"inf"``/``"-inf"``, a complex number
    ``[real, imag]``, dict keys strings."""
    import math

    import numpy as np

    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (np.floating, np.integer, np.bool_, np.complexfloating)):
        value = value.item()
    if isinstance(value, complex):
        return [to_jsonable(value.real), to_jsonable(value.imag)]
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, Path):
        return str(value)
    return value


def json_text(data, *, indent: int | None = 1, conventions: bool = True, default=None) -> str:
    """*data* (a dict) as JSON text by the conventions (:func:`to_jsonable`; strict JSON, no NaN
    literals), with ``conventions`` (:data:`JSON_CONVENTIONS`) after ``format_version`` or ``format``
    (else first); *default* converts what is still not JSON, as in :func:`json.dumps`."""
    if conventions and isinstance(data, dict) and "conventions" not in data:
        items = list(data.items())
        at = next((i + 1 for i, (k, _) in enumerate(items) if k == "format_version"),
                  next((i + 1 for i, (k, _) in enumerate(items) if k == "format"), 0))
        data = dict(items[:at] + [("conventions", JSON_CONVENTIONS)] + items[at:])
    return json.dumps(to_jsonable(data), indent=indent, allow_nan=False, default=default)


def write_json(path: str | Path, data, *, indent: int | None = 1, conventions: bool = True) -> Path:
    """Write *data* as JSON (:func:`json_text`) to *path* atomically; return the path."""
    return atomic_write_text(path, json_text(data, indent=indent, conventions=conventions) + "\n")


def flatten(mapping: dict, prefix: str = ""):
    """Yield ``(dotted key, value)`` for every leaf of the nested dict *mapping*."""
    for key, value in mapping.items():
        if isinstance(value, dict):
            yield from flatten(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value
