"""The gain-scheduled LQR, the controller that runs a :class:`~spherectl.control.schedule.ScheduleTable`.

**Controller** (:class:`ScheduledLqr`, the :class:`~spherectl.simulation.controller.Controller`
interface). Every ``sample_time`` it

1. maps the measured simulation-chart state to the analysis chart (:func:`measure`: heading,
   lean, spin from the ZXY Euler angles of the shell quaternion; the shell's angular velocity in
   the axle frame; ``pendulum_pitch = spin + drive_angle`` wrapped to (-pi, pi]);
2. schedules the gain on the *measured* forward speed ``v`` and takes the operating point at the
   *reference* speed ``v_ref``: ``u = u0(v_ref) - K(v) x_dev`` with ``x_dev = (lean,
   pendulum_pitch - pitch0(v_ref), tilt, lean_rate, axle_rate - v_ref / r, normal_rate,
   pendulum_pitch_rate, tilt_rate, heading_error, speed_error_integral)``. (Scheduling the
   operating point on the measured speed would make the speed error zero by construction.)
   ``heading_error`` is clipped to ``+-heading_error_limit`` (a large heading step then turns at
   a bounded rate instead of saturating the tilt motor for a long time). With a yaw-rate
   reference ``w`` the operating point is the steady turn to first order, ``x0 + w dx``,
   ``u0 + w du`` (:func:`~spherectl.control.lqr.turn_trim_slopes`): lean, tilt, normal rate and tilt
   torque of the turn as feedforward;
3. saturates each torque to its motor limit;
4. updates its integrator ``z += Ts (v - v_ref)`` -- with ``anti_windup = "clamp"`` only when
   the step does not push a saturated torque further into saturation (conditional
   integration); ``"none"`` always integrates.

**Reference**: a :class:`Reference` ``(speed [m/s], heading [rad] or None)``, a mapping with
those keys, a number (the speed; heading held), or a callable of time returning one of these
(the simulator evaluates it). A heading of ``None`` holds the heading measured at the first
call after :meth:`ScheduledLqr.reset`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ..exceptions import ParameterError
from ..interop.statefbk import schedule_statefbk
from ..model.params import RobotParams
from ..model.rotations import np_euler_zxy, np_quat_to_matrix, np_rot_x, np_rot_z
from ..model.sphere import SphereModel
from ..simulation.controller import Controller
from .lqr import DESIGN_STATES, STATE_INDEX
from .schedule import ScheduleTable

__all__ = ["Reference", "ScheduledLqr", "measure", "state_indices", "measure_state", "wrap_angle"]

_I_HEADING = STATE_INDEX["heading_error"]
_I_INTEGRAL = STATE_INDEX["speed_error_integral"]


@dataclass(frozen=True)
class Reference:
    """What the robot should do: forward *speed* [m/s], *heading* [rad] (``None``: hold) and an
    optional *yaw_rate* feedforward [rad/s] (the rate of a moving heading reference; the
    controller then regulates ``normal_rate`` about it instead of about zero)."""

    speed: float = 0.0
    heading: float | None = None
    yaw_rate: float = 0.0

    @classmethod
    def parse(cls, value) -> "Reference":
        """A :class:`Reference` from a Reference, a mapping, a number (the speed) or ``None``."""
        if isinstance(value, Reference):
            return value
        if value is None:
            return cls()
        if isinstance(value, Mapping):
            unknown = [k for k in value if k not in ("speed", "heading", "yaw_rate")]
            if unknown:
                raise ParameterError(f"reference key {unknown[0]!r} is not one of speed, heading, yaw_rate")
            return cls(float(value.get("speed", 0.0)), None if value.get("heading") is None else float(value["heading"]),
                       float(value.get("yaw_rate", 0.0)))
        try:
            return cls(float(value))
        except (TypeError, ValueError):
            raise ParameterError(f"reference = {value!r} must be a Reference, a mapping with speed [m/s] and heading "
                                 "[rad], or a number (the speed)") from None


def measure(x: np.ndarray, model: SphereModel, params: RobotParams) -> dict[str, float]:
    """Analysis-chart quantities of a simulation-chart state *x* (module docstring, step 1):
    ``heading, lean, spin, pendulum_pitch, tilt, lean_rate, axle_rate, normal_rate,
    pendulum_pitch_rate, tilt_rate`` [rad, rad/s] and ``forward_speed`` [m/s]."""
    return measure_state(np.asarray(x, dtype=float), state_indices(model), params.shell_radius)


class ScheduledLqr(Controller):
    """The gain-scheduled LQR (module docstring).

    Parameters
    ----------
    table : ScheduleTable
        From :meth:`GainSchedule.table` or :func:`load_schedule`.
    model : SphereModel
        The simulation-chart model it controls (torque drive and torque tilt).
    discrete : bool
        Use the discrete gains (designed for this sample time); False uses the continuous
        gains, for comparison.

    Examples
    --------
    >>> import spherectl as sc
    >>> schedule = sc.design_schedule(sc.preset(), sc.load_lqr_config("controllers/lqr_cruise.toml"))
    >>> model = sc.build_model(sc.ModelSpec(chart="simulation"))
    >>> ctrl = sc.ScheduledLqr(schedule.table(), model)
    >>> x0 = sc.InitialCondition(speed=3.0, lean_deg=5.0).state(model, sc.preset())
    >>> traj = sc.Simulator(model, sc.preset()).run(x0, 4.0, ctrl, reference=sc.Reference(3.0, 0.0))
    >>> bool(abs(traj.signal("lean")[-1]) < 0.01)
    True
    """

    def __init__(self, table: ScheduleTable, model: SphereModel, *, discrete: bool = True):
        if model.spec.chart != "simulation" or model.spec.drive != "torque" or model.spec.tilt != "torque":
            raise ParameterError(f"ScheduledLqr needs the simulation chart with torque drive and tilt; got chart="
                                 f"{model.spec.chart!r}, drive={model.spec.drive!r}, tilt={model.spec.tilt!r}")
        self.table = table
        self.sample_time = float(table.sample_time)
        self.discrete = bool(discrete)
        self._idx = state_indices(model)
        self._limits = np.array(table.limits, dtype=float)
        self.reset()

    def reset(self) -> None:
        """Zero the speed-error integrator and forget the held heading."""
        self.integral = 0.0
        self._held_heading: float | None = None
        self.saturated_samples = 0

    def to_statefbk(self):
        """This controller's law as python-control's gain-scheduled state feedback
        (``create_statefbk_iosystem`` with ``gainsched_indices``), from the same table and gains:
        :func:`spherectl.interop.statefbk.schedule_statefbk`, which says what differs (continuous,
        unsaturated)."""
        return schedule_statefbk(self.table, discrete=self.discrete)

    def __call__(self, t: float, x: np.ndarray, reference) -> np.ndarray:
        """Torques ``(drive_torque, tilt_torque)`` [N m] for state *x* and *reference*."""
        ref = Reference.parse(reference)
        tab = self.table
        if not (tab.speeds[0] - 1e-9 <= ref.speed <= tab.speeds[-1] + 1e-9):
            raise ParameterError(f"reference speed {ref.speed!r} m/s is outside the schedule's grid "
                                 f"[{tab.speeds[0]:g}, {tab.speeds[-1]:g}] m/s")
        m = measure_state(np.asarray(x, dtype=float), self._idx, tab.shell_radius)
        if ref.heading is None:
            if self._held_heading is None:
                self._held_heading = m["heading"]
            heading_ref = self._held_heading
        else:
            heading_ref = ref.heading
        x0, u0 = tab.trim(ref.speed, ref.yaw_rate)
        dev = np.array([m[s] if s in m else 0.0 for s in DESIGN_STATES]) - x0
        dev[STATE_INDEX["pendulum_pitch"]] = wrap_angle(dev[STATE_INDEX["pendulum_pitch"]])
        dev[_I_HEADING] = np.clip(wrap_angle(m["heading"] - heading_ref), -tab.heading_error_limit, tab.heading_error_limit)
        dev[_I_INTEGRAL] = self.integral
        k = tab.gain(m["forward_speed"], discrete=self.discrete)
        u_raw = u0 - k @ dev
        u = np.clip(u_raw, -self._limits, self._limits)
        saturated = u != u_raw
        self.saturated_samples += int(np.any(saturated))
        step = self.sample_time * (m["forward_speed"] - ref.speed)
        if tab.anti_windup == "clamp" and np.any(saturated):
            push = -k[:, _I_INTEGRAL] * step  # change of each raw torque this step would cause
            if np.any(saturated & (np.sign(push) == np.sign(u_raw)) & (push != 0.0)):
                step = 0.0
        self.integral += step
        return u


# ---------------------------------------------------------------------- measurement
def state_indices(model: SphereModel) -> dict[str, int]:
    """The indices in the simulation-chart state of *model* that :func:`measure_state` reads."""
    names = ("quat_w", "drive_angle", "tilt", "omega_x", "drive_rate", "tilt_rate")
    return {n: model.index(n) for n in names}


def measure_state(x: np.ndarray, idx: dict[str, int], radius: float) -> dict[str, float]:
    """:func:`measure` with the indices of :func:`state_indices` and the shell radius [m] given."""
    q = idx["quat_w"]
    rot = np_quat_to_matrix(x[q:q + 4])
    heading, lean, spin = np_euler_zxy(rot)
    frame = np_rot_z(heading) @ np_rot_x(lean)
    o = idx["omega_x"]
    w = frame.T @ (rot @ x[o:o + 3])
    spin_rate = w[1] - w[2] * math.tan(lean)
    return {"heading": heading, "lean": lean, "spin": spin,
            "pendulum_pitch": wrap_angle(spin + x[idx["drive_angle"]]), "tilt": float(x[idx["tilt"]]),
            "lean_rate": float(w[0]), "axle_rate": float(w[1]), "normal_rate": float(w[2]),
            "pendulum_pitch_rate": float(spin_rate + x[idx["drive_rate"]]), "tilt_rate": float(x[idx["tilt_rate"]]),
            "forward_speed": float(radius * (w[1] * math.cos(lean) - w[2] * math.sin(lean)))}


def wrap_angle(angle: float) -> float:
    """*angle* [rad] wrapped to [-pi, pi)."""
    return float((angle + math.pi) % (2.0 * math.pi) - math.pi)
