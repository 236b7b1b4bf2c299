"""A spherectl model as a python-control ``NonlinearIOSystem``: named states, inputs and outputs.

:func:`to_nlsys` wraps a built model (any chart, any joint modes, with or without the CMG pair or
an incline) and a parameter set into ``control.nlsys``, so that python-control's own tools --
``input_output_response``, ``linearize``, ``interconnect``, ``create_estimator_iosystem``,
``create_statefbk_iosystem`` -- work on the nonlinear plant directly::

    sys = to_nlsys(model, params, constants)     # states, inputs: the model's, by name
    resp = control.input_output_response(sys, t, u, x0)

**Signals.** States and inputs carry the model's names (``model.describe()`` lists them with
their units: positions [m], angles [rad], rates [rad/s], quaternion components [1]; torques
[N m] or servo references [rad]). Outputs are the state (default), or names chosen from the
model's state names and :data:`SIGNALS` -- the analysis-chart quantities of the design states of
:mod:`spherectl.control.lqr`, available from every chart::

    heading, lean, spin, pendulum_pitch, tilt, drive_angle       [rad]    (wrapped to (-pi, pi])
    lean_rate, axle_rate, normal_rate, pendulum_pitch_rate,
    tilt_rate, drive_rate, yaw_rate                              [rad/s]
    forward_speed                                                [m/s]

A name that is a state of the model is that state (the analysis chart's ``heading`` state is the
unwrapped heading). ``outputs="measured"`` gives :data:`MEASURED_SIGNALS`, what the exported gain
schedule reads (:mod:`spherectl.interop.statefbk`).

**Parameters.** The system's python-control ``params`` are the robot parameters by
:data:`~spherectl.model.params.PARAM_NAMES` (SI units, :data:`~spherectl.model.params.PARAM_UNITS`)
and the model's joint constants by ``model.constant_names``; ``input_output_response(...,
params={"pendulum_mass": 12.0})`` overrides entries for one run, as python-control does for any
system. (No validation on that path: a physically impossible override gives impossible motion.)
"""

from __future__ import annotations

import functools
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

from ..exceptions import ParameterError, did_you_mean
from ..model.params import PARAM_NAMES, RobotParams
from ..model.rotations import rot_x, rot_z
from ..model.sphere import SphereModel

__all__ = ["SIGNALS", "MEASURED_SIGNALS", "to_nlsys", "signal_function"]

SIGNALS: dict[str, tuple[str, str]] = {
    "heading": ("rad", "heading psi of the axle frame about world Z (ZXY Euler angles of the shell), wrapped"),
    "lean": ("rad", "lean phi: elevation of the axle above horizontal, positive with its +y end up"),
    "spin": ("rad", "spin theta of the shell about its axle (ZXY Euler angle), wrapped"),
    "pendulum_pitch": ("rad", "absolute pitch of the pendulum about the axle, spin + drive angle, wrapped"),
    "tilt": ("rad", "tilt joint angle beta (the lock angle for a locked tilt)"),
    "drive_angle": ("rad", "drive joint angle alpha (the lock angle for a locked drive)"),
    "lean_rate": ("rad/s", "shell angular velocity about the x axis of the axle frame A = Rz(heading) Rx(lean)"),
    "axle_rate": ("rad/s", "shell angular velocity about the axle (y axis of A)"),
    "normal_rate": ("rad/s", "shell angular velocity about the z axis of A (= yaw rate * cos(lean))"),
    "pendulum_pitch_rate": ("rad/s", "rate of pendulum_pitch: axle_rate - normal_rate tan(lean) + drive rate"),
    "tilt_rate": ("rad/s", "tilt joint rate"),
    "drive_rate": ("rad/s", "drive joint rate"),
    "yaw_rate": ("rad/s", "rate of the heading, normal_rate / cos(lean)"),
    "forward_speed": ("m/s", "speed of the shell centre along the direction of travel, "
                             "shell_radius (axle_rate cos(lean) - normal_rate sin(lean))"),
}
"""Output name -> (unit, definition) of the quantities :func:`to_nlsys` offers besides the states."""

