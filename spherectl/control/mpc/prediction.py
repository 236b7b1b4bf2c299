"""What an MPC predicts with: the scheduled model on the speed grid and the reference along the horizon.

:class:`ModelTable` (:func:`model_table`) holds the zero-order-hold models ``Ad``, ``Bd`` and the
LQR's Riccati solutions ``P`` of a gain schedule's grid designs, interpolated linearly in speed as
the schedule interpolates its gains. A :class:`PreviewReference` (:func:`previewed`) is a
:class:`~spherectl.control.scheduled_lqr.Reference` that also carries the reference as a function
of time, so that each stage of the horizon gets the reference of its own time. How the stages'
targets are formed from them: :mod:`spherectl.control.mpc.base`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ...exceptions import ParameterError
from ..schedule import GainSchedule
from ..scheduled_lqr import Reference

__all__ = ["PreviewReference", "previewed", "ModelTable", "model_table", "sqrt_psd"]


@dataclass(frozen=True)
class PreviewReference(Reference):
    """A :class:`~spherectl.control.schedule.Reference` (its fields: the reference now) that also carries
    the reference as a function of time, for the stages of an MPC's horizon.

    Attributes
    ----------
    preview : callable or None
        ``preview(t)`` -> :class:`~spherectl.control.schedule.Reference` at time *t* [s].
    time : float
        [s] the time the fields belong to.

    Controllers that know nothing of previews (the LQR) read it as a plain ``Reference``.
    """

    preview: Callable | None = field(default=None, compare=False)
    time: float = 0.0

    def at(self, t: float) -> Reference:
        """The reference at time *t* [s] (the fields themselves without a preview)."""
        if self.preview is None:
            return Reference(self.speed, self.heading, self.yaw_rate)
        return Reference.parse(self.preview(t))


def previewed(reference: Callable[[float], Reference]) -> Callable[[float], PreviewReference]:
    """Wrap a reference function of time so that the simulator passes a :class:`PreviewReference`
    (its value now, plus the function) to the controller at every sample.

    Examples
    --------
    >>> import spherectl as sc
    >>> ref = sc.previewed(lambda t: sc.Reference(1.0 if t < 2 else 3.0, 0.0))
    >>> r = ref(1.9)
    >>> r.speed, r.at(2.1).speed
    (1.0, 3.0)
    """
    if not callable(reference):
        raise ParameterError(f"reference = {reference!r} must be a function of time returning a Reference")

    def at(t: float) -> PreviewReference:
        r = Reference.parse(reference(t))
        return PreviewReference(r.speed, r.heading, r.yaw_rate, preview=reference, time=float(t))

    return at


@dataclass(frozen=True)
class ModelTable:
    """The scheduled prediction model on the speed grid (module docstring).

    Attributes
    ----------
    speeds : ndarray, shape (n,)
        [m/s] grid speeds.
    Ad, Bd : ndarray, shape (n, 10, 10) and (n, 10, 2)
        ZOH models at the sample time, over :data:`~spherectl.control.lqr.DESIGN_STATES`.
    P : ndarray, shape (n, 10, 10)
        Discrete Riccati solutions (zero heading row and column where the heading is not designed).
    heading_weight : ndarray, shape (n,)
        1 where the heading is in the design, 0 where not (interpolated: the fade).
    sample_time : float
        [s].
    """

    speeds: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    P: np.ndarray
    heading_weight: np.ndarray
    sample_time: float

    def at(self, speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """``(Ad, Bd, P, heading_weight)`` at *speed* [m/s], interpolated linearly (held outside the grid)."""
        v = min(max(float(speed), self.speeds[0]), self.speeds[-1])
        i = int(np.clip(np.searchsorted(self.speeds, v, side="right") - 1, 0, len(self.speeds) - 2))
        s = (v - self.speeds[i]) / (self.speeds[i + 1] - self.speeds[i])
        mix = lambda a: (1.0 - s) * a[i] + s * a[i + 1]  # noqa: E731
        return mix(self.Ad), mix(self.Bd), mix(self.P), float(mix(self.heading_weight))


def model_table(schedule: GainSchedule) -> ModelTable:
    """The :class:`ModelTable` of a gain schedule (its grid designs' ``Ad``, ``Bd``, ``P``)."""
    d = schedule.designs
    return ModelTable(np.array([x.speed for x in d]), np.array([x.Ad for x in d]), np.array([x.Bd for x in d]),
                      np.array([x.P_discrete for x in d]), np.array([1.0 if x.heading else 0.0 for x in d]),
                      float(schedule.config.sample_time))


def sqrt_psd(m: np.ndarray) -> np.ndarray:
    """``L`` with ``L' L = m`` for a symmetric positive semi-definite *m* (eigen-decomposition)."""
    w, v = np.linalg.eigh(0.5 * (m + m.T))
    return (v * np.sqrt(np.clip(w, 0.0, None))).T
