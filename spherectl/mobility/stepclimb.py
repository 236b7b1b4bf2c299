"""Planar step climbing, simulated: rolling, touching the edge, pivoting, climbing or not.

The planar robot of :mod:`spherectl.mobility.climbmodel` (the sphere, its pendulum and an optional
dual CMG pair) is integrated phase by phase (DOP853): on the ``floor``, in ``double`` contact with
floor and edge (the shell held still), and pivoting on the ``edge`` alone. Events end a phase:
touching the edge (a plastic impact at the edge), lifting off the floor or rolling back from the
edge (the contact that would have to pull lets go), falling back onto the floor (a plastic impact
with both contacts), and the terminal ones -- the centre above the edge (``climbed``), the edge's
normal force falling to zero (``lost_contact``) or friction needing more than ``mu N``
(``slipped``). :func:`simulate_step_climb` returns a :class:`StepClimbResult` with the outcome, the
friction the climb needed, peak torques and the sampled history; :func:`max_climbable_step`
bisects on the outcome for the tallest step a manoeuvre climbs.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from ..exceptions import ParameterError, SimulationError
from ..figures import axes_for, figure_or_axes
from ..fileio import to_jsonable
from ..model.params import RobotParams
from .climbmodel import PlanarClimbModel, StepClimbSetup

__all__ = ["OUTCOMES", "StepClimbResult", "simulate_step_climb", "max_climbable_step"]

OUTCOMES = ("climbed", "no_climb", "lost_contact", "slipped")
"""Possible :attr:`StepClimbResult.outcome` values: the centre got above the edge; the time ran out
with the sphere not over the edge; the edge's normal force fell to zero; friction needed more than
``mu N``."""

_HALF_PI = 0.5 * math.pi


@dataclass
class StepClimbResult:
    """What happened in one climb (result of :func:`simulate_step_climb`).

    Attributes
    ----------
    outcome : str
        One of :data:`OUTCOMES`.
    step_height : float
        [m].
    climb_time : float or None
        [s], when the centre got above the edge (None unless climbed).
    liftoff_time : float or None
        [s], when the shell first left the floor and pivoted on the edge alone.
    required_friction : float
        ``max |F_t| / N`` over the edge-only contact [-] (nan if the shell never pivoted on it).
    required_friction_time : float
        [s], where that maximum occurs.
    min_normal_force : float
        [N], the least edge normal force while pivoting.
    peak_drive_torque, peak_gimbal_torque : float
        [N m], the largest |motor torque| of the drive and of each gimbal motor.
    events : list of (float, str)
        Phase changes and terminal events, in time order.
    time : ndarray
        [s], sample times.
    phase : ndarray of str
        ``"floor"``, ``"double"`` or ``"edge"`` at each sample.
    state : ndarray, shape (n, 6)
        ``theta, gamma, delta`` [rad] and their rates [rad/s].
    centre : ndarray, shape (n, 2)
        Shell centre ``(X, Z)`` [m].
    contact_angle : ndarray
        ``eps`` [rad] (``pi/2`` on the floor).
    normal_force, friction_force : ndarray
        [N] at the single contact (nan in double contact, where the split is indeterminate).
    drive_torque, gimbal_torque : ndarray
        [N m], motor torques (gimbal: each of the two motors).
    energy : ndarray
        [J], ``T2 + V`` (without the constant spin energy).
    input_power : ndarray
        [W], power of the motors and the damping, ``dE/dt`` away from impacts.
    params : RobotParams
        The robot.
    setup : StepClimbSetup
        The manoeuvre.
    """

    outcome: str
    step_height: float
    climb_time: float | None
    liftoff_time: float | None
    required_friction: float
    required_friction_time: float
    min_normal_force: float
    peak_drive_torque: float
    peak_gimbal_torque: float
    events: list
    time: np.ndarray = field(repr=False)
    phase: np.ndarray = field(repr=False)
    state: np.ndarray = field(repr=False)
    centre: np.ndarray = field(repr=False)
    contact_angle: np.ndarray = field(repr=False)
    normal_force: np.ndarray = field(repr=False)
    friction_force: np.ndarray = field(repr=False)
    drive_torque: np.ndarray = field(repr=False)
    gimbal_torque: np.ndarray = field(repr=False)
    energy: np.ndarray = field(repr=False)
    input_power: np.ndarray = field(repr=False)
    params: RobotParams = field(repr=False)
    setup: StepClimbSetup = field(repr=False)

    @property
    def climbed(self) -> bool:
        """True when the centre got above the edge."""
        return self.outcome == "climbed"

    def summary(self) -> dict:
        """The scalar results as a JSON-ready dict [SI]."""
        keys = ("outcome", "step_height", "climb_time", "liftoff_time", "required_friction",
                "required_friction_time", "min_normal_force", "peak_drive_torque", "peak_gimbal_torque")
        out = {k: getattr(self, k) for k in keys}
        out["events"] = [[float(t), kind] for t, kind in self.events]
        setup = asdict(self.setup)
        setup["cmg"] = None if self.setup.cmg is None else self.setup.cmg.to_dict()
        out["setup"] = setup
        return to_jsonable(out)

    def plot(self, ax=None, *, fig=None):
        """Plot contact angle, forces, friction ratio, torques and energy against time.

        Parameters
        ----------
        ax : four matplotlib Axes or a Figure, optional
            Where to draw (a Figure without axes gets four rows); a new figure if None.
        fig : matplotlib Figure, optional
            The older name of *ax* for a Figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        fig, axes = axes_for(figure_or_axes(ax, fig), 4, 1, figsize=(9, 8), what="StepClimbResult.plot", sharex=True)
        t = self.time
        axes[0].plot(t, np.degrees(self.contact_angle), label="contact angle eps [deg]")
        axes[0].plot(t, np.degrees(self.state[:, 2]), label="gimbal angle [deg]")
        axes[0].axhline(90.0, color="k", lw=0.5)
        axes[1].plot(t, self.normal_force, label="normal N [N]")
        axes[1].plot(t, self.friction_force, label="friction F_t [N]")
        ratio = np.abs(self.friction_force) / np.where(self.normal_force > 0, self.normal_force, np.nan)
        twin = axes[1].twinx()
        twin.plot(t, ratio, "C3:", label="|F_t| / N")
        twin.set_ylabel("|F_t| / N")
        axes[2].plot(t, self.drive_torque, label="drive torque [N m]")
        axes[2].plot(t, self.gimbal_torque, label="gimbal torque, each [N m]")
        axes[3].plot(t, self.energy - self.energy[0], label="E - E(0) [J]")
        axes[3].set_xlabel("time [s]")
        for ax in axes:
            ax.legend(fontsize=8, loc="best")
            ax.grid(True, alpha=0.3)
        title = f"step {100 * self.step_height:.1f} cm: {self.outcome}"
        if self.climb_time is not None:
            title += f" in {self.climb_time:.2f} s"
        if math.isfinite(self.required_friction):
            title += f", needs mu >= {self.required_friction:.2f}"
        axes[0].set_title(title)
        return fig


