"""Constrained linear MPC on drive and tilt, scheduled on speed, with the LQR as terminal cost and fallback.

**Prediction model.** The augmented design states of :mod:`spherectl.control.lqr` (``lean, pendulum_pitch,
tilt, lean_rate, axle_rate, normal_rate, pendulum_pitch_rate, tilt_rate, heading_error,
speed_error_integral``) in deviations from the operating point at the *first stage's* reference
speed, ``x_dev``, exactly as :class:`~spherectl.control.schedule.ScheduledLqr` forms them. The model
``x[k+1] = Ad x[k] + Bd u[k] + c[k]`` is the zero-order hold at the controller's sample time of
the linearisation about straight rolling, scheduled on the *measured* forward speed: ``Ad``,
``Bd`` and the LQR's Riccati solution ``P`` are designed at every grid speed of the gain schedule
(:func:`~spherectl.control.schedule.design_schedule` at the MPC's sample time) and interpolated linearly
between them, as the schedule interpolates its gains. ``c[k]`` carries the speed-reference change
along the horizon into the integrator: ``c[k] = Ts (v_ref[0] - v_ref[k])`` on
``speed_error_integral``.

**Problem** (horizon ``N``; ``u`` the torque deviation from the operating torques ``u0``)::

    min  sum_{k<N} |x[k] - r[k]|^2_Qd + |u[k] - u_r[k]|^2_Rd + rho_1 s[k] + rho_2 s[k]^2
         + |x[N] - r[N]|^2_P
    s.t. x[0] = x_dev,  x[k+1] = Ad x[k] + Bd u[k] + c[k]
         |u0 + u[k]| <= torque limit            (hard; each torque)
         |u[k] - u[k-1]| <= rate limit * Ts      (hard; u[-1] = the input applied last)
         |tilt[k]| <= tilt limit + s_t[k],  |pendulum_pitch[k]| <= pitch limit + s_p[k]
                                          k = 1..N (exact penalty: the plant's hard limits)
         |lean[k]| <= lean limit + s[k],  s[k] >= 0                        k = 1..N (soft)

(the cost also carries ``sigma_1 (s_t[k] + s_p[k]) + sigma_2 (s_t[k]^2 + s_p[k]^2)``).

``Qd = Q Ts`` and ``Rd = R Ts`` are the LQR's weights (same design file), ``P`` its discrete
Riccati solution. State limits are absolute (operating point plus deviation) and tightened by
``state_margin`` (a fraction of each limit) so that the model error between the linear
prediction and the nonlinear plant does not carry the plant over the true limit. The lean
slack costs ``rho_1`` [per rad, per stage] (exact penalty: large enough, the slack is used only
when no feasible lean exists) plus ``rho_2`` [per rad^2] (smoothness).

**Why the tilt and pitch limits are exact penalties, not hard QP constraints.** They are the
plant's hard limits, but as hard constraints of the *prediction* they make the QP infeasible
whenever the pendulum already has so much momentum that no torque within its limits can keep the
predicted tilt or pitch inside the (tightened) bound -- which happens on the nonlinear plant
after model error has carried it a little further than the linear prediction said. An
infeasible QP falls back to the saturated LQR, which knows nothing of the limits: with hard
state constraints ``pendulum_swing`` fell back on 93 of 600 steps and swung the pendulum to 55 deg
against a 30 deg limit (15 fallbacks in ``torque_limit_acceleration``); with the exact penalty
none falls back and the peak pitch is 28.9 deg (``spherectl design mpc controllers/mpc_cruise.toml``).
With an L1 slack whose weight ``sigma_1`` (``MpcLimits.state_penalty_linear``) is larger than the
largest Lagrange multiplier of those constraints, the penalty is *exact*: whenever the
hard-constrained QP is feasible its solution is the soft QP's solution (slack zero), and
otherwise the soft QP still has a solution that violates the bound as little as the weighted L1
norm allows, instead of handing the step to the LQR. The torques and their rates stay hard
constraints (an input box and a rate box about the last input always intersect: the QP is
always feasible). The largest prediction slack of each step is recorded
(:attr:`StepRecord.state_slack`), so the use of the softening is visible.

**Why it reproduces the LQR with the limits inactive.** With no constraint active, a constant
reference (``r = 0``, ``u_r = 0``, ``c = 0``) and ``P`` the stabilising solution of the discrete
Riccati equation of ``(Ad, Bd, Qd, Rd)``, the cost-to-go of the infinite-horizon LQR from any
state is ``x' P x``; by Bellman's principle the finite-horizon problem with terminal cost
``x' P x`` has the same cost-to-go at every stage, so its optimal inputs are ``u[k] = -K x[k]``
for every ``k``, in particular the first, whatever ``N``. (Exactly so at grid speeds, where
``Ad``, ``Bd``, ``P`` and ``K`` are the grid design's; between them the schedule interpolates
``K`` and the MPC interpolates ``P``, which differ to second order in the grid spacing.)

**References along the horizon.** A :class:`~spherectl.control.schedule.Reference` gives stage ``k`` the
speed ``v_ref`` and the heading ``heading + yaw_rate k Ts`` (a moving heading, with the turn's
operating point as feedforward). The linear model's heading deviation is taken about the first
stage's operating point, which already turns at its yaw rate, so the heading target of stage ``k``
is the reference's advance *beyond* ``yaw_rate k Ts``. No stage target lies further than the LQR's
``heading_error_limit`` from the present heading (the clip the LQR applies to its heading error). A :class:`PreviewReference` -- a ``Reference`` that also
carries the reference as a function of time -- gives stage ``k`` the reference at ``t + k Ts``.
Stage targets are the operating points of the stage references relative to the first stage's.
The heading weight fades to zero below the schedule's first heading speed, as the LQR's
heading gain does (the heading is uncontrollable at standstill).

**Solvers and routes** (:data:`ROUTES`, :data:`ROUTE_SOLVERS`): ``condensed`` -- the states
eliminated, the dense QP in the input corrections solved by DAQP, warm-started from the last
multipliers (:mod:`spherectl.control.mpc.condensed`; the tilt, pitch and lean slacks are one per limit,
the largest violation over the horizon, weighted ``N`` times the per-stage weights: equal to the
other routes' solution whenever the tightened limits are reachable, tested; optionally a
*constraint tail*, ``constraint_tail`` stages after the horizon on which the state limits are
imposed along the LQR's own continuation; the default, with a 30-stage tail in
``controllers/mpc_cruise.toml``: median 1.5 ms, p95 1.7 ms at horizon 30 with limits binding,
``benchmarks/bench_mpc.py``); ``cvxpy`` -- the problem is written once in cvxpy with
parameters (DPP), compiled once and re-solved with warm start (``solver`` OSQP or Clarabel);
``osqp_direct`` -- the problem data cvxpy compiled (its parameter-to-data map) applied to the new
parameters and handed to one OSQP object with in-place updates (``update(q, l, u, Ax)``; ``Ax``
only when the scheduled model changed, so a constant speed costs no new factorisation), warm
started from the previous solution, no cvxpy call per step; ``cvxpy_rebuild`` -- the same problem
rebuilt from scratch every step (the baseline of the benchmark).

**Failures.** A solver status other than optimal (iteration limit, numerical trouble, an
exception; infeasibility only if the input limits themselves were contradictory) makes that
step fall back to the saturated LQR of the same schedule (``u = u0 - K(v) x_dev`` clipped to
the torque limits and to the rate limits about the input applied last); the event is recorded in
:attr:`LinearMpc.log` with its reason and the loop continues.

**Integral action.** The speed-error integral advances by ``Ts (v - v_ref)`` each step unless that
step would ask a torque for more in the direction a limit already holds it back: the applied
torque is compared with the unconstrained law ``u0 - K x_dev`` (which the MPC equals while no limit
binds), so saturation, a binding rate limit and a binding pendulum-pitch or tilt limit all stop the
integration (conditional integration; with the LQR's saturation-only rule the pitch limit wound
the integrator up on the speed steps: 0.034 m/s steady-state error against 0.005 now). Every step records the solve time, solver status and iterations
(:class:`SolveLog`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ...exceptions import ParameterError, did_you_mean
from ...model.sphere import SphereModel
from ...simulation.controller import Controller
from ..lqr import DESIGN_STATES, N_INPUTS, N_STATES, STATE_INDEX
from ..schedule import GainSchedule, Reference, _indices, _measure, _wrap
from .condensed import CondensedQp

__all__ = [
    "ROUTES",
    "SOLVERS",
    "ROUTE_SOLVERS",
    "check_route_solver",
    "MPC_ROUTES",
    "QP_SOLVERS",
    "MpcLimits",
    "PreviewReference",
    "previewed",
    "StepRecord",
    "SolveLog",
    "ModelTable",
    "model_table",
    "LinearMpc",
]

ROUTES: tuple[str, ...] = ("cvxpy", "osqp_direct", "condensed", "cvxpy_rebuild")
"""How the linear MPC's QP is solved (module docstring)."""

