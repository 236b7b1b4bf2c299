"""Nonlinear simulation of the simulation-chart model: adaptive integration, inputs, events.

:class:`Simulator` integrates a simulation-chart model (quaternion attitude: no singular
configuration, so a run can follow the axle flipping end over end) with CVODES (Adams or BDF,
user tolerances) on CasADi's compiled C code, or with CasADi's fixed-step RK4 (for convergence
studies). Inputs are

* constant torques (the thesis's case),
* a function of time ``u(t)`` (integrated by scipy's ``solve_ivp`` with the compiled right-hand
  side and its exact Jacobian, so the input is followed exactly, not sampled), or
* a :class:`~spherectl.simulation.controller.Controller` called every ``sample_time`` seconds, its output
  held between calls (zero-order hold) while the plant integrates adaptively over each sample.

Events end (or, with ``stop_at_events=False``, only mark) a run: the axle past a lean limit,
the pendulum swung past a limit from hanging. Integrator failure and a non-finite state end it
too. A run always returns a :class:`~spherectl.simulation.trajectory.Trajectory` with a ``status``
(``"completed"``, ``"event"`` or ``"failed"``) and a ``reason``; a failed run keeps the
trajectory up to the failure. Event times are located by bisection on the integrated state to
``event_time_tolerance``.

How it is fast: the right-hand side (with its exact Jacobian, which CVODES needs for its
Newton iterations) is generated as C, compiled once per joint configuration and cached on disk
(``$SPHERECTL_CACHE``, see :mod:`spherectl.model.codegen`); the integrators are called through
CasADi's buffer interface; time is scaled (``dx/ds = tau f(x)`` over ``s`` in [0, 1]) so one
compiled integrator serves every step length.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np

from ..exceptions import SimulationError, did_you_mean
from ..model.codegen import CompilerNotFoundError, Evaluator, compile_functions
from ..model.params import PARAM_NAMES, RobotParams
from ..model.sphere import SphereModel
from ..progress import progress_bar
from .controller import Controller
from .trajectory import Event, Trajectory

_NP = len(PARAM_NAMES)  # length of the robot parameter vector p

__all__ = ["SimulationOptions", "Simulator", "METHODS", "COMPILE_FLAGS"]

METHODS: tuple[str, ...] = ("adams", "bdf", "rk4", "lsoda", "radau", "dop853")
"""``adams``/``bdf``: CVODES; ``rk4``: fixed-step classical Runge-Kutta (order 4); ``lsoda``,
``radau``, ``dop853``: scipy ``solve_ivp`` (the only ones for inputs given as functions of time)."""

COMPILE_FLAGS: tuple[str, ...] = ("-O2",)
"""C compiler flags for the simulator's right-hand side (-O2: compiles in about half the time
of -O3 -march=native and runs as fast, measured on the nutation scenario)."""

_SCIPY_METHODS = {"lsoda": "LSODA", "radau": "Radau", "dop853": "DOP853"}


@dataclass(frozen=True)
class SimulationOptions:
    """How to integrate (every field has a unit and a range; invalid values raise).

    Attributes
    ----------
    method : str
        One of :data:`METHODS`. Default ``"adams"``: the model is not stiff at thesis
        parameters, and Adams with functional iteration needs no Jacobian factorisations.
    rtol, atol : float
        Relative and absolute tolerances of the adaptive methods, > 0.
    output_step : float
        [s] spacing of the recorded samples (with a controller: its sample time if smaller).
    rk4_substeps : int
        RK4 steps per output step (``rk4`` only), >= 1.
    lean_limit_deg : float or None
        [deg] event when ``|lean|`` (axle elevation) exceeds it, in (0, 90); ``None``: none.
    pendulum_limit_deg : float or None
        [deg] event when the pendulum swings further than this from hanging straight down, in
        (0, 180); ``None``: none. 90 is "above horizontal", past which a drive torque larger
        than ``Mp g d`` swings it over the top.
    tilt_stop_events : bool
        Events ``tilt_stop_upper`` / ``tilt_stop_lower`` when the tilt enters an end stop
        (``tilt_upper`` / ``tilt_lower`` of the robot, which act only when ``tilt_stop_stiffness``
        > 0; the stop itself is a stiff, damped spring in the model, not an impact map, so the run
        can go on through the contact with ``stop_at_events=False``). Off by default.
    stop_at_events : bool
        End the run at the first event (status ``"event"``); else record events and go on.
    event_time_tolerance : float
        [s] bisection tolerance of event times, > 0.
    max_steps : int
        Most internal steps of CVODES per integrator call (an output step, a controller sample or
        a chunk of up to 100 output steps), >= 1; past it the run fails with CV_TOO_MUCH_WORK.
    compiled : bool
        Use compiled C (falls back to CasADi's virtual machine, and says so in the
        trajectory's metadata, when no C compiler is found).
    """

    method: str = "adams"
    rtol: float = 1e-8
    atol: float = 1e-8
    output_step: float = 0.01
    rk4_substeps: int = 4
    lean_limit_deg: float | None = None
    pendulum_limit_deg: float | None = None
    tilt_stop_events: bool = False
    stop_at_events: bool = True
    event_time_tolerance: float = 1e-9
    max_steps: int = 100_000
    compiled: bool = True

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise SimulationError(f"method = {self.method!r} is not a method{did_you_mean(self.method, METHODS)}; "
                                  f"methods: {', '.join(METHODS)}")
        for name in ("rtol", "atol", "output_step", "event_time_tolerance"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise SimulationError(f"{name} = {value!r} must be a finite number > 0")
        if not (isinstance(self.max_steps, int) and self.max_steps >= 1):
            raise SimulationError(f"max_steps = {self.max_steps!r} must be an integer >= 1")
        if not (isinstance(self.rk4_substeps, int) and self.rk4_substeps >= 1):
            raise SimulationError(f"rk4_substeps = {self.rk4_substeps!r} must be an integer >= 1")
        for name, upper in (("lean_limit_deg", 90.0), ("pendulum_limit_deg", 180.0)):
            value = getattr(self, name)
            if value is not None and not (0.0 < value < upper):
                raise SimulationError(f"{name} = {value!r} must lie in (0, {upper:g}) degrees, or be None")


@dataclass
class _Run:
    """Samples collected during one run."""

    t: list = field(default_factory=list)
    x: list = field(default_factory=list)
    u: list = field(default_factory=list)
    events: list = field(default_factory=list)
    status: str = "completed"
    reason: str = ""


class Simulator:
    """Simulate a simulation-chart model at fixed parameters (see the module docstring).

    Parameters
    ----------
    model : SphereModel
        Built with ``ModelSpec(chart="simulation", ...)``.
    params : RobotParams
    constants : dict or array_like, optional
        Joint constants (``model.constant_names``: lock angles [rad], servo gains), as a dict
        by name or a vector.
    options : SimulationOptions

    Examples
    --------
    >>> import spherectl as sc
    >>> model = sc.build_model(sc.ModelSpec(chart="simulation", tilt="locked"))
    >>> sim = sc.Simulator(model, sc.preset(), {"tilt_lock_angle": 0.0})
    >>> x0 = sc.InitialCondition(lean_deg=1.0).state(model, sc.preset())
    >>> traj = sim.run(x0, 1.0, inputs=[-10.0])
    >>> traj.status, round(float(traj.t[-1]), 6)
    ('completed', 1.0)
    """

    def __init__(self, model: SphereModel, params: RobotParams, constants=None, *,
                 options: SimulationOptions = SimulationOptions()):
        if model.spec.chart != "simulation":
            raise SimulationError(f"the simulator integrates the simulation chart (quaternions, no "
                                  f"singularity); got chart={model.spec.chart!r}")
        self.model, self.params, self.options = model, params, options
        self.constants = _constant_vector(model, constants)
        self._nu = len(model.inputs)
        self._pvec = params.to_vector()
        self._dae, self.evaluation = _dae_function(model, options.compiled)
        self._steppers: dict = {}
        self._quat = model.index("quat_w")
        self._drive = model.index("drive_angle") if model.spec.drive != "locked" else None
        self._tilt = model.index("tilt") if model.spec.tilt != "locked" else None
        names = model.constant_names
        self._drive_lock = self.constants[names.index("drive_lock_angle")] if self._drive is None else None
        self._tilt_lock = self.constants[names.index("tilt_lock_angle")] if self._tilt is None else None

    # ------------------------------------------------------------------ public
    def run(self, x0, duration: float, inputs=None, *, reference=None, progress: bool = False,
            metadata: dict | None = None) -> Trajectory:
        """Simulate from state *x0* for *duration* seconds.

        Parameters
        ----------
        x0 : array_like
            Initial simulation-chart state (e.g. from :meth:`InitialCondition.state`).
        duration : float
            [s], > 0.
        inputs : None, array_like, callable or Controller
            ``None``: zero inputs; an array: constant inputs (``model.input_names``); a callable
            ``u(t)``: inputs as a function of time; a :class:`Controller`: called every
            ``sample_time`` with ``(t, x, reference)``, zero-order hold in between.
        reference : optional
            Passed to the controller (a constant, or a callable of time).
        progress : bool
            Show progress if the run takes longer than two seconds (a tqdm bar on a terminal,
            plain lines otherwise: :func:`spherectl.progress.progress_bar`).
        metadata : dict, optional
            Extra entries for the trajectory's metadata (scenario name, initial condition, ...).

        Returns
        -------
        Trajectory
            Always; check ``status`` and ``reason``.
        """
        x0 = np.asarray(x0, dtype=float).ravel()
        self.model.check_vectors(x0, np.zeros(self._nu), self.constants)
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise SimulationError(f"duration = {duration!r} s must be a finite number > 0")
        if not np.all(np.isfinite(x0)):
            raise SimulationError(f"the initial state has non-finite entries: {x0.tolist()}")
        run = _Run()
        start = time.perf_counter()
        bar = progress_bar(float(duration), desc="simulate", unit="s simulated", delay=2.0, disable=not progress,
                           bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s simulated [{elapsed}]")
        self._events, self._g_at = self._event_functions(), (None, ())
        try:
            active = [name for (name, _), g in zip(self._events, self._event_values(x0)) if g >= 0.0]
            if active:
                raise SimulationError(f"the initial state is already past the event {active[0]!r}: "
                                      f"{self._event_text(active[0])}")
            if isinstance(inputs, Controller):
                kind = f"controller {type(inputs).__name__} at {1.0 / inputs.sample_time:g} Hz"
                self._run_controller(run, x0, duration, inputs, reference, bar)
            elif callable(inputs):
                kind = "function of time"
                self._run_scipy(run, x0, duration, inputs, bar)
            else:
                u = np.zeros(self._nu) if inputs is None else np.asarray(inputs, dtype=float).ravel()
                self.model.check_vectors(x0, u, self.constants)
                kind = "constant"
                if self.options.method in _SCIPY_METHODS:
                    self._run_scipy(run, x0, duration, lambda t: u, bar)
                else:
                    self._run_constant(run, x0, duration, u, bar)
        finally:
            bar.close()
        wall = time.perf_counter() - start
        meta = {"input_kind": kind, "evaluation": self.evaluation, "wall_seconds": wall,
                "options": {k: getattr(self.options, k) for k in self.options.__dataclass_fields__}}
        meta.update(metadata or {})
        return Trajectory(spec=self.model.spec, params=self.params, constants=self.constants,
                          t=np.asarray(run.t), x=np.vstack(run.x), u=np.vstack(run.u).reshape(len(run.t), self._nu),
                          status=run.status, reason=run.reason or "ran to the end", events=run.events,
                          metadata=meta)

    # ------------------------------------------------------------------ loops
    def _run_constant(self, run: _Run, x0, duration, u, bar) -> None:
        dt = self.options.output_step
        n_total = max(1, int(math.ceil(duration / dt - 1e-9)))
        h = duration / n_total
        chunk = self._stepper(min(n_total, 100))
        single = self._stepper(1)
        self._record(run, 0.0, x0, u)
        k, x = 0, x0
        while k < n_total:
            n = min(chunk.n, n_total - k)
            stepper = chunk if n == chunk.n else self._stepper(n)
            try:
                xs = stepper(x, u, self.constants, h, self._pvec)
            except RuntimeError:
                xs = None
            if xs is None:  # retry sample by sample, keeping all that integrates
                for j in range(n):
                    if not self._advance(run, single, x, u, h, (k + 1) * h):
                        return
                    x, k = run.x[-1], k + 1
                continue
            for j in range(n):
                if not self._accept(run, single, x, u, h, xs[j], (k + j + 1) * h):
                    return
                x = xs[j]
            k += n
            bar.update(n * h)

    def _run_controller(self, run: _Run, x0, duration, controller: Controller, reference, bar) -> None:
        ts = float(controller.sample_time)
        if not (math.isfinite(ts) and ts > 0):
            raise SimulationError(f"controller sample_time = {ts!r} s must be a finite number > 0")
        n_total = max(1, int(round(duration / ts)))
        sub = max(1, int(round(ts / self.options.output_step))) if ts > self.options.output_step else 1
        h = ts / sub
        stepper = self._stepper(sub)
        single = self._stepper(1)
        controller.reset()
        x, t = x0, 0.0
        for k in range(n_total):
            t = k * ts
            ref = reference(t) if callable(reference) else reference
            jumped = controller.plant_disturbance(t, x)
            if jumped is not None:  # a state jump between samples (recorded as the state at t)
                x = np.asarray(jumped, dtype=float).ravel()
                if run.t:
                    run.x[-1] = x
            u = np.asarray(controller(t, x, ref), dtype=float).ravel()
            # u.u is finite for a finite u unless it overflows (then the element-wise check decides), as for x
            if u.size != self._nu or (not math.isfinite(u.dot(u)) and not np.isfinite(u).all()):
                run.status, run.reason = "failed", (f"controller returned {u.tolist()} at t = {t:.6g} s: expected "
                                                    f"{self._nu} finite values {self.model.input_names}")
                if not run.t:
                    self._record(run, t, x, np.zeros(self._nu))
                return
            if k == 0:
                self._record(run, 0.0, x, u)
            else:
                run.u[-1] = u  # the sample at t holds the input applied from t on
            try:
                xs = stepper(x, u, self.constants, h, self._pvec)
            except RuntimeError as exc:
                run.status, run.reason = "failed", f"integrator failure after t = {t:.6g} s: {_short(exc)}"
                return
            for j in range(sub):
                if not self._accept(run, single, x, u, h, xs[j], t + (j + 1) * h if j + 1 < sub else (k + 1) * ts):
                    return
                x = xs[j]
            bar.update(ts)

    def _run_scipy(self, run: _Run, x0, duration, u_of_t: Callable, bar) -> None:
        method = self.options.method if self.options.method in _SCIPY_METHODS else "lsoda"
        ev = Evaluator(self.model, self.params, self.constants, compiled=self.options.compiled
                       and self.evaluation == "compiled C")

        def u_at(t):
            u = np.asarray(u_of_t(t), dtype=float).ravel()
            if u.size != self._nu:
                raise SimulationError(f"the input function returned {u.size} values at t = {t:g} s; the model "
                                      f"takes {self._nu}: {self.model.input_names}")
            return u

        events = self._scipy_events()
        n = max(1, int(math.ceil(duration / self.options.output_step - 1e-9)))
        t_eval = np.linspace(0.0, duration, n + 1)
        from scipy.integrate import solve_ivp  # heavy (0.3 s to import): only for inputs as functions of time

        sol = solve_ivp(lambda t, x: ev.xdot(x, u_at(t)), (0.0, duration), x0, method=_SCIPY_METHODS[method],
                        t_eval=t_eval, rtol=self.options.rtol, atol=self.options.atol,
                        jac=None if method == "dop853" else (lambda t, x: ev.jacobian(x, u_at(t))[0]),
                        events=[e for e, _ in events] or None)
        for tk, xk in zip(sol.t, sol.y.T):
            self._record(run, float(tk), xk, u_at(tk))
        for (_, name), times, states in zip(events, sol.t_events or [], sol.y_events or []):
            for te, xe in zip(times, states):
                run.events.append(Event(name, float(te), self._event_text(name)))
        run.events.sort(key=lambda e: e.time)
        if sol.status == 1 and self.options.stop_at_events:
            first = run.events[0]
            xe = [xe for (_, nm), ts_, ys in zip(events, sol.t_events, sol.y_events) for te, xe in zip(ts_, ys)
                  if nm == first.name and te == first.time][0]
            self._record(run, first.time, xe, u_at(first.time))
            run.status, run.reason = "event", f"{first.name} at t = {first.time:.6g} s: {first.description}"
        elif sol.status == -1:
            run.status, run.reason = "failed", f"integrator failure ({method}) after t = {sol.t[-1]:.6g} s: {sol.message}"
        elif not np.all(np.isfinite(sol.y)):
            bad = int(np.argmax(~np.all(np.isfinite(sol.y), axis=0)))
            del run.t[bad:], run.x[bad:], run.u[bad:]
            run.status, run.reason = "failed", f"non-finite state at t = {sol.t[bad]:.6g} s"
        bar.update(duration)

    # ------------------------------------------------------------------ helpers
    def _record(self, run: _Run, t, x, u) -> None:
        run.t.append(float(t))
        run.x.append(np.array(x, dtype=float))
        run.u.append(np.array(u, dtype=float))

    def _advance(self, run: _Run, single, x, u, h, t_next) -> bool:
        """One output step with the single-step integrator; False (run ended) on failure."""
        try:
            xn = single(x, u, self.constants, h, self._pvec)[0]
        except RuntimeError as exc:
            run.status = "failed"
            run.reason = f"integrator failure after t = {run.t[-1]:.6g} s: {_short(exc)}"
            return False
        return self._accept(run, single, x, u, h, xn, t_next)

    def _accept(self, run: _Run, single, x, u, h, xn, t_next) -> bool:
        """Check the step ``x -> xn`` over ``h`` (ending at ``t_next``) for a non-finite state and for events, record
        what is valid; False when the run ends here."""
        t = run.t[-1]
        # x.x is finite for a finite x unless it overflows (then the element-wise check decides)
        if not math.isfinite(xn.dot(xn)) and not np.isfinite(xn).all():
            run.status, run.reason = "failed", f"non-finite state after t = {t:.6g} s"
            return False
        for (name, g), before, after in zip(self._events, self._event_values(x), self._event_values(xn)):
            if before < 0.0 <= after:
                te, xe = self._locate(single, x, u, h, g)
                run.events.append(Event(name, t + te, self._event_text(name)))
                if self.options.stop_at_events:
                    self._record(run, t + te, xe, u)
                    run.status = "event"
                    run.reason = f"{name} at t = {t + te:.6g} s: {self._event_text(name)}"
                    return False
        self._record(run, t_next, xn, u)
        return True

    def _event_values(self, x) -> tuple:
        """``g(x)`` of every event function of the run (``self._events``), memoised for the last state by its
        bytes (the state a step ends at is the next step's start: each state's values are computed once)."""
        key = x.tobytes()
        if key != self._g_at[0]:
            self._g_at = (key, self._all_event_values(x))
        return self._g_at[1]

    def _all_event_values(self, x) -> tuple:
        """``tuple(g(x) for _, g in self._events)`` in one pass, the arithmetic of :meth:`_event_functions`
        (the lean and pendulum events share the shell's unit quaternion: made once)."""
        o, out = self.options, []
        if o.lean_limit_deg is not None or o.pendulum_limit_deg is not None:
            q = x[self._quat:self._quat + 4]
            w, a, b, c = (q / math.sqrt(q.dot(q))).tolist()  # _axle_z's and _pendulum_down's numbers
            if o.lean_limit_deg is not None:
                out.append(abs(2.0 * (b * c + w * a)) - math.sin(math.radians(o.lean_limit_deg)))
            if o.pendulum_limit_deg is not None:
                out.append(math.cos(math.radians(o.pendulum_limit_deg)) - self._pendulum_down(x, (w, a, b, c)))
        if len(out) < len(self._events):  # the tilt stops
            i = self._tilt
            out += [x[i] - self.params.tilt_upper, self.params.tilt_lower - x[i]]
        return tuple(out)

    def _locate(self, single, x, u, h, g) -> tuple[float, np.ndarray]:
        """Bisection for the first root of ``g`` in ``(0, h]`` along the trajectory from x."""
        lo, hi, x_hi = 0.0, h, None
        while hi - lo > self.options.event_time_tolerance:
            mid = 0.5 * (lo + hi)
            xm = single(x, u, self.constants, mid, self._pvec)[0]
            if g(xm) >= 0.0:
                hi, x_hi = mid, xm
            else:
                lo = mid
        return hi, (x_hi if x_hi is not None else single(x, u, self.constants, hi, self._pvec)[0])

    def _event_functions(self):
        """``(name, g)`` pairs; an event fires when ``g`` crosses zero from below."""
        out = []
        q = self._quat
        if self.options.lean_limit_deg is not None:
            s = math.sin(math.radians(self.options.lean_limit_deg))
            out.append(("lean_limit", lambda x: abs(_axle_z(x[q:q + 4])) - s))
        if self.options.pendulum_limit_deg is not None:
            c = math.cos(math.radians(self.options.pendulum_limit_deg))
            out.append(("pendulum_limit", lambda x: c - self._pendulum_down(x)))
        if self.options.tilt_stop_events and self._tilt is not None and self.params.tilt_stop_stiffness > 0:
            i, upper, lower = self._tilt, self.params.tilt_upper, self.params.tilt_lower
            out.append(("tilt_stop_upper", lambda x: x[i] - upper))
            out.append(("tilt_stop_lower", lambda x: lower - x[i]))
        return out

    def _scipy_events(self):
        out = []
        for name, g in self._event_functions():
            def fn(t, x, g=g):
                return g(x)
            fn.terminal = self.options.stop_at_events
            fn.direction = 1.0
            out.append((fn, name))
        return out

    def _event_text(self, name: str) -> str:
        if name == "lean_limit":
            return f"the axle passed {self.options.lean_limit_deg:g} degrees of lean"
        if name.startswith("tilt_stop"):
            side = "upper" if name.endswith("upper") else "lower"
            return f"the tilt reached its {side} end stop ({getattr(self.params, 'tilt_' + side):g} rad)"
        return f"the pendulum swung {self.options.pendulum_limit_deg:g} degrees from hanging"

    def _pendulum_down(self, x, unit=None) -> float:
        """Cosine of the pendulum's swing from hanging straight down (*unit*: the shell's unit quaternion
        of *x*, if made already)."""
        q = x[self._quat:self._quat + 4]
        w, a, b, c = (q / math.sqrt(q.dot(q))).tolist() if unit is None else unit  # np.linalg.norm's sqrt(q.q)
        alpha = float(x[self._drive] if self._drive is not None else self._drive_lock)
        beta = float(x[self._tilt] if self._tilt is not None else self._tilt_lock)
        r20, r21, r22 = 2 * (a * c - w * b), 2 * (b * c + w * a), 1 - 2 * (a * a + b * b)
        return float(r20 * math.sin(alpha) * math.cos(beta) - r21 * math.sin(beta)
                     + r22 * math.cos(alpha) * math.cos(beta))

    def _stepper(self, n: int):
        key = n
        if key not in self._steppers:
            self._steppers[key] = _Stepper(self._dae, self.model.nx, n, self.options)
        return self._steppers[key]


class _Stepper:
    """A CasADi integrator over ``n`` equal steps of length ``tau`` (time scaled to [0, n]),
    called through the buffer interface."""

    def __init__(self, dae: ca.Function, nx: int, n: int, options: SimulationOptions):
        grid = [float(k) for k in range(1, n + 1)]
        if options.method == "rk4":
            # the finite elements are spread over the whole grid: substeps per output step times n
            opts = {"number_of_finite_elements": options.rk4_substeps * n}
            self._fn = ca.integrator("sim_rk4", "rk", dae, 0.0, grid, opts)
        else:
            opts = {"abstol": options.atol, "reltol": options.rtol, "max_num_steps": options.max_steps,
                    "linear_multistep_method": options.method, "disable_internal_warnings": True}
            if options.method == "adams":
                opts["nonlinear_solver_iteration"] = "functional"
            self._fn = ca.integrator("sim_cvodes", "cvodes", dae, 0.0, grid, opts)
        self.n, self.nx = n, nx
        np_ = dae.size1_in(dae.index_in("p"))
        self._x0, self._p = np.zeros(nx), np.zeros(np_)
        self._out = np.zeros(nx * n)
        self._buf, self._eval = self._fn.buffer()
        self._buf.set_arg(self._fn.index_in("x0"), memoryview(self._x0))
        self._buf.set_arg(self._fn.index_in("p"), memoryview(self._p))
        self._buf.set_res(self._fn.index_out("xf"), memoryview(self._out))

    def __call__(self, x, u, c, tau, pvec) -> np.ndarray:
        nu, nc = len(u), len(c)
        self._x0[:] = x
        self._p[:nu] = u
        self._p[nu:nu + _NP] = pvec
        self._p[nu + _NP:nu + _NP + nc] = c
        self._p[-1] = tau
        self._eval()
        return self._out.reshape(self.n, self.nx).copy()


# ---------------------------------------------------------------------- private helpers
def _short(exc: Exception) -> str:
    text = str(exc).strip().splitlines()
    return text[-1] if text else type(exc).__name__


def _axle_z(q) -> float:
    """World Z component of the shell's y axis (sine of the lean) for quaternion q."""
    q = np.asarray(q, dtype=float)
    w, a, b, c = (q / math.sqrt(q.dot(q))).tolist()  # np.linalg.norm's sqrt(q.q), the same numbers
    return 2.0 * (b * c + w * a)


def _constant_vector(model: SphereModel, constants) -> np.ndarray:
    names = model.constant_names
    if constants is None:
        if names:
            raise SimulationError(f"this model needs the constants {names} (lock angles [rad], servo gains); "
                                  "pass them as a dict")
        return np.zeros(0)
    if isinstance(constants, dict):
        for key in constants:
            if key not in names:
                raise SimulationError(f"constant {key!r} is not one of this model's{did_you_mean(key, names)}; "
                                      f"it takes {names}")
        missing = [n for n in names if n not in constants]
        if missing:
            raise SimulationError(f"constants {missing} are missing; this model takes {names}")
        return np.array([float(constants[n]) for n in names])
    vec = np.atleast_1d(np.asarray(constants, dtype=float)).ravel()
    if vec.size != len(names):
        raise SimulationError(f"constants has {vec.size} entries; this model takes {len(names)}: {names}")
    return vec


@functools.lru_cache(maxsize=None)
def _dae_function(model: SphereModel, compiled: bool) -> tuple[ca.Function, str]:
    """The time-scaled DAE ``ode = tau * dynamics(x, u, p, c)`` with ``p_dae = [u, p, c, tau]``
    in CasADi's integrator signature, compiled to C (with its Jacobian) when possible."""
    nu, nc = len(model.inputs), len(model.constants)
    x = ca.SX.sym("x", model.nx)
    pp = ca.SX.sym("p", nu + _NP + nc + 1)
    ode = pp[-1] * model.dynamics(x, pp[:nu], pp[nu:nu + _NP], pp[nu + _NP:nu + _NP + nc])
    empty = ca.SX(0, 1)
    name = "sim_" + "_".join((model.spec.drive, model.spec.tilt))
    dae = ca.Function(name, [ca.SX.sym("t"), x, empty, pp, empty], [ode, empty, empty, empty],
                      ca.dyn_in(), ca.dyn_out())
    if not compiled:
        return dae, "casadi virtual machine"
    try:
        return _compile(dae), "compiled C"
    except CompilerNotFoundError:
        return dae, "casadi virtual machine (no C compiler found)"


def _compile(fn: ca.Function) -> ca.Function:
    """Generate C for *fn* and its Jacobian (CVODES asks for it even with Adams), compile and
    cache it with :func:`spherectl.model.codegen.compile_functions`."""
    try:
        loaded, _, _ = compile_functions([fn, fn.jacobian()], name=fn.name(), flags=COMPILE_FLAGS)
    except CompilerNotFoundError:
        raise
    except RuntimeError as exc:
        raise SimulationError(f"compiling the simulator's right-hand side failed: {exc}") from None
    return loaded[fn.name()]
