"""Closed-loop verification on the nonlinear model: scenarios, metrics, criteria, margins.

Every scenario runs the *nonlinear* simulation-chart model (:class:`~spherectl.simulation.simulator.Simulator`,
torque drive and torque tilt) with a controller in the loop at its own sample rate. The scenarios
know nothing about how the controller works: they take any
:class:`~spherectl.simulation.controller.Controller` whose reference is a
:class:`~spherectl.control.scheduled_lqr.Reference` (speed [m/s], heading [rad], yaw-rate feedforward
[rad/s]), so an MPC is verified by the same code.

Scenarios (:data:`SCENARIOS`; each returns a :class:`ScenarioOutcome` with metrics, a criterion
and pass/fail):

``cruise_lean``
    Cruise at 3 m/s from a 5 degree lean (the open-loop nutation case: without feedback the lean
    grows at about 2.6 /s). Criterion: the lean settles within 0.25 deg (5 %) before the end.
``speed_steps``
    From standstill, speed references 1, 3, 5 m/s in steps. Per step: rise time (10 to 90 %),
    overshoot [%], steady-state error (mean over the step's last second).
``heading_step``
    A 90 degree heading step at 2 m/s: settling time (within 2 % of the step), overshoot, peak lean.
``figure_eight``
    At 2 m/s a left loop then a right loop (heading ramps at +-2 pi / loop_time, with that yaw
    rate as feedforward): RMS and peak heading tracking error. The figure-eight is a *planned
    path*: its reference is handed over with its preview (:func:`~spherectl.control.mpc.prediction.previewed`), so a
    predictive controller sees the reversal coming over its horizon; a controller that cannot use a
    preview (the LQR) reads the present value only, as in the other scenarios, which are operator
    commands (steps) nobody knows in advance.
``push``
    Sideways impulses at the shell centre while cruising at 2 m/s (left, then right): peak lean
    and recovery time (lean back within 0.5 deg for good). An impulse ``J`` [N s] is applied
    exactly as a jump of the generalized speeds of the rolling system, ``M du = V' J``, with
    ``M`` the mass matrix (the Hessian of the kinetic energy in the speeds) and ``V`` the partial
    velocities of the shell centre.
``mismatch``
    The plant with masses, inertias and dampers each scaled by ``1 +- 20 %`` (the 8 corners),
    the controller unchanged (designed for nominal), running ``cruise_lean``: which corners
    stay stable (lean settled, speed held, no event).

Metrics everywhere: settling time, overshoot, peak lean, RMS tracking errors, peak and RMS
torques. :func:`loop_margins` adds, per grid speed of a gain schedule, the margins of each input
loop broken at the plant input with the other closed (python-control ``stability_margins`` on
the frequency response, and ``disk_margins``). The two-input disk margin needs slycot, which is
not installed here, so only the single-loop disk margins are given.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np

from ..display import html_table, one_line
from ..exceptions import ParameterError, did_you_mean
from ..figures import axes_for, save_figure
from ..fileio import atomic_write_json, to_jsonable
from ..model.params import PARAM_NAMES, RobotParams
from ..model.sphere import ModelSpec, SphereModel, build_model, simulation_model
from ..simulation.controller import Controller
from ..simulation.initial import InitialCondition
from ..simulation.simulator import SimulationOptions, Simulator
from ..simulation.trajectory import Trajectory
from .margins import loop_margins
from .mpc.prediction import previewed
from .scheduled_lqr import Reference

__all__ = ["plot_outcome", "SCENARIOS", "ScenarioOutcome", "VerificationReport", "verify", "run_scenario_named",
           "push_state", "mismatch_corners", "loop_margins", "settling_time", "step_metrics"]

SCENARIOS: tuple[str, ...] = ("cruise_lean", "speed_steps", "heading_step", "figure_eight", "push", "mismatch")
"""The scenario names, in the order of issue 5."""

_OPTIONS = SimulationOptions(lean_limit_deg=60.0, pendulum_limit_deg=150.0, output_step=0.005)


@dataclass
class ScenarioOutcome:
    """One scenario's result.

    Attributes
    ----------
    name : str
    description : str
    criterion : str
        What must hold, in words with the numbers.
    passed : bool
    metrics : dict
        Named numbers (units in the names: ``_s``, ``_deg``, ``_m_s``, ``_pct``, ``_nm``).
    trajectories : dict of str to Trajectory
        The runs (not saved in JSON; plotted).
    bands : list of dict
        The criterion's bands, for plots: ``{"signal", "low", "high", "t0", "label"}`` (``signal``
        a name of :func:`~spherectl.report.plots.run_series`, e.g. ``lean_deg``; ``t0`` [s] where the
        band starts to apply, None from the start), from the same numbers as :attr:`criterion`.
    """

    name: str
    description: str
    criterion: str
    passed: bool
    metrics: dict
    trajectories: dict = field(default_factory=dict, repr=False)
    bands: list = field(default_factory=list, repr=False)

    def __repr__(self) -> str:
        return one_line("ScenarioOutcome", name=self.name, passed=bool(self.passed), runs=len(self.trajectories))

    def _repr_html_(self) -> str:
        rows = [("verdict", "PASS" if self.passed else "FAIL"), ("criterion", self.criterion)]
        rows += [(k, v) for k, v in self.metrics.items() if not isinstance(v, (dict, list))]
        return html_table(f"ScenarioOutcome {self.name}: {self.description}", rows)

    def to_dict(self) -> dict:
        """Plain dict without the trajectories (their status and reason are kept)."""
        return {"name": self.name, "description": self.description, "criterion": self.criterion,
                "passed": bool(self.passed), "metrics": to_jsonable(self.metrics), "bands": to_jsonable(self.bands),
                "runs": {k: {"status": t.status, "reason": t.reason, "t_end": float(t.t[-1])}
                         for k, t in self.trajectories.items()}}


@dataclass
class VerificationReport:
    """All scenario outcomes (and optionally margins) for one controller.

    Attributes
    ----------
    controller : str
        A description of the controller.
    outcomes : list of ScenarioOutcome
    margins : list of dict
        From :func:`loop_margins` (empty when not computed).
    """

    controller: str
    outcomes: list
    margins: list = field(default_factory=list)

    def __repr__(self) -> str:
        return one_line("VerificationReport", controller=self.controller,
                        passed=f"{sum(o.passed for o in self.outcomes)} of {len(self.outcomes)}")

    def _repr_html_(self) -> str:
        return html_table(f"VerificationReport: {self.controller}",
                          [(o.name, "PASS" if o.passed else "FAIL", o.criterion) for o in self.outcomes],
                          ("scenario", "verdict", "criterion"))

    @property
    def passed(self) -> bool:
        """Every scenario passed."""
        return all(o.passed for o in self.outcomes)

    def to_dict(self) -> dict:
        """The content of ``verification.json``."""
        return {"controller": self.controller, "all_passed": self.passed,
                "scenarios": [o.to_dict() for o in self.outcomes], "margins": to_jsonable(self.margins)}

    def save(self, out_dir: str | Path, *, plots: bool = True) -> dict[str, Path]:
        """Write ``verification.json`` and (by default) one time-history plot per scenario."""
        out = Path(out_dir)
        paths = {"verification": atomic_write_json(out / "verification.json", self.to_dict(), indent=1)}
        if plots:
            for o in self.outcomes:
                paths[o.name] = plot_outcome(o, out / f"verification_{o.name}.png")
        return paths

    def summary(self) -> str:
        """One line per scenario."""
        lines = []
        for o in self.outcomes:
            lines.append(f"[{'PASS' if o.passed else 'FAIL'}] {o.name}: {o.criterion}")
        return "\n".join(lines)


# ---------------------------------------------------------------------- metrics
def settling_time(t, error, band: float) -> float:
    """First time after which ``|error| <= band`` for good (``inf`` if it never settles; the last
    sample must be inside the band)."""
    t, e = np.asarray(t, dtype=float), np.abs(np.asarray(error, dtype=float))
    outside = np.nonzero(e > band)[0]
    if len(outside) == 0:
        return float(t[0]) if len(t) else math.inf  # no samples (a run that ended before): never settled
    if outside[-1] == len(t) - 1:
        return math.inf
    return float(t[outside[-1] + 1])


SETTLING_BAND = 0.02
"""The settling band of :func:`step_metrics`, a fraction of the step (2 %)."""


def step_metrics(t, y, y0: float, y1: float, t_step: float) -> dict:
    """Rise time (10 to 90 %) [s], overshoot [% of the step], settling time (2 %) [s] after
    *t_step* of a step of *y* from *y0* to *y1*, and the steady-state error (mean over the last
    second) in the units of *y*."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    sel = t >= t_step
    tt, yy = t[sel] - t_step, (y[sel] - y0) / (y1 - y0)
    def first(level):
        idx = np.nonzero(yy >= level)[0]
        return float(tt[idx[0]]) if len(idx) else math.inf
    tail = tt >= tt[-1] - 1.0
    return {"rise_time_s": first(0.9) - first(0.1), "overshoot_pct": float(max(0.0, 100.0 * (np.max(yy) - 1.0))),
            "settling_time_s": settling_time(tt, yy - 1.0, SETTLING_BAND),
            "steady_state_error": float(np.mean(y[sel][tail]) - y1)}


