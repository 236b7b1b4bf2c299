"""The limits an MPC honours: torques and their rates (hard), tilt and pendulum pitch (exact penalty), lean (soft).

:class:`MpcLimits` holds them with the weights of their slacks and the margin by which the
prediction tightens the state limits against model error. Why the tilt and pitch limits, hard
limits of the plant, are exact penalties of the prediction rather than hard QP constraints, and
what the slack weights must exceed: :mod:`spherectl.control.mpc.base`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ...exceptions import ParameterError

__all__ = ["MpcLimits"]


@dataclass(frozen=True)
class MpcLimits:
    """The limits an MPC honours (``math.inf``: none).

    Attributes
    ----------
    drive_torque, tilt_torque : float
        [N m] hard limits on ``|torque|``, > 0.
    drive_torque_rate, tilt_torque_rate : float
        [N m/s] hard limits on ``|d torque / dt|`` (per sample: ``rate * Ts``), > 0.
    tilt_deg : float
        [deg] hard limit on ``|tilt|`` (the mechanical tilt stop), in (0, 90] or inf.
    pendulum_pitch_deg : float
        [deg] hard limit on ``|pendulum_pitch|`` (how far the pendulum may swing from hanging),
        in (0, 180) or inf.
    lean_deg : float
        [deg] soft limit on ``|lean|``, > 0 or inf.
    lean_penalty_linear : float
        ``rho_1`` [1/rad per stage], >= 0: exact-penalty weight of the lean slack.
    lean_penalty_quadratic : float
        ``rho_2`` [1/rad^2 per stage], > 0: quadratic weight of the lean slack.
    state_penalty_linear : float
        ``sigma_1`` [1/rad per stage], > 0: exact-penalty weight of the tilt and pendulum-pitch
        slacks (module docstring); it must exceed the largest multiplier of those constraints for
        the solution to equal the hard-constrained one whenever that exists (with the Bryson
        weights of ``controllers/lqr_cruise.toml`` the tilt multiplier of a turn pressed against a
        2 deg limit is about 42, so the default 1000 is some twenty times larger; 1e4 and more
        slow OSQP's convergence by an order of magnitude without changing any solution).
    state_penalty_quadratic : float
        ``sigma_2`` [1/rad^2 per stage], > 0: quadratic weight of the tilt and pitch slacks.
    state_margin : float
        Fraction in [0, 0.5) by which the MPC tightens the hard state limits (tilt, pitch) and
        the soft lean limit against model error; the plant is judged against the untightened
        limits.
    """

    drive_torque: float
    tilt_torque: float
    drive_torque_rate: float = math.inf
    tilt_torque_rate: float = math.inf
    tilt_deg: float = math.inf
    pendulum_pitch_deg: float = math.inf
    lean_deg: float = math.inf
    lean_penalty_linear: float = 1000.0
    lean_penalty_quadratic: float = 10000.0
    state_margin: float = 0.05
    state_penalty_linear: float = 1000.0
    state_penalty_quadratic: float = 1000.0

    def __post_init__(self) -> None:
        for name, upper in (("drive_torque", 1e6), ("tilt_torque", 1e6), ("drive_torque_rate", 1e9),
                            ("tilt_torque_rate", 1e9), ("tilt_deg", 90.0), ("pendulum_pitch_deg", 180.0),
                            ("lean_deg", 90.0)):
            value = getattr(self, name)
            if isinstance(value, str) and value != "inf":
                raise ParameterError(f"limit {name} = {value!r} is a string; it must be a number (or \"inf\": no "
                                     "limit)")
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise ParameterError(f"limit {name} = {value!r} must be a number (inf: no limit)") from None
            if isinstance(value, bool) or math.isnan(v) or not v > 0 or (math.isfinite(v) and v > upper):
                raise ParameterError(f"limit {name} = {value!r} is not allowed: it must be > 0"
                                     + (f" and <= {upper:g}" if math.isfinite(upper) else "") + " (inf: no limit)")
            object.__setattr__(self, name, v)
        for name in ("drive_torque", "tilt_torque"):
            if not math.isfinite(getattr(self, name)):
                raise ParameterError(f"limit {name} = {getattr(self, name)!r} N m must be finite (at most 1e+06 N m): "
                                     "the fallback is the LQR saturated at it")
        if not (math.isfinite(float(self.lean_penalty_linear)) and float(self.lean_penalty_linear) >= 0):
            raise ParameterError(f"lean_penalty_linear = {self.lean_penalty_linear!r} must be a finite number >= 0")
        if not (math.isfinite(float(self.lean_penalty_quadratic)) and float(self.lean_penalty_quadratic) > 0):
            raise ParameterError(f"lean_penalty_quadratic = {self.lean_penalty_quadratic!r} must be a finite "
                                 "number > 0")
        for name in ("state_penalty_linear", "state_penalty_quadratic"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
                raise ParameterError(f"{name} = {value!r} must be a finite number > 0 (the weight of the tilt and "
                                     "pendulum-pitch slacks; see spherectl.control.mpc.base)")
        if not (0.0 <= float(self.state_margin) < 0.5):
            raise ParameterError(f"state_margin = {self.state_margin!r} must lie in [0, 0.5)")

    @property
    def torque(self) -> np.ndarray:
        """``(drive, tilt)`` torque limits [N m]."""
        return np.array([self.drive_torque, self.tilt_torque])

    @property
    def torque_rate(self) -> np.ndarray:
        """``(drive, tilt)`` torque-rate limits [N m/s]."""
        return np.array([self.drive_torque_rate, self.tilt_torque_rate])

    def to_dict(self) -> dict:
        """Plain dict (``inf`` as the string ``"inf"``)."""
        return {f.name: ("inf" if math.isinf(getattr(self, f.name)) else getattr(self, f.name))
                for f in dataclasses.fields(self)}

    def tightened(self, deg: float) -> float:
        """The limit *deg* [deg] tightened by :attr:`state_margin`, in rad (``inf`` stays ``inf``)."""
        return math.radians(deg) * (1.0 - self.state_margin) if math.isfinite(deg) else math.inf
