"""Compiled C code and low-overhead evaluation of a model's Functions.

CasADi's virtual machine evaluates the model in microseconds, but a call from Python with numpy
arrays costs tens of microseconds of argument conversion. Two tools remove both costs:

* :func:`compile_model` generates C for ``dynamics`` and ``dynamics_jacobian``
  (``casadi.CodeGenerator``), compiles it with the system C compiler and loads it with
  ``casadi.external``. The shared library is cached under ``$SPHERECTL_CACHE`` (default
  ``~/.cache/spherectl``) by a hash of the C source, the flags, the compiler and the processor,
  written to a temporary name and renamed into place, so concurrent processes never load a
  half-written library.
* :class:`Evaluator` calls a Function through CasADi's buffer interface: numpy arrays bound
  once, no conversion per call.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..exceptions import CompilerNotFoundError
from ..fileio import atomic_path
from .params import RobotParams
from .sphere import SphereModel

__all__ = ["CompilerNotFoundError", "CompiledFunctions", "compile_functions", "compile_model", "Evaluator",
           "DEFAULT_FLAGS"]

DEFAULT_FLAGS: tuple[str, ...] = ("-O3", "-march=native")


@dataclass(frozen=True)
class CompiledFunctions:
    """The compiled ``dynamics`` and ``dynamics_jacobian`` of a model, and where they live."""

    dynamics: ca.Function
    dynamics_jacobian: ca.Function
    library: Path
    compiled_now: bool


def _compiler() -> str:
    for candidate in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if candidate and shutil.which(candidate):
            return shutil.which(candidate)
    raise CompilerNotFoundError(
        "no C compiler found: set the CC environment variable or install gcc or clang "
        "(or evaluate the model uncompiled, Evaluator(..., compiled=False))"
    )


def _cpu_tag() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def cache_folder(cache_dir: str | Path | None = None) -> Path:
    """The folder of spherectl's cached build products, made if missing: *cache_dir*, else
    ``$SPHERECTL_CACHE``, else ``~/.cache/spherectl``."""
    cache = Path(cache_dir or os.environ.get("SPHERECTL_CACHE") or Path.home() / ".cache" / "spherectl")
    cache.mkdir(parents=True, exist_ok=True)
    return cache


def compile_functions(functions, *, name: str, flags: tuple[str, ...] = DEFAULT_FLAGS,
                      cache_dir: str | Path | None = None) -> tuple[dict[str, ca.Function], Path, bool]:
    """Generate C for *functions* (``casadi.Function``s), compile it into one shared library and
    load each back with ``casadi.external``.

    Returns ``(functions by name, library path, compiled_now)``. The library is cached under
    *cache_dir* (default ``$SPHERECTL_CACHE`` or ``~/.cache/spherectl``) as
    ``<name>_<hash>.so``, the hash covering the C source, the flags, the compiler and the
    processor; it is compiled under a temporary name and renamed into place.

    Raises
    ------
    CompilerNotFoundError
        If there is no C compiler.
    RuntimeError
        If the compiler fails (its message is included).
    """
    cc = _compiler()
    cache = cache_folder(cache_dir)
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for fn in functions:
            gen.add(fn)
        gen.generate(tmp + os.sep)
        source = Path(tmp, f"{name}.c").read_text()
    version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.splitlines()[:1]
    key = hashlib.sha256("\n".join([source, " ".join(flags), *version, _cpu_tag(), ca.__version__]).encode())
    library = cache / f"{name}_{key.hexdigest()[:24]}.so"
    compiled_now = False
    if not library.exists():
        with tempfile.TemporaryDirectory() as tmp, atomic_path(library) as out:
            c_file = Path(tmp, f"{name}.c")
            c_file.write_text(source)
            proc = subprocess.run([cc, *flags, "-shared", "-fPIC", str(c_file), "-o", str(out), "-lm"],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                raise RuntimeError(f"compiling {name} with {cc} {' '.join(flags)} failed:\n{proc.stderr[-2000:]}")
            compiled_now = True
    loaded = {fn.name(): ca.external(fn.name(), str(library)) for fn in functions}
    return loaded, library, compiled_now


def compile_model(model: SphereModel, *, flags: tuple[str, ...] = DEFAULT_FLAGS,
                  cache_dir: str | Path | None = None) -> CompiledFunctions:
    """Compile *model*'s ``dynamics`` and ``dynamics_jacobian`` to a shared library (cached,
    see :func:`compile_functions`)."""
    loaded, library, compiled_now = compile_functions([model.dynamics, model.dynamics_jacobian], name="model",
                                                      flags=flags, cache_dir=cache_dir)
    return CompiledFunctions(dynamics=loaded["dynamics"], dynamics_jacobian=loaded["dynamics_jacobian"],
                             library=library, compiled_now=compiled_now)


class Evaluator:
    """Fast repeated evaluation of a model's state derivative and its Jacobians.

    Parameters
    ----------
    model : SphereModel
    params : RobotParams
        Fixed for the evaluator's lifetime (make a new one for other parameters).
    c : array_like, optional
        Joint constants.
    compiled : bool
        Use the compiled C code (:func:`compile_model`); otherwise CasADi's virtual machine.

    Examples
    --------
    >>> import numpy as np, spherectl as sc
    >>> from spherectl.model.codegen import Evaluator
    >>> model = sc.build_model(sc.ModelSpec(chart="analysis"))
    >>> ev = Evaluator(model, sc.preset(), compiled=False)
    >>> ev.xdot(np.zeros(model.nx), [0.0, 0.0]).shape
    (12,)
    """

    def __init__(self, model: SphereModel, params: RobotParams, c=None, *, compiled: bool = True,
                 flags: tuple[str, ...] = DEFAULT_FLAGS, cache_dir: str | Path | None = None):
        x0, u0, c = model.check_vectors(np.zeros(model.nx), np.zeros(len(model.inputs)), c)
        self.model = model
        if compiled:
            functions = compile_model(model, flags=flags, cache_dir=cache_dir)
            dyn, jac = functions.dynamics, functions.dynamics_jacobian
        else:
            dyn, jac = model.dynamics, model.dynamics_jacobian
        self._x, self._u = x0.copy(), u0.copy()
        self._p, self._c = params.to_vector(), c.copy()
        self._xdot = np.zeros(model.nx)
        # CasADi stores matrices column-major: bind flat views of Fortran-ordered arrays
        self._a = np.zeros((model.nx, model.nx), order="F")
        self._b = np.zeros((model.nx, len(model.inputs)), order="F")
        self._buffers = []  # keep the CasADi buffers (and the memory they point at) alive
        self._eval_xdot = self._bind(dyn, [self._xdot])
        self._eval_jac = self._bind(jac, [self._a.reshape(-1, order="F"), self._b.reshape(-1, order="F")])

    def _bind(self, fn: ca.Function, results):
        buf, evaluate = fn.buffer()
        for i, arr in enumerate((self._x, self._u, self._p, self._c)):
            buf.set_arg(i, memoryview(arr))
        for i, arr in enumerate(results):
            buf.set_res(i, memoryview(arr))
        self._buffers.append(buf)
        return evaluate

    def _load(self, x, u) -> None:
        self._x[:] = x
        if u is not None:
            self._u[:] = u

    def xdot(self, x, u=None) -> np.ndarray:
        """State derivative at ``(x, u)`` (a new array)."""
        self._load(x, u)
        self._eval_xdot()
        return self._xdot.copy()

    def jacobian(self, x, u=None) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B) = (dxdot/dx, dxdot/du)`` at ``(x, u)`` (new arrays)."""
        self._load(x, u)
        self._eval_jac()
        return self._a.copy(order="K"), self._b.copy(order="K")