def _torque_metrics(traj: Trajectory) -> dict:
    u = traj.u
    return {"peak_drive_torque_nm": float(np.max(np.abs(u[:, 0]))), "rms_drive_torque_nm": _rms(u[:, 0]),
            "peak_tilt_torque_nm": float(np.max(np.abs(u[:, 1]))), "rms_tilt_torque_nm": _rms(u[:, 1])}


def _band(signal: str, low: float, high: float, label: str, t0: float | None = None) -> dict:
    return {"signal": signal, "low": float(low), "high": float(high), "t0": t0, "label": label}


def _rms(values) -> float:
    v = np.asarray(values, dtype=float)
    return float(np.sqrt(np.mean(v * v))) if v.size else math.nan


# ---------------------------------------------------------------------- pushes
def push_state(model: SphereModel, params: RobotParams, x: np.ndarray, impulse) -> np.ndarray:
    """The state just after a horizontal impulse *impulse* ``(Jx, Jy)`` [N s] (world frame) at the
    shell centre: ``du = M^-1 V' J`` on the speeds (module docstring); positions unchanged."""
    fn = _push_function(model.spec)
    out = np.asarray(fn(np.asarray(x, dtype=float), params.to_vector(), np.zeros(len(model.constants)),
                        np.array([impulse[0], impulse[1], 0.0]))).ravel()
    return out


