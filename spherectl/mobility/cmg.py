"""Control-moment-gyroscope theory of thesis chapter 3.1.4 and the prototype's flywheels (3.2.1).

Sign conventions (one flywheel, thesis figure 3-4): the flywheel's spin momentum ``L`` points along
+Z, the gimbal (tilt) axis is +Y and the output axis is +X. Tilting the gimbal at rate ``w_Y`` turns
the momentum, ``dL/dt = w_Y e_Y x L e_Z = L w_Y e_X``, so the flywheel pushes on its mount with the
precession (output) torque ``-L w_Y`` about +X (eqs. 3.9-3.10). If instead the mount turns about the
output axis at ``w_X``, holding the gimbal still takes the gimbal torque ``tau_t = -L w_X`` (eqs.
3.7-3.8). The thesis writes magnitudes where these carry signs.

The dual counter-rotating pair (figure 3-3b): two equal flywheels with opposite momenta, tilted by
``+delta`` and ``-delta`` about their gimbal axes. Their momenta add to ``2 L sin(delta)`` along the
output axis (the components along the spin axes cancel), so the torque on the mount about the output
axis is ``-d/dt (2 L sin delta) = -2 L cos(delta) delta_dot``: eq. 3.13, ``|tau_px| = 2 L w cos(tilt)``
with its cosine fall-off. The two gimbal torques are equal and opposite and cancel on the mount.

Units: SI throughout (kg m^2, rad/s, N m s, J, N m, W); ``rpm`` only where a name says so.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..exceptions import ParameterError

__all__ = [
    "rpm_to_rad_per_s",
    "flywheel_momentum",
    "flywheel_energy",
    "precession_torque",
    "tilt_rate_for_torque",
    "pair_momentum",
    "pair_output_torque",
    "pair_gimbal_rate_for_torque",
    "CMGPower",
    "pair_power",
    "CMGPair",
    "prototype_cmg",
    "prototype_cmg_figures",
    "THESIS_CMG_FIGURES",
]

THESIS_CMG_FIGURES = {"combined_kinetic_energy": 5000.0, "angular_momentum": 10.0}
"""The rounded figures of thesis 3.2.1: "a combined kinetic energy of 5000 J and angular momentum
of 10 N m s" [J, N m s] for two flywheels of 10 g m^2 each at 10000 rpm."""


def rpm_to_rad_per_s(rpm: float) -> float:
    """Convert revolutions per minute to rad/s (``2 pi rpm / 60``).

    Parameters
    ----------
    rpm : float
        Spin rate [rev/min].

    Returns
    -------
    float
        [rad/s].
    """
    return 2.0 * math.pi * _finite("rpm", rpm) / 60.0


def flywheel_momentum(spin_inertia: float, spin_rate: float) -> float:
    """Spin angular momentum ``L = I Omega`` of a flywheel, eq. 3.2 [N m s].

    Parameters
    ----------
    spin_inertia : float
        ``I`` [kg m^2] about the spin axis, ``> 0``.
    spin_rate : float
        ``Omega`` [rad/s].

    Returns
    -------
    float
        [N m s].

    Examples
    --------
    >>> round(flywheel_momentum(0.01, rpm_to_rad_per_s(10000)), 3)
    10.472
    """
    return _positive("spin_inertia", spin_inertia) * _finite("spin_rate", spin_rate)


def flywheel_energy(spin_inertia: float, spin_rate: float) -> float:
    """Spin kinetic energy ``E = I Omega^2 / 2`` of a flywheel, eq. 3.3 [J].

    Parameters
    ----------
    spin_inertia : float
        ``I`` [kg m^2], ``> 0``.
    spin_rate : float
        ``Omega`` [rad/s].

    Returns
    -------
    float
        [J].
    """
    return 0.5 * _positive("spin_inertia", spin_inertia) * _finite("spin_rate", spin_rate) ** 2


def precession_torque(momentum: float, tilt_rate: float) -> float:
    """Output (precession) torque of one CMG on its mount, about the output axis, eqs. 3.9-3.10 [N m].

    Parameters
    ----------
    momentum : float
        ``L`` [N m s], spin momentum along +Z.
    tilt_rate : float
        ``w_Y`` [rad/s], gimbal rate about +Y.

    Returns
    -------
    float
        ``-L w_Y`` [N m] about +X (the module's sign convention; the thesis's magnitude is ``L |w_Y|``).
    """
    return -_finite("momentum", momentum) * _finite("tilt_rate", tilt_rate)


def tilt_rate_for_torque(momentum: float, torque: float) -> float:
    """Gimbal rate that makes one CMG give *torque* about its output axis, eq. 3.10 [rad/s].

    Parameters
    ----------
    momentum : float
        ``L`` [N m s], ``!= 0``.
    torque : float
        Output torque on the mount about +X [N m].

    Returns
    -------
    float
        ``-torque / L`` [rad/s].
    """
    L = _finite("momentum", momentum)
    if L == 0.0:
        raise ParameterError("momentum = 0.0 N m s: a flywheel that does not spin gives no torque; use momentum != 0")
    return -_finite("torque", torque) / L


