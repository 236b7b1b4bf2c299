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

import bisect
import math
from dataclasses import dataclass
from operator import mul
from typing import Mapping

import numpy as np

from ..exceptions import ParameterError
from ..interop.statefbk import schedule_statefbk
from ..model.params import RobotParams
from ..model.sphere import SphereModel
from ..simulation.controller import Controller
from .lqr import DESIGN_STATES, STATE_INDEX
from .lqr_step import CompiledLqrLaw
from .schedule import ScheduleTable

__all__ = ["Reference", "ScheduledLqr", "measure", "state_indices", "measure_state", "wrap_angle"]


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
    compiled : bool
        True (default): the law evaluated as one CasADi expression on bound numpy buffers
        (:mod:`spherectl.control.lqr_step`); False: the same law in Python floats (the route before,
        kept to test against).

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

    def __init__(self, table: ScheduleTable, model: SphereModel, *, discrete: bool = True, compiled: bool = True):
        if model.spec.chart != "simulation" or model.spec.drive != "torque" or model.spec.tilt != "torque":
            raise ParameterError(f"ScheduledLqr needs the simulation chart with torque drive and tilt; got chart="
                                 f"{model.spec.chart!r}, drive={model.spec.drive!r}, tilt={model.spec.tilt!r}")
        self.table = table
        self.sample_time = float(table.sample_time)
        self.discrete = bool(discrete)
        self._idx = state_indices(model)
        self._fast = _FastTable(table, self.discrete, self._idx)
        self._law = CompiledLqrLaw(self._fast, model.nx) if compiled else None
        self.reset()

    def reset(self) -> None:
        """Zero the speed-error integrator and forget the held heading."""
        self.integral = 0.0
        self._held_heading: float | None = None
        self.saturated_samples = 0
        self._trim_key = None  # the (speed, yaw rate) whose trim self._trim holds

    def to_statefbk(self):
        """This controller's law as python-control's gain-scheduled state feedback
        (``create_statefbk_iosystem`` with ``gainsched_indices``), from the same table and gains:
        :func:`spherectl.interop.statefbk.schedule_statefbk`, which says what differs (continuous,
        unsaturated)."""
        return schedule_statefbk(self.table, discrete=self.discrete)

    def __call__(self, t: float, x: np.ndarray, reference) -> np.ndarray:
        """Torques ``(drive_torque, tilt_torque)`` [N m] for state *x* and *reference*.

        The law of the module docstring as one CasADi expression on bound buffers
        (:mod:`spherectl.control.lqr_step`), or with ``compiled=False`` in scalar arithmetic on the
        table's numbers, held as Python floats (:class:`_FastTable`): a step is about fifty
        multiplications, which numpy's per-call overhead on 3x3 and 2x10 arrays made ~10x slower. :func:`measure_state`,
        :meth:`ScheduleTable.gain` and :meth:`ScheduleTable.trim` state the same law on arrays
        (``tests/test_scheduled_lqr_fast.py`` holds the two to 1e-12 N m)."""
        ref = reference if type(reference) is Reference else Reference.parse(reference)
        f = self._fast
        v_ref = ref.speed
        if not (f.v_lo - 1e-9 <= v_ref <= f.v_hi + 1e-9):
            raise ParameterError(f"reference speed {v_ref!r} m/s is outside the schedule's grid "
                                 f"[{f.v_lo:g}, {f.v_hi:g}] m/s")
        law = self._law
        if law is None:
            return self._scalar_step(x, ref)
        key = (v_ref, ref.yaw_rate)
        if key != self._trim_key:
            self._trim_key, self._trim = key, f.trim(v_ref, ref.yaw_rate)
            law.set_trim(*self._trim)
        if ref.heading is None:
            if self._held_heading is None:
                self._held_heading = law(x, 0.0, self.integral)[5]  # the heading measured now
            heading_ref = self._held_heading
        else:
            heading_ref = ref.heading
        u_0, u_1, raw0, raw1, speed, _, push0, push1 = law(x, heading_ref, self.integral)
        sat0, sat1 = u_0 != raw0, u_1 != raw1
        step = self.sample_time * (speed - v_ref)
        if sat0 or sat1:
            self.saturated_samples += 1
            if f.clamp:  # change of each raw torque this step would cause: -k[:, integral] step
                p0, p1 = push0 * step, push1 * step
                if (sat0 and ((p0 > 0.0 and raw0 > 0.0) or (p0 < 0.0 and raw0 < 0.0))) or \
                        (sat1 and ((p1 > 0.0 and raw1 > 0.0) or (p1 < 0.0 and raw1 < 0.0))):
                    step = 0.0
        self.integral += step
        return np.array((u_0, u_1))

    def _scalar_step(self, x, ref: Reference) -> np.ndarray:
        """:meth:`__call__` in Python floats (``compiled=False``)."""
        f = self._fast
        v_ref = ref.speed
        xs = x.tolist() if type(x) is np.ndarray and x.dtype == np.float64 else np.asarray(x, dtype=float).tolist()
        (heading, lean, spin, pitch, tilt, lean_rate, axle_rate, normal_rate, pitch_rate, tilt_rate,
         speed) = _measure_scalars(xs, f.idx, f.radius)
        if ref.heading is None:
            if self._held_heading is None:
                self._held_heading = heading
            heading_ref = self._held_heading
        else:
            heading_ref = ref.heading
        lim = f.heading_limit
        heading_error = min(max(wrap_angle(heading - heading_ref), -lim), lim)
        # the trim at the reference speed (ScheduleTable.trim), kept while the reference holds
        key = (v_ref, ref.yaw_rate)
        if key != self._trim_key:
            self._trim_key, self._trim = key, f.trim(v_ref, ref.yaw_rate)
        x0, u0a, u0b = self._trim
        dev = [lean - x0[0], wrap_angle(pitch - x0[1]), tilt - x0[2], lean_rate - x0[3], axle_rate - x0[4],
               normal_rate - x0[5], pitch_rate - x0[6], tilt_rate - x0[7], heading_error, self.integral]
        # the gain at the measured speed (ScheduleTable.gain), k = (1 - s) K_i + s K_(i+1)
        i, s = f.weights(speed)
        r_ = 1.0 - s
        ka, kb = f.k[i], f.k[i + 1]
        raw0 = u0a - (r_ * sum(map(mul, ka[0], dev)) + s * sum(map(mul, kb[0], dev)))
        raw1 = u0b - (r_ * sum(map(mul, ka[1], dev)) + s * sum(map(mul, kb[1], dev)))
        l0, l1 = f.limits
        u_0 = min(max(raw0, -l0), l0)
        u_1 = min(max(raw1, -l1), l1)
        sat0, sat1 = u_0 != raw0, u_1 != raw1
        step = self.sample_time * (speed - v_ref)
        if sat0 or sat1:
            self.saturated_samples += 1
            if f.clamp:  # change of each raw torque this step would cause: -k[:, integral] step
                p0 = -(r_ * ka[0][9] + s * kb[0][9]) * step
                p1 = -(r_ * ka[1][9] + s * kb[1][9]) * step
                if (sat0 and ((p0 > 0.0 and raw0 > 0.0) or (p0 < 0.0 and raw0 < 0.0))) or \
                        (sat1 and ((p1 > 0.0 and raw1 > 0.0) or (p1 < 0.0 and raw1 < 0.0))):
                    step = 0.0
        self.integral += step
        return np.array((u_0, u_1))