def simulate_step_climb(params: RobotParams, setup: StepClimbSetup, *, samples_per_second: float = 400.0) -> StepClimbResult:
    """Simulate the planar robot at a step: rolling, touching the edge, pivoting, climbing or not.

    Parameters
    ----------
    params : RobotParams
        The robot; ``shell_inertia[1]``, ``pendulum_inertia[1]``, the masses, ``pendulum_offset``,
        ``gravity``, ``drive_damping`` and ``rolling_damping`` enter the planar model.
    setup : StepClimbSetup
        Step height, actuators and initial state.
    samples_per_second : float
        Density of the recorded samples [1/s] (the integrator's own steps are adaptive).

    Returns
    -------
    StepClimbResult

    Examples
    --------
    >>> from spherectl import preset
    >>> from spherectl.mobility import max_step_from_rest
    >>> p = preset("prototype")
    >>> h = 0.95 * max_step_from_rest(p.com_displacement, p.shell_radius)
    >>> simulate_step_climb(p, StepClimbSetup(step_height=h)).outcome
    'climbed'
    """
    if not samples_per_second > 0.0:
        raise ParameterError(f"samples_per_second = {samples_per_second!r} must be > 0")
    model = PlanarClimbModel(params, setup)
    gimbal0 = setup.gimbal_start if setup.cmg is not None else 0.0
    y = np.array([0.0, model.gamma0, gimbal0, setup.start_speed, setup.start_pendulum_rate,
                  setup.start_gimbal_rate if setup.cmg is not None else 0.0])
    phase = "floor" if setup.start_gap > 0.0 else "double"
    t, t_end = 0.0, setup.duration
    events: list[tuple[float, str]] = []
    pieces = []
    outcome, climb_time, liftoff_time = "no_climb", None, None
    max_ratio, max_ratio_time = -math.inf, math.nan
    for _ in range(200):
        phase = _settle_phase(model, t, y, phase, events)
        if phase == "edge" and liftoff_time is None:
            liftoff_time = t
        if phase == "edge":
            start_violation = _contact_violation(model, t, y)
            if start_violation is not None:
                events.append((t, start_violation))
                outcome = start_violation
                pieces.append((phase, t, t, lambda tt, y0=y.copy(): y0))
                break
        ev, names = _events(model, phase)
        sol = solve_ivp(lambda tt, yy: _rhs(model, tt, yy, phase), (t, t_end), y, method="DOP853",
                        rtol=setup.rtol, atol=setup.rtol * 1e-2, events=ev, dense_output=True)
        if sol.status == -1:
            raise SimulationError(f"step climb integration failed at t = {sol.t[-1]:.4g} s in phase {phase!r}: {sol.message}")
        t_stop = float(sol.t[-1])
        pieces.append((phase, t, t_stop, sol.sol))
        if phase == "edge":
            ratio, at = _max_friction_ratio(model, sol.sol, t, t_stop)
            if ratio > max_ratio:
                max_ratio, max_ratio_time = ratio, at
        hit = [(sol.t_events[i][0], names[i], sol.y_events[i][0]) for i in range(len(names)) if len(sol.t_events[i])]
        if not hit:
            break
        t, kind, y = min(hit, key=lambda item: item[0])
        t, y = float(t), np.array(y, dtype=float)
        events.append((t, kind))
        if kind in ("climbed", "lost_contact", "slipped"):
            outcome = kind
            climb_time = t if kind == "climbed" else None
            break
        if kind == "touch":
            model.theta_touch = y[0]
            y = _touch(model, y, events, t)
            phase = "edge" if y[3] > 0.0 else "double"
        elif kind == "fell_back":
            y = _land(model, y)
            phase = "double"
        elif kind == "liftoff":
            phase = "edge"
        elif kind == "roll_back":
            phase = "floor"
            model.centre_x0 = model.touch_x - model.R * (y[0])
            model.theta_touch = y[0]
    else:
        raise SimulationError("step climb: more than 200 contact changes (the contact chatters); shorten duration")
    return _assemble(model, pieces, events, outcome, climb_time, liftoff_time, max_ratio, max_ratio_time,
                     samples_per_second)