SOLVERS: tuple[str, ...] = ("osqp", "clarabel", "daqp")
"""QP solvers: ``osqp`` and ``clarabel`` for the ``cvxpy`` routes (``osqp_direct`` is OSQP by
construction), ``daqp`` (a dense dual active-set method) for ``condensed``."""

MPC_ROUTES = ROUTES
"""Alias of :data:`ROUTES` (the name exported by :mod:`spherectl`)."""

QP_SOLVERS = SOLVERS
"""Alias of :data:`SOLVERS` (the name exported by :mod:`spherectl`)."""

ROUTE_SOLVERS: dict[str, tuple[str, ...]] = {"cvxpy": ("osqp", "clarabel"), "osqp_direct": ("osqp",),
                                             "condensed": ("daqp",), "cvxpy_rebuild": ("osqp", "clarabel")}
"""The solvers each route takes."""


def check_route_solver(route: str, solver: str) -> None:
    """Raise :class:`~spherectl.exceptions.ParameterError` unless *route* (one of :data:`ROUTES`)
    takes *solver*."""
    if route not in ROUTES:
        raise ParameterError(f"route = {route!r} is not one of {', '.join(ROUTES)}{did_you_mean(str(route), ROUTES)}")
    if solver not in ROUTE_SOLVERS[route]:
        raise ParameterError(f"solver = {solver!r} is not allowed with route {route!r}: it takes "
                             f"{' or '.join(ROUTE_SOLVERS[route])}")




