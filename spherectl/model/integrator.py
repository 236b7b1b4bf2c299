"""Numerical integration of a built model with constant inputs (CasADi CVODES).

This is the integrator the model-level checks use; the full simulator (controllers in the loop,
events, trajectory files) builds on it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..exceptions import SimulationError
from .params import PARAM_NAMES, RobotParams
from .sphere import SphereModel

__all__ = ["Solution", "integrate"]


@dataclass(frozen=True)
class Solution:
    """States of a model on a time grid.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Times [s].
    x : ndarray, shape (n, nx)
        States, columns as in ``model.state_names``.
    """

    model: SphereModel
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    c: np.ndarray
    params: RobotParams

    def signal(self, name: str) -> np.ndarray:
        """The state variable *name* along the solution."""
        return self.x[:, self.model.index(name)]

    def evaluate(self, function: str, output: str) -> np.ndarray:
        """Evaluate an output of one of the model's Functions at every sample, stacked."""
        f = getattr(self.model, function)
        mapped = f.map(len(self.t))
        kwargs = {"x": self.x.T, "p": np.tile(self.params.to_vector()[:, None], len(self.t)),
                  "c": np.tile(self.c[:, None], len(self.t))}
        if "u" in f.name_in():
            kwargs["u"] = np.tile(self.u[:, None], len(self.t))
        out = np.asarray(mapped(**kwargs)[output])
        rows, cols = f.size1_out(output), f.size2_out(output)
        if rows * cols == 1:
            return out.ravel()
        if cols == 1:
            return out.T
        return out.T.reshape(len(self.t), cols, rows).transpose(0, 2, 1)


def integrate(
    model: SphereModel,
    x0,
    times,
    params: RobotParams,
    u=None,
    c=None,
    *,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    method: str = "bdf",
) -> Solution:
    """Integrate *model* from ``x0`` at ``times[0]`` with constant inputs ``u`` and constants ``c``.

    Parameters
    ----------
    model : SphereModel
    x0 : array_like
        Initial state (``model.state_names``).
    times : array_like
        Increasing output times [s]; the first is the initial time.
    params : RobotParams
    u, c : array_like, optional
        Inputs and joint constants (empty for models that take none).
    rtol, atol : float
        CVODES relative and absolute tolerances.
    method : {"bdf", "adams"}
        CVODES linear multistep method.

    Raises
    ------
    SimulationError
        If CVODES fails; the message carries its reason.
    """
    x0, u, c = model.check_vectors(x0, u, c)
    times = np.asarray(times, dtype=float).ravel()
    if times.size < 2 or np.any(np.diff(times) <= 0):
        raise ValueError(f"times must be at least two increasing values, got {times!r}")
    if method not in ("bdf", "adams"):
        raise ValueError(f"method = {method!r}: choose 'bdf' or 'adams'")
    if not (rtol > 0 and atol > 0):
        raise ValueError(f"rtol = {rtol!r} and atol = {atol!r} must both be > 0")
    solver = _integrator(model, tuple(times), rtol, atol, method)
    pvec = np.concatenate([u, params.to_vector(), c])
    try:
        out = solver(x0=x0, p=pvec)
    except RuntimeError as exc:
        raise SimulationError(f"CVODES failed for the {model.spec.chart} chart: {exc}") from None
    xs = np.asarray(out["xf"]).T
    return Solution(model, times, np.vstack([x0, xs]), u, c, params)


@functools.lru_cache(maxsize=64)
def _integrator(model: SphereModel, times: tuple, rtol: float, atol: float, method: str):
    x = ca.MX.sym("x", model.nx)
    pu = ca.MX.sym("u", len(model.inputs))
    pp = ca.MX.sym("p", len(PARAM_NAMES))
    pc = ca.MX.sym("c", len(model.constants))
    ode = model.dynamics(x, pu, pp, pc)
    dae = {"x": x, "p": ca.vertcat(pu, pp, pc), "ode": ode}
    opts = {"abstol": atol, "reltol": rtol, "linear_multistep_method": method,
            "max_num_steps": 1_000_000}
    return ca.integrator("integrator", "cvodes", dae, times[0], list(times[1:]), opts)