def _push_function(spec: ModelSpec) -> ca.Function:
    return _PUSH_CACHE.setdefault(spec, _build_push(spec))


_PUSH_CACHE: dict = {}


def _build_push(spec: ModelSpec) -> ca.Function:
    model = build_model(spec)
    x = ca.SX.sym("x", model.nx)
    p = ca.SX.sym("p", len(PARAM_NAMES))
    c = ca.SX.sym("c", len(model.constants))
    j = ca.SX.sym("J", 3)
    speeds = [model.index(n) for n in ("omega_x", "omega_y", "omega_z", "drive_rate", "tilt_rate")]
    u = ca.vertcat(*[x[i] for i in speeds])
    kinetic = model.energy(x=x, p=p, c=c)["kinetic"]
    mass = ca.hessian(kinetic, u)[0]
    vel = model.kinematics(x=x, p=p, c=c)["centre_velocity"]
    partial = ca.jacobian(vel, u)
    du = ca.solve(mass, partial.T @ j)
    x_new = ca.vertcat(*[x[i] + (du[speeds.index(i)] if i in speeds else 0) for i in range(model.nx)])
    return ca.Function("push", [x, p, c, j], [x_new])


class _Continuing(Controller):
    """Delegates to *inner*, shifting time by *offset*; :meth:`reset` does nothing (so a run can
    be continued after a push without forgetting the integrator)."""

    def __init__(self, inner: Controller):
        self.inner = inner
        self.sample_time = inner.sample_time
        self.offset = 0.0

    def reset(self) -> None:
        """Nothing: the inner controller keeps its state across segments."""

    def plant_disturbance(self, t, x):
        return self.inner.plant_disturbance(t + self.offset, x)

    def __call__(self, t, x, reference):
        return self.inner(t + self.offset, x, reference)