def pair_momentum(momentum: float, gimbal_angle):
    """Net momentum of the counter-rotating pair along the output axis, ``2 L sin(delta)`` [N m s].

    Parameters
    ----------
    momentum : float
        ``L`` [N m s], each flywheel.
    gimbal_angle : float or array
        ``delta`` [rad], the tilt of each gimbal (they tilt by ``+delta`` and ``-delta``).

    Returns
    -------
    float or ndarray
        [N m s].
    """
    return 2.0 * _finite("momentum", momentum) * np.sin(gimbal_angle)


def pair_output_torque(momentum: float, gimbal_angle, gimbal_rate):
    """Torque of the dual CMG pair on its mount about the output axis, eqs. 3.12-3.13 [N m].

    ``-2 L cos(delta) delta_dot``: the thesis's ``tau_px = 2 tau_p cos(tilt) = 2 L w cos(tilt)`` with
    the module's sign (the torque opposes the change of the pair's momentum ``2 L sin delta``).

    Parameters
    ----------
    momentum : float
        ``L`` [N m s], each flywheel.
    gimbal_angle : float or array
        ``delta`` [rad].
    gimbal_rate : float or array
        ``delta_dot`` [rad/s].

    Returns
    -------
    float or ndarray
        [N m].
    """
    return -2.0 * _finite("momentum", momentum) * np.cos(gimbal_angle) * np.asarray(gimbal_rate, dtype=float)


def pair_gimbal_rate_for_torque(momentum: float, torque: float, gimbal_angle: float = 0.0) -> float:
    """Gimbal rate at which the pair gives output *torque* at gimbal angle delta [rad/s].

    Parameters
    ----------
    momentum : float
        ``L`` [N m s], each flywheel, ``!= 0``.
    torque : float
        Wanted torque on the mount about the output axis [N m].
    gimbal_angle : float
        ``delta`` [rad], ``|delta| < pi/2`` (at 90 degrees the pair gives no output torque).

    Returns
    -------
    float
        ``-torque / (2 L cos delta)`` [rad/s].
    """
    L = _finite("momentum", momentum)
    delta = _finite("gimbal_angle", gimbal_angle)
    if L == 0.0:
        raise ParameterError("momentum = 0.0 N m s: a flywheel that does not spin gives no torque; use momentum != 0")
    if abs(delta) >= 0.5 * math.pi * (1.0 - 1e-12):
        raise ParameterError(
            f"gimbal_angle = {delta!r} rad: the pair has no output torque at |gimbal_angle| >= pi/2; "
            "use |gimbal_angle| < pi/2"
        )
    return -_finite("torque", torque) / (2.0 * L * math.cos(delta))


@dataclass(frozen=True)
class CMGPower:
    """Torques and powers of the dual pair, eq. 3.11 (result of :func:`pair_power`).

    Attributes
    ----------
    gimbal_torque : float
        [N m], the torque each gimbal motor must give, ``-L w_out cos(delta)`` (eq. 3.7 per gimbal).
    output_torque : float
        [N m], the pair's torque on the mount about the output axis (eq. 3.13).
    input_power : float
        [W], ``2 * gimbal_torque * delta_dot`` (both gimbal motors).
    output_power : float
        [W], ``output_torque * w_out``; equal to the input power (the flywheels' energy is unchanged).
    """

    gimbal_torque: float
    output_torque: float
    input_power: float
    output_power: float

    def to_dict(self) -> dict:
        """Plain dict of the fields [N m, W]."""
        return asdict(self)


def pair_power(momentum: float, gimbal_angle: float, gimbal_rate: float, output_rate: float) -> CMGPower:
    """Gimbal torque, output torque and the input/output powers of the dual pair, eq. 3.11.

    Quasi-steady (the flywheels' transverse inertia neglected, as in the thesis).

    Parameters
    ----------
    momentum : float
        ``L`` [N m s], each flywheel.
    gimbal_angle : float
        ``delta`` [rad].
    gimbal_rate : float
        ``delta_dot`` [rad/s].
    output_rate : float
        ``w_out`` [rad/s], the mount's rotation rate about the output axis.

    Returns
    -------
    CMGPower
    """
    L = _finite("momentum", momentum)
    delta = _finite("gimbal_angle", gimbal_angle)
    rate = _finite("gimbal_rate", gimbal_rate)
    w_out = _finite("output_rate", output_rate)
    gimbal_torque = -L * w_out * math.cos(delta)
    output_torque = float(pair_output_torque(L, delta, rate))
    return CMGPower(gimbal_torque=gimbal_torque, output_torque=output_torque,
                    input_power=2.0 * gimbal_torque * rate, output_power=output_torque * w_out)


