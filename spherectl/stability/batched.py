"""Batched evaluation of a model's state derivative and Jacobians over many points at once.

Steady motions, linearisations and eigenvalue sweeps evaluate the same two Functions
(``dynamics`` and ``dynamics_jacobian``) at hundreds of thousands of ``(x, u, p, c)`` points.
From Python a single call costs microseconds of argument conversion; a ``casadi.Function.map``
over ``N`` columns pays that once for all of them. :class:`BatchModel` maps the compiled C code
of :func:`spherectl.model.codegen.compile_model` (or CasADi's virtual machine when asked, or when no C
compiler is found) and evaluates it in place on numpy buffers bound to the mapped Function's
arguments and results (``Function.buffer``, as :class:`~spherectl.model.codegen.Evaluator` does for one
point): row-stacked ``(N, n)`` arrays in C order are CasADi's ``(n, N)`` column-major matrices
byte for byte, so no conversion to or from CasADi's ``DM`` is made (it was half the time of a
batched Jacobian, issue 19); a mapped ``nx x nx`` result is the ``N`` blocks side by side, i.e.
``(N, nx, nx)`` in C order holding each block transposed.
"""

from __future__ import annotations

import functools
import threading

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
        self._local = threading.local()

    @functools.lru_cache(maxsize=32)
    def _mapped(self, which: str, n: int) -> ca.Function:
        fn = self._dyn if which == "dynamics" else self._jac
        return fn if n == 1 else fn.map(n, "serial")

    def _bound(self, which: str, n: int):
        """``(evaluate, inputs, results, buffer)``: the mapped Function of *n* columns with numpy
        buffers bound to its arguments ``x, u, p, c`` (``(n, width)`` each) and results (``xdot``
        ``(n, nx)``; or the transposed blocks ``A'`` ``(n, nx, nx)`` and ``B'`` ``(n, nu, nx)``), one set
        per thread (a threaded backend's workers must not share them)."""
        cache = getattr(self._local, "bound", None)
        if cache is None:
            cache = self._local.bound = {}
        key = (which, n)
        if key not in cache:
            if len(cache) >= 16:
                cache.pop(next(iter(cache)))
            cache[key] = self._bind(which, n)
        return cache[key]

    def _bind(self, which: str, n: int):
        fn = self._mapped(which, n)
        inputs = [np.zeros((n, w)) for w in (self.nx, self.nu, len(PARAM_NAMES), self.nc)]
        if which == "dynamics":
            results = [np.zeros((n, self.nx))]
        else:
            results = [np.zeros((n, self.nx, self.nx)), np.zeros((n, self.nu, self.nx))]
        buf, evaluate = fn.buffer()
        for i, arr in enumerate(inputs):
            if arr.size:  # an empty argument (no joint constants) stays unset
                buf.set_arg(i, memoryview(arr.reshape(-1)))
        for i, arr in enumerate(results):
            if arr.size:
                buf.set_res(i, memoryview(arr.reshape(-1)))
        return evaluate, inputs, results, buf  # buf: kept alive with the memory it points at

    def _evaluate(self, which: str, x, u, p, c, lo: int, hi: int):
        evaluate, inputs, results, _ = self._bound(which, hi - lo)
        for arr, value in zip(inputs, (x, u, p, c)):
            if arr.shape[1]:
                arr[:] = value[lo:hi]
        evaluate()
        return results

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
            result[lo:hi] = self._evaluate("dynamics", x, u, p, c, lo, hi)[0]
        return result

    def jacobian_views(self, x, u=None, p=None, c=None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`jacobian` as views ``A`` (N, nx, nx) and ``B`` (N, nx, nu) of the bound result buffers,
        without a copy: valid until the next evaluation of the same size (at most one chunk of points)."""
        n, (x, u, p, c) = self._columns(x, u, p, c)
        if n > _CHUNK:
            return self.jacobian(x, u, p, c)
        out_a, out_b = self._evaluate("jacobian", x, u, p, c, 0, n)
        return out_a.transpose(0, 2, 1), out_b.transpose(0, 2, 1)

    def jacobian(self, x, u=None, p=None, c=None) -> tuple[np.ndarray, np.ndarray]:
        """``A`` (N, nx, nx) and ``B`` (N, nx, nu) at every point (exact, algorithmic)."""
        n, (x, u, p, c) = self._columns(x, u, p, c)
        a = np.empty((n, self.nx, self.nx))
        b = np.empty((n, self.nx, self.nu))
        for lo in range(0, n, _CHUNK):
            hi = min(n, lo + _CHUNK)
            out_a, out_b = self._evaluate("jacobian", x, u, p, c, lo, hi)
            a[lo:hi] = out_a.transpose(0, 2, 1)  # each block was stored transposed (column-major)
            if self.nu:
                b[lo:hi] = out_b.transpose(0, 2, 1)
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
