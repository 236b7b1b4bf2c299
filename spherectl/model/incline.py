"""Station keeping on an inclined plane: the steady state of a robot at rest on a slope.

The ground plane is inclined by ``incline`` (zeta); its frame has X up the slope and Z normal to
it, gravity ``g (-sin zeta, 0, -cos zeta)`` (:func:`spherectl.model.physics.gravity_vector`). With the
robot upright at rest, heading 0 (axle across the slope, +X uphill), only the contact force and
gravity act on it, so the total moment of gravity about the contact line must vanish, and the
pendulum's own moment balance about the axle fixes the drive torque:

    Mp d sin(gamma - zeta) = -M r sin(zeta)          (robot about the contact line)
    M1 = -Mp g d sin(zeta - gamma) = -M g r sin(zeta)  (pendulum about the axle)

with ``M = Ms + Mp`` and ``gamma`` the pendulum's absolute pitch (analysis chart). A solution
exists while ``M r sin(zeta) <= Mp d``, i.e. ``zeta <= asin(x / r)`` with the centre-of-mass
displacement ``x = Mp d / M`` (thesis eq. 2.1). The required torque, the whole weight times
``r sin(zeta)``, does not depend on the pendulum; the pendulum's weight can react at most
``Mp g d``, reached at the limit incline with the pendulum horizontal.

The hold is an equilibrium of the nonlinear model (``tests/test_incline.py`` checks the residual
and that above the limit even the best torque loses ground). It is not asymptotically stable
by itself: the position along the slope is neutral (a zero eigenvalue), and with the tilt locked
the wobble can be weakly unstable close to the limit (thesis parameters at 0.95 of the limit:
eigenvalues +0.0115 +- 1.573j, from the analysis chart's exact Jacobian). Holding station
against disturbances is a job for feedback.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..exceptions import ParameterError
from .params import RobotParams

__all__ = ["InclineHold", "limit_incline", "hold_on_incline"]


@dataclass(frozen=True)
class InclineHold:
    """The robot at rest on a slope: ``pendulum_pitch`` [rad] (absolute, analysis chart) and
    ``drive_torque`` [N m] (negative: the pendulum leads uphill), for ``incline`` [rad]."""

    incline: float
    pendulum_pitch: float
    drive_torque: float


def limit_incline(params: RobotParams) -> float:
    """Steepest incline [rad] on which the robot can hold station: ``asin(x / r)``."""
    return math.asin(params.com_displacement / params.shell_radius)


def hold_on_incline(params: RobotParams, incline: float) -> InclineHold:
    """The pendulum pitch and drive torque that hold the robot at rest on *incline* [rad]
    (heading up the slope). Raises :class:`ParameterError` above :func:`limit_incline`."""
    if not math.isfinite(incline) or abs(incline) >= math.pi / 2:
        raise ParameterError(f"incline = {incline!r} rad must be finite and within (-pi/2, pi/2)")
    ratio = params.total_mass * params.shell_radius * math.sin(incline) / (
        params.pendulum_mass * params.pendulum_offset)
    limit = limit_incline(params)
    if abs(ratio) > 1.0:
        raise ParameterError(
            f"incline = {math.degrees(incline):.3f} deg is steeper than this robot can hold: the limit is "
            f"asin(x/r) = {math.degrees(limit):.3f} deg (centre-of-mass displacement x = "
            f"{params.com_displacement:.4g} m, r = {params.shell_radius:.4g} m); even with the pendulum "
            "horizontal its weight cannot react the torque that holds the robot"
        )
    pitch = incline - math.asin(ratio)
    torque = -params.total_mass * params.gravity * params.shell_radius * math.sin(incline)
    return InclineHold(incline=incline, pendulum_pitch=pitch, drive_torque=torque)
