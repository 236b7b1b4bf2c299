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
(:attr:`~spherectl.control.mpc.records.StepRecord.state_slack`), so the use of the softening is visible.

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
``heading_error_limit`` from the present heading (the clip the LQR applies to its heading error). A :class:`~spherectl.control.mpc.prediction.PreviewReference` -- a ``Reference`` that also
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
``controllers/mpc_cruise.toml``: the QP formed for one model in whole arrays,
:mod:`spherectl.control.mpc.ldp_step`; median 0.9 ms at horizon 30 with limits binding at load 3.4,
``benchmarks/bench_step.py``); the sparse routes (:mod:`spherectl.control.mpc.sparse`): ``cvxpy`` -- the problem is written once in cvxpy with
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
(:class:`~spherectl.control.mpc.records.SolveLog`).
"""

from __future__ import annotations

import bisect
import math
import time

import numpy as np

from ...exceptions import ParameterError, did_you_mean
from ...model.sphere import SphereModel
from ...simulation.controller import Controller
from ...threads import one_blas_thread
from ..lqr import DESIGN_STATES, N_INPUTS, N_STATES, STATE_INDEX
from ..schedule import GainSchedule
from ..scheduled_lqr import Reference, measure_state, state_indices, wrap_angle
from .condensed import CondensedQp
from .ldp_step import StepValues
from .limits import MpcLimits
from .prediction import PreviewReference, model_table, sqrt_psd
from .records import SolveLog, StepRecord
from .sparse import DirectOsqp, SparseQp

_HEADING, _INTEGRAL, _PITCH = STATE_INDEX["heading_error"], STATE_INDEX["speed_error_integral"], STATE_INDEX["pendulum_pitch"]

__all__ = ["ROUTES", "SOLVERS", "ROUTE_SOLVERS", "check_route_solver", "MPC_ROUTES", "QP_SOLVERS", "LinearMpc"]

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
        self._wx = sqrt_psd(qd_rest)
        self._wh = math.sqrt(qd[h, h])
        self._wu = sqrt_psd(r * ts)
        self.schedule = schedule
        self.table = schedule.table()
        self.models = model_table(schedule)
        self.params = schedule.params
        self.limits = limits
        self.horizon = int(horizon)
        self.sample_time = float(self.table.sample_time)
        self._idx = state_indices(model)
        self.log = SolveLog(self.sample_time)
        self.reset()

    def reset(self) -> None:
        """Zero the integrator, forget the held heading, the last input and the solve log."""
        self.integral = 0.0
        self._held_heading: float | None = None
        self._u_prev: np.ndarray | None = None
        self._trims: dict = {}
        self.log.clear()
        self._reset_solver()

    def _reset_solver(self) -> None:
        """Forget warm-start data (subclasses)."""

    # ------------------------------------------------------------------ references
    def _stage_references(self, t: float, reference) -> list[Reference]:
        """The stage references ``0..N`` as :class:`Reference` objects (:meth:`_stages`)."""
        return [Reference(*stage) for stage in self._stages(t, reference)]

    def _stages(self, t: float, reference) -> list[tuple]:
        """The stage references ``0..N`` as ``(speed, heading, yaw_rate)``, the speed held inside the
        schedule's grid (tuples: the step makes ``N + 1`` of them)."""
        ref = Reference.parse(reference)
        tab = self.table
        lo, hi = tab.speeds[0], tab.speeds[-1]
        if not (lo - 1e-9 <= ref.speed <= hi + 1e-9):
            raise ParameterError(f"reference speed {ref.speed!r} m/s is outside the schedule's grid [{lo:g}, {hi:g}] m/s")
        ts, n = self.sample_time, self.horizon
        if isinstance(ref, PreviewReference) and ref.preview is not None:
            refs = [ref] + [ref.at(t + k * ts) for k in range(1, n + 1)]
            return [(min(max(r.speed, lo), hi), r.heading, r.yaw_rate) for r in refs]
        v, heading, yaw = min(max(ref.speed, lo), hi), ref.heading, ref.yaw_rate
        if heading is None:
            return [(v, None, yaw)] * (n + 1)
        return [(v, heading + yaw * k * ts, yaw) for k in range(n + 1)]

    def _targets(self, stages: list[tuple], heading_now: float):
        """``(dev_offset_x0, u0, xref (10, N+1), uref (2, N), c (10, N), heading_ref0)`` for the stage
        references *stages* (:meth:`_stages`)."""
        tab = self.table
        v0, head0, yaw0 = stages[0]
        x0, u0 = self._trim(v0, yaw0)
        if head0 is None:
            if self._held_heading is None:
                self._held_heading = heading_now
            h0 = self._held_heading
        else:
            h0 = head0
        n = self.horizon
        keys = [(v, yaw) for v, _, yaw in stages]
        c = np.zeros((N_STATES, n))
        if keys.count(keys[0]) == len(keys):
            # one reference over the horizon: every stage target is x0 - x0, u0 - u0 (exactly zero: the
            # trims are finite) and every offset Ts (v0 - v0) zero
            xref, uref = np.zeros((N_STATES, n + 1)), np.zeros((N_INPUTS, n))
        else:
            trims = {keys[0]: (x0, u0)}  # stages mostly repeat a reference
            for key in keys:
                if key not in trims:
                    trims[key] = tab.trim(*key)
            # whole arrays, the same element-wise differences as stage by stage
            xref = np.ascontiguousarray(np.array([trims[key][0] for key in keys]).T) - x0[:, None]
            uref = np.ascontiguousarray(np.array([trims[key][1] for key in keys[:n]]).reshape(n, N_INPUTS).T) - u0[:, None]
            c[_INTEGRAL] = [self.sample_time * (v0 - v) for v, _ in keys[:n]]
        heading = []
        h_prev, h_acc = h0, 0.0
        ts, pi, tau = self.sample_time, math.pi, 2.0 * math.pi
        for k, (_, hk, _) in enumerate(stages):
            if hk is None:
                hk = h_prev
            h_acc += float((hk - h_prev + pi) % tau - pi)  # wrap_angle(hk - h_prev)
            h_prev = hk
            # the linear model's heading deviation is taken about the first stage's operating point,
            # a turn at its yaw rate: after k stages that turn alone has advanced the heading by
            # yaw_rate k Ts, which the target must not ask for a second time (it did: the
            # figure-eight's RMS heading error was 6.8 deg against the LQR's 2.4)
            heading.append(h_acc - (yaw0 * k * ts if self._heading_about_turn else 0.0))
        xref[_HEADING] = heading
        xref[_INTEGRAL] = 0.0
        return x0, u0, xref, uref, c, h0

    def _trim(self, speed, yaw_rate) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`ScheduleTable.trim <spherectl.control.schedule.ScheduleTable.trim>` of the first stage's
        reference, kept per ``(speed, yaw_rate)`` (a reference holds for many steps), read-only."""
        cache = self._trims
        trim = cache.get((speed, yaw_rate))
        if trim is None:
            if len(cache) >= 256:
                cache.clear()
            trim = cache[(speed, yaw_rate)] = self.table.trim(speed, yaw_rate)
            for array in trim:
                array.flags.writeable = False
        return trim

    # ------------------------------------------------------------------ the step
    def __call__(self, t: float, x: np.ndarray, reference) -> np.ndarray:
        """Torques ``(drive_torque, tilt_torque)`` [N m] for the simulation-chart state *x*."""
        stages = self._stages(t, reference)
        m = measure_state(np.asarray(x, dtype=float), self._idx, self.table.shell_radius)
        x0, u0, xref, uref, c, h0 = self._targets(stages, m["heading"])
        dev = np.array([m[s] if s in m else 0.0 for s in DESIGN_STATES]) - x0
        dev[_PITCH] = wrap_angle(dev[_PITCH])
        lim = self.table.heading_error_limit
        dev_h = dev[_HEADING] = min(max(wrap_angle(m["heading"] - h0), -lim), lim)  # np.clip's min(max())
        # the LQR's heading-error limit holds along the horizon too: no stage target further than it
        # from the present heading (a previewed 90 deg heading step otherwise asks the prediction for
        # the whole step at once; the nonlinear MPC then turned hard enough to fall, measured)
        xref[_HEADING] = dev_h + np.minimum(np.maximum(xref[_HEADING] - dev_h, -lim), lim)
        dev[_INTEGRAL] = self.integral
        speed = m["forward_speed"]
        u_prev = u0.copy() if self._u_prev is None else self._u_prev
        start = time.perf_counter()
        self._last_slack = 0.0
        self._gain_now = None
        try:
            with one_blas_thread():  # the condensing's products are small: threads only wait (spherectl.threads)
                u, status, iterations, solver_seconds = self._solve(t, speed, m, dev, x0, u0, xref, uref, c, u_prev)
            ok = status == "optimal" and u is not None and bool(np.all(np.isfinite(u)))
            reason = "" if ok else (f"solver status {status}" if status != "optimal" else "non-finite solution")
        except Exception as exc:  # any solver failure must not stop the loop: fall back, record why
            u, status, iterations, solver_seconds, ok = None, "error", 0, math.nan, False
            reason = f"solver error: {type(exc).__name__}: {exc}"[:300]
        elapsed = time.perf_counter() - start
        # the gain at the measured speed: the one the solve interpolated there, if it did (the same
        # arithmetic as ScheduleTable.gain, LinearMpc._interpolated)
        known = self._gain_now
        k = known[1] if known is not None and known[0] == speed else self.table.gain(speed)
        unconstrained = u0 - k @ dev
        u_abs = u if ok else unconstrained
        # saturation: torque limits, and the rate limits about the input applied last (for the
        # fallback this is the saturated LQR; for a solution only the rounding of the solver's tolerance)
        step_max, torque, tolerance = self._saturation()
        if self._u_prev is not None:
            u_abs = np.minimum(np.maximum(u_abs, u_prev - step_max), u_prev + step_max)  # np.clip's min(max())
        u_abs = np.minimum(np.maximum(u_abs, -torque), torque)
        self.log.append(StepRecord(float(t), elapsed, float(solver_seconds), status, int(iterations), not ok, reason,
                                   float(self._last_slack) if ok else math.nan))
        step = self.sample_time * (speed - stages[0][0])
        # conditional integration against the unconstrained law: no integrator step that asks a torque
        # for more in the direction a limit already holds it back. The unconstrained law is the LQR
        # with the present integrator, u0 - K x_dev, which the MPC reproduces while no limit binds
        # (module docstring); where the applied torque falls short of it -- saturated, rate-limited,
        # or held back by the predicted pendulum-pitch or tilt limit -- integrating the speed error
        # further only winds the integrator up. (Torque saturation alone, the LQR's clamp rule, missed
        # the pitch limit: on the 1 -> 3 m/s step the pendulum sat at the 28.5 deg bound for 0.8 s,
        # the integrator gathered -0.6 m and the speed settled 0.034 m/s high, measured.) The
        # tolerance covers the solver's: OSQP at eps = 1e-4 leaves an active bound ~3e-4 N m inside it.
        # (Per input, in floats: |shortfall| > tolerance and the integrator's push of the same sign.)
        for short, push_k, tol in zip((unconstrained - u_abs).tolist(), (-k[:, _INTEGRAL] * step).tolist(), tolerance):
            if abs(short) > tol and ((push_k > 0.0 and short > 0.0) or (push_k < 0.0 and short < 0.0)):
                step = 0.0
                break
        self.integral += step
        self._u_prev = u_abs.copy()
        return u_abs

    def _saturation(self) -> tuple:
        """``(rate step Ts * rate limit, torque limit, the integrator's tolerance per input)`` for the
        present limits and ``eps`` (made again when either changes)."""
        eps = float(getattr(self, "eps", 1e-6))
        kept = getattr(self, "_saturation_kept", None)
        if kept is None or kept[0] is not self.limits or kept[1] != eps or kept[2] != self.sample_time:
            limits = np.asarray(self.limits.torque, dtype=float)
            kept = self._saturation_kept = (self.limits, eps, self.sample_time, (
                self.limits.torque_rate * self.sample_time, self.limits.torque,
                (10.0 * eps * np.maximum(1.0, limits)).tolist()))
        return kept[3]

    def _solve(self, t, speed, m, dev, x0, u0, xref, uref, c, u_prev):  # pragma: no cover - abstract
        raise NotImplementedError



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
    model_quantum : float
        Route ``condensed`` only: [m/s] in [0, 1]. 0 (default) predicts with the model interpolated at
        the measured speed and condenses the QP afresh every step. ``q > 0`` predicts with the model
        at the nearest multiple of ``q`` (the schedule's interpolation there) and keeps the condensed
        matrices of each multiple (:meth:`~spherectl.control.mpc.condensed.CondensedQp.data`), so a
        step only forms the gradient and the bounds; the model then differs from the measured speed's
        by at most ``q / 2`` of interpolation (0.01 m/s: median step 2.2x faster than the default at
        horizon 30, ``benchmarks/bench_step.py --only mpc``). At multiples of ``q`` the QP is the default's.

    Attributes
    ----------
    log : SolveLog
        One :class:`~spherectl.control.mpc.records.StepRecord` per call since :meth:`reset`.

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
                 solver_options: dict | None = None, constraint_tail: int = 0, model_quantum: float = 0.0):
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
        if isinstance(model_quantum, bool) or not isinstance(model_quantum, (int, float)) \
                or not (math.isfinite(model_quantum) and 0.0 <= model_quantum <= 1.0):
            raise ParameterError(f"model_quantum = {model_quantum!r} must be a speed in [0, 1] m/s (0: the model at "
                                 "the measured speed)")
        if model_quantum and route != "condensed":
            raise ParameterError(f"model_quantum = {model_quantum} needs route 'condensed' (route = {route!r})")
        self.model_quantum = float(model_quantum)
        self._models_by_key: dict = {}
        self._step_models: dict = {}
        self._grid = None
        self._matrix_cache: dict = {}
        if not (isinstance(eps, (int, float)) and math.isfinite(eps) and eps > 0):
            raise ParameterError(f"eps = {eps!r} must be a finite number > 0")
        if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
            raise ParameterError(f"max_iter = {max_iter!r} must be an integer >= 1")
        self.route, self.solver, self.eps, self.max_iter = route, solver, float(eps), int(max_iter)
        self.solver_options = dict(solver_options or {})
        super().__init__(schedule, model, limits, horizon)
        self._sparse = SparseQp(self) if route in ("cvxpy", "osqp_direct") else None
        self._direct = self._condensed = None

    def _reset_solver(self) -> None:
        """Forget the solver objects (and with them the warm start): rebuilt on the next step."""
        self._direct = self._condensed = None

    def _prediction_model(self, speed):
        """``(Acl, Bd, K, Lp, w, key)`` the prediction uses at the measured *speed* [m/s]: at that speed
        itself (``key`` None), or with :attr:`model_quantum` at the nearest multiple of it, computed
        once per multiple (``key`` the multiple's index, which also names the condensed matrices)."""
        q = self.model_quantum
        if q == 0.0:
            ad, bd, p, hw = self.models.at(speed)
            k = self.table.gain(speed)
            return ad - bd @ k, bd, k, sqrt_psd(p), hw * self._wh, None
        key = int(round(float(speed) / q))
        model = self._models_by_key.get(key)
        if model is None:
            at = key * q
            ad, bd, p, hw = self.models.at(at)
            k = self.table.gain(at)
            model = self._models_by_key[key] = (ad - bd @ k, bd, k, sqrt_psd(p), hw * self._wh, key)
        return model

    def _parameter_values(self, speed, dev, x0, u0, xref, uref, c, u_prev) -> dict:
        """Numeric values of every problem parameter, by name."""
        acl, bd, k, lp, w, self._model_key = self._prediction_model(speed)
        n = self.horizon
        lim = self.limits.torque
        val = {"Acl": acl, "Bd": bd, "K": k, "Lp": lp, "terminal_target": lp @ xref[:, n], "x_init": dev,
               "xref": xref[:, :n], "uref": uref, "c": c, "heading_weight": np.array(w),
               "heading_target": w * xref[STATE_INDEX["heading_error"], :n],
               "u_lo": np.repeat((-lim - u0)[:, None], n, axis=1), "u_hi": np.repeat((lim - u0)[:, None], n, axis=1),
               "u_prev": u_prev - u0}
        for name, deg in (("tilt", self.limits.tilt_deg), ("pendulum_pitch", self.limits.pendulum_pitch_deg),
                          ("lean", self.limits.lean_deg)):
            if math.isfinite(deg):
                bound = self.limits.tightened(deg)
                base = x0[STATE_INDEX[name]]  # absolute = first stage's operating point + deviation
                val[f"{name}_lo"] = np.full(n, -bound - base)
                val[f"{name}_hi"] = np.full(n, bound - base)
        return val

    def _condensed_qp(self) -> CondensedQp:
        """The condensed route's QP (made on the first step and after a reset)."""
        if self._condensed is None:
            self._condensed = CondensedQp(self, self.solver, iter_limit=self.max_iter, tail=self.constraint_tail)
            self._condensed.matrix_cache = self._matrix_cache  # kept over resets: a model's matrices stay valid
            self._soft_bounds = np.array([self.limits.tightened(getattr(self.limits, f"{name}_deg"))
                                          for name, *_ in self._condensed.soft])
            self._soft_states = np.array([idx for _, idx, *_ in self._condensed.soft], dtype=int)
            self._soft_names = [name for name, *_ in self._condensed.soft]
        return self._condensed

    def _step_model(self, speed):
        """``(Acl, Bd, K, P, w, key)``: :meth:`_prediction_model` with the terminal cost ``P`` itself, as
        the structured step takes it (no ``Lp``)."""
        q = self.model_quantum
        key = None if q == 0.0 else int(round(float(speed) / q))
        model = self._step_models.get(key) if key is not None else None
        if model is None:
            ad, bd, p, hw, k = self._interpolated(speed if key is None else key * q)
            model = (ad - bd @ k, bd, k, p, hw * self._wh, key)
            if key is not None:
                self._step_models[key] = model
        return model

    def _interpolated(self, speed):
        """``(Ad, Bd, P, heading_weight, K)`` at *speed*, interpolated as :meth:`ModelTable.at
        <spherectl.control.mpc.prediction.ModelTable.at>` and :meth:`ScheduleTable.gain
        <spherectl.control.schedule.ScheduleTable.gain>` interpolate them (the same arithmetic, on one
        stacked table)."""
        grid = self._grid
        if grid is None:
            mt = self.models
            grid = self._grid = (mt.speeds.tolist(), np.concatenate([mt.Ad, mt.Bd, mt.P], axis=2),
                                 np.array(self.table.K_discrete, dtype=float), mt.heading_weight.tolist())
        speeds, stacked, gains, hws = grid
        v = min(max(float(speed), speeds[0]), speeds[-1])
        i = min(max(bisect.bisect_right(speeds, v) - 1, 0), len(speeds) - 2)
        s = (v - speeds[i]) / (speeds[i + 1] - speeds[i])
        mix = (1.0 - s) * stacked[i] + s * stacked[i + 1]
        nx = N_STATES
        return (mix[:, :nx], mix[:, nx:nx + N_INPUTS], mix[:, nx + N_INPUTS:], (1.0 - s) * hws[i] + s * hws[i + 1],
                (1.0 - s) * gains[i] + s * gains[i + 1])

    def _step_values(self, speed, dev, x0, u0, xref, uref, c, u_prev) -> StepValues:
        """:meth:`_parameter_values` for the condensed route's whole-array step
        (:class:`~spherectl.control.mpc.ldp_step.StepValues`): the terminal cost as ``P``, the bounds as
        one column a limit; ``Lp`` and the per-stage arrays made only if a route reads them."""
        acl, bd, k, p, w, key = self._step_model(speed)
        n = self.horizon
        lim = self.limits.torque
        base = x0[self._soft_states]  # absolute = first stage's operating point + deviation
        names = self._soft_names
        return StepValues(
            {"Acl": acl, "Bd": bd, "K": k, "P": p, "x_init": dev, "xref": xref[:, :n], "xref_end": xref[:, n],
             "uref": uref, "c": c, "heading_weight": w, "heading_target": w * xref[STATE_INDEX["heading_error"], :n],
             "u_prev": u_prev - u0, "model_key": key},
            n, -lim - u0, lim - u0, names, -self._soft_bounds - base, self._soft_bounds - base)

    def _solve(self, t, speed, m, dev, x0, u0, xref, uref, c, u_prev):
        if self.route == "condensed" and self._condensed_qp().structured:
            values = self._step_values(speed, dev, x0, u0, xref, uref, c, u_prev)
            if values["model_key"] is None:  # K interpolated at the measured speed, as ScheduleTable.gain does
                self._gain_now = (speed, values["K"])
            return self._condensed.solve(values, u0 - values["K"] @ dev)  # u[0] = u0 - K x[0] + v[0]
        values = self._parameter_values(speed, dev, x0, u0, xref, uref, c, u_prev)
        u_lqr = u0 - values["K"] @ dev  # u[0] = u0 - K x[0] + v[0]
        if self.route == "condensed":
            values["model_key"] = self._model_key  # names the condensed matrices (None: condense afresh)
            return self._condensed_qp().solve(values, u_lqr)
        if self.route == "osqp_direct":
            if self._direct is None:
                self._direct = DirectOsqp(self._sparse, values)
            return self._direct.solve(values, u_lqr)
        qp = SparseQp(self) if self.route == "cvxpy_rebuild" else self._sparse
        return qp.solve(values, u_lqr, warm_start=self.route == "cvxpy")
