"""The gain-scheduled LQR in python-control's own form: ``create_statefbk_iosystem`` with a schedule.

:func:`schedule_statefbk` builds, from a :class:`~spherectl.control.schedule.ScheduleTable` (what
``design.json`` stores under ``table``), python-control's gain-scheduled state feedback
``control.create_statefbk_iosystem(sys, (gains, points), gainsched_indices=["forward_speed"])``
together with the speed-error integrator it feeds back::

    u = ud - K(v) (x - xd),        d/dt speed_error_integral = v - speed_ref

``x`` is the design state of :mod:`spherectl.control.lqr` with the heading in place of the heading
error (:data:`FEEDBACK_STATES`: ``lean, pendulum_pitch, tilt, lean_rate, axle_rate, normal_rate,
pendulum_pitch_rate, tilt_rate, heading, speed_error_integral``), ``xd`` and ``ud`` the operating
point at the reference (inputs ``xd_<state>``, ``ud_drive_torque``, ``ud_tilt_torque``, made by
:func:`schedule_reference` from ``speed_ref`` [m/s], ``heading_ref`` [rad] and ``yaw_rate_ref``
[rad/s]; ``xd_heading = heading_ref``, so ``x - xd`` holds ``heading - heading_ref``) and ``v`` the
measured forward speed, the scheduling variable. ``K(v)`` is the table's gain, its columns in the
table's order, interpolated linearly in ``v``. This is :class:`~spherectl.control.scheduled_lqr.ScheduledLqr`'s
law ``u = u0(v_ref) - K(v) x_dev`` term for term. The controller's other inputs are the measured
signals of ``to_nlsys(..., outputs="measured")`` (:data:`~spherectl.interop.nlsys.MEASURED_SIGNALS`,
by name) and ``speed_ref`` (for the integrator).

**Why the integrator is its own state** rather than python-control's ``integral_action``: with a
gain schedule, python-control 0.10.2 evaluates ``K_[:, 0:n] @ (x - xd)`` on the interpolated gain,
which scipy returns with shape ``(1, m, n + n_i)``, so the slice cuts the rows, not the integral
columns, and every call fails with a shape mismatch whenever ``integral_action`` is given (without
it the extra leading axis is harmless). Feeding the integral back as the tenth state, with
``xd_speed_error_integral = 0``, is the same law.

**What differs** from the sampled controller, by construction: python-control's controller is
continuous (gains applied continuously, the integral integrated exactly instead of ``z += Ts (v -
v_ref)``), unsaturated (no torque clip, no anti-windup), and does not wrap or clip the heading
error; compare it with a ScheduledLqr at a fine sample time, with continuous gains
(``discrete=False``), limits that do not bind and small heading errors
(``tests/test_interop_statefbk.py``: the difference vanishes at first order in the sample time).

The table is read by its attributes (``speeds``, ``K_discrete``, ``K_continuous``, ``trim``): this
module sits below :mod:`spherectl.control` and never imports it (``ScheduleTable`` in the
docstrings names the type; nothing imports it).

**Schedule.** ``points`` are the grid speeds [m/s]. python-control's 1-D interpolation
(``scipy.interpolate.interp1d``) raises outside the grid, where the table *holds* its end gains,
so the grid is padded with one point :data:`HOLD_DISTANCE` beyond each end carrying the end gain:
interpolating between equal gains holds them.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..exceptions import ParameterError
from .nlsys import MEASURED_SIGNALS

__all__ = ["HOLD_DISTANCE", "FEEDBACK_STATES", "REFERENCE_INPUTS", "schedule_gains", "schedule_statefbk",
           "schedule_reference", "closed_loop"]

HOLD_DISTANCE = 1.0e6
"""[m/s] how far beyond each end of the speed grid the held end gain is placed (module docstring)."""

REFERENCE_INPUTS: tuple[str, ...] = ("speed_ref", "heading_ref", "yaw_rate_ref")
"""Inputs of :func:`schedule_reference` and :func:`closed_loop`: [m/s], [rad], [rad/s]."""

_INPUTS = ("drive_torque", "tilt_torque")
_PLANT_STATES = ("lean", "pendulum_pitch", "tilt", "lean_rate", "axle_rate", "normal_rate",
                 "pendulum_pitch_rate", "tilt_rate")
_DESIGN_STATES = _PLANT_STATES + ("heading_error", "speed_error_integral")  # the table's gain columns

FEEDBACK_STATES: tuple[str, ...] = _PLANT_STATES + ("heading", "speed_error_integral")
"""The ``x`` of the exported state feedback, in the order of the gain's columns (module docstring)."""