class _FastTable:
    """A :class:`ScheduleTable`'s numbers as Python floats and lists, for :meth:`ScheduledLqr.__call__`."""

    def __init__(self, table: ScheduleTable, discrete: bool, idx: dict[str, int]):
        self.speeds = [float(v) for v in table.speeds]
        self.v_lo, self.v_hi = self.speeds[0], self.speeds[-1]
        self.last = len(self.speeds) - 2
        self.k = np.asarray(table.K_discrete if discrete else table.K_continuous, dtype=float).tolist()
        self.pitch0 = np.asarray(table.pendulum_pitch, dtype=float).tolist()
        self.drive0 = np.asarray(table.drive_torque, dtype=float).tolist()
        self.tilt0 = np.asarray(table.tilt_torque, dtype=float).tolist()
        self.state_slope = np.asarray(table.turn_state_slope, dtype=float).tolist()
        self.input_slope = np.asarray(table.turn_input_slope, dtype=float).tolist()
        self.radius = float(table.shell_radius)
        self.limits = (float(table.limits[0]), float(table.limits[1]))
        self.heading_limit = float(table.heading_error_limit)
        self.clamp = table.anti_windup == "clamp"
        self.i_pitch = STATE_INDEX["pendulum_pitch"]
        self.i_axle = STATE_INDEX["axle_rate"]
        self.idx = (idx["quat_w"], idx["drive_angle"], idx["tilt"], idx["omega_x"], idx["drive_rate"], idx["tilt_rate"])
        if tuple(DESIGN_STATES[:8]) != _MEASURED_ORDER or DESIGN_STATES[8:] != ("heading_error", "speed_error_integral"):
            raise AssertionError(f"DESIGN_STATES changed order: {DESIGN_STATES}")  # the scalar law's layout

    def trim(self, speed: float, yaw_rate: float) -> tuple[list, float, float]:
        """:meth:`ScheduleTable.trim` as ``(x0 of the 8 plant states, drive torque, tilt torque)``."""
        i, s = self.weights(speed)
        r_ = 1.0 - s
        x0 = [0.0] * 8
        x0[self.i_pitch] = r_ * self.pitch0[i] + s * self.pitch0[i + 1]
        x0[self.i_axle] = speed / self.radius
        u0a = r_ * self.drive0[i] + s * self.drive0[i + 1]
        u0b = r_ * self.tilt0[i] + s * self.tilt0[i + 1]
        if yaw_rate != 0.0:  # x0 + w dx, u0 + w du (the turn's first-order operating point)
            sa, sb = self.state_slope[i], self.state_slope[i + 1]
            x0 = [x + yaw_rate * (r_ * p + s * q) for x, p, q in zip(x0, sa, sb)]
            ia, ib = self.input_slope[i], self.input_slope[i + 1]
            u0a = u0a + yaw_rate * (r_ * ia[0] + s * ib[0])
            u0b = u0b + yaw_rate * (r_ * ia[1] + s * ib[1])
        return x0, u0a, u0b

    def weights(self, speed: float) -> tuple[int, float]:
        """:meth:`ScheduleTable._weights` on the float list."""
        sp = self.speeds
        v = min(max(float(speed), sp[0]), sp[-1])
        i = min(max(bisect.bisect_right(sp, v) - 1, 0), self.last)
        return i, (v - sp[i]) / (sp[i + 1] - sp[i])