def max_climbable_step(params: RobotParams, setup: StepClimbSetup, *, low: float, high: float,
                       tolerance: float = 1e-4) -> float:
    """The tallest step the manoeuvre *setup* climbs, by bisection on the outcome [m].

    Parameters
    ----------
    params : RobotParams
        The robot.
    setup : StepClimbSetup
        The manoeuvre; its ``step_height`` is replaced.
    low, high : float
        [m], a height it climbs and one it does not (checked), ``0 < low < high < shell_radius``.
    tolerance : float
        [m], ``> 0``, width of the final bracket.

    Returns
    -------
    float
        The largest climbed height of the final bracket [m].
    """
    if not tolerance > 0.0:
        raise ParameterError(f"tolerance = {tolerance!r} m must be > 0")
    if not 0.0 < low < high < params.shell_radius:
        raise ParameterError(f"low = {low!r}, high = {high!r} must satisfy 0 < low < high < shell_radius = {params.shell_radius!r} m")
    climbs = lambda hh: simulate_step_climb(params, setup.replace(step_height=hh), samples_per_second=20.0).climbed
    if not climbs(low):
        raise ParameterError(f"low = {low!r} m: the manoeuvre does not climb it; give a lower bracket")
    if climbs(high):
        raise ParameterError(f"high = {high!r} m: the manoeuvre climbs it; give a higher bracket")
    while high - low > tolerance:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if climbs(mid) else (low, mid)
    return low


