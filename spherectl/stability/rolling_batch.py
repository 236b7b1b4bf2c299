"""Straight rolling at many ``(parameters, speed)`` rows at once, its reduced Jacobians and growth rates.

The eigenvalue sweeps (:mod:`spherectl.stability.sweep`, :mod:`spherectl.stability.onset_map`) need
steady straight rolling -- the pendulum pitch and drive torque that hold a speed -- and the
linearisation about it at thousands of points. :func:`straight_rolling_batch` finds them all at
once: the closed form of the pendulum pitch without the damping couplings as the start, then a
vectorized Newton iteration on the ``(axle_rate, pendulum_pitch_rate)`` accelerations over
``(pendulum_pitch, drive_torque)``, through the compiled model mapped over all rows
(:mod:`spherectl.stability.batched`). :func:`reduced_jacobians` takes the state matrix of the
reduced state (:func:`~spherectl.stability.linearisation.reduced_indices`), :func:`growth_at` the
growth rate of its eigenvalues (:func:`~spherectl.stability.modes.largest_growth`).

Rows: ``p_rows`` is ``(n, len(PARAM_NAMES))`` parameter vectors (:meth:`~spherectl.model.params.RobotParams.to_vector`),
``speeds`` ``(n,)`` [m/s]; the tilt joint is ``locked``, ``passive`` or a ``servo`` with gains
``kp`` [N m/rad], ``kd`` [N m s/rad].
"""

from __future__ import annotations

import numpy as np

from ..exceptions import SteadyMotionError
from .batched import batch_model
from .linearisation import reduced_indices
from .modes import largest_growth

__all__ = ["straight_rolling_batch", "reduced_jacobians", "reduced_state_names", "growth_at"]


def straight_rolling_batch(p_rows, speeds, tilt_mode, kp, kd, *, tol=1e-12, max_iter=8):
    """Straight rolling at every (parameters, speed) row (module docstring).

    Returns
    -------
    x, u, c, residual : ndarray
        States ``(n, nx)`` and inputs ``(n, nu)`` of the analysis chart, the joint constants
        ``(n, nc)`` and the largest reduced-state acceleration residual of each row [1/s^2].

    Raises
    ------
    SteadyMotionError
        A speed the pendulum's weight cannot hold against the rolling resistance, or Newton's
        method stopping above a residual of 1e-10 1/s^2.
    """
    bm = batch_model(tilt_mode)
    model = bm.model
    n = speeds.size
    ms, r, mp, d, g, f1, f3 = (p_rows[:, i] for i in (0, 1, 5, 6, 10, 11, 13))
    weight = mp * g * d
    load = f3 * r * speeds
    bad = np.abs(load) >= weight
    if bad.any():
        k = int(np.argmax(bad))
        raise SteadyMotionError(f"speed = {speeds[k]:g} m/s is not possible: the rolling resistance needs "
                                f"f3 r v = {abs(load[k]):.6g} N m but the pendulum's weight can react at most "
                                f"Mp g d = {weight[k]:.6g} N m (pendulum horizontal)")
    i_pitch, i_axle, i_pitch_rate = (model.index(s) for s in ("pendulum_pitch", "axle_rate", "pendulum_pitch_rate"))
    x = np.zeros((n, model.nx))
    with np.errstate(invalid="ignore", divide="ignore"):
        x[:, i_pitch] = np.where(weight > 0, -np.arcsin(load / np.where(weight > 0, weight, 1)), 0.0)
    x[:, i_axle] = speeds / r
    u = np.zeros((n, bm.nu))
    u[:, 0] = -(f3 * r + f1 / r) * speeds
    if tilt_mode == "servo":
        c = np.array([kp, kd])
    elif tilt_mode == "locked":
        c = np.array([0.0])
    else:
        c = np.zeros(0)
    red = reduced_indices(model.state_names)
    eq = [i_axle, i_pitch_rate]
    converged = None
    for _ in range(max_iter):
        xdot = bm.xdot(x, u, p_rows, c)
        f = xdot[:, eq]
        if np.max(np.abs(f)) < tol:
            converged = xdot  # the state derivative at the final point: the residual's
            break
        a, b = bm.jacobian_views(x, u, p_rows, c)
        jac = np.stack([a[:, eq, i_pitch], b[:, eq, 0]], axis=2)
        step = np.linalg.solve(jac, -f[:, :, None])[:, :, 0]
        x[:, i_pitch] += step[:, 0]
        u[:, 0] += step[:, 1]
    xdot = bm.xdot(x, u, p_rows, c) if converged is None else converged
    residual = np.max(np.abs(xdot[:, red]), axis=1)
    if np.max(residual) > 1e-10:
        k = int(np.argmax(residual))
        raise SteadyMotionError(f"straight rolling at {speeds[k]:g} m/s: Newton's method stopped at a residual "
                                f"of {residual[k]:.3g} 1/s^2")
    return x, u, np.broadcast_to(c, (n, c.size)), residual


def reduced_jacobians(x, u, c, p_rows, tilt_mode) -> np.ndarray:
    """The reduced-state matrices ``A`` ``(n, m, m)`` at the rows ``(x, u, c, p_rows)``."""
    bm = batch_model(tilt_mode)
    a, _ = bm.jacobian_views(x, u, p_rows, c)
    red = _reduced(bm)
    at = a.transpose(0, 2, 1)  # the buffer's own C order (each block transposed): take rows, columns there
    return at.take(red, axis=1).take(red, axis=2).transpose(0, 2, 1)


def _reduced(bm) -> np.ndarray:
    red = getattr(bm, "_reduced_indices", None)
    if red is None:
        red = bm._reduced_indices = np.array(reduced_indices(bm.model.state_names))
    return red


def reduced_state_names(tilt_mode: str) -> list[str]:
    """The names of the reduced state of the analysis chart with tilt *tilt_mode*."""
    names = batch_model(tilt_mode).model.state_names
    return [names[i] for i in reduced_indices(names)]


def growth_at(p_rows, speeds, tilt_mode, kp, kd) -> np.ndarray:
    """The growth rate [1/s] of straight rolling at every (parameters, speed) row."""
    x, u, c, _ = straight_rolling_batch(p_rows, speeds, tilt_mode, kp, kd)
    return largest_growth(np.linalg.eigvals(reduced_jacobians(x, u, c, p_rows, tilt_mode)))
