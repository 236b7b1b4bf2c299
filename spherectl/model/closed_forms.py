"""Small-oscillation closed forms of the general robot (issue 15): hub + bob, shell centre-of-mass offset.

Every frequency below is the small oscillation about the *hanging equilibrium* (shell upright, hub
and bob hanging, joints at zero), derived with Lagrange's equations from the kinetic and potential
energies to second order; damping and friction are off. Frames and signs are docs/model.md's:
shell frame ``S``, axle along ``y_S``; hub frame ``H = S Ry(alpha)``, hub centre of mass at
``-dh z_H``; bob frame ``P = H Rx(beta)``, bob centre of mass at ``-d z_P``; shell centre of mass at
``c = (cx, cy, cz)`` in ``S``; shell inertia about that centre of mass. Symbols: ``Ms, Mh, Mp``
masses, ``r`` shell radius, ``I*_s, I*_h, I*_p`` principal inertias, ``g`` gravity.

Derivation (one body ``b`` of mass ``m``, inertia ``I`` about its centre of mass, a length ``l``
below the shell centre, swinging by the absolute angle ``gamma`` about an axis through the centre):
its centre of mass is at ``(-l sin gamma, -l cos gamma)`` relative to the shell centre, so it adds
``1/2 (I + m l^2) gamma'^2`` to ``T`` and ``-m g l cos gamma ~ 1/2 m g l gamma^2`` (+ const) to ``V``.

1. **Held shell (the stand), drive swing** (tilt locked): hub and bob turn together by ``alpha``,
   a compound pendulum about the axle:
   ``I_d = Iyy_p + Mp d^2 + Iyy_h + Mh dh^2``, ``K_d = g (Mp d + Mh dh)``, ``omega^2 = K_d / I_d``
   (:func:`stand_drive_frequency`). Large amplitude: ``I_d alpha'' = -K_d sin alpha`` exactly (both
   bodies hang along ``-z`` at rest), so the period is ``4 sqrt(I_d / K_d) K(sin^2(a/2))``.
2. **Held shell, tilt swing** (drive locked): the bob alone turns about ``x_H`` through the centre:
   ``omega^2 = g Mp d / (Ixx_p + Mp d^2)`` (:func:`stand_tilt_frequency`; the stand log's swing).
3. **On the ground, drive swing (pitch wobble)**, pendulum free, tilt locked: the shell rolls by
   ``theta`` about ``y`` (centre ``x = r theta``), the hub and bob pitch by ``gamma = theta + alpha``.
   The shell's centre of mass ``(r theta + cz sin theta, r + cz cos theta)`` moves ``(r + cz) theta'``
   to first order; a body ``l`` below the centre moves ``r theta' - l gamma'``. Hence
   ``T = 1/2 [M11 theta'^2 + 2 M12 theta' gamma' + M22 gamma'^2]`` with
   ``M11 = Ms (r + cz)^2 + Iyy_s + (Mh + Mp) r^2``, ``M12 = -(Mp d + Mh dh) r``, ``M22 = I_d``, and
   ``V = 1/2 [K11 theta^2 + K22 gamma^2]`` with ``K11 = -Ms g cz`` (the shell's own centre of mass
   rises as it rolls when ``cz < 0``), ``K22 = K_d``. ``det(K - omega^2 M) = 0``:
   ``omega^2`` the roots of ``det M w^2 - (K11 M22 + K22 M11) w + K11 K22 = 0``
   (:func:`pitch_wobble_frequencies`); with ``cz = 0`` one root is 0 (free rolling) and the other
   ``K22 M11 / det M``, the thesis's one-stage formula when ``Mh = 0``.
4. **On the ground, sideways rocking** (tilt locked): the shell leans by ``phi`` about ``x``
   carrying hub and bob; the centre moves ``-r phi`` along ``y``, the shell's centre of mass
   ``-(r + cz) phi``, a body ``l`` below the centre ``-(r - l) phi``; the potential is
   ``1/2 g (Mp d + Mh dh - Ms cz) phi^2``, so
   ``omega^2 = g (Mp d + Mh dh - Ms cz) / (Ms (r + cz)^2 + Ixx_s + Mp (r - d)^2 + Ixx_p + Mh (r - dh)^2 + Ixx_h)``
   (:func:`rocking_frequency`). At rest the lean decouples from the pitch and drive to first order
   (the inertias are principal in ``S = H = P`` at zero angles).
5. **Pendulum fixed in the shell** (drive and tilt locked, thesis 5.3.3): the same rolling about
   ``y`` with ``gamma = theta``: ``omega^2 = g (Mp d + Mh dh - Ms cz) / (Ms (r + cz)^2 + Iyy_s +
   Mp (r - d)^2 + Iyy_p + Mh (r - dh)^2 + Iyy_h)`` (:func:`fixed_pendulum_frequency`).

With ``Mh = 0`` (no hub) and ``cz = 0`` each is the thesis's one-stage formula. A shell centre of
mass off the axis (``cx`` or ``cy`` not zero) moves the rest equilibrium away from zero lean / pitch
and couples the modes: these closed forms then do not apply and raise :class:`ParameterError`.
"""

from __future__ import annotations