def schedule_gains(table, *, discrete: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """``(gains (n+2, 2, 10), points (n+2,))``: the table's gains over :data:`FEEDBACK_STATES` on
    the grid padded at both ends with the held end gains (module docstring)."""
    k = np.asarray(table.K_discrete if discrete else table.K_continuous, dtype=float)
    speeds = np.asarray(table.speeds, dtype=float)
    if k.ndim != 3 or k.shape[1:] != (len(_INPUTS), len(_DESIGN_STATES)) or len(speeds) != k.shape[0]:
        raise ParameterError(f"the table's gains have shape {k.shape}; expected ({len(speeds)}, {len(_INPUTS)}, "
                             f"{len(_DESIGN_STATES)}) over the design states {_DESIGN_STATES}")
    gains = np.concatenate([k[:1], k, k[-1:]])
    points = np.concatenate([[speeds[0] - HOLD_DISTANCE], speeds, [speeds[-1] + HOLD_DISTANCE]])
    return gains, points


def schedule_statefbk(table, *, discrete: bool = True, name: str = "scheduled_lqr"):
    """python-control's gain-scheduled state feedback of *table*, with its speed-error integrator
    (module docstring).

    Parameters
    ----------
    table : ScheduleTable
        From :meth:`GainSchedule.table` or :func:`~spherectl.control.schedule.load_schedule`.
    discrete : bool
        The discrete gains (designed for the table's sample time; what ScheduledLqr uses by
        default) or the continuous ones.
    name : str
        The controller's name.

    Returns
    -------
    control.InterconnectedSystem
        Inputs ``xd_<s>`` for ``s`` in :data:`FEEDBACK_STATES`, ``ud_drive_torque``,
        ``ud_tilt_torque``, the :data:`~spherectl.interop.nlsys.MEASURED_SIGNALS` and ``speed_ref``;
        outputs ``drive_torque``, ``tilt_torque`` [N m]; state ``speed_error_integral`` [m].
    """
    import control  # heavy (python-control with scipy.signal): only where a system is made

    gains, points = schedule_gains(table, discrete=discrete)
    # create_statefbk_iosystem reads the names and sizes of the signals it feeds back from a system:
    # this one is their interface -- forward_speed (to schedule on), then the fed-back states -- and
    # its dynamics are never used (only the controller is kept)
    signals = control.nlsys(lambda t, x, u, p: np.zeros(len(FEEDBACK_STATES)), lambda t, x, u, p: np.zeros(11),
                            states=list(FEEDBACK_STATES), inputs=list(_INPUTS),
                            outputs=["forward_speed"] + list(FEEDBACK_STATES), name="feedback_signals")
    with warnings.catch_warnings():  # "cannot verify system output is system state": it is, after forward_speed
        warnings.simplefilter("ignore", UserWarning)
        law, _ = control.create_statefbk_iosystem(
            signals, (list(gains), list(points)), gainsched_indices=["forward_speed"], gainsched_method="linear",
            xd_labels=[f"xd_{s}" for s in FEEDBACK_STATES], ud_labels=[f"ud_{u}" for u in _INPUTS],
            name=f"{name}_law")
    integrator = control.nlsys(lambda t, x, u, p: np.array([u[0] - u[1]]), None, states=["speed_error_integral"],
                               inputs=["forward_speed", "speed_ref"], outputs=["speed_error_integral"],
                               name=f"{name}_integrator")
    inputs = ([f"xd_{s}" for s in FEEDBACK_STATES] + [f"ud_{u}" for u in _INPUTS] + list(MEASURED_SIGNALS)
              + ["speed_ref"])
    return control.interconnect([law, integrator], inplist=inputs, inputs=inputs, outlist=list(_INPUTS),
                                outputs=list(_INPUTS), name=name)


def schedule_reference(table, *, name: str = "schedule_reference"):
    """The operating point of *table* as a static python-control system: inputs
    :data:`REFERENCE_INPUTS`, outputs ``xd_<s>`` (:data:`FEEDBACK_STATES`), ``ud_drive_torque`` and
    ``ud_tilt_torque``: ``table.trim(speed_ref, yaw_rate_ref)`` (straight rolling, or the steady
    turn to first order) with ``xd_heading = heading_ref`` and ``xd_speed_error_integral = 0``."""
    import control  # heavy (python-control with scipy.signal): only where a system is made

    index = {n: i for i, n in enumerate(_DESIGN_STATES)}

    def output(t, x, u, p):
        speed, heading, yaw_rate = (float(v) for v in u)
        x0, u0 = table.trim(speed, yaw_rate)
        return np.concatenate([[x0[index[s]] for s in _PLANT_STATES], [heading, 0.0], u0])

    return control.nlsys(None, output, inputs=list(REFERENCE_INPUTS),
                         outputs=[f"xd_{s}" for s in FEEDBACK_STATES] + [f"ud_{u}" for u in _INPUTS], name=name)


def closed_loop(plant, table, *, discrete: bool = True, name: str = "closed_loop"):
    """*plant* (``to_nlsys(simulation-chart model with torque drive and tilt, params,
    outputs="measured")``), the reference generator and the scheduled controller of *table*,
    interconnected by signal names.

    Returns
    -------
    control.InterconnectedSystem
        Inputs :data:`REFERENCE_INPUTS`; outputs ``drive_torque``, ``tilt_torque`` [N m] and the
        :data:`~spherectl.interop.nlsys.MEASURED_SIGNALS`; states the plant's (first, in its order)
        and the controller's ``speed_error_integral``.
    """
    import control  # heavy (python-control with scipy.signal): only where a system is made

    missing = [s for s in MEASURED_SIGNALS if s not in plant.output_labels]
    if missing or list(plant.input_labels) != list(_INPUTS):
        raise ParameterError(f"plant must take the inputs {list(_INPUTS)} and output {list(MEASURED_SIGNALS)} "
                             f"(to_nlsys(..., outputs='measured')); it takes {plant.input_labels}, lacks {missing}")
    ctrl = schedule_statefbk(table, discrete=discrete)
    ref = schedule_reference(table)
    outlist = [f"{ctrl.name}.{u}" for u in _INPUTS] + [f"{plant.name}.{s}" for s in MEASURED_SIGNALS]
    return control.interconnect([plant, ctrl, ref], inplist=list(REFERENCE_INPUTS), inputs=list(REFERENCE_INPUTS),
                                outlist=outlist, outputs=list(_INPUTS) + list(MEASURED_SIGNALS), name=name)
