"""Stability assertions for users' test suites, in the spirit of :mod:`numpy.testing`.

Each assertion computes what it checks with the public analysis functions of spherectl and
raises :class:`AssertionError` with a message that names the speed, the offending eigenvalues
and the mode (its largest eigenvector components), so that a failing test says *where* and
*why*:

* :func:`assert_stable` -- a linear model (a :class:`~spherectl.stability.linearisation.LinearModel`, an
  :class:`~spherectl.stability.steady.OperatingPoint` linearised in a tilt mode, a ``control.StateSpace``
  or a square matrix ``A``) has every non-neutral eigenvalue with real part below ``-margin``;
* :func:`assert_onset_between` -- the first speed at which steady straight rolling loses
  stability, for a tilt mode, lies in a speed interval (:func:`~spherectl.stability.sweep.speed_sweep`);
* :func:`assert_stable_over_speeds` -- a controller design (a
  :class:`~spherectl.control.schedule.GainSchedule`, a :class:`~spherectl.control.schedule.ScheduleTable` with
  its parameters, or a single :class:`~spherectl.control.lqr.LqrDesign`) stabilises the frozen-speed
  closed loop at every speed of a range, continuous (``max Re < -margin``) and discrete
  (``max |z| < exp(-margin Ts)``);
* :func:`assert_closed_loop_meets` -- a verification scenario of
  :mod:`spherectl.control.verification` on the nonlinear model meets its criterion, and optional bounds
  on its metrics.

:func:`frozen_speed_eigenvalues` is the frozen-speed closed loop these use (the same
construction as :meth:`~spherectl.control.schedule.GainSchedule.stability`, at any speed); ``spherectl
report`` uses it for the speed range a controller stabilises.

Input errors (a wrong type, an empty interval) raise :class:`~spherectl.exceptions.ParameterError`,
never :class:`AssertionError`, so a mistyped test does not pass as a failed design. The pytest
fixtures live in :mod:`spherectl.testing.plugin`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from ..control.lqr import DESIGN_STATES, LqrDesign, augmented_model
from ..control.schedule import GainSchedule, ScheduleTable
from ..control.verification import run_scenario_named
from ..exceptions import ParameterError, did_you_mean
from ..stability.linearisation import LinearModel, linearise
from ..stability.steady import OperatingPoint, max_straight_speed, straight_rolling
from ..stability.modes import NEUTRAL_TOL
from ..stability.sweep import speed_sweep

__all__ = [
    "FrozenLoop",
    "describe_mode",
    "frozen_speed_eigenvalues",
    "assert_stable",
    "assert_onset_between",
    "assert_stable_over_speeds",
    "assert_closed_loop_meets",
]


@dataclass(frozen=True)
class FrozenLoop:
    """The frozen-speed closed loop of a gain schedule at one speed.

    Attributes
    ----------
    speed : float
        [m/s] of the plant's straight rolling and of the interpolated gain.
    heading_included : bool
        Whether the heading is part of the loop (False where the gain has no heading column,
        at standstill).
    state_names : tuple of str
        The design states of the loop.
    eigenvalues_continuous : ndarray
        ``eig(A - B K_c)`` [1/s], decreasing real part.
    eigenvectors_continuous : ndarray
        Columns in the order of :attr:`eigenvalues_continuous`.
    eigenvalues_discrete : ndarray
        ``eig(Ad - Bd K_d)``, decreasing modulus.
    eigenvalues_open_loop : ndarray
        ``eig(A)`` [1/s] (the integrators at 0).
    sample_time : float
        [s].
    """

    speed: float
    heading_included: bool
    state_names: tuple
    eigenvalues_continuous: np.ndarray = field(repr=False)
    eigenvectors_continuous: np.ndarray = field(repr=False)
    eigenvalues_discrete: np.ndarray = field(repr=False)
    eigenvalues_open_loop: np.ndarray = field(repr=False)
    sample_time: float = 0.0

    @property
    def max_real_continuous(self) -> float:
        """Largest real part of the continuous closed loop [1/s]."""
        return float(np.max(self.eigenvalues_continuous.real))

    @property
    def max_abs_discrete(self) -> float:
        """Largest modulus of the discrete closed loop."""
        return float(np.max(np.abs(self.eigenvalues_discrete)))

    @property
    def max_real_open_loop(self) -> float:
        """Largest real part of the open loop [1/s] (0 at least: the integrators)."""
        return float(np.max(self.eigenvalues_open_loop.real))

    def stable(self, margin: float = 0.0) -> bool:
        """``max Re < -margin`` (continuous) and ``max |z| < exp(-margin Ts)`` (discrete)."""
        return self.max_real_continuous < -margin and self.max_abs_discrete < math.exp(-margin * self.sample_time)


def describe_mode(eigenvalue: complex, vector, state_names) -> str:
    """A mode in words: oscillatory (with its frequency) or real, and its largest components.

    The components compared are the rate states (names ending in ``_rate``, all in rad/s)
    when the vector has them, else all states; the vector is normalised to its largest such
    component.

    Parameters
    ----------
    eigenvalue : complex
        [1/s].
    vector : array_like
        Its eigenvector, in *state_names*.
    state_names : sequence of str

    Returns
    -------
    str
        E.g. ``"oscillatory mode (1.31 rad/s), mostly lean_rate 1.00, normal_rate 0.62"``.
    """
    names = list(state_names)
    v = np.abs(np.asarray(vector, dtype=complex).ravel())
    if v.size != len(names):
        raise ParameterError(f"vector has {v.size} entries but state_names has {len(names)}")
    rate = [i for i, n in enumerate(names) if n.endswith("_rate")]
    pick = rate if rate else list(range(len(names)))
    if rate and float(np.max(v[rate])) < 1e-6 * float(np.max(v)):
        pick = list(range(len(names)))  # a mode without motion (an integrator): name its states
    top = max(float(np.max(v[pick])), 1e-300)
    order = sorted(pick, key=lambda i: -v[i])[:3]
    parts = ", ".join(f"{names[i]} {v[i] / top:.2f}" for i in order if v[i] / top >= 0.1)
    kind = (f"oscillatory mode ({abs(eigenvalue.imag):.3g} rad/s)" if abs(eigenvalue.imag) > 1e-9
            else "real mode")
    return f"{kind}, mostly {parts}"


def _format_eig(value: complex) -> str:
    if abs(value.imag) < 1e-12:
        return f"{value.real:.4g}"
    return f"{value.real:.4g}{'+' if value.imag >= 0 else '-'}{abs(value.imag):.4g}j"


# ---------------------------------------------------------------------- assert_stable
def assert_stable(system, *, margin: float = 0.0, tilt_mode: str = "locked", servo_kp: float | None = None,
                  servo_kd: float | None = None, neutral_tol: float | None = None) -> np.ndarray:
    """Assert that every non-neutral eigenvalue of a linear model has real part below ``-margin``.

    Parameters
    ----------
    system : LinearModel, OperatingPoint, control.StateSpace or array_like
        The linear model; an operating point is linearised with *tilt_mode* (and the servo
        gains); a matrix is the state matrix ``A`` [1/s].
    margin : float
        [1/s], >= 0: the required distance of the real parts from the imaginary axis.
    tilt_mode : str
        For an operating point: ``locked``, ``passive``, ``servo`` or ``torque``.
    servo_kp, servo_kd : float, optional
        Tilt servo gains for ``tilt_mode="servo"``.
    neutral_tol : float, optional
        [1/s] eigenvalues of smaller modulus are neutral (a family of steady motions) and left
        out; default :data:`~spherectl.stability.modes.NEUTRAL_TOL`.

    Returns
    -------
    ndarray
        The eigenvalues [1/s], decreasing real part.

    Raises
    ------
    AssertionError
        Naming the speed (for a model about a steady motion), each offending eigenvalue and its
        mode.
    ParameterError
        For a *system* of another type or a negative margin.

    Examples
    --------
    >>> import spherectl as sc
    >>> from spherectl.testing import assert_stable
    >>> _ = assert_stable(sc.straight_rolling(sc.preset(), 0.05), tilt_mode="locked")
    """
    margin = _nonnegative("margin", margin)
    tol = NEUTRAL_TOL if neutral_tol is None else _nonnegative("neutral_tol", neutral_tol)
    a, names, where = _state_matrix(system, tilt_mode, servo_kp, servo_kd)
    values, vectors = np.linalg.eig(a)
    order = np.lexsort((-values.imag, -values.real))
    values, vectors = values[order], vectors[:, order]
    bad = [k for k, ev in enumerate(values) if abs(ev) > tol and ev.real >= -margin]
    if bad:
        lines = [f"not stable{where}: {len(bad)} eigenvalue(s) with real part >= {-margin or 0.0:g} 1/s (margin {margin:g} 1/s)"]
        for k in bad:
            if values[k].imag < -1e-12 and any(abs(values[j] - values[k].conjugate()) < 1e-9 for j in bad):
                continue  # the conjugate is listed
            lines.append(f"  eigenvalue {_format_eig(values[k])} 1/s: "
                         f"{describe_mode(values[k], vectors[:, k], names)}")
        raise AssertionError("\n".join(lines))
    return values


def _state_matrix(system, tilt_mode, servo_kp, servo_kd):
    import control  # heavy (0.7 s with scipy.signal): only to read a python-control StateSpace

    if isinstance(system, OperatingPoint):
        system = linearise(system, tilt_mode, servo_kp=servo_kp, servo_kd=servo_kd)
    if isinstance(system, LinearModel):
        op = system.operating_point
        what = "straight rolling" if op.kind == "straight" else f"steady turn (yaw rate {op.yaw_rate:.4g} rad/s)"
        return system.A, system.state_names, f" at speed {op.speed:g} m/s ({what}, tilt {system.tilt_mode})"
    if isinstance(system, control.StateSpace):
        return np.asarray(system.A), list(system.state_labels), ""
    try:
        a = np.asarray(system, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"system = {type(system).__name__} is not a LinearModel, OperatingPoint, "
                             "control.StateSpace or a square matrix") from None
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.size == 0:
        raise ParameterError(f"system has shape {a.shape}: a state matrix must be square and non-empty")
    return a, [f"x{i}" for i in range(a.shape[0])], ""


# ---------------------------------------------------------------------- onset
def assert_onset_between(params, low: float, high: float, tilt_mode: str = "locked", *, speeds=None,
                         servo_kp: float | None = None, servo_kd: float | None = None):
    """Assert that steady straight rolling first loses stability at a speed in ``[low, high]``.

    The onset is the lowest speed of a :func:`~spherectl.stability.sweep.speed_sweep` at which the growth
    rate crosses zero upwards ("loses stability"), refined by root finding.

    Parameters
    ----------
    params : RobotParams
    low, high : float
        [m/s], ``0 <= low <= high``.
    tilt_mode : {"locked", "passive", "servo"}
    speeds : array_like, optional
        Sweep grid [m/s]; default 201 speeds from 0 to ``1.5 * high`` (or the largest speed
        of steady rolling, if lower): an onset past the grid counts as missing.
    servo_kp, servo_kd : float, optional
        Tilt servo gains for ``tilt_mode="servo"`` [N m/rad], [N m s/rad].

    Returns
    -------
    Onset
        The onset found.

    Raises
    ------
    AssertionError
        If the first onset is outside the interval (naming its speed, eigenvalue and mode
        shape) or there is none on the grid (naming the growth rate and the eigenvalues at the
        highest speed).

    Examples
    --------
    >>> import spherectl as sc
    >>> from spherectl.testing import assert_onset_between
    >>> round(assert_onset_between(sc.preset(), 0.05, 0.1, "locked").speed, 3)
    0.072
    """
    low, high = _nonnegative("low", low), _nonnegative("high", high)
    if high < low:
        raise ParameterError(f"high = {high!r} m/s is below low = {low!r} m/s: give the interval as low <= high")
    if speeds is None:
        top = min(1.5 * high, 0.95 * max_straight_speed(params)) if high > 0 else 1.0
        speeds = np.linspace(0.0, top, 201)
    sweep = speed_sweep(params, speeds, tilt_mode, servo_kp=servo_kp, servo_kd=servo_kd)
    losses = [o for o in sweep.onsets if o.direction == "loses stability"]
    g0 = sweep.growth_rates[0]
    if g0 > 0 and (not losses or losses[0].speed > sweep.speeds[0]):
        k = int(np.argmax(sweep.eigenvalues[0].real))
        raise AssertionError(
            f"tilt {tilt_mode}: straight rolling is already unstable at the lowest speed {sweep.speeds[0]:g} m/s "
            f"(growth rate {g0:.4g} 1/s), so no onset lies in [{low:g}, {high:g}] m/s: eigenvalue "
            f"{_format_eig(sweep.eigenvalues[0, k])} 1/s, {sweep.labels[0, k]} mode "
            f"({describe_mode(sweep.eigenvalues[0, k], sweep.eigenvectors[0, :, k], sweep.state_names)})")
    if not losses:
        k = int(np.argmax(sweep.eigenvalues[-1].real))
        raise AssertionError(
            f"tilt {tilt_mode}: no onset between {sweep.speeds[0]:g} and {sweep.speeds[-1]:g} m/s, expected one in "
            f"[{low:g}, {high:g}] m/s; at {sweep.speeds[-1]:g} m/s the growth rate is {sweep.growth_rates[-1]:.4g} 1/s "
            f"(least damped eigenvalue {_format_eig(sweep.eigenvalues[-1, k])} 1/s, {sweep.labels[-1, k]} mode)")
    first = losses[0]
    if not (low <= first.speed <= high):
        shape = ", ".join(f"{n} {m:.2f}" for n, (m, _) in sorted(first.shape.items(), key=lambda kv: -kv[1][0])[:3])
        raise AssertionError(
            f"tilt {tilt_mode}: onset speed {first.speed:.6g} m/s is outside [{low:g}, {high:g}] m/s: the "
            f"{first.label} mode loses stability there with eigenvalue {_format_eig(first.eigenvalue)} 1/s "
            f"(frequency {abs(first.eigenvalue.imag):.4g} rad/s; shape {shape})")
    return first


# ---------------------------------------------------------------------- frozen-speed closed loops
def frozen_speed_eigenvalues(design, speeds, *, params=None) -> list[FrozenLoop]:
    """The frozen-speed closed loop of a controller design at each of *speeds*.

    At each speed ``v``: the augmented plant about straight rolling at ``v``
    (:func:`~spherectl.control.lqr.augmented_model`) closed with the design's gain at ``v`` (a
    schedule interpolates, and holds its end gains outside its grid), continuous
    ``A - B K_c`` and discrete ``Ad - Bd K_d`` at the design's sample time. The heading is in
    the loop where the gain has a heading column.

    Parameters
    ----------
    design : GainSchedule, ScheduleTable or LqrDesign
        A :class:`~spherectl.control.lqr.LqrDesign` applies its one gain at every speed.
    speeds : array_like
        [m/s], each >= 0 and below the largest speed of steady rolling.
    params : RobotParams, optional
        The plant; required for a :class:`~spherectl.control.schedule.ScheduleTable`, else taken from
        the design.

    Returns
    -------
    list of FrozenLoop
    """
    if isinstance(design, GainSchedule):
        table, plant = design.table(), design.params if params is None else params

        def gains(v):
            return table.gain(v, discrete=False), table.gain(v)
        ts = table.sample_time
    elif isinstance(design, ScheduleTable):
        if params is None:
            raise ParameterError("params = None: a ScheduleTable does not know its plant; pass params=RobotParams")
        table, plant, ts = design, params, design.sample_time

        def gains(v):
            return table.gain(v, discrete=False), table.gain(v)
    elif isinstance(design, LqrDesign):
        plant = design.operating_point.params if params is None else params
        ts = design.sample_time

        def gains(v):
            return design.K_continuous, design.K_discrete
    else:
        raise ParameterError(f"design = {type(design).__name__} is not a GainSchedule, ScheduleTable or LqrDesign")
    values = np.atleast_1d(np.asarray(speeds, dtype=float))
    if values.size == 0 or not np.all(np.isfinite(values)) or np.any(values < 0):
        raise ParameterError(f"speeds = {np.asarray(speeds).tolist()!r}: give one or more finite speeds >= 0 m/s")
    i_heading = DESIGN_STATES.index("heading_error")
    out = []
    for v in values:
        aug = augmented_model(straight_rolling(plant, float(v)), heading=True)
        ad, bd = aug.discrete(ts)
        kc, kd = gains(float(v))
        heading = bool(np.any(np.asarray(kd)[:, i_heading] != 0.0))
        keep = [i for i in range(len(DESIGN_STATES)) if heading or i != i_heading]
        ix = np.ix_(keep, keep)
        evc, vec = np.linalg.eig(aug.A[ix] - aug.B[keep] @ np.asarray(kc)[:, keep])
        order = np.lexsort((-evc.imag, -evc.real))
        evd = np.linalg.eigvals(ad[ix] - bd[keep] @ np.asarray(kd)[:, keep])
        evo = np.linalg.eigvals(aug.A[ix])
        out.append(FrozenLoop(float(v), heading, tuple(DESIGN_STATES[i] for i in keep), evc[order], vec[:, order],
                              evd[np.argsort(-np.abs(evd))], evo[np.lexsort((-evo.imag, -evo.real))], ts))
    return out


def assert_stable_over_speeds(design, speeds, *, margin: float = 0.0, params=None) -> list[FrozenLoop]:
    """Assert that a controller design stabilises the frozen-speed closed loop at every speed.

    Parameters
    ----------
    design : GainSchedule, ScheduleTable or LqrDesign
        See :func:`frozen_speed_eigenvalues`.
    speeds : array_like
        [m/s] the speeds checked (e.g. ``numpy.linspace(0, 6, 61)``).
    margin : float
        [1/s], >= 0: every continuous closed-loop eigenvalue must have real part below
        ``-margin`` and every discrete one modulus below ``exp(-margin Ts)``.
    params : RobotParams, optional
        The plant (default: the design's; required for a ScheduleTable). A different plant
        checks robustness to a parameter change.

    Returns
    -------
    list of FrozenLoop

    Raises
    ------
    AssertionError
        Naming each failing speed (the first five in full), the offending eigenvalues and their
        modes.

    Examples
    --------
    >>> import numpy as np, spherectl as sc
    >>> from spherectl.testing import assert_stable_over_speeds
    >>> schedule = sc.design_schedule(sc.preset(), sc.load_lqr_config("controllers/lqr_cruise.toml"))
    >>> _ = assert_stable_over_speeds(schedule, np.linspace(0.0, 6.0, 13), margin=0.05)
    """
    margin = _nonnegative("margin", margin)
    loops = frozen_speed_eigenvalues(design, speeds, params=params)
    failing = [lp for lp in loops if not lp.stable(margin)]
    if failing:
        zlim = math.exp(-margin * failing[0].sample_time)
        lines = [f"frozen-speed closed loop not stable with margin {margin:g} 1/s at {len(failing)} of {len(loops)} "
                 f"speeds: {', '.join(f'{lp.speed:g}' for lp in failing)} m/s"]
        for lp in failing[:5]:
            lines.append(f"  at speed {lp.speed:g} m/s: largest real part {lp.max_real_continuous:.4g} 1/s, largest "
                         f"discrete |z| {lp.max_abs_discrete:.6g} (limit {zlim:.6g})")
            for k, ev in enumerate(lp.eigenvalues_continuous):
                if ev.real >= -margin and ev.imag >= -1e-12:
                    lines.append(f"    eigenvalue {_format_eig(ev)} 1/s: "
                                 f"{describe_mode(ev, lp.eigenvectors_continuous[:, k], lp.state_names)}")
        raise AssertionError("\n".join(lines))
    return loops


# ---------------------------------------------------------------------- closed loop on the nonlinear model
def assert_closed_loop_meets(controller, params, scenario: str = "cruise_lean", *,
                             bounds: Mapping[str, tuple] | None = None, **options):
    """Assert that a verification scenario on the nonlinear model meets its criterion and *bounds*.

    Parameters
    ----------
    controller : Controller
        Any controller taking a :class:`~spherectl.control.scheduled_lqr.Reference` (e.g.
        :class:`~spherectl.control.scheduled_lqr.ScheduledLqr`).
    params : RobotParams
        The plant simulated.
    scenario : str
        One of :data:`~spherectl.control.verification.SCENARIOS`.
    bounds : mapping, optional
        Metric name (dotted for nested metrics, e.g. ``"step_1_to_3.overshoot_pct"``) ->
        ``(lower, upper)``, either None for no bound; checked in addition to the scenario's
        own criterion.
    **options
        Passed to the scenario (:func:`~spherectl.control.verification.run_scenario_named`), e.g.
        ``speed=4.0, duration=6.0`` for ``cruise_lean``.

    Returns
    -------
    ScenarioOutcome

    Raises
    ------
    AssertionError
        Naming the scenario (with its speed), the criterion, how the run ended and every
        metric out of bounds.
    ParameterError
        For an unknown scenario or metric name.
    """
    outcome = run_scenario_named(scenario, controller, params, **options)
    problems = []
    if not outcome.passed:
        runs = "; ".join(f"{k}: {t.status} ({t.reason}) at t = {float(t.t[-1]):.3g} s"
                         for k, t in outcome.trajectories.items())
        problems.append(f"criterion not met: {outcome.criterion} [runs: {runs}]")
        headline = {k: v for k, v in outcome.metrics.items() if not isinstance(v, dict)}
        problems.append("metrics: " + ", ".join(f"{k} = {_fmt(v)}" for k, v in headline.items()))
    for name, bound in dict(bounds or {}).items():
        value = _metric(outcome.metrics, name, scenario)
        if not (isinstance(bound, (tuple, list)) and len(bound) == 2):
            raise ParameterError(f"bounds[{name!r}] = {bound!r} must be a pair (lower, upper), None for no bound")
        lo, hi = bound
        if (lo is not None and not value >= lo) or (hi is not None and not value <= hi):
            problems.append(f"{name} = {_fmt(value)} is outside [{'-inf' if lo is None else f'{lo:g}'}, "
                            f"{'inf' if hi is None else f'{hi:g}'}]")
    if problems:
        raise AssertionError(f"scenario {scenario} ({outcome.description}) on the nonlinear model:\n  "
                             + "\n  ".join(problems))
    return outcome


def _metric(metrics: dict, name: str, scenario: str) -> float:
    value = metrics
    for part in name.split("."):
        if not isinstance(value, dict) or part not in value:
            keys = _metric_names(metrics)
            raise ParameterError(f"metric {name!r} is not a metric of scenario {scenario}{did_you_mean(name, keys)}; "
                                 f"metrics: {', '.join(keys)}")
        value = value[part]
    return float(value)


def _metric_names(metrics: dict, prefix: str = "") -> list[str]:
    out = []
    for k, v in metrics.items():
        out += _metric_names(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]
    return out


def _fmt(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def _nonnegative(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} must be a number") from None
    if not (math.isfinite(v) and v >= 0):
        raise ParameterError(f"{name} = {value!r} is not allowed: it must be a finite number >= 0")
    return v