import math

from ..exceptions import ParameterError
from .params import RobotParams

__all__ = ["check_axial_shell_com", "stand_drive_inertia", "stand_drive_frequency", "stand_tilt_frequency",
           "pitch_wobble_frequencies", "pitch_wobble_frequency", "rocking_frequency", "fixed_pendulum_frequency",
           "fixed_pendulum_inertia", "gravity_moment"]


def check_axial_shell_com(params: RobotParams, what: str = "the closed forms") -> None:
    """Raise :class:`ParameterError` unless the shell's centre of mass lies on its z axis."""
    cx, cy, _ = params.shell_com_offset
    if cx != 0.0 or cy != 0.0:
        raise ParameterError(f"shell_com_offset = {tuple(params.shell_com_offset)!r} m: {what} need cx = cy = 0 "
                             "(an off-axis shell centre of mass moves the rest equilibrium away from zero)")


def gravity_moment(params: RobotParams) -> float:
    """``g (Mp d + Mh dh)`` [N m/rad]: the hub's and bob's restoring moment per radian of swing."""
    p = params
    return p.gravity * (p.pendulum_mass * p.pendulum_offset + p.hub_mass * p.hub_offset)


def stand_drive_inertia(params: RobotParams) -> float:
    """``I_d = Iyy_p + Mp d^2 + Iyy_h + Mh dh^2`` [kg m^2]: hub and bob about the axle."""
    p = params
    return (p.pendulum_inertia[1] + p.pendulum_mass * p.pendulum_offset ** 2
            + p.hub_inertia[1] + p.hub_mass * p.hub_offset ** 2)


def stand_drive_frequency(params: RobotParams) -> float:
    """Drive swing in a held shell (tilt locked) [rad/s]: ``sqrt(K_d / I_d)`` (module docstring, 1)."""
    return math.sqrt(gravity_moment(params) / stand_drive_inertia(params))


def stand_tilt_frequency(params: RobotParams) -> float:
    """Tilt swing of the bob in a held shell (drive locked) [rad/s]: ``sqrt(g Mp d / (Ixx_p + Mp d^2))``."""
    p = params
    return math.sqrt(p.gravity * p.pendulum_mass * p.pendulum_offset
                     / (p.pendulum_inertia[0] + p.pendulum_mass * p.pendulum_offset ** 2))


def pitch_wobble_frequencies(params: RobotParams) -> tuple[float, float]:
    """Both pitch-plane frequencies on the ground, pendulum free, tilt locked [rad/s], ascending
    (module docstring, 3); the lower is 0 (free rolling) when ``cz = 0``."""
    check_axial_shell_com(params, "the pitch wobble closed form")
    p = params
    r, cz = p.shell_radius, p.shell_com_offset[2]
    m11 = p.shell_mass * (r + cz) ** 2 + p.shell_inertia[1] + (p.hub_mass + p.pendulum_mass) * r ** 2
    m12 = -(p.pendulum_mass * p.pendulum_offset + p.hub_mass * p.hub_offset) * r
    m22 = stand_drive_inertia(p)
    k11, k22 = -p.shell_mass * p.gravity * cz, gravity_moment(p)
    det = m11 * m22 - m12 ** 2
    b = k11 * m22 + k22 * m11
    disc = math.sqrt(max(b * b - 4.0 * det * k11 * k22, 0.0))
    low, high = (b - disc) / (2 * det), (b + disc) / (2 * det)
    return math.sqrt(max(low, 0.0)), math.sqrt(high)


def pitch_wobble_frequency(params: RobotParams) -> float:
    """The pitch wobble on the ground [rad/s]: the higher root of :func:`pitch_wobble_frequencies`."""
    return pitch_wobble_frequencies(params)[1]


def _rolling_inertia(params: RobotParams, axis: int) -> float:
    p = params
    r, cz = p.shell_radius, p.shell_com_offset[2]
    return (p.shell_mass * (r + cz) ** 2 + p.shell_inertia[axis] + p.pendulum_mass * (r - p.pendulum_offset) ** 2
            + p.pendulum_inertia[axis] + p.hub_mass * (r - p.hub_offset) ** 2 + p.hub_inertia[axis])


def _rolling_moment(params: RobotParams) -> float:
    return gravity_moment(params) - params.shell_mass * params.gravity * params.shell_com_offset[2]


def rocking_frequency(params: RobotParams) -> float:
    """Sideways rocking on the ground, tilt locked [rad/s] (module docstring, 4)."""
    check_axial_shell_com(params, "the rocking closed form")
    return math.sqrt(_rolling_moment(params) / _rolling_inertia(params, 0))


def fixed_pendulum_inertia(params: RobotParams) -> float:
    """Inertia [kg m^2] of the rigid robot (drive and tilt locked) rolling about ``y``, about the contact."""
    return _rolling_inertia(params, 1)


def fixed_pendulum_frequency(params: RobotParams) -> float:
    """Rocking about the axle with drive and tilt locked [rad/s] (module docstring, 5)."""
    check_axial_shell_com(params, "the fixed-pendulum rocking closed form")
    return math.sqrt(_rolling_moment(params) / fixed_pendulum_inertia(params))
