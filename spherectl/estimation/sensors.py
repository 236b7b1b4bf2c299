"""Sensor models as CasADi Functions of the state: IMU (gyro, accelerometer), encoders, motor current.

For any chart of :func:`~spherectl.model.sphere.build_model` (the simulation chart for the plant,
the analysis chart for the estimator), :func:`sensor_function` returns the Function ``sensors``
``(x, u, p, c) -> (y, gyro, accel, encoders, current)`` and :func:`sensor_jacobian` its exact
Jacobians ``(C, D) = (dy/dx, dy/du)`` (algorithmic differentiation). The measurement vector ``y``
is :func:`measurement_names` in order:

``gyro_x, gyro_y, gyro_z`` [rad/s]
    The angular velocity of the IMU's body (``shell`` or ``pendulum``) in that body's axes,
    ``R_B^T omega_B``. (The sensor axes are the body axes.)
``accel_x, accel_y, accel_z`` [m/s^2]
    The **specific force** at the IMU's point, in the body axes: ``R_B^T (a_P - g)`` with ``g =
    (0, 0, -gravity)`` and ``a_P`` the acceleration of the point ``r_P = centre + R_B p`` (``p`` =
    ``imu_position``; the pendulum's frame has its origin at the joint, the shell centre). ``a_P``
    is the exact second time derivative along the model's motion: ``v_P = (dr_P/dx) xdot`` and
    ``a_P = (dv_P/dx) xdot`` with ``xdot`` the model's own ``dynamics`` (so it depends on the
    torques ``u``). At rest it reads ``+gravity`` along the body's up axis.
``drive_encoder, tilt_encoder`` [rad]
    The joint angles alpha (multi-turn: it grows while the shell rolls) and beta.
``drive_current, tilt_current`` [A] (with ``current = true``)
    ``torque / torque_constant``: the motor torques the drive applies. For a torque-commanded
    motor this is the commanded torque, known to the estimator: it carries information only when
    the actuator is in error, which this model does not simulate.

Noise, bias, quantisation, sample rate and latency are applied by
:class:`~spherectl.estimation.noise.SensorStream`; these Functions are the noise-free part.
"""

from __future__ import annotations

import functools

import casadi as ca

from ..model.params import PARAM_NAMES
from ..model.sphere import SphereModel
from .config import SensorConfig

__all__ = ["measurement_names", "sensor_function", "sensor_jacobian", "sensor_expressions", "measurement_vector"]

_G = PARAM_NAMES.index("gravity")


def measurement_names(config: SensorConfig) -> list[str]:
    """Names of the entries of ``y`` for *config* (module docstring)."""
    names = ["gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z", "drive_encoder", "tilt_encoder"]
    if config.current:
        names += ["drive_current", "tilt_current"]
    return names


def sensor_expressions(model: SphereModel, config: SensorConfig, x, u, p, c, *, xdot=None) -> dict:
    """The noise-free measurements as CasADi expressions of the symbols ``x, u, p, c`` of *model*.

    *xdot*: the state's rate as an expression of those symbols, the model's ``dynamics`` by default (the
    estimator passes the same dynamics evaluated without its cyclic coordinates,
    :mod:`spherectl.estimation.model`)."""
    geo = model.geometry(x=x, p=p, c=c)
    kin = model.kinematics(x=x, p=p, c=c)
    if xdot is None:
        xdot = model.dynamics(x=x, u=u, p=p, c=c)["xdot"]
    if config.imu_body == "shell":
        rot, omega = geo["shell_rotation"], kin["shell_omega"]
    else:
        rot, omega = geo["pendulum_rotation"], kin["pendulum_omega"]
    point = geo["centre"] + rot @ ca.DM(config.imu_position)
    velocity = ca.jtimes(point, x, xdot)
    acceleration = ca.jtimes(velocity, x, xdot)
    gravity = ca.vertcat(0, 0, -p[_G])
    gyro = rot.T @ omega
    accel = rot.T @ (acceleration - gravity)
    encoders = ca.vertcat(kin["drive_angle"], kin["tilt"])
    current = ca.SX(0, 1)
    if config.current:
        if u.numel() != 2:
            raise ValueError(f"motor currents need a model with drive and tilt torque inputs; this one has inputs "
                             f"{model.input_names}")
        current = u / config.torque_constant
    return {"gyro": gyro, "accel": accel, "encoders": encoders, "current": current}


@functools.lru_cache(maxsize=32)
def sensor_function(model: SphereModel, config: SensorConfig) -> ca.Function:
    """The Function ``sensors(x, u, p, c) -> (y, gyro, accel, encoders, current)`` of *model*
    (module docstring); cached per model and config."""
    x, u, p, c = _symbols(model)
    e = sensor_expressions(model, config, x, u, p, c)
    y = ca.cse(measurement_vector(e))
    return ca.Function("sensors", [x, u, p, c], [y, e["gyro"], e["accel"], e["encoders"], e["current"]],
                       ["x", "u", "p", "c"], ["y", "gyro", "accel", "encoders", "current"])


@functools.lru_cache(maxsize=32)
def sensor_jacobian(model: SphereModel, config: SensorConfig) -> ca.Function:
    """The Function ``sensors_jacobian(x, u, p, c) -> (C, D)``: exact ``dy/dx`` and ``dy/du``."""
    x, u, p, c = _symbols(model)
    y = sensor_function(model, config)(x, u, p, c)[0]
    return ca.Function("sensors_jacobian", [x, u, p, c],
                       [ca.cse(ca.densify(ca.jacobian(y, x))), ca.cse(ca.densify(ca.jacobian(y, u)))],
                       ["x", "u", "p", "c"], ["C", "D"])


def measurement_vector(expressions: dict):
    """``y`` (:func:`measurement_names` order) of the dict of :func:`sensor_expressions`."""
    e = expressions
    return ca.vertcat(e["gyro"], e["accel"], e["encoders"], e["current"])


def _symbols(model: SphereModel):
    return (ca.SX.sym("x", model.nx), ca.SX.sym("u", len(model.inputs)), ca.SX.sym("p", len(PARAM_NAMES)),
            ca.SX.sym("c", len(model.constants)))