@dataclass(frozen=True)
class CMGPair:
    """A dual counter-rotating CMG pair mounted on the pendulum (thesis figure 3-3b).

    The flywheels' masses belong to the pendulum's mass (``RobotParams.pendulum_mass``); this object
    holds what the pendulum's rigid-body inertia does not: the spin and the gimbal freedom.

    Attributes
    ----------
    spin_inertia : float
        [kg m^2], each flywheel about its spin axis, ``> 0``.
    spin_rate : float
        [rad/s], each flywheel's spin relative to its gimbal at rest.
    transverse_inertia : float
        [kg m^2], each flywheel (with its gimbal frame) about a diameter, ``>= 0``; it enters the
        planar model's pendulum inertia (``2 It cos^2 delta``) and the gimbal inertia (``It``).
    """

    spin_inertia: float
    spin_rate: float
    transverse_inertia: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "spin_inertia", _positive("spin_inertia", self.spin_inertia))
        object.__setattr__(self, "spin_rate", _finite("spin_rate", self.spin_rate))
        it = _finite("transverse_inertia", self.transverse_inertia)
        if it <= 0.0:
            raise ParameterError(
                f"transverse_inertia = {it!r} kg m^2 must be > 0 (the gimbal needs an inertia to be a "
                "degree of freedom)"
            )
        object.__setattr__(self, "transverse_inertia", it)

    @property
    def momentum(self) -> float:
        """``L = I Omega`` [N m s], each flywheel."""
        return flywheel_momentum(self.spin_inertia, self.spin_rate)

    @property
    def energy(self) -> float:
        """``I Omega^2 / 2`` [J], each flywheel."""
        return flywheel_energy(self.spin_inertia, self.spin_rate)

    def to_dict(self) -> dict:
        """Fields and derived figures [SI]."""
        return {**asdict(self), "spin_rate_rpm": self.spin_rate * 60.0 / (2.0 * math.pi),
                "momentum_each": self.momentum, "energy_each": self.energy,
                "energy_pair": 2.0 * self.energy, "momentum_pair_sum_of_magnitudes": 2.0 * self.momentum}


def prototype_cmg() -> CMGPair:
    """The prototype's pair (thesis 3.2.1): 10 g m^2 flywheels at 10000 rpm.

    ASSUMED (not in the thesis): the transverse inertia of a thin disc, half the spin inertia,
    5 g m^2 each.

    Returns
    -------
    CMGPair
    """
    return CMGPair(spin_inertia=0.01, spin_rate=rpm_to_rad_per_s(10000.0), transverse_inertia=0.005)


def prototype_cmg_figures() -> dict:
    """L and E of the prototype's flywheels against the thesis's rounded figures (3.2.1).

    Returns
    -------
    dict
        ``momentum_each`` [N m s], ``energy_each`` [J], ``momentum_pair`` (sum of the magnitudes;
        the pair's *net* momentum at zero tilt is zero), ``energy_pair`` [J], the thesis's figures,
        the relative deviations of each reading, and a one-paragraph ``verdict``.
    """
    pair = prototype_cmg()
    L, E = pair.momentum, pair.energy
    thesis_E = THESIS_CMG_FIGURES["combined_kinetic_energy"]
    thesis_L = THESIS_CMG_FIGURES["angular_momentum"]
    figures = {
        "spin_inertia_each": pair.spin_inertia,
        "spin_rate": pair.spin_rate,
        "spin_rate_rpm": 10000.0,
        "momentum_each": L,
        "energy_each": E,
        "momentum_pair": 2.0 * L,
        "net_momentum_pair_at_zero_tilt": 0.0,
        "energy_pair": 2.0 * E,
        "thesis_combined_energy": thesis_E,
        "thesis_momentum": thesis_L,
        "deviation_energy_each_vs_thesis": E / thesis_E - 1.0,
        "deviation_energy_pair_vs_thesis": 2.0 * E / thesis_E - 1.0,
        "deviation_momentum_each_vs_thesis": L / thesis_L - 1.0,
        "deviation_momentum_pair_vs_thesis": 2.0 * L / thesis_L - 1.0,
    }
    figures["verdict"] = (
        f"Each flywheel: L = {L:.2f} N m s, E = {E:.0f} J; the pair: {2 * L:.2f} N m s (sum of "
        f"magnitudes, net zero) and {2 * E:.0f} J. The thesis's 10 N m s and 5000 J are the figures of "
        f"ONE flywheel, rounded down ({100 * (L / thesis_L - 1):+.0f} % and {100 * (E / thesis_E - 1):+.0f} %); "
        f"as 'combined' figures for the pair they are not reproduced: the pair holds "
        f"{2 * E / thesis_E:.2f} x the energy and {2 * L / thesis_L:.2f} x the momentum quoted. They would "
        "be the pair's if 10 g m^2 were the inertia of both flywheels together."
    )
    return figures


# ---------------------------------------------------------------------- helpers
def _finite(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} must be a real number") from None
    if not math.isfinite(v):
        raise ParameterError(f"{name} = {value!r} must be a finite number")
    return v


def _positive(name: str, value) -> float:
    v = _finite(name, value)
    if v <= 0.0:
        raise ParameterError(f"{name} = {value!r} must be > 0")
    return v