def _run_segments(sim: Simulator, controller: Controller, x0, duration: float, reference: Callable,
                  pushes, model, params) -> Trajectory:
    """Run with impulses at given times: ``pushes`` = [(time, (Jx, Jy)), ...]."""
    controller.reset()
    wrapper = _Continuing(controller)
    pieces, t0, x = [], 0.0, np.asarray(x0, dtype=float)
    for t_push, impulse in list(pushes) + [(duration, None)]:
        seg = t_push - t0
        if seg > 1e-9:
            wrapper.offset = t0
            traj = sim.run(x, seg, wrapper, reference=lambda t, o=t0: reference(t + o))
            pieces.append((t0, traj))
            if traj.status != "completed":
                break
            x = traj.x[-1]
        if impulse is not None:
            x = push_state(model, params, x, impulse)
        t0 = t_push
    ts = [off + tr.t if k == 0 else off + tr.t[1:] for k, (off, tr) in enumerate(pieces)]
    xs = [tr.x if k == 0 else tr.x[1:] for k, (_, tr) in enumerate(pieces)]
    us = [tr.u if k == 0 else tr.u[1:] for k, (_, tr) in enumerate(pieces)]
    last = pieces[-1][1]
    return Trajectory(spec=last.spec, params=last.params, constants=last.constants, t=np.concatenate(ts),
                      x=np.vstack(xs), u=np.vstack(us), status=last.status, reason=last.reason,
                      events=[e for _, tr in pieces for e in tr.events], reference=reference, metadata={"pushes": [
                          [float(tp), list(map(float, imp))] for tp, imp in pushes]})


# ---------------------------------------------------------------------- scenarios
def _simulate(controller, params, x0_ic: InitialCondition, duration, reference, pushes=()) -> Trajectory:
    model = simulation_model()
    sim = Simulator(model, params, options=_OPTIONS)
    x0 = x0_ic.state(model, params)
    ref = reference if callable(reference) else (lambda t: reference)
    return _run_segments(sim, controller, x0, duration, ref, pushes, model, params)


def _cruise_lean(controller, params, *, duration=10.0, speed=3.0, lean_deg=5.0, name="cruise_lean"):
    traj = _simulate(controller, params, InitialCondition(speed=speed, lean_deg=lean_deg), duration,
                     Reference(speed, 0.0))
    s = traj.signals
    band = 0.05 * lean_deg
    ts = settling_time(traj.t, np.degrees(s["lean"]), band) if traj.status == "completed" else math.inf
    metrics = {"lean_settling_time_s": ts, "peak_lean_deg": float(np.max(np.abs(np.degrees(s["lean"])))),
               "final_lean_deg": float(np.degrees(s["lean"][-1])),
               "rms_speed_error_m_s": _rms(s["forward_speed"] - speed),
               "final_speed_error_m_s": float(s["forward_speed"][-1] - speed), **_torque_metrics(traj)}
    criterion = (f"lean settles within {band:g} deg ({100 * band / lean_deg:g} % of the {lean_deg:g} deg start) "
                 f"before t = {duration:g} s at {speed:g} m/s, run completed")
    bands = [_band("lean_deg", -band, band, f"criterion: |lean| within {band:g} deg")]
    return ScenarioOutcome(name, f"cruise at {speed:g} m/s from a {lean_deg:g} deg lean (open-loop nutation case)",
                           criterion, traj.status == "completed" and ts < duration, metrics, {"cruise": traj}, bands)


def _speed_steps(controller, params, *, steps=(1.0, 3.0, 5.0), step_time=8.0, overshoot_pct=20.0,
                 rise_s=3.0, error_m_s=0.02):
    times = [0.5 + k * step_time for k in range(len(steps))]
    duration = times[-1] + step_time

    def reference(t):
        v = 0.0
        for tk, vk in zip(times, steps):
            if t >= tk - 1e-12:
                v = vk
        return Reference(v, 0.0)

    traj = _simulate(controller, params, InitialCondition(), duration, reference)
    s = traj.signals
    metrics, ok = {}, traj.status == "completed"
    prev = 0.0
    for k, (tk, vk) in enumerate(zip(times, steps)):
        end = tk + step_time
        sel = (traj.t <= end + 1e-9)
        m = step_metrics(traj.t[sel], s["forward_speed"][sel], prev, vk, tk)
        metrics[f"step_{prev:g}_to_{vk:g}"] = m
        ok = ok and m["overshoot_pct"] <= overshoot_pct and m["rise_time_s"] <= rise_s \
            and abs(m["steady_state_error"]) <= error_m_s
        prev = vk
    metrics["peak_lean_deg"] = float(np.max(np.abs(np.degrees(s["lean"]))))
    metrics.update(_torque_metrics(traj))
    speeds = " -> ".join(["0"] + [f"{v:g}" for v in steps])
    criterion = (f"each step: overshoot <= {overshoot_pct:g} %, rise time (10-90 %) <= {rise_s:g} s, "
                 f"|steady-state error| <= {error_m_s:g} m/s; run completed")
    return ScenarioOutcome("speed_steps", f"speed steps {speeds} m/s every {step_time:g} s", criterion, ok, metrics,
                           {"speed_steps": traj})