# ---------------------------------------------------------------------- helpers
def _rhs(model: PlanarClimbModel, t: float, y: np.ndarray, phase: str) -> np.ndarray:
    acc = model.solve(t, y, phase, lock=(phase == "double"))["acc"]
    return np.concatenate([y[3:], acc])


def _hold_edge(model, t, y):
    """Generalized force the floor must give to keep the shell still on floor + edge (>= 0: pushes)."""
    return model.solve(t, y, "double", lock=True)["hold"]


def _hold_floor(model, t, y):
    """Generalized force the edge must give to keep the shell still, in floor kinematics (<= 0: pushes)."""
    return model.solve(t, y, "floor", lock=True)["hold"]


def _settle_phase(model, t, y, phase, events):
    """In double contact, leave at once if a contact would have to pull."""
    if phase != "double":
        return phase
    scale = model.M * model.g * model.R
    if _hold_edge(model, t, y) < -1e-12 * scale:
        events.append((t, "liftoff"))
        return "edge"
    if _hold_floor(model, t, y) > 1e-12 * scale:
        events.append((t, "roll_back"))
        model.centre_x0 = model.touch_x - model.R * y[0]
        model.theta_touch = y[0]
        return "floor"
    return phase


def _events(model: PlanarClimbModel, phase: str):
    names, funcs = [], []

    def add(name, func, direction):
        func.terminal, func.direction = True, direction
        names.append(name)
        funcs.append(func)

    if phase == "floor":
        add("touch", lambda t, y: model.centre(y[0], "floor")[0] - model.touch_x, 1.0)
    elif phase == "double":
        add("liftoff", lambda t, y: _hold_edge(model, t, y), -1.0)
        add("roll_back", lambda t, y: _hold_floor(model, t, y), 1.0)
    else:
        add("climbed", lambda t, y: model.eps(y[0], "edge") - _HALF_PI, 1.0)
        add("fell_back", lambda t, y: model.eps(y[0], "edge") - model.eps0, -1.0)

        def normal(t, y):
            return model.contact_force(y, model.solve(t, y, "edge", lock=False)["acc"], "edge")[0]

        add("lost_contact", normal, -1.0)
        mu = model.s.friction
        if mu is not None:
            def slip_forward(t, y):
                n, f = model.contact_force(y, model.solve(t, y, "edge", lock=False)["acc"], "edge")
                return mu * n - f

            def slip_backward(t, y):
                n, f = model.contact_force(y, model.solve(t, y, "edge", lock=False)["acc"], "edge")
                return mu * n + f

            add("slipped", slip_forward, -1.0)
            add("slipped", slip_backward, -1.0)
    return funcs, names


def _contact_violation(model, t, y):
    """``"lost_contact"`` or ``"slipped"`` if the edge contact is already violated at (t, y), else None."""
    n, f = model.contact_force(y, model.solve(t, y, "edge", lock=False)["acc"], "edge")
    if n < 0.0:
        return "lost_contact"
    if model.s.friction is not None and abs(f) > model.s.friction * n:
        return "slipped"
    return None