# ---------------------------------------------------------------------- limits
@dataclass(frozen=True)
class MpcLimits:
    """The limits an MPC honours (``math.inf``: none).

    Attributes
    ----------
    drive_torque, tilt_torque : float
        [N m] hard limits on ``|torque|``, > 0.
    drive_torque_rate, tilt_torque_rate : float
        [N m/s] hard limits on ``|d torque / dt|`` (per sample: ``rate * Ts``), > 0.
    tilt_deg : float
        [deg] hard limit on ``|tilt|`` (the mechanical tilt stop), in (0, 90] or inf.
    pendulum_pitch_deg : float
        [deg] hard limit on ``|pendulum_pitch|`` (how far the pendulum may swing from hanging),
        in (0, 180) or inf.
    lean_deg : float
        [deg] soft limit on ``|lean|``, > 0 or inf.
    lean_penalty_linear : float
        ``rho_1`` [1/rad per stage], >= 0: exact-penalty weight of the lean slack.
    lean_penalty_quadratic : float
        ``rho_2`` [1/rad^2 per stage], > 0: quadratic weight of the lean slack.
    state_penalty_linear : float
        ``sigma_1`` [1/rad per stage], > 0: exact-penalty weight of the tilt and pendulum-pitch
        slacks (module docstring); it must exceed the largest multiplier of those constraints for
        the solution to equal the hard-constrained one whenever that exists (with the Bryson
        weights of ``controllers/lqr_cruise.toml`` the tilt multiplier of a turn pressed against a
        2 deg limit is about 42, so the default 1000 is some twenty times larger; 1e4 and more
        slow OSQP's convergence by an order of magnitude without changing any solution).
    state_penalty_quadratic : float
        ``sigma_2`` [1/rad^2 per stage], > 0: quadratic weight of the tilt and pitch slacks.
    state_margin : float
        Fraction in [0, 0.5) by which the MPC tightens the hard state limits (tilt, pitch) and
        the soft lean limit against model error; the plant is judged against the untightened
        limits.
    """

    drive_torque: float
    tilt_torque: float
    drive_torque_rate: float = math.inf
    tilt_torque_rate: float = math.inf
    tilt_deg: float = math.inf
    pendulum_pitch_deg: float = math.inf
    lean_deg: float = math.inf
    lean_penalty_linear: float = 1000.0
    lean_penalty_quadratic: float = 10000.0
    state_margin: float = 0.05
    state_penalty_linear: float = 1000.0
    state_penalty_quadratic: float = 1000.0

    def __post_init__(self) -> None:
        for name, upper in (("drive_torque", math.inf), ("tilt_torque", math.inf), ("drive_torque_rate", math.inf),
                            ("tilt_torque_rate", math.inf), ("tilt_deg", 90.0), ("pendulum_pitch_deg", 180.0),
                            ("lean_deg", 90.0)):
            value = getattr(self, name)
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise ParameterError(f"limit {name} = {value!r} must be a number (inf: no limit)") from None
            if isinstance(value, bool) or math.isnan(v) or not v > 0 or (math.isfinite(v) and v > upper):
                raise ParameterError(f"limit {name} = {value!r} is not allowed: it must be > 0"
                                     + (f" and <= {upper:g}" if math.isfinite(upper) else "") + " (inf: no limit)")
            object.__setattr__(self, name, v)
        if not (math.isfinite(self.drive_torque) and math.isfinite(self.tilt_torque)):
            raise ParameterError(f"torque limits ({self.drive_torque!r}, {self.tilt_torque!r}) N m must be finite: "
                                 "the fallback is the LQR saturated at them")
        if not (math.isfinite(float(self.lean_penalty_linear)) and float(self.lean_penalty_linear) >= 0):
            raise ParameterError(f"lean_penalty_linear = {self.lean_penalty_linear!r} must be a finite number >= 0")
        if not (math.isfinite(float(self.lean_penalty_quadratic)) and float(self.lean_penalty_quadratic) > 0):
            raise ParameterError(f"lean_penalty_quadratic = {self.lean_penalty_quadratic!r} must be a finite "
                                 "number > 0")
        for name in ("state_penalty_linear", "state_penalty_quadratic"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
                raise ParameterError(f"{name} = {value!r} must be a finite number > 0 (the weight of the tilt and "
                                     "pendulum-pitch slacks; see spherectl.control.mpc.base)")
        if not (0.0 <= float(self.state_margin) < 0.5):
            raise ParameterError(f"state_margin = {self.state_margin!r} must lie in [0, 0.5)")

    @property
    def torque(self) -> np.ndarray:
        """``(drive, tilt)`` torque limits [N m]."""
        return np.array([self.drive_torque, self.tilt_torque])

    @property
    def torque_rate(self) -> np.ndarray:
        """``(drive, tilt)`` torque-rate limits [N m/s]."""
        return np.array([self.drive_torque_rate, self.tilt_torque_rate])

    def to_dict(self) -> dict:
        """Plain dict (``inf`` as the string ``"inf"``)."""
        return {f.name: ("inf" if math.isinf(getattr(self, f.name)) else getattr(self, f.name))
                for f in dataclasses.fields(self)}


# ---------------------------------------------------------------------- references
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


# ---------------------------------------------------------------------- logging
@dataclass(frozen=True)
class StepRecord:
    """One controller step.

    Attributes
    ----------
    time : float
        [s] simulation time of the step.
    solve_seconds : float
        Wall time of the optimisation (parameter updates, solver, reading the solution).
    solver_seconds : float
        The solver's own reported time (NaN when it reports none).
    status : str
        Solver status (``"optimal"``, ``"infeasible"``, ...).
    iterations : int
    fallback : bool
        Whether the step used the saturated LQR instead.
    reason : str
        Why it fell back (empty otherwise).
    state_slack : float
        [rad] the largest slack of the tilt and pendulum-pitch limits along the predicted horizon
        (0: the prediction honours the tightened hard limits; NaN on a fallback).
    """

    time: float
    solve_seconds: float
    solver_seconds: float
    status: str
    iterations: int
    fallback: bool
    reason: str = ""
    state_slack: float = 0.0


class SolveLog:
    """Per-step solve records of an MPC and their statistics.

    Parameters
    ----------
    sample_time : float
        [s] the controller's period, to count the steps whose solve took longer.
    """

    def __init__(self, sample_time: float):
        self.sample_time = float(sample_time)
        self.records: list[StepRecord] = []

    def append(self, record: StepRecord) -> None:
        """Add one step."""
        self.records.append(record)

    def clear(self) -> None:
        """Forget all steps."""
        self.records.clear()

    def __len__(self) -> int:
        return len(self.records)

    @property
    def fallbacks(self) -> list[StepRecord]:
        """The steps that fell back to the LQR."""
        return [r for r in self.records if r.fallback]

    def statistics(self) -> dict:
        """Solve-time statistics [s]: ``median``, ``p95``, ``max``, ``mean``, ``share_over_sample_period``
        (fraction of steps whose solve took longer than the sample time), ``steps``, ``fallbacks``,
        ``fallback_reasons`` (reason -> count), ``statuses`` (status -> count), ``median_iterations``,
        ``max_iterations``, ``max_state_slack_rad`` (largest tilt/pitch prediction slack of the solved
        steps) and ``steps_with_state_slack`` (solved steps whose slack exceeded 1e-6 rad)."""
        t = np.array([r.solve_seconds for r in self.records], dtype=float)
        it = np.array([r.iterations for r in self.records], dtype=float)
        reasons: dict[str, int] = {}
        statuses: dict[str, int] = {}
        for r in self.records:
            statuses[r.status] = statuses.get(r.status, 0) + 1
            if r.fallback:
                reasons[r.reason] = reasons.get(r.reason, 0) + 1
        if not len(t):
            return {"steps": 0, "fallbacks": 0, "median_s": math.nan, "p95_s": math.nan, "max_s": math.nan,
                    "mean_s": math.nan, "share_over_sample_period": math.nan, "sample_time_s": self.sample_time,
                    "fallback_reasons": {}, "statuses": {}, "median_iterations": math.nan, "max_iterations": 0,
                    "max_state_slack_rad": 0.0, "steps_with_state_slack": 0}
        slack = np.array([r.state_slack for r in self.records if not r.fallback], dtype=float)
        return {"steps": int(len(t)), "fallbacks": int(sum(r.fallback for r in self.records)),
                "median_s": float(np.median(t)), "p95_s": float(np.percentile(t, 95)), "max_s": float(np.max(t)),
                "mean_s": float(np.mean(t)), "share_over_sample_period": float(np.mean(t > self.sample_time)),
                "sample_time_s": self.sample_time, "fallback_reasons": reasons, "statuses": statuses,
                "median_iterations": float(np.median(it)), "max_iterations": int(np.max(it)),
                "max_state_slack_rad": float(np.max(slack)) if len(slack) else 0.0,
                "steps_with_state_slack": int(np.sum(slack > 1e-6))}


# ---------------------------------------------------------------------- model table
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


# ---------------------------------------------------------------------- shared stepping logic
class _MpcBase(Controller):
    """Measurement, references, integrator, fallback and logging shared by the linear and the
    nonlinear MPC (subclasses implement :meth:`_solve`)."""

    _heading_about_turn = True
    """Whether the prediction's heading state is a deviation about the first stage's turn (the linear
    model's) rather than the heading itself (the nonlinear model's)."""

    def __init__(self, schedule: GainSchedule, model: SphereModel, limits: MpcLimits, horizon: int):
        if model.spec.chart != "simulation" or model.spec.drive != "torque" or model.spec.tilt != "torque":
            raise ParameterError(f"an MPC needs the simulation chart with torque drive and tilt; got chart="
                                 f"{model.spec.chart!r}, drive={model.spec.drive!r}, tilt={model.spec.tilt!r}")
        if not isinstance(limits, MpcLimits):
            raise ParameterError(f"limits = {limits!r} must be an MpcLimits")
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or not 1 <= horizon <= 500:
            raise ParameterError(f"horizon = {horizon!r} must be an integer number of stages in [1, 500]")
        q, r = schedule.designs[0].weights.Q, schedule.designs[0].weights.R
        h = STATE_INDEX["heading_error"]
        if np.any(np.delete(q[h], h) != 0.0):
            raise ParameterError("the LQR weight Q couples heading_error with other states; the MPC fades the heading "
                                 "weight at low speed and needs the heading row and column of Q zero off the diagonal")
        ts = float(schedule.config.sample_time)
        qd = q * ts
        qd_rest = qd.copy()
        qd_rest[h, :] = 0.0
        qd_rest[:, h] = 0.0
        # stage cost |Wx (x - r)|^2 + (wh hw (heading - r_h))^2 + |Wu (u - u_r)|^2 (hw: the heading fade)
        self._wx = _sqrt_psd(qd_rest)
        self._wh = math.sqrt(qd[h, h])
        self._wu = _sqrt_psd(r * ts)
        self.schedule = schedule
        self.table = schedule.table()
        self.models = model_table(schedule)
        self.params = schedule.params
        self.limits = limits
        self.horizon = int(horizon)
        self.sample_time = float(self.table.sample_time)
        self._idx = _indices(model)
        self.log = SolveLog(self.sample_time)
        self.reset()

    def reset(self) -> None:
        """Zero the integrator, forget the held heading, the last input and the solve log."""
        self.integral = 0.0
        self._held_heading: float | None = None
        self._u_prev: np.ndarray | None = None
        self.log.clear()
        self._reset_solver()

    def _reset_solver(self) -> None:
        """Forget warm-start data (subclasses)."""

    # ------------------------------------------------------------------ references
    def _stage_references(self, t: float, reference) -> list[Reference]:
        ref = Reference.parse(reference)
        tab = self.table
        lo, hi = tab.speeds[0], tab.speeds[-1]
        if not (lo - 1e-9 <= ref.speed <= hi + 1e-9):
            raise ParameterError(f"reference speed {ref.speed!r} m/s is outside the schedule's grid [{lo:g}, {hi:g}] m/s")
        ts, n = self.sample_time, self.horizon
        if isinstance(ref, PreviewReference) and ref.preview is not None:
            stages = [ref] + [ref.at(t + k * ts) for k in range(1, n + 1)]
        else:
            stages = [Reference(ref.speed, None if ref.heading is None else ref.heading + ref.yaw_rate * k * ts,
                                ref.yaw_rate) for k in range(n + 1)]
        out = []
        for r in stages:
            v = min(max(r.speed, lo), hi)
            out.append(Reference(v, r.heading, r.yaw_rate))
        return out

    def _targets(self, stages: list[Reference], heading_now: float):
        """``(dev_offset_x0, u0, xref (10, N+1), uref (2, N), c (10, N), heading_ref0)``."""
        tab = self.table
        x0, u0 = tab.trim(stages[0].speed, stages[0].yaw_rate)
        if stages[0].heading is None:
            if self._held_heading is None:
                self._held_heading = heading_now
            h0 = self._held_heading
        else:
            h0 = stages[0].heading
        n = self.horizon
        xref, uref, c = np.zeros((N_STATES, n + 1)), np.zeros((N_INPUTS, n)), np.zeros((N_STATES, n))
        trims = {(stages[0].speed, stages[0].yaw_rate): (x0, u0)}  # stages mostly repeat a reference
        h_prev, h_acc = h0, 0.0
        for k, r in enumerate(stages):
            key = (r.speed, r.yaw_rate)
            if key not in trims:
                trims[key] = tab.trim(r.speed, r.yaw_rate)
            xk, uk = trims[key]
            xref[:, k] = xk - x0
            hk = h_prev if r.heading is None else r.heading
            h_acc += _wrap(hk - h_prev)
            h_prev = hk
            # the linear model's heading deviation is taken about the first stage's operating point,
            # a turn at its yaw rate: after k stages that turn alone has advanced the heading by
            # yaw_rate k Ts, which the target must not ask for a second time (it did: the
            # figure-eight's RMS heading error was 6.8 deg against the LQR's 2.4)
            xref[STATE_INDEX["heading_error"], k] = h_acc - (stages[0].yaw_rate * k * self.sample_time
                                                    if self._heading_about_turn else 0.0)
            xref[STATE_INDEX["speed_error_integral"], k] = 0.0
            if k < n:
                uref[:, k] = uk - u0
                c[STATE_INDEX["speed_error_integral"], k] = self.sample_time * (stages[0].speed - r.speed)
        return x0, u0, xref, uref, c, h0

    # ------------------------------------------------------------------ the step
    def __call__(self, t: float, x: np.ndarray, reference) -> np.ndarray:
        """Torques ``(drive_torque, tilt_torque)`` [N m] for the simulation-chart state *x*."""
        stages = self._stage_references(t, reference)
        m = _measure(np.asarray(x, dtype=float), self._idx, self.table.shell_radius)
        x0, u0, xref, uref, c, h0 = self._targets(stages, m["heading"])
        dev = np.array([m[s] if s in m else 0.0 for s in DESIGN_STATES]) - x0
        dev[STATE_INDEX["pendulum_pitch"]] = _wrap(dev[STATE_INDEX["pendulum_pitch"]])
        lim = self.table.heading_error_limit
        dev[STATE_INDEX["heading_error"]] = float(np.clip(_wrap(m["heading"] - h0), -lim, lim))
        # the LQR's heading-error limit holds along the horizon too: no stage target further than it
        # from the present heading (a previewed 90 deg heading step otherwise asks the prediction for
        # the whole step at once; the nonlinear MPC then turned hard enough to fall, measured)
        row = xref[STATE_INDEX["heading_error"]]
        xref[STATE_INDEX["heading_error"]] = dev[STATE_INDEX["heading_error"]] + np.clip(row - dev[STATE_INDEX["heading_error"]], -lim, lim)
        dev[STATE_INDEX["speed_error_integral"]] = self.integral
        speed = m["forward_speed"]
        u_prev = u0.copy() if self._u_prev is None else self._u_prev
        start = time.perf_counter()
        self._last_slack = 0.0
        try:
            u, status, iterations, solver_seconds = self._solve(t, speed, m, dev, x0, u0, xref, uref, c, u_prev)
            ok = status == "optimal" and u is not None and bool(np.all(np.isfinite(u)))
            reason = "" if ok else (f"solver status {status}" if status != "optimal" else "non-finite solution")
        except Exception as exc:  # any solver failure must not stop the loop: fall back, record why
            u, status, iterations, solver_seconds, ok = None, "error", 0, math.nan, False
            reason = f"solver error: {type(exc).__name__}: {exc}"[:300]
        elapsed = time.perf_counter() - start
        k = self.table.gain(speed)
        if ok:
            u_abs = u
        else:
            u_abs = u0 - k @ dev
        # saturation: torque limits, and the rate limits about the input applied last (for the
        # fallback this is the saturated LQR; for a solution only the rounding of the solver's tolerance)
        step_max = self.limits.torque_rate * self.sample_time
        u_abs = np.clip(u_abs, u_prev - step_max, u_prev + step_max) if self._u_prev is not None else u_abs
        u_abs = np.clip(u_abs, -self.limits.torque, self.limits.torque)
        self.log.append(StepRecord(float(t), elapsed, float(solver_seconds), status, int(iterations), not ok, reason,
                                   float(self._last_slack) if ok else math.nan))
        step = self.sample_time * (speed - stages[0].speed)
        # conditional integration against the unconstrained law: no integrator step that asks a torque
        # for more in the direction a limit already holds it back. The unconstrained law is the LQR
        # with the present integrator, u0 - K x_dev, which the MPC reproduces while no limit binds
        # (module docstring); where the applied torque falls short of it -- saturated, rate-limited,
        # or held back by the predicted pendulum-pitch or tilt limit -- integrating the speed error
        # further only winds the integrator up. (Torque saturation alone, the LQR's clamp rule, missed
        # the pitch limit: on the 1 -> 3 m/s step the pendulum sat at the 28.5 deg bound for 0.8 s,
        # the integrator gathered -0.6 m and the speed settled 0.034 m/s high, measured.) The
        # tolerance covers the solver's: OSQP at eps = 1e-4 leaves an active bound ~3e-4 N m inside it.
        limits = np.asarray(self.limits.torque, dtype=float)
        tolerance = 10.0 * float(getattr(self, "eps", 1e-6)) * np.maximum(1.0, limits)
        shortfall = (u0 - k @ dev) - u_abs
        push = -k[:, STATE_INDEX["speed_error_integral"]] * step
        held = (np.abs(shortfall) > tolerance) & (np.sign(push) == np.sign(shortfall)) & (push != 0.0)
        if np.any(held):
            step = 0.0
        self.integral += step
        self._u_prev = u_abs.copy()
        return u_abs

    def _solve(self, t, speed, m, dev, x0, u0, xref, uref, c, u_prev):  # pragma: no cover - abstract
        raise NotImplementedError

    def _tightened(self, deg: float) -> float:
        return math.radians(deg) * (1.0 - self.limits.state_margin) if math.isfinite(deg) else math.inf


# ---------------------------------------------------------------------- linear MPC
class LinearMpc(_MpcBase):
    """Constrained linear MPC (module docstring), behind the :class:`~spherectl.simulation.controller.Controller`
    interface.

    Parameters
    ----------
    schedule : GainSchedule
        The LQR schedule *at the MPC's sample time* (terminal cost ``P``, fallback gain ``K``,
        prediction models ``Ad``, ``Bd`` and the operating points).
    model : SphereModel
        The simulation-chart model it controls (torque drive and tilt).
    limits : MpcLimits
    horizon : int
        Stages ``N`` in [1, 500].
    route : str
        One of :data:`ROUTES` (default ``"condensed"``, the fastest).
    solver : str
        One the route takes (:data:`ROUTE_SOLVERS`): ``"daqp"`` for ``condensed``, ``"osqp"`` for
        ``osqp_direct``, ``"osqp"`` or ``"clarabel"`` for the cvxpy routes.
    eps : float
        Absolute and relative tolerance of OSQP (Clarabel: its gap tolerances), > 0. The default
        1e-4 is far inside the state margin (5 % of a 12 deg limit is 1e-2 rad) and the applied
        torques are clipped to their hard limits anyway; 1e-5 costs OSQP about twice the
        iterations when the limits bind (p95 solve 23-37 ms against 10-14 ms in the limit scenarios).
    max_iter : int
        Iteration limit of the solver, >= 1 (OSQP: ADMM iterations; DAQP: active-set changes).
    solver_options : dict, optional
        Further settings passed to the solver as they are (e.g. OSQP's ``rho``, ``scaling``).
    constraint_tail : int
        Route ``condensed`` only: stages in [0, 500] after the horizon on which the tilt, pitch and
        lean limits are also imposed, the LQR alone acting there (:mod:`spherectl.control.mpc.condensed`).

    Attributes
    ----------
    log : SolveLog
        One :class:`StepRecord` per call since :meth:`reset`.

    Examples
    --------
    >>> import dataclasses, spherectl as sc
    >>> cfg = dataclasses.replace(sc.load_lqr_config("controllers/lqr_cruise.toml"), sample_rate=50.0)
    >>> schedule = sc.design_schedule(sc.preset(), cfg)
    >>> model = sc.build_model(sc.ModelSpec(chart="simulation"))
    >>> mpc = sc.LinearMpc(schedule, model, sc.MpcLimits(10.0, 10.0), horizon=10)
    >>> x0 = sc.InitialCondition(speed=3.0, lean_deg=2.0).state(model, sc.preset())
    >>> u = mpc(0.0, x0, sc.Reference(3.0, 0.0))
    >>> mpc.log.records[0].status
    'optimal'
    """

    def __init__(self, schedule: GainSchedule, model: SphereModel, limits: MpcLimits, *, horizon: int = 30,
                 route: str = "condensed", solver: str = "daqp", eps: float = 1e-4, max_iter: int = 4000,
                 solver_options: dict | None = None, constraint_tail: int = 0):
        if route not in ROUTES:
            raise ParameterError(f"route = {route!r} is not one of {', '.join(ROUTES)}{did_you_mean(str(route), ROUTES)}")
        if solver not in SOLVERS:
            raise ParameterError(f"solver = {solver!r} is not one of {', '.join(SOLVERS)}"
                                 f"{did_you_mean(str(solver), SOLVERS)}")
        check_route_solver(route, solver)
        if isinstance(constraint_tail, bool) or not isinstance(constraint_tail, (int, np.integer)) \
                or not 0 <= constraint_tail <= 500:
            raise ParameterError(f"constraint_tail = {constraint_tail!r} must be an integer number of stages in [0, 500]")
        if constraint_tail and route != "condensed":
            raise ParameterError(f"constraint_tail = {constraint_tail} needs route 'condensed' (route = {route!r})")
        self.constraint_tail = int(constraint_tail)
        if not (isinstance(eps, (int, float)) and math.isfinite(eps) and eps > 0):
            raise ParameterError(f"eps = {eps!r} must be a finite number > 0")
        if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
            raise ParameterError(f"max_iter = {max_iter!r} must be an integer >= 1")
        self.route, self.solver, self.eps, self.max_iter = route, solver, float(eps), int(max_iter)
        self.solver_options = dict(solver_options or {})
        super().__init__(schedule, model, limits, horizon)
        self._problem = self._build() if route in ("cvxpy", "osqp_direct") else None
        self._direct = self._condensed = None

    # ------------------------------------------------------------------ problem
    def _build(self):
        import cvxpy as cp

        n, nx, nu = self.horizon, N_STATES, N_INPUTS
        lim = self.limits
        par = {
            "Acl": cp.Parameter((nx, nx), name="Acl"), "Bd": cp.Parameter((nx, nu), name="Bd"),
            "K": cp.Parameter((nu, nx), name="K"),
            "Lp": cp.Parameter((nx, nx), name="Lp"), "terminal_target": cp.Parameter(nx, name="terminal_target"),
            "x_init": cp.Parameter(nx, name="x_init"), "xref": cp.Parameter((nx, n), name="xref"),
            "uref": cp.Parameter((nu, n), name="uref"), "c": cp.Parameter((nx, n), name="c"),
            "heading_weight": cp.Parameter(nonneg=True, name="heading_weight"),
            "heading_target": cp.Parameter(n, name="heading_target"),
            "u_lo": cp.Parameter((nu, n), name="u_lo"), "u_hi": cp.Parameter((nu, n), name="u_hi"),
            "u_prev": cp.Parameter(nu, name="u_prev"),
        }
        # pre-stabilised prediction: u = -K x + v, v the decision (zero when the LQR is optimal)
        x, v = cp.Variable((nx, n + 1), name="x"), cp.Variable((nu, n), name="v")
        u = v - par["K"] @ x[:, :-1]
        cons = [x[:, 0] == par["x_init"], x[:, 1:] == par["Acl"] @ x[:, :-1] + par["Bd"] @ v + par["c"],
                u >= par["u_lo"], u <= par["u_hi"]]
        cost = (cp.sum_squares(self._wx @ (x[:, :-1] - par["xref"])) + cp.sum_squares(self._wu @ (u - par["uref"]))
                + cp.sum_squares(par["heading_weight"] * x[STATE_INDEX["heading_error"], :-1] - par["heading_target"])
                + cp.sum_squares(par["Lp"] @ x[:, n] - par["terminal_target"]))
        rate = lim.torque_rate * self.sample_time
        for j in range(nu):
            if math.isfinite(rate[j]):
                du = cp.hstack([u[j, :1] - par["u_prev"][j:j + 1], u[j, 1:] - u[j, :-1]]) if n > 1 else \
                    u[j, :1] - par["u_prev"][j:j + 1]
                cons += [du <= rate[j], du >= -rate[j]]
        slacks = []
        for name, deg in (("tilt", lim.tilt_deg), ("pendulum_pitch", lim.pendulum_pitch_deg)):
            if math.isfinite(deg):  # exact-penalty soft constraints (module docstring)
                p_lo, p_hi = cp.Parameter(n, name=f"{name}_lo"), cp.Parameter(n, name=f"{name}_hi")
                par[f"{name}_lo"], par[f"{name}_hi"] = p_lo, p_hi
                s = cp.Variable(n, name=f"{name}_slack")  # s >= 0 as a constraint: keeps the variable's id
                slacks.append(s)
                cons += [x[STATE_INDEX[name], 1:] >= p_lo - s, x[STATE_INDEX[name], 1:] <= p_hi + s, s >= 0]
                cost = cost + lim.state_penalty_linear * cp.sum(s) + lim.state_penalty_quadratic * cp.sum_squares(s)
        if math.isfinite(lim.lean_deg):
            s = cp.Variable(n, name="lean_slack")
            p_lo, p_hi = cp.Parameter(n, name="lean_lo"), cp.Parameter(n, name="lean_hi")
            par["lean_lo"], par["lean_hi"] = p_lo, p_hi
            cons += [x[STATE_INDEX["lean"], 1:] >= p_lo - s, x[STATE_INDEX["lean"], 1:] <= p_hi + s, s >= 0]
            cost = cost + lim.lean_penalty_linear * cp.sum(s) + lim.lean_penalty_quadratic * cp.sum_squares(s)
        problem = cp.Problem(cp.Minimize(cost), cons)
        if not problem.is_dpp():  # pragma: no cover - a modelling bug
            raise RuntimeError("the MPC problem is not DPP")
        self._slacks = slacks
        return problem, par, x, v

    def _reset_solver(self) -> None:
        """Forget the solver objects (and with them the warm start): rebuilt on the next step."""
        self._direct = self._condensed = None

    def _parameter_values(self, speed, dev, x0, u0, xref, uref, c, u_prev) -> dict:
        """Numeric values of every problem parameter, by name."""
        ad, bd, p, hw = self.models.at(speed)
        k = self.table.gain(speed)
        lp = _sqrt_psd(p)
        n = self.horizon
        w = hw * self._wh
        lim = self.limits.torque
        val = {"Acl": ad - bd @ k, "Bd": bd, "K": k, "Lp": lp, "terminal_target": lp @ xref[:, n], "x_init": dev,
               "xref": xref[:, :n], "uref": uref, "c": c, "heading_weight": np.array(w),
               "heading_target": w * xref[STATE_INDEX["heading_error"], :n],
               "u_lo": np.repeat((-lim - u0)[:, None], n, axis=1), "u_hi": np.repeat((lim - u0)[:, None], n, axis=1),
               "u_prev": u_prev - u0}
        for name, deg in (("tilt", self.limits.tilt_deg), ("pendulum_pitch", self.limits.pendulum_pitch_deg),
                          ("lean", self.limits.lean_deg)):
            if math.isfinite(deg):
                bound = self._tightened(deg)
                base = x0[STATE_INDEX[name]]  # absolute = first stage's operating point + deviation
                val[f"{name}_lo"] = np.full(n, -bound - base)
                val[f"{name}_hi"] = np.full(n, bound - base)
        return val

    def _solve(self, t, speed, m, dev, x0, u0, xref, uref, c, u_prev):
        values = self._parameter_values(speed, dev, x0, u0, xref, uref, c, u_prev)
        u_lqr = u0 - values["K"] @ dev  # u[0] = u0 - K x[0] + v[0]
        if self.route == "condensed":
            if self._condensed is None:
                self._condensed = CondensedQp(self, self.solver, iter_limit=self.max_iter, tail=self.constraint_tail)
            return self._condensed.solve(values, u_lqr)
        problem, par, x, v = self._build() if self.route == "cvxpy_rebuild" else self._problem
        if self.route == "osqp_direct":
            return self._solve_direct(problem, par, v, values, u_lqr)
        import cvxpy as cp

        for name, value in values.items():
            par[name].value = value
        if self.solver == "osqp":
            opts = dict(solver=cp.OSQP, eps_abs=self.eps, eps_rel=self.eps, max_iter=self.max_iter, polishing=False,
                        **self.solver_options)
        else:
            opts = dict(solver=cp.CLARABEL, tol_gap_abs=self.eps, tol_gap_rel=self.eps, tol_feas=self.eps,
                        max_iter=self.max_iter, **self.solver_options)
        problem.solve(warm_start=self.route == "cvxpy", **opts)
        stats = problem.solver_stats
        status = _STATUS.get(problem.status, problem.status)
        iters = int(stats.num_iters or 0) if stats is not None else 0
        solver_seconds = float(stats.solve_time) if stats is not None and stats.solve_time is not None else math.nan
        if status != "optimal" or v.value is None:
            return None, status, iters, solver_seconds
        self._last_slack = max((float(np.max(sl.value)) for sl in self._slacks), default=0.0)
        return u_lqr + v.value[:, 0], status, iters, solver_seconds

    def _solve_direct(self, problem, par, v, values, u_lqr):
        """cvxpy's compiled parameter-to-data map applied to the new parameters, OSQP updated in place."""
        if self._direct is None:
            self._direct = _DirectOsqp(problem, par, v, values, self)
        return self._direct.solve(values, u_lqr)


class _DirectOsqp:
    """OSQP fed from cvxpy's compiled problem data (its ``ParamConeProg``: the sparse map from
    the parameter vector to the constraint matrix, offsets and linear cost, as cvxpy 1.9 stores
    it), with a fixed sparsity pattern so that every step is ``update(q, l, u, Ax)`` and ``solve``.

    The map is built once: the nonzeros of cvxpy's ``[A | b]`` are labelled, the labels are
    carried through the conversion to OSQP's ``l <= A x <= u`` form, and every step multiplies
    cvxpy's reduced tensor by the parameter vector and scatters the values by label. The first
    step checks the result against cvxpy's own ``apply_parameters``.
    """

    def __init__(self, problem, par, v, values, mpc: "LinearMpc"):
        import cvxpy as cp
        import osqp
        import scipy.sparse as sp

        for name, value in values.items():
            par[name].value = value
        data, _, _ = problem.get_problem_data(cp.OSQP)
        pp = data["param_prob"]
        self.pp, self.n_eq, self.nvar = pp, int(data["dims"].zero), int(pp.x.size)
        self.cols = {name: (pp.param_id_to_col[p.id], p.size) for name, p in par.items()
                     if p.id in pp.param_id_to_col}  # a parameter no constraint uses is not in the data
        self.offset_col = pp.param_id_to_col[-1] if -1 in pp.param_id_to_col else pp.total_param_size
        off = pp.var_id_to_col[v.id]
        self.v_cols = slice(off, off + N_INPUTS)  # v[:, 0] (column-major: the first column's entries)
        self.slack_cols = [slice(pp.var_id_to_col[sl.id], pp.var_id_to_col[sl.id] + sl.size) for sl in mpc._slacks]
        self.mpc = mpc
        ra = pp.reduced_A
        ra.cache(keep_zeros=True)
        indices, indptr, shape = ra.problem_data_index
        nnz = len(indices)
        labels = sp.csc_matrix((np.arange(1, nnz + 1, dtype=float), indices, indptr), shape=shape)
        ne, n = self.n_eq, self.nvar
        af, b = labels[:, :n], np.asarray(labels[:, n].todense()).ravel()
        a = sp.vstack([af[:ne], -af[ne:]], format="csc")
        a.sort_indices()
        self.a_src = np.abs(a.data).astype(np.int64) - 1
        self.a_sign = np.sign(a.data)
        self.b_src = b.astype(np.int64) - 1  # -1: no entry (zero offset)
        self.m = shape[0]
        self.pattern = a
        self.q_tensor = sp.csr_matrix(pp.q)
        reduced_p = pp.reduced_P
        reduced_p.cache(keep_zeros=True)
        p_mat, _ = reduced_p.get_matrix_from_tensor(self._vector(values), with_offset=False)
        if sp.csr_matrix(reduced_p.reduced_mat)[:, :-1].nnz and pp.total_param_size:
            raise RuntimeError("the MPC's quadratic cost depends on parameters; the direct route expects it constant")
        ax, q, lo, hi = self._data(values)
        # check against cvxpy's own application of the parameters, once
        pq, q_ref, _, af_ref, bg_ref = pp.apply_parameters(quad_obj=True, keep_zeros=True)
        a_ref = sp.vstack([af_ref[:ne], -af_ref[ne:]], format="csc")
        mine = sp.csc_matrix((ax, a.indices, a.indptr), shape=a.shape)
        if abs(mine - a_ref).max() > 1e-9 * max(1.0, abs(a_ref).max()) or np.max(np.abs(q - q_ref)) > 1e-9 * max(
                1.0, np.max(np.abs(q_ref))) or np.max(np.abs(hi - np.concatenate([-bg_ref[:ne], bg_ref[ne:]]))) > 1e-9:
            raise RuntimeError("the direct OSQP data disagree with cvxpy's; this cvxpy version stores its compiled "
                               "problem differently: use route='cvxpy'")  # pragma: no cover
        self.solver = osqp.OSQP()
        mat = sp.csc_matrix((ax, a.indices, a.indptr), shape=a.shape)
        self.solver.setup(_csc32(sp.triu(sp.csc_matrix(pq), format="csc")), q, _csc32(mat), lo, hi, verbose=False,
                          eps_abs=mpc.eps, eps_rel=mpc.eps, max_iter=mpc.max_iter, polishing=False,
                          warm_starting=True, **mpc.solver_options)
        self.first = True

    def _vector(self, values) -> np.ndarray:
        vec = np.zeros(self.pp.total_param_size + 1)
        for name, (col, size) in self.cols.items():
            vec[col:col + size] = np.asarray(values[name], dtype=float).ravel(order="F")
        vec[self.offset_col] = 1.0
        return vec

    def _data(self, values):
        vec = self._vector(values)
        flat = self.pp.reduced_A.reduced_mat @ vec
        ax = self.a_sign * flat[self.a_src]
        b = np.where(self.b_src >= 0, flat[np.maximum(self.b_src, 0)], 0.0)
        ne = self.n_eq
        q = (self.q_tensor @ vec)[:self.nvar]
        lo = np.concatenate([-b[:ne], np.full(self.m - ne, -np.inf)])
        hi = np.concatenate([-b[:ne], b[ne:]])
        return ax, q, lo, hi

    def solve(self, values, u_lqr):
        """One step: new data in place, warm-started solve; ``(u, status, iterations, solver_seconds)``."""
        ax, q, lo, hi = self._data(values)
        if self.first:
            self.first = False
        elif np.array_equal(ax, self.ax_last):  # same model: no new factorisation
            self.solver.update(q=q, l=lo, u=hi)
        else:
            self.solver.update(q=q, l=lo, u=hi, Ax=ax)
        self.ax_last = ax
        res = self.solver.solve(raise_error=False)
        status = _OSQP_STATUS.get(res.info.status, res.info.status)
        if status != "optimal":
            return None, status, int(res.info.iter), float(res.info.run_time)
        sol = np.asarray(res.x)
        self.mpc._last_slack = max((float(np.max(sol[c])) for c in self.slack_cols), default=0.0)
        return u_lqr + sol[self.v_cols], status, int(res.info.iter), float(res.info.run_time)


_STATUS = {"optimal": "optimal", "optimal_inaccurate": "optimal_inaccurate", "infeasible": "infeasible",
           "infeasible_inaccurate": "infeasible_inaccurate", "unbounded": "unbounded"}
_OSQP_STATUS = {"solved": "optimal", "solved inaccurate": "optimal_inaccurate", "primal infeasible": "infeasible",
                "primal infeasible inaccurate": "infeasible_inaccurate", "dual infeasible": "unbounded",
                "maximum iterations reached": "max_iterations", "run time limit reached": "time_limit"}


def _csc32(m):
    """A CSC matrix with 32-bit indices (what OSQP's setup takes)."""
    import scipy.sparse as sp

    m = sp.csc_matrix(m)
    return sp.csc_matrix((m.data, m.indices.astype(np.int32), m.indptr.astype(np.int32)), shape=m.shape)


def _sqrt_psd(m: np.ndarray) -> np.ndarray:
    """``L`` with ``L' L = m`` for a symmetric positive semi-definite *m* (eigen-decomposition)."""
    w, v = np.linalg.eigh(0.5 * (m + m.T))
    return (v * np.sqrt(np.clip(w, 0.0, None))).T
