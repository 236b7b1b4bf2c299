"""The built-in scenario, controller-design and study files, shipped inside the package.

They are package data, found with :mod:`importlib.resources`, so an installed wheel finds them as
a checkout does; the repository's ``controllers/``, ``analyses/scenarios/`` and
``analyses/studies/`` are links to these folders (one copy).
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

__all__ = ["KINDS", "builtin_path", "builtin_names"]

KINDS: tuple[str, ...] = ("scenarios", "controllers", "studies")
"""The kinds of built-in file, one folder each."""


def _folder(kind: str) -> Path:
    if kind not in KINDS:
        raise ValueError(f"kind = {kind!r} is not one of {', '.join(KINDS)}")
    return Path(str(files(__name__) / kind))


def builtin_names(kind: str) -> tuple[str, ...]:
    """The names (file stems) of the built-in files of *kind*, sorted."""
    return tuple(sorted(p.stem for p in _folder(kind).glob("*.toml")))


def builtin_path(kind: str, name: str) -> Path:
    """The path of the built-in file *name* (stem, or stem + ``.toml``) of *kind*.

    Raises
    ------
    FileNotFoundError
        If there is no such built-in file (the message lists the ones there are).
    """
    stem = name[:-5] if name.endswith(".toml") else name
    path = _folder(kind) / f"{stem}.toml"
    if not path.is_file():
        raise FileNotFoundError(f"no built-in {kind[:-1]} {name!r}; built-in: {', '.join(builtin_names(kind))}")
    return path