def _touch(model, y, events, t):
    """Plastic impact at the edge from floor rolling; returns the state after it."""
    v_after, impulse = model.impact(y, model.edge_rows())
    y = y.copy()
    y[3:] = v_after[2:]
    if y[3] <= 0.0:
        return _land(model, y)
    normal = np.array([-math.cos(model.eps0), math.sin(model.eps0)])
    if impulse @ normal < 0.0:
        raise SimulationError(f"edge impact at t = {t:.4g} s needs a pulling impulse; the approach is not forward")
    return y


def _land(model, y):
    """Plastic impact onto floor and edge together: the shell stops; the joints keep their momenta."""
    rows = np.eye(5)[:3]
    v = np.concatenate([model.R * y[3] * np.array([math.sin(model.eps(y[0], "edge")), math.cos(model.eps(y[0], "edge"))]), y[3:]])
    m = model.full_mass(y)
    minv_at = np.linalg.solve(m, rows.T)
    impulse = -np.linalg.solve(rows @ minv_at, rows @ v)
    y = y.copy()
    y[3:] = (v + minv_at @ impulse)[2:]
    y[3] = 0.0
    return y


def _ratio(model, sol, t):
    y = sol(t)
    n, f = model.contact_force(y, model.solve(t, y, "edge", lock=False)["acc"], "edge")
    return abs(f) / n if n > 0.0 else math.inf


def _max_friction_ratio(model, sol, t0, t1):
    if t1 <= t0:
        return -math.inf, math.nan
    grid = np.linspace(t0, t1, 801)
    values = np.array([_ratio(model, sol, tt) for tt in grid])
    i = int(np.argmax(values))
    if not math.isfinite(values[i]):
        return values[i], grid[i]
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    if hi > lo:
        res = minimize_scalar(lambda tt: -_ratio(model, sol, tt), bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-10})
        if -res.fun > values[i]:
            return float(-res.fun), float(res.x)
    return float(values[i]), float(grid[i])


def _assemble(model, pieces, events, outcome, climb_time, liftoff_time, max_ratio, max_ratio_time, rate):
    rows = []
    for phase, t0, t1, sol in pieces:
        n = max(int(math.ceil((t1 - t0) * rate)), 2)
        for tt in np.linspace(t0, t1, n):
            y = sol(tt)
            out = model.solve(tt, y, phase, lock=(phase == "double"))
            if phase == "double":
                nf, ff = math.nan, math.nan
            else:
                nf, ff = model.contact_force(y, out["acc"], phase)
            alpha_dot = y[4] - y[3]
            power = (out["drive_torque"] * alpha_dot + 2.0 * out["gimbal_torque"] * y[5]
                     - model.f1 * alpha_dot**2 - model.f3 * (model.R * y[3]) ** 2)
            rows.append((tt, phase, y, model.centre(y[0], phase), out["eps"], nf, ff, out["drive_torque"],
                         out["gimbal_torque"], model.energy(y, phase), power))
    time = np.array([r[0] for r in rows])
    phases = np.array([r[1] for r in rows])
    normal = np.array([r[5] for r in rows])
    edge = phases == "edge"
    drive = np.array([r[7] for r in rows])
    gimbal = np.array([r[8] for r in rows])
    return StepClimbResult(
        outcome=outcome, step_height=model.h, climb_time=climb_time, liftoff_time=liftoff_time,
        required_friction=max_ratio if math.isfinite(max_ratio) else math.nan,
        required_friction_time=max_ratio_time,
        min_normal_force=float(np.nanmin(normal[edge])) if edge.any() else math.nan,
        peak_drive_torque=float(np.max(np.abs(drive))), peak_gimbal_torque=float(np.max(np.abs(gimbal))),
        events=list(events), time=time, phase=phases, state=np.array([r[2] for r in rows]),
        centre=np.array([r[3] for r in rows]), contact_angle=np.array([r[4] for r in rows]),
        normal_force=normal, friction_force=np.array([r[6] for r in rows]), drive_torque=drive,
        gimbal_torque=gimbal, energy=np.array([r[9] for r in rows]), input_power=np.array([r[10] for r in rows]),
        params=model.p, setup=model.s,
    )