MEASURED_SIGNALS: tuple[str, ...] = ("lean", "pendulum_pitch", "tilt", "lean_rate", "axle_rate", "normal_rate",
                                     "pendulum_pitch_rate", "tilt_rate", "heading", "forward_speed")
"""What the scheduled LQR measures (:func:`spherectl.control.scheduled_lqr.measure`), in the order of
the inputs of its python-control form (:func:`spherectl.interop.statefbk.schedule_statefbk`)."""


def to_nlsys(model: SphereModel, params: RobotParams, constants=None, *, outputs: str | Sequence[str] | None = None,
             name: str | None = None):
    """The nonlinear model as a python-control ``NonlinearIOSystem`` (module docstring).

    Parameters
    ----------
    model : SphereModel
        Any chart and joint modes (:func:`spherectl.model.sphere.build_model`).
    params : RobotParams
        The default parameter values (python-control ``params``, overridable per run by name).
    constants : mapping or array_like, optional
        The joint constants (``model.constant_names``: lock angles [rad], servo gains
        [N m/rad], [N m s/rad], CMG inertias [kg m^2], incline [rad]), by name or as a vector;
        required when the model has any.
    outputs : None, "measured" or sequence of str
        ``None``: the state; ``"measured"``: :data:`MEASURED_SIGNALS`; or names from the model's
        states and :data:`SIGNALS`.
    name : str, optional
        The system's name (default ``sphere_<chart>_<drive>_<tilt>``).

    Returns
    -------
    control.NonlinearIOSystem
        States ``model.state_names``, inputs ``model.input_names``, the chosen outputs.

    Raises
    ------
    ParameterError
        For missing or unknown constants or output names (the message lists the allowed ones).

    Examples
    --------
    >>> import numpy as np, control, spherectl as sc
    >>> from spherectl.interop import to_nlsys
    >>> model = sc.build_model(sc.ModelSpec(chart="simulation", tilt="locked"))
    >>> sys = to_nlsys(model, sc.preset(), {"tilt_lock_angle": 0.0}, outputs=["forward_speed", "lean"])
    >>> x0 = sc.InitialCondition(speed=1.0).state(model, sc.preset())
    >>> resp = control.input_output_response(sys, [0.0, 0.5], [[-5.0, -5.0]], x0)
    >>> resp.output_labels
    ['forward_speed', 'lean']
    """
    import control  # heavy (python-control with scipy.signal): only where a system is made

    if not isinstance(model, SphereModel):
        raise ParameterError(f"model = {model!r} must be a SphereModel (spherectl.build_model)")
    if not isinstance(params, RobotParams):
        raise ParameterError(f"params = {params!r} must be a RobotParams (spherectl.preset, load_params)")
    const = _constants(model, constants)
    defaults = dict(zip(PARAM_NAMES, params.to_vector().tolist()))
    defaults.update(zip(model.constant_names, const.tolist()))
    constant_names = tuple(model.constant_names)
    dynamics = model.dynamics

    def vectors(p: Mapping):
        return (np.array([p[k] for k in PARAM_NAMES], dtype=float),
                np.array([p[k] for k in constant_names], dtype=float))

    def update(t, x, u, p):
        pv, cv = vectors(p)
        return np.asarray(dynamics(x, u, pv, cv)).ravel()

    if outputs is None:
        out_names, output = list(model.state_names), None
    else:
        out_names = list(MEASURED_SIGNALS) if isinstance(outputs, str) and outputs == "measured" else \
            _output_names(model, outputs)
        fn = signal_function(model, tuple(out_names))

        def output(t, x, u, p):
            pv, cv = vectors(p)
            return np.asarray(fn(x, u, pv, cv)).ravel()

    spec = model.spec
    return control.nlsys(update, output, states=list(model.state_names), inputs=list(model.input_names),
                         outputs=out_names, params=defaults,
                         name=name or f"sphere_{spec.chart}_{spec.drive}_{spec.tilt}")


