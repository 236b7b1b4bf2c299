"""Building an exported library with the system's tools: ``make``, the C compiler, ``size``.

:func:`build_library` runs the export's own ``Makefile`` (so what is tested is what a user
builds), one build folder per precision and target; :func:`object_sizes` reads the sections of its
object files with ``size`` (Berkeley format: ``text`` is code plus ``const`` data, ``data`` the
initialised and ``bss`` the zeroed variables). :func:`find_tool` finds a compiler or binutils
program, or says which is missing and how to get it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from ..exceptions import CompilerNotFoundError, ParameterError

__all__ = ["PRECISIONS", "CORTEX_M4F_FLAGS", "find_tool", "build_library", "ObjectSize", "object_sizes"]

PRECISIONS: tuple[str, ...] = ("double", "single")
"""The precisions an exported library builds in (``make PRECISION=...``)."""

CORTEX_M4F_FLAGS: tuple[str, ...] = ("-O2", "-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard")
"""``arm-none-eabi-gcc`` flags of a Cortex-M4F (single-precision FPU, hard-float ABI)."""


def find_tool(names, *, what: str, hint: str = "") -> str:
    """The first of *names* on ``PATH`` (an absolute path), else :class:`~spherectl.exceptions.CompilerNotFoundError`."""
    for name in names:
        if name and shutil.which(name):
            return shutil.which(name)
    tried = ", ".join(n for n in names if n)
    raise CompilerNotFoundError(f"no {what} found (tried {tried})" + (f": {hint}" if hint else ""))


def build_library(folder: str | Path, *, precision: str = "double", shared: bool = False, cc: str | None = None,
                  cflags: str | None = None, ar: str | None = None, build: str | None = None,
                  jobs: int = 1) -> Path:
    """Run ``make`` in an export *folder*; returns the library (``.so`` when *shared*, else ``.a``).

    Parameters
    ----------
    precision : {"double", "single"}
    shared : bool
        Build the shared library (for ctypes) instead of the static one.
    cc, cflags, ar : str, optional
        Compiler, its flags (default the Makefile's ``-O2``) and archiver (cross builds).
    build : str, optional
        The build folder under *folder* (default ``build-<precision>``).

    Raises
    ------
    CompilerNotFoundError
        Without ``make`` or a C compiler.
    RuntimeError
        If the build fails (the compiler's output is in the message).
    """
    if precision not in PRECISIONS:
        raise ParameterError(f"precision = {precision!r} is not one of {', '.join(PRECISIONS)}")
    folder = Path(folder)
    make = find_tool(["make"], what="make", hint="install make (Debian: apt-get install make)")
    cc = cc or find_tool([os.environ.get("CC"), "cc", "gcc", "clang"], what="C compiler",
                         hint="set CC or install gcc (Debian: apt-get install gcc)")
    build = build or f"build-{precision}"
    args = [make, "-C", str(folder), f"-j{int(jobs)}", f"PRECISION={precision}", f"BUILD={build}", f"CC={cc}"]
    if cflags is not None:
        args.append(f"CFLAGS={cflags}")
    if ar is not None:
        args.append(f"AR={ar}")
    args.append("shared" if shared else "all")
    result = subprocess.run(args, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"building {folder} failed ({' '.join(args[1:])}):\n{result.stdout}\n{result.stderr}")
    prefix = _prefix(folder)
    return folder / build / (f"lib{prefix}.so" if shared else f"lib{prefix}.a")


def _prefix(folder: Path) -> str:
    try:
        return json.loads((folder / "export.json").read_text())["prefix"]
    except FileNotFoundError:
        raise ParameterError(f"{str(folder)!r} is not an export folder: no export.json (spherectl export c)") from None


@dataclass(frozen=True)
class ObjectSize:
    """Sections of one object file, in bytes (``size``'s Berkeley format)."""

    file: str
    text: int
    data: int
    bss: int

    @property
    def total(self) -> int:
        """``text + data + bss``."""
        return self.text + self.data + self.bss


def object_sizes(objects, *, size_tool: str = "size") -> list[ObjectSize]:
    """``size`` of each object file (or archive member) in *objects*."""
    tool = find_tool([size_tool], what=size_tool, hint="install binutils")
    result = subprocess.run([tool, *map(str, objects)], capture_output=True, text=True, check=True)
    out = []
    for line in result.stdout.splitlines()[1:]:
        parts = line.split()
        if len(parts) >= 6:
            out.append(ObjectSize(Path(parts[5]).name, int(parts[0]), int(parts[1]), int(parts[2])))
    return out