_MEASURED_ORDER = ("lean", "pendulum_pitch", "tilt", "lean_rate", "axle_rate", "normal_rate", "pendulum_pitch_rate",
                   "tilt_rate")


# ---------------------------------------------------------------------- measurement
def state_indices(model: SphereModel) -> dict[str, int]:
    """The indices in the simulation-chart state of *model* that :func:`measure_state` reads."""
    names = ("quat_w", "drive_angle", "tilt", "omega_x", "drive_rate", "tilt_rate")
    return {n: model.index(n) for n in names}


def measure_state(x: np.ndarray, idx: dict[str, int], radius: float) -> dict[str, float]:
    """:func:`measure` with the indices of :func:`state_indices` and the shell radius [m] given."""
    values = _measure_scalars(np.asarray(x, dtype=float).tolist(), (idx["quat_w"], idx["drive_angle"], idx["tilt"],
                              idx["omega_x"], idx["drive_rate"], idx["tilt_rate"]), radius)
    return dict(zip(_MEASURE_NAMES, values))


_MEASURE_NAMES = ("heading", "lean", "spin", "pendulum_pitch", "tilt", "lean_rate", "axle_rate", "normal_rate",
                  "pendulum_pitch_rate", "tilt_rate", "forward_speed")


def _measure_scalars(xs: list, idx: tuple, radius: float) -> tuple:
    """The values of :func:`measure_state`, in the order of ``_MEASURE_NAMES``, from the state as a list
    *xs* and the indices ``(quat_w, drive_angle, tilt, omega_x, drive_rate, tilt_rate)``.

    The shell's attitude ``R`` (the normalised quaternion's matrix) is ``Rz(heading) Rx(lean)
    Ry(spin)`` (ZXY Euler angles, analysis chart); the angular velocity in the axle frame is
    ``w = (Rz Rx)^T R omega`` with ``omega`` in the body frame, and the axle rate about the spin
    axis less the part of the normal rate that the leaning axle carries is ``w_y - w_z tan(lean)``.
    The same arithmetic as :func:`~spherectl.model.rotations.np_quat_to_matrix` and
    :func:`~spherectl.model.rotations.np_euler_zxy`, in scalars."""
    q, d, tl, o, dr, tr = idx
    qw, qx, qy, qz = xs[q], xs[q + 1], xs[q + 2], xs[q + 3]
    norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    w, x, y, z = qw / norm, qx / norm, qy / norm, qz / norm
    r00, r01, r02 = w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)
    r10, r11, r12 = 2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)
    r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z
    lean = math.asin(min(max(r21, -1.0), 1.0))
    heading = math.atan2(-r01, r11)
    spin = math.atan2(-r20, r22)
    ox, oy, oz = xs[o], xs[o + 1], xs[o + 2]
    a0 = r00 * ox + r01 * oy + r02 * oz  # R omega, the angular velocity in the world frame
    a1 = r10 * ox + r11 * oy + r12 * oz
    a2 = r20 * ox + r21 * oy + r22 * oz
    ch, sh, cl, sl = math.cos(heading), math.sin(heading), math.cos(lean), math.sin(lean)
    # (Rz Rx)^T = Rx^T Rz^T: first undo the heading, then the lean
    b0 = ch * a0 + sh * a1
    b1 = -sh * a0 + ch * a1
    w0, w1, w2 = b0, cl * b1 + sl * a2, -sl * b1 + cl * a2
    spin_rate = w1 - w2 * math.tan(lean)
    return (heading, lean, spin, wrap_angle(spin + xs[d]), float(xs[tl]), w0, w1, w2, spin_rate + xs[dr], float(xs[tr]),
            radius * (w1 * cl - w2 * sl))


def wrap_angle(angle: float) -> float:
    """*angle* [rad] wrapped to [-pi, pi)."""
    return float((angle + math.pi) % (2.0 * math.pi) - math.pi)
