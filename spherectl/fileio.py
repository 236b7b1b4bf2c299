"""Atomic file writes: results are written to a temporary name beside the target and renamed
into place, so a reader (or a run interrupted mid-write) never sees a half-written file."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["atomic_write_bytes", "atomic_write_text", "read_toml", "to_jsonable", "flatten"]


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


def flatten(mapping: dict, prefix: str = ""):
    """Yield ``(dotted key, value)`` for every leaf of the nested dict *mapping*."""
    for key, value in mapping.items():
        if isinstance(value, dict):
            yield from flatten(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value