@functools.lru_cache(maxsize=None)
def signal_function(model: SphereModel, names: tuple[str, ...]) -> ca.Function:
    """The CasADi Function ``(x, u, p, c) -> y`` of the output *names* (states of *model* or
    :data:`SIGNALS`), one SX graph built on the model's ``geometry`` and ``kinematics``."""
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", len(model.inputs))
    p = ca.SX.sym("p", len(PARAM_NAMES))
    c = ca.SX.sym("c", len(model.constants))
    geo = model.geometry(x=x, p=p, c=c)
    kin = model.kinematics(x=x, p=p, c=c)
    rot = geo["shell_rotation"]
    heading = ca.atan2(-rot[0, 1], rot[1, 1])
    lean = ca.asin(ca.fmin(ca.fmax(rot[2, 1], -1.0), 1.0))
    spin = ca.atan2(-rot[2, 0], rot[2, 2])
    w = (rot_z(heading) @ rot_x(lean)).T @ kin["shell_omega"]
    drive_angle, drive_rate = kin["drive_angle"], kin["drive_rate"]
    pitch = spin + drive_angle
    values = {
        "heading": heading, "lean": lean, "spin": spin, "pendulum_pitch": ca.atan2(ca.sin(pitch), ca.cos(pitch)),
        "tilt": kin["tilt"], "drive_angle": ca.atan2(ca.sin(drive_angle), ca.cos(drive_angle)),
        "lean_rate": w[0], "axle_rate": w[1], "normal_rate": w[2],
        "pendulum_pitch_rate": w[1] - w[2] * ca.tan(lean) + drive_rate, "tilt_rate": kin["tilt_rate"],
        "drive_rate": drive_rate, "yaw_rate": w[2] / ca.cos(lean),
        "forward_speed": p[PARAM_NAMES.index("shell_radius")] * (w[1] * ca.cos(lean) - w[2] * ca.sin(lean)),
    }
    states = model.state_names
    y = [x[states.index(n)] if n in states else values[n] for n in names]
    return ca.Function("signals", [x, u, p, c], [ca.vertcat(*y)], ["x", "u", "p", "c"], ["y"])


# ---------------------------------------------------------------------- helpers
def _output_names(model: SphereModel, outputs) -> list[str]:
    if isinstance(outputs, str):
        raise ParameterError(f"outputs = {outputs!r} must be None, 'measured' or a list of names")
    names = list(outputs)
    allowed = list(dict.fromkeys(model.state_names + list(SIGNALS)))
    for n in names:
        if n not in allowed:
            raise ParameterError(f"output {n!r} is not a state of this model or a signal{did_you_mean(str(n), allowed)}; "
                                 f"allowed: {', '.join(allowed)}")
    if len(set(names)) != len(names):
        raise ParameterError(f"outputs = {names!r} names a signal twice")
    return names


def _constants(model: SphereModel, constants) -> np.ndarray:
    names = model.constant_names
    if constants is None:
        if names:
            raise ParameterError(f"constants: this model needs {names} (lock angles [rad], servo gains, ...); "
                                 "pass them by name")
        return np.zeros(0)
    if isinstance(constants, Mapping):
        for key in constants:
            if key not in names:
                raise ParameterError(f"constant {key!r} is not one of this model's{did_you_mean(str(key), names)}; "
                                     f"it takes {names}")
        missing = [n for n in names if n not in constants]
        if missing:
            raise ParameterError(f"constants {missing} are missing; this model takes {names}")
        return np.array([float(constants[n]) for n in names])
    vec = np.atleast_1d(np.asarray(constants, dtype=float)).ravel()
    if vec.size != len(names):
        raise ParameterError(f"constants has {vec.size} entries; this model takes {len(names)}: {names}")
    return vec