def _heading_step(controller, params, *, speed=2.0, step_deg=90.0, duration=12.0, settle_s=8.0,
                  overshoot_pct=10.0):
    t_step = 1.0
    traj = _simulate(controller, params, InitialCondition(speed=speed), duration,
                     lambda t: Reference(speed, math.radians(step_deg) if t >= t_step else 0.0))
    s = traj.signals
    m = step_metrics(traj.t, np.degrees(s["heading"]), 0.0, step_deg, t_step)
    sel = traj.t >= t_step + m["settling_time_s"] if math.isfinite(m["settling_time_s"]) else traj.t > duration
    metrics = {"heading_settling_time_s": m["settling_time_s"], "heading_overshoot_pct": m["overshoot_pct"],
               "heading_rise_time_s": m["rise_time_s"],
               "final_heading_error_deg": float(np.degrees(s["heading"][-1]) - step_deg),
               "rms_heading_error_after_settling_deg": _rms(np.degrees(s["heading"][sel]) - step_deg),
               "peak_lean_deg": float(np.max(np.abs(np.degrees(s["lean"])))),
               "rms_speed_error_m_s": _rms(s["forward_speed"] - speed), **_torque_metrics(traj)}
    ok = traj.status == "completed" and m["settling_time_s"] <= settle_s and m["overshoot_pct"] <= overshoot_pct
    criterion = (f"heading within {100 * SETTLING_BAND:g} % of the {step_deg:g} deg step within {settle_s:g} s, "
                 f"overshoot <= {overshoot_pct:g} %; run completed")
    half = SETTLING_BAND * abs(step_deg)
    bands = [_band("heading_deg", step_deg - half, step_deg + half, f"criterion: heading within {100 * SETTLING_BAND:g} "
                   f"% of {step_deg:g} deg from {settle_s:g} s after the step", t_step + settle_s)]
    return ScenarioOutcome("heading_step", f"{step_deg:g} deg heading step at {speed:g} m/s", criterion, ok, metrics,
                           {"heading_step": traj}, bands)


def _figure_eight(controller, params, *, speed=2.0, loop_time=24.0, rms_deg=5.0, peak_deg=15.0):
    t0 = 1.0
    rate = 2.0 * math.pi / loop_time
    duration = t0 + 2 * loop_time + 2.0

    def heading(t):
        if t < t0:
            return 0.0, 0.0
        if t < t0 + loop_time:
            return rate * (t - t0), rate
        if t < t0 + 2 * loop_time:
            return 2 * math.pi - rate * (t - t0 - loop_time), -rate
        return 0.0, 0.0

    def reference(t):
        h, w = heading(t)
        return Reference(speed, h, w)

    # a planned path: handed over with its preview (module docstring)
    traj = _simulate(controller, params, InitialCondition(speed=speed), duration, previewed(reference))
    s = traj.signals
    ref = np.array([heading(t)[0] for t in traj.t])
    err = np.degrees(np.angle(np.exp(1j * (s["heading"] - ref))))
    metrics = {"rms_heading_error_deg": _rms(err), "peak_heading_error_deg": float(np.max(np.abs(err))),
               "peak_lean_deg": float(np.max(np.abs(np.degrees(s["lean"])))),
               "rms_speed_error_m_s": _rms(s["forward_speed"] - speed),
               "path_closure_m": float(math.hypot(s["x"][-1] - s["x"][0] - speed * (duration - 2 * loop_time),
                                                  s["y"][-1] - s["y"][0])),
               "turn_radius_nominal_m": speed / rate, **_torque_metrics(traj)}
    ok = traj.status == "completed" and metrics["rms_heading_error_deg"] <= rms_deg \
        and metrics["peak_heading_error_deg"] <= peak_deg
    criterion = (f"RMS heading error <= {rms_deg:g} deg and peak <= {peak_deg:g} deg over a left then a right loop "
                 f"({loop_time:g} s each, yaw rate {math.degrees(rate):.3g} deg/s, a planned path: previewed) at "
                 f"{speed:g} m/s; run completed")
    return ScenarioOutcome("figure_eight", "figure-eight of headings at constant speed", criterion, ok, metrics,
                           {"figure_eight": traj})


