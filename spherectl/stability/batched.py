"""Batched evaluation of a model's state derivative and Jacobians over many points at once.

Steady motions, linearisations and eigenvalue sweeps evaluate the same two Functions
(``dynamics`` and ``dynamics_jacobian``) at hundreds of thousands of ``(x, u, p, c)`` points.
From Python a single call costs microseconds of argument conversion; a ``casadi.Function.map``
over ``N`` columns pays that once for all of them. :class:`BatchModel` maps the compiled C code
of :func:`spherectl.model.codegen.compile_model` (or CasADi's virtual machine when asked, or when no C
compiler is found) and converts between row-stacked numpy arrays and CasADi's column layout.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from ..model.codegen import CompilerNotFoundError, compile_model
from ..model.params import PARAM_NAMES
from ..model.sphere import ModelSpec, SphereModel, build_model

__all__ = ["BatchModel", "batch_model"]

_CHUNK = 20_000  # columns per mapped call: bounds the memory of the Jacobian stack


class BatchModel:
    """Row-stacked evaluation of ``dynamics`` and ``dynamics_jacobian``.

    Parameters
    ----------
    model : SphereModel
    compiled : bool
        Map the compiled C code (fast); otherwise CasADi's virtual machine.

    Every method takes arrays with one row per point: ``x`` (N, nx), ``u`` (N, nu), ``p``
    (N, len(PARAM_NAMES)), ``c`` (N, nc); a single row (1-D array) is broadcast to all N points.
    """

    def __init__(self, model: SphereModel, *, compiled: bool = True):
        self.model = model
        self.compiled = compiled
        if compiled:
            functions = compile_model(model)
            self._dyn, self._jac = functions.dynamics, functions.dynamics_jacobian
        else:
            self._dyn, self._jac = model.dynamics, model.dynamics_jacobian
        self.nx = model.nx
        self.nu = len(model.inputs)
        self.nc = len(model.constants)

    @functools.lru_cache(maxsize=32)
    def _mapped(self, which: str, n: int) -> ca.Function:
        fn = self._dyn if which == "dynamics" else self._jac
        return fn if n == 1 else fn.map(n, "serial")

    def _columns(self, x, u, p, c):
        x = np.atleast_2d(np.asarray(x, dtype=float))
        n = x.shape[0]
        out = [x]
        for value, width in ((u, self.nu), (p, len(PARAM_NAMES)), (c, self.nc)):
            arr = np.zeros((1, width)) if value is None else np.atleast_2d(np.asarray(value, dtype=float))
            if arr.shape[1] != width:
                raise ValueError(f"expected {width} columns, got an array of shape {arr.shape}")
            if arr.shape[0] not in (1, n):
                raise ValueError(f"expected 1 or {n} rows, got an array of shape {arr.shape}")
            out.append(np.broadcast_to(arr, (n, width)))
        return n, out

    def xdot(self, x, u=None, p=None, c=None) -> np.ndarray:
        """State derivatives, shape (N, nx)."""
        n, (x, u, p, c) = self._columns(x, u, p, c)
        result = np.empty((n, self.nx))
        for lo in range(0, n, _CHUNK):
            hi = min(n, lo + _CHUNK)
            f = self._mapped("dynamics", hi - lo)
            result[lo:hi] = np.asarray(f(x[lo:hi].T, u[lo:hi].T, p[lo:hi].T, c[lo:hi].T)).T
        return result

    def jacobian(self, x, u=None, p=None, c=None) -> tuple[np.ndarray, np.ndarray]:
        """``A`` (N, nx, nx) and ``B`` (N, nx, nu) at every point (exact, algorithmic)."""
        n, (x, u, p, c) = self._columns(x, u, p, c)
        a = np.empty((n, self.nx, self.nx))
        b = np.empty((n, self.nx, self.nu))
        for lo in range(0, n, _CHUNK):
            hi = min(n, lo + _CHUNK)
            f = self._mapped("jacobian", hi - lo)
            out_a, out_b = f(x[lo:hi].T, u[lo:hi].T, p[lo:hi].T, c[lo:hi].T)
            # a mapped (nx x nx) output is (nx, nx * N), the N blocks side by side
            a[lo:hi] = np.asarray(out_a).reshape(self.nx, hi - lo, self.nx).transpose(1, 0, 2)
            if self.nu:
                b[lo:hi] = np.asarray(out_b).reshape(self.nx, hi - lo, self.nu).transpose(1, 0, 2)
        return a, b


@functools.lru_cache(maxsize=None)
def batch_model(tilt: str, compiled: bool | None = None) -> BatchModel:
    """The cached :class:`BatchModel` of the analysis chart with a torque drive and *tilt*.

    ``compiled=None`` compiles when a C compiler is found and falls back to the virtual
    machine otherwise.
    """
    model = build_model(ModelSpec(chart="analysis", drive="torque", tilt=tilt))
    if compiled is None:
        try:
            return BatchModel(model, compiled=True)
        except CompilerNotFoundError:
            return BatchModel(model, compiled=False)
    return BatchModel(model, compiled=compiled)
