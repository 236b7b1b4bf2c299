"""The one controller interface of spherectl, and a simple speed-hold controller.

Every controller, whatever its design (PD, LQR, MPC), is called the same way by the simulator
(:class:`spherectl.simulation.simulator.Simulator`): at its own fixed rate ``1 / sample_time``, with the
time, the plant state in the simulation chart and the reference, returning the joint inputs
that are then held constant until the next sample (zero-order hold)::

    controller.reset()                       # once, before a run
    u = controller(t, x, reference)          # every sample_time seconds

``u`` has one entry per model input (``model.input_names``: ``drive_torque`` and, with a
torque-driven tilt, ``tilt_torque``, in N m; servo joints take their reference angle in rad).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from ..exceptions import ParameterError
from ..model.params import RobotParams
from ..model.sphere import SphereModel

__all__ = ["Controller", "SpeedHoldPD"]


class Controller(ABC):
    """Base class of every controller (see the module docstring).

    Subclasses set :attr:`sample_time` [s] and implement :meth:`__call__`; :meth:`reset`
    clears internal state (integrators, estimators) before a run and does nothing by default.
    """

    sample_time: float

    def reset(self) -> None:
        """Forget everything from a previous run."""

    def plant_disturbance(self, t: float, x: np.ndarray) -> np.ndarray | None:
        """The plant state to go on from at the sample time *t* [s] instead of *x*, or ``None`` (the
        default): no disturbance. The simulator asks just before every call of the controller, so a
        harness around a controller can jump the plant's state between samples, as a push does -- the
        output-feedback loop's simulated process noise (:mod:`spherectl.estimation.loop`)."""
        return None

    @abstractmethod
    def __call__(self, t: float, x: np.ndarray, reference) -> np.ndarray:
        """Inputs to hold from time *t* [s] on, for the simulation-chart state *x*.

        *reference* is whatever the run was given (a number, an array, ``None``); each
        controller documents what it expects.
        """


class SpeedHoldPD(Controller):
    """Hold a forward speed with the drive motor; keep the tilt centred with the tilt motor.

    ``drive_torque = -speed_gain (v_ref / r - omega_y) - drive_damping_gain * drive_rate`` and,
    if the tilt is torque-driven, ``tilt_torque = -tilt_kp * tilt - tilt_kd * tilt_rate``; each
    clipped to ``+-torque_limit``. ``omega_y`` is the shell's angular velocity about its axle, so
    ``r omega_y`` is the forward speed when the axle is level. A negative drive torque swings the
    pendulum forward and rolls the robot forward (+x for an unturned shell). The reference is
    the target forward speed ``v_ref`` [m/s]. A deliberately simple test controller: it has no
    model of the nutation and does not remove it.

    Parameters
    ----------
    model : SphereModel
        Simulation-chart model with a torque-driven drive joint.
    params : RobotParams
    sample_time : float
        [s], > 0.
    speed_gain : float
        [N m s/rad] on the axle-rate error.
    drive_damping_gain : float
        [N m s/rad] on the drive joint rate (damps the pendulum's swing in the shell).
    tilt_kp, tilt_kd : float
        [N m/rad], [N m s/rad]; used only with a torque-driven tilt.
    torque_limit : float
        [N m], > 0 (``math.inf`` for none).
    """

    def __init__(self, model: SphereModel, params: RobotParams, *, sample_time: float = 0.005,
                 speed_gain: float = 20.0, drive_damping_gain: float = 2.0, tilt_kp: float = 20.0,
                 tilt_kd: float = 2.0, torque_limit: float = math.inf):
        if model.spec.chart != "simulation" or model.spec.drive != "torque":
            raise ParameterError(
                f"SpeedHoldPD needs the simulation chart with a torque-driven drive joint; got "
                f"chart={model.spec.chart!r}, drive={model.spec.drive!r}"
            )
        if not (sample_time > 0 and math.isfinite(sample_time)):
            raise ParameterError(f"sample_time = {sample_time!r} s must be a finite number > 0")
        if not torque_limit > 0:
            raise ParameterError(f"torque_limit = {torque_limit!r} N m must be > 0 (math.inf for none)")
        self.sample_time = float(sample_time)
        self.radius = params.shell_radius
        self.gains = (speed_gain, drive_damping_gain, tilt_kp, tilt_kd)
        self.torque_limit = float(torque_limit)
        self._omega_y = model.index("omega_y")
        self._drive_rate = model.index("drive_rate")
        self._tilt = model.index("tilt") if model.spec.tilt == "torque" else None
        self._tilt_rate = model.index("tilt_rate") if model.spec.tilt == "torque" else None
        self._nu = len(model.inputs)

    def __call__(self, t: float, x: np.ndarray, reference) -> np.ndarray:
        speed_ref = 0.0 if reference is None else float(reference)
        kv, kd, kp_t, kd_t = self.gains
        u = np.zeros(self._nu)
        u[0] = -kv * (speed_ref / self.radius - x[self._omega_y]) - kd * x[self._drive_rate]
        if self._tilt is not None:
            u[1] = -kp_t * x[self._tilt] - kd_t * x[self._tilt_rate]
        return np.clip(u, -self.torque_limit, self.torque_limit)