def _push(controller, params, *, speed=2.0, impulse=4.0, times=(2.0, 8.0), duration=14.0, recover_s=5.0,
          band_deg=0.5):
    if not (0.0 < times[0] < times[1] < duration):
        raise ValueError(f"push scenario: push times {list(times)} s must increase within (0, duration = {duration:g} s)")
    # sideways = along the axle (heading 0: world +Y is the axle, to the left)
    pushes = [(times[0], (0.0, impulse)), (times[1], (0.0, -impulse))]
    traj = _simulate(controller, params, InitialCondition(speed=speed), duration, Reference(speed, 0.0), pushes)
    s = traj.signals
    lean = np.degrees(s["lean"])
    metrics, ok = {"impulse_n_s": impulse}, traj.status == "completed"
    for k, (tp, _) in enumerate(pushes):
        end = pushes[k + 1][0] if k + 1 < len(pushes) else duration
        sel = (traj.t >= tp) & (traj.t <= end + 1e-9)
        if not sel.any():  # the run ended before this push (it fell over): failed, nothing to measure
            ok, metrics[f"push_{k + 1}"] = False, {"time_s": tp, "recovery_time_s": math.inf}
            continue
        rec = settling_time(traj.t[sel], lean[sel], band_deg) - tp
        metrics[f"push_{k + 1}"] = {"time_s": tp, "peak_lean_deg": float(np.max(np.abs(lean[sel]))),
                                    "recovery_time_s": rec,
                                    "heading_change_deg": float(np.degrees(s["heading"][sel][-1] - s["heading"][sel][0]))}
        ok = ok and rec <= recover_s
    metrics["rms_heading_error_deg"] = _rms(np.degrees(s["heading"]))
    metrics.update(_torque_metrics(traj))
    criterion = (f"after each {impulse:g} N s sideways push the lean is back within {band_deg:g} deg for good within "
                 f"{recover_s:g} s; run completed")
    bands = [_band("lean_deg", -band_deg, band_deg,
                   f"criterion: |lean| back within {band_deg:g} deg within {recover_s:g} s of each push")]
    return ScenarioOutcome("push", f"sideways pushes (left, right) at the shell centre while cruising at {speed:g} m/s",
                           criterion, ok, metrics, {"push": traj}, bands)


def mismatch_corners(params: RobotParams, fraction: float = 0.2) -> list[tuple[str, RobotParams]]:
    """The 8 plants with masses, inertias and dampers each scaled by ``1 +- fraction``."""
    if not (0.0 < fraction < 1.0):
        raise ParameterError(f"fraction = {fraction!r} must lie in (0, 1)")
    out = []
    for sm, si, sd in itertools.product((-1, 1), repeat=3):
        fm, fi, fd = 1 + sm * fraction, 1 + si * fraction, 1 + sd * fraction
        p = params.replace(shell_mass=params.shell_mass * fm, pendulum_mass=params.pendulum_mass * fm,
                           shell_inertia=tuple(v * fi for v in params.shell_inertia),
                           pendulum_inertia=tuple(v * fi for v in params.pendulum_inertia),
                           drive_damping=params.drive_damping * fd, tilt_damping=params.tilt_damping * fd,
                           rolling_damping=params.rolling_damping * fd, spin_damping=params.spin_damping * fd)
        label = f"mass{'+-'[sm < 0]}_inertia{'+-'[si < 0]}_damping{'+-'[sd < 0]}"
        out.append((label, p))
    return out


