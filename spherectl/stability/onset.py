"""Onset speeds: where the growth rate of straight rolling crosses zero, and which mode crosses.

The growth rate ``g(v)`` is the largest real part of the non-neutral eigenvalues of steady
straight rolling at speed ``v`` (:func:`growth_rate`; neutral: ``|lambda|`` below
:data:`~spherectl.stability.modes.NEUTRAL_TOL`). An **onset speed** is a speed where ``g`` crosses
:data:`~spherectl.stability.modes.NEUTRAL_TOL` (i.e. zero, up to rounding): upwards, steady rolling
*loses* stability there; downwards it regains it. Crossings are bracketed on a sweep's grid (so a
pair closer than the grid spacing can be missed) and refined by root finding to
:data:`ONSET_XTOL` -- one bracket by Brent's method (the speed sweep), many at once by false
position (:func:`onset_roots`, the parameter maps); the crossing mode is the one whose eigenvalue
is the largest at the root (:func:`crossing_labels`), an :class:`Onset` records it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..exceptions import ParameterError
from ..model.params import RobotParams
from .axes import SWEEP_TILT_MODES
from .modes import NEUTRAL_TOL, label_modes, non_neutral_real
from .rolling_batch import growth_at, reduced_jacobians, reduced_state_names, straight_rolling_batch
from .steady import check_servo_gains, check_tilt_mode, require_axisymmetric

__all__ = ["ONSET_XTOL", "Onset", "growth_rate", "check_sweep_mode", "check_speeds", "onset_roots",
           "crossing_labels"]

ONSET_XTOL = 1e-7
"""[m/s] bracket width at which the root finding of an onset speed stops."""


@dataclass(frozen=True)
class Onset:
    """One crossing of the growth rate through zero.

    Attributes
    ----------
    speed : float
        [m/s], refined to :data:`ONSET_XTOL`.
    direction : {"loses stability", "regains stability"}
        As the speed increases through :attr:`speed`.
    mode : int
        Index of the crossing mode's track in the sweep (the member with ``Im >= 0``).
    label : str
        Its label at the crossing (:mod:`spherectl.stability.modes`).
    eigenvalue : complex
        The crossing eigenvalue at the root (its imaginary part is the frequency there [rad/s]).
    shape : dict
        The eigenvector at the root in the named reduced states, ``name -> (modulus, phase_deg)``,
        normalised to the largest modulus 1 with that component at phase 0.
    """

    speed: float
    direction: str
    mode: int
    label: str
    eigenvalue: complex
    shape: dict

    def to_dict(self) -> dict:
        """Plain dict (the eigenvalue as ``[real, imag]``)."""
        return {"speed": self.speed, "direction": self.direction, "mode": self.mode, "label": self.label,
                "eigenvalue": [self.eigenvalue.real, self.eigenvalue.imag],
                "frequency_rad_s": abs(self.eigenvalue.imag), "shape": self.shape}


def growth_rate(params: RobotParams, speed: float, tilt_mode: str = "locked", *, servo_kp: float | None = None,
                servo_kd: float | None = None) -> float:
    """``g(v)``: the largest real part [1/s] of the non-neutral eigenvalues of straight rolling."""
    kp, kd = check_sweep_mode(tilt_mode, servo_kp, servo_kd)
    require_axisymmetric(params)
    return float(growth_at(params.to_vector()[None, :], np.array([float(speed)]), tilt_mode, kp, kd)[0])


def check_sweep_mode(tilt_mode, servo_kp, servo_kd) -> tuple[float | None, float | None]:
    """The servo gains ``(kp, kd)`` of an open-loop sweep in *tilt_mode* (``(None, None)`` unless
    ``servo``); raise :class:`~spherectl.exceptions.ParameterError` for a mode a sweep does not
    take or gains given to a mode without a servo."""
    check_tilt_mode(tilt_mode)
    if tilt_mode not in SWEEP_TILT_MODES:
        raise ParameterError(f"tilt mode {tilt_mode!r}: an open-loop stability sweep takes the tilt "
                             f"{', '.join(SWEEP_TILT_MODES)} (the torque mode is for control design: linearise())")
    if tilt_mode == "servo":
        return check_servo_gains(servo_kp, servo_kd)
    if servo_kp is not None or servo_kd is not None:
        raise ParameterError(f"servo_kp/servo_kd were given but tilt mode is {tilt_mode!r}; they apply to "
                             "tilt mode 'servo' only")
    return None, None


def check_speeds(speeds) -> np.ndarray:
    """*speeds* as a float array; raise :class:`~spherectl.exceptions.ParameterError` unless there
    are at least two, finite and strictly increasing [m/s]."""
    arr = np.asarray(speeds, dtype=float).ravel()
    if arr.size < 2 or not np.all(np.isfinite(arr)) or np.any(np.diff(arr) <= 0):
        raise ParameterError(f"speeds must be at least two finite, strictly increasing values in m/s; got "
                             f"{arr.size} value(s) from {arr[:3].tolist()}{'...' if arr.size > 3 else ''}")
    return arr


def onset_roots(p_rows, lo_v, hi_v, lo_g, hi_g, tilt_mode, kp, kd) -> np.ndarray:
    """Roots of ``g(v) - NEUTRAL_TOL`` in the brackets ``[lo_v, hi_v]`` (growth rates ``lo_g``,
    ``hi_g`` there) of every parameter row at once: false position (Illinois) steps with a
    bisection every third iteration, to :data:`ONSET_XTOL`."""
    a, b = lo_v.copy(), hi_v.copy()
    fa, fb = lo_g - NEUTRAL_TOL, hi_g - NEUTRAL_TOL
    side = np.zeros(a.size, dtype=int)
    for it in range(200):
        width = b - a
        active = width > ONSET_XTOL
        if not active.any():
            break
        with np.errstate(invalid="ignore", divide="ignore"):
            mid = np.where((it % 3 == 2) | (fb == fa), 0.5 * (a + b), b - fb * (b - a) / (fb - fa))
        mid = np.clip(mid, a + 0.01 * width, b - 0.01 * width)
        f_mid = np.zeros(a.size)
        f_mid[active] = growth_at(p_rows[active], mid[active], tilt_mode, kp, kd) - NEUTRAL_TOL
        left = active & (f_mid <= 0)   # the root lies above mid
        right = active & (f_mid > 0)
        a[left], fa[left] = mid[left], f_mid[left]
        fb[left & (side == 1)] *= 0.5
        b[right], fb[right] = mid[right], f_mid[right]
        fa[right & (side == -1)] *= 0.5
        side = np.where(left, 1, np.where(right, -1, side))
    return 0.5 * (a + b)


def crossing_labels(p_rows, speeds, tilt_mode, kp, kd) -> np.ndarray:
    """The label of the mode with the largest growth at every (parameters, speed) row."""
    x, u, c, _ = straight_rolling_batch(p_rows, speeds, tilt_mode, kp, kd)
    values, vectors = np.linalg.eig(reduced_jacobians(x, u, c, p_rows, tilt_mode))
    labels = label_modes(values, vectors, reduced_state_names(tilt_mode))
    return labels[np.arange(len(speeds)), np.argmax(non_neutral_real(values), axis=1)]