def _mismatch(controller, params, *, fraction=0.2, duration=10.0, speed=3.0, corners=None):
    cases = mismatch_corners(params, fraction)
    if corners is not None:
        cases = [c for c in cases if c[0] in corners]
    metrics, trajs, stable, bands = {}, {}, [], []
    for label, p in cases:
        o = _cruise_lean(controller, p, duration=duration, speed=speed, name=label)
        bands = o.bands
        traj = o.trajectories["cruise"]
        ok = o.passed and abs(o.metrics["final_speed_error_m_s"]) < 0.05
        metrics[label] = {"stable": ok, **{k: o.metrics[k] for k in ("lean_settling_time_s", "peak_lean_deg",
                                                                    "final_speed_error_m_s",
                                                                    "peak_tilt_torque_nm")}}
        trajs[label] = traj
        stable.append(ok)
    metrics["stable_corners"] = int(sum(stable))
    metrics["corners"] = len(stable)
    lean = f"within {bands[0]['high']:g} deg" if bands else "settled"
    criterion = (f"every corner of masses, inertias and dampers x (1 +- {fraction:g}) stays stable on cruise_lean at "
                 f"{speed:g} m/s: lean settled {lean} and |speed error| < 0.05 m/s by t = {duration:g} s")
    return ScenarioOutcome("mismatch", "parameter mismatch: controller designed for nominal, plant at the corners",
                           criterion, all(stable), metrics, trajs, bands)


_RUNNERS = {"cruise_lean": _cruise_lean, "speed_steps": _speed_steps, "heading_step": _heading_step,
            "figure_eight": _figure_eight, "push": _push, "mismatch": _mismatch}


def run_scenario_named(name: str, controller: Controller, params: RobotParams, **options) -> ScenarioOutcome:
    """Run one scenario of :data:`SCENARIOS` (keyword *options* shorten or change it, e.g.
    ``duration=6`` for ``cruise_lean``, ``corners=[...]`` for ``mismatch``)."""
    if name not in _RUNNERS:
        raise ParameterError(f"scenario {name!r} is not one of {', '.join(SCENARIOS)}{did_you_mean(name, SCENARIOS)}")
    return _RUNNERS[name](controller, params, **options)


def verify(controller: Controller, params: RobotParams, *, scenarios=SCENARIOS, description: str = "",
           margins: list | None = None) -> VerificationReport:
    """Run *scenarios* (default: all) with *controller* on the nonlinear plant at *params*."""
    outcomes = [run_scenario_named(name, controller, params) for name in scenarios]
    return VerificationReport(description or type(controller).__name__, outcomes, list(margins or []))


# ---------------------------------------------------------------------- output helpers
def plot_outcome(outcome: ScenarioOutcome, path: Path | None = None, *, ax=None):
    """Time histories of one verification scenario (speed, heading, lean, torques), its criterion
    bands shaded; written to *path* (returned) when given, else the Figure. *ax*: four matplotlib
    ``Axes`` or a ``Figure`` to draw on instead of a new figure."""
    fig, axes = axes_for(ax, 4, 1, figsize=(9, 9), what="plot_outcome", sharex=True)
    for label, traj in outcome.trajectories.items():
        s = traj.signals
        axes[0].plot(traj.t, s["forward_speed"], label=label)
        axes[1].plot(traj.t, np.degrees(s["heading"]))
        axes[2].plot(traj.t, np.degrees(s["lean"]))
        axes[3].plot(traj.t, traj.u[:, 0], "-", traj.t, traj.u[:, 1], "--")
    panel, runs = {"forward_speed_m_s": 0, "heading_deg": 1, "lean_deg": 2}, list(outcome.trajectories.values())
    for b in (b for b in outcome.bands if b["signal"] in panel and runs):
        t0 = min(float(t.t[0]) for t in runs) if b.get("t0") is None else b["t0"]
        a = axes[panel[b["signal"]]]
        a.fill_between([t0, max(float(t.t[-1]) for t in runs)], b["low"], b["high"], color="tab:green", alpha=0.15,
                       lw=0, label=b["label"])
        a.legend(fontsize=7)
    axes[0].set_ylabel("forward speed [m/s]")
    axes[1].set_ylabel("heading [deg]")
    axes[2].set_ylabel("lean [deg]")
    axes[3].set_ylabel("torque [N m]\n(drive -, tilt --)")
    axes[3].set_xlabel("time [s]")
    if len(outcome.trajectories) > 1:
        axes[0].legend(fontsize=7, ncol=2)
    axes[0].set_title(f"{outcome.name}: {'PASS' if outcome.passed else 'FAIL'}")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig if path is None else save_figure(fig, path)
