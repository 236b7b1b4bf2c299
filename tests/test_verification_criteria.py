"""The verification metrics against closed forms, and every scenario criterion at both sides of
its threshold, by behaviour.

The metrics (:func:`step_metrics`, :func:`settling_time`, the RMS and peak figures of the
scenarios) are evaluated on responses whose values are known in closed form: the first-order step
``1 - exp(-t/tau)`` (rise 10-90 % ``tau ln 9``, 2 % settling ``tau ln 50``), a ramp (rise ``0.8 T``),
the underdamped second-order step (overshoot ``exp(-zeta pi / sqrt(1 - zeta^2))``, its 10 %, 90 %
and last 2 % crossings by root finding on the analytic response), sines (RMS ``a / sqrt 2``). Each
tolerance is the sampling step (a crossing is reported at the first sample past it).

The criteria are pinned by handing each scenario a *recorded* run instead of a simulation: a
:class:`~spherectl.simulation.trajectory.Trajectory` whose states are built sample by sample from
an :class:`~spherectl.simulation.initial.InitialCondition` with the wanted speed, heading and lean
(so the signals are computed by the library's own code from real states), with one metric set at
``threshold * (1 - EPS)`` (must pass) or ``threshold * (1 + EPS)`` (must fail). A threshold
loosened (or tightened) by more than ``EPS`` makes one of the pair fail. The thresholds are the
scenario functions' documented defaults, written here once (``THRESHOLDS``), from the criteria
texts of :mod:`spherectl.control.verification`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import brentq

import spherectl as sc
from spherectl.control import verification
from spherectl.control.mpc import MpcLimits, limit_violations
from spherectl.control.verification import mismatch_corners, run_scenario_named, settling_time, step_metrics
from spherectl.model.sphere import simulation_model
from spherectl.simulation.controller import Controller
from spherectl.testing import assert_closed_loop_meets

EPS = 0.05
"""Relative distance from a threshold of the recorded metric."""

THRESHOLDS = {
    "cruise_lean": {"band_fraction": 0.05, "duration_s": 10.0, "speed": 3.0, "lean_deg": 5.0},
    "speed_steps": {"overshoot_pct": 20.0, "rise_s": 3.0, "error_m_s": 0.02, "steps": (1.0, 3.0, 5.0),
                    "step_time_s": 8.0, "first_step_s": 0.5},
    "heading_step": {"settle_s": 8.0, "band_fraction": 0.02, "overshoot_pct": 10.0, "step_deg": 90.0,
                     "t_step_s": 1.0, "duration_s": 12.0, "speed": 2.0},
    "figure_eight": {"rms_deg": 5.0, "peak_deg": 15.0, "loop_s": 24.0, "t0_s": 1.0, "speed": 2.0},
    "push": {"recover_s": 5.0, "band_deg": 0.5, "times_s": (2.0, 8.0), "duration_s": 14.0, "speed": 2.0},
    "mismatch": {"speed_error_m_s": 0.05, "fraction": 0.2, "duration_s": 10.0},
}


# ---------------------------------------------------------------------- closed-form responses
def first_order(t, tau):
    return np.where(t >= 0, 1.0 - np.exp(-np.maximum(t, 0.0) / tau), 0.0)


def ramp(t, length):
    return np.clip(t / length, 0.0, 1.0)


def second_order(t, zeta, wn):
    wd = wn * math.sqrt(1 - zeta ** 2)
    tp = np.maximum(t, 0.0)
    y = 1 - np.exp(-zeta * wn * tp) * (np.cos(wd * tp) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * tp))
    return np.where(t >= 0, y, 0.0)


def zeta_for_overshoot(fraction):
    """The damping ratio whose step response overshoots by *fraction* (of the step)."""
    lg = math.log(fraction)
    return -lg / math.sqrt(math.pi ** 2 + lg ** 2)


# ---------------------------------------------------------------------- metrics
@pytest.mark.parametrize("y0, y1, t_step", [(2.0, 5.0, 0.0), (5.0, 2.0, 0.7), (0.0, -1.5, 1.3)])
def test_first_order_step_rise_settling_and_steady_state_error(y0, y1, t_step):
    tau, dt, end = 0.8, 1e-3, 4.0
    t = np.arange(0.0, t_step + end + dt / 2, dt)
    y = y0 + (y1 - y0) * first_order(t - t_step, tau)
    m = step_metrics(t, y, y0, y1, t_step)
    assert m["rise_time_s"] == pytest.approx(tau * math.log(9.0), abs=dt)
    assert m["settling_time_s"] == pytest.approx(tau * math.log(50.0), abs=dt)
    assert m["overshoot_pct"] == 0.0
    # mean of y - y1 over the last second: -(y1 - y0) tau (e^{-(end-1)/tau} - e^{-end/tau}), 1 s long
    expected = -(y1 - y0) * tau * (math.exp(-(end - 1.0) / tau) - math.exp(-end / tau))
    assert abs(expected) > 0.01 * abs(y1 - y0)  # not negligible: the window's length matters
    assert m["steady_state_error"] == pytest.approx(expected, rel=3e-3)


def test_ramp_rise_time_is_80_percent_of_its_length():
    # a ramp from the step time: 10 % at 0.1 T, 90 % at 0.9 T, whatever the step size
    dt, length = 1e-3, 2.5
    t = np.arange(0.0, 8.0, dt)
    m = step_metrics(t, 1.0 + 3.0 * ramp(t - 0.5, length), 1.0, 4.0, 0.5)
    assert m["rise_time_s"] == pytest.approx(0.8 * length, abs=dt)
    assert m["settling_time_s"] == pytest.approx(0.98 * length, abs=dt)
    assert m["steady_state_error"] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("zeta, wn", [(0.3, 2.0), (0.5, 2.0), (0.7, 5.0)])
def test_second_order_step_overshoot_rise_and_settling(zeta, wn):
    dt = 1e-3
    t = np.arange(0.0, 30.0, dt)
    y = 2.0 + 3.0 * second_order(t, zeta, wn)
    m = step_metrics(t, y, 2.0, 5.0, 0.0)
    assert m["overshoot_pct"] == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)),
                                               rel=1e-4)
    # the first 10 % and 90 % crossings and the last 2 % crossing, by root finding on the response
    wd = wn * math.sqrt(1 - zeta ** 2)
    f = lambda s, level: float(second_order(np.array([s]), zeta, wn)[0]) - level  # noqa: E731
    t10 = brentq(f, 0.0, math.pi / wd, args=(0.1,))
    t90 = brentq(f, 0.0, math.pi / wd, args=(0.9,))
    assert m["rise_time_s"] == pytest.approx(t90 - t10, abs=dt)
    fine = np.arange(0.0, 30.0, 1e-5)
    outside = np.nonzero(np.abs(second_order(fine, zeta, wn) - 1.0) > 0.02)[0][-1]
    g = lambda s: abs(float(second_order(np.array([s]), zeta, wn)[0]) - 1.0) - 0.02  # noqa: E731
    t_settle = brentq(g, fine[outside], fine[outside + 1])
    assert m["settling_time_s"] == pytest.approx(t_settle, abs=dt)


def test_overshoot_is_of_the_reference_not_of_the_final_value():
    # a second-order step that settles 10 % past the reference: overshoot and error both of y1
    zeta, wn, dt = 0.5, 3.0, 1e-3
    t = np.arange(0.0, 15.0, dt)
    peak = 1.1 * (1 + math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)))
    m = step_metrics(t, 2.0 + 3.0 * 1.1 * second_order(t, zeta, wn), 2.0, 5.0, 0.0)
    assert m["overshoot_pct"] == pytest.approx(100 * (peak - 1.0), rel=1e-4)
    assert m["steady_state_error"] == pytest.approx(0.3, rel=1e-6)
    assert m["settling_time_s"] == math.inf  # never within 2 % of the reference


def test_ideal_step_rises_and_settles_at_once():
    # y jumps to y1 at a sample time: rise and settling are zero, measured from that sample
    dt = 1e-3
    t = np.arange(0.0, 3.0, dt)
    t_step = t[700]
    m = step_metrics(t, np.where(t >= t_step, 4.0, 1.0), 1.0, 4.0, t_step)
    assert m["rise_time_s"] == 0.0 and m["settling_time_s"] == 0.0 and m["overshoot_pct"] == 0.0
    assert m["steady_state_error"] == 0.0


def test_settling_time_is_the_entry_into_the_band_for_good():
    dt = 1e-3
    t = np.arange(0.0, 10.0, dt)
    assert settling_time(t, np.exp(-t), 0.1) == pytest.approx(math.log(10), abs=dt)
    assert settling_time(t, -3.0 * np.exp(-t / 2), 0.3) == pytest.approx(2 * math.log(10), abs=dt)
    # a decaying oscillation leaves the band again after its first entry: the last exit counts
    e = np.exp(-0.5 * t) * np.cos(2 * t)
    last = t[np.nonzero(np.abs(e) > 0.05)[0][-1] + 1]
    assert settling_time(t, e, 0.05) == last and last > 4.0
    assert settling_time(t, np.full_like(t, 0.099), 0.1) == 0.0  # inside from the start
    assert settling_time(t, np.full_like(t, 0.25), 0.25) == 0.0  # the band is closed: |e| <= band
    assert settling_time(t, np.full_like(t, 0.101), 0.1) == math.inf
    spike = np.zeros_like(t)
    spike[-1] = 1.0  # outside at the last sample: it has not settled
    assert settling_time(t, spike, 0.1) == math.inf


# ---------------------------------------------------------------------- recorded runs
class _NoController(Controller):
    """The scenarios' controller argument; never called (the run is recorded)."""

    sample_time = 0.005

    def __call__(self, t, x, reference):  # pragma: no cover - never called
        raise AssertionError("a recorded run calls no controller")


CONTROLLER = _NoController()


def recorded(t, *, speed=0.0, heading_deg=0.0, lean_deg=0.0, drive=0.0, tilt=0.0, status="completed",
             params=None, tilt_deg=0.0, pendulum_pitch_deg=0.0) -> sc.Trajectory:
    """A trajectory whose states have the given forward speed, heading, lean, tilt and pendulum
    pitch at each time (each an array over *t* or a number), and the given torques."""
    model = simulation_model()
    p = sc.preset() if params is None else params
    n = len(t)
    col = lambda v: np.broadcast_to(np.asarray(v, dtype=float), (n,))  # noqa: E731
    v, h, le, tl, pp = col(speed), col(heading_deg), col(lean_deg), col(tilt_deg), col(pendulum_pitch_deg)
    x = np.array([sc.InitialCondition(speed=v[k], heading_deg=h[k], lean_deg=le[k], tilt_deg=tl[k],
                                      pendulum_pitch_deg=pp[k]).state(model, p) for k in range(n)])
    u = np.column_stack([col(drive), col(tilt)])
    return sc.Trajectory(spec=model.spec, params=p, constants=np.zeros(len(model.constants)), t=np.asarray(t),
                         x=x, u=u, status=status, reason="recorded")


@pytest.fixture
def replay(monkeypatch):
    """``replay(make)``: the scenarios run *make(params, duration)* instead of a simulation."""

    def install(make):
        def simulate(controller, params, ic, duration, reference, pushes=()):
            return make(params, duration)

        monkeypatch.setattr(verification, "_simulate", simulate)

    return install


def test_recorded_states_have_the_wanted_signals():
    t = np.linspace(0.0, 1.0, 5)
    traj = recorded(t, speed=np.linspace(1, 2, 5), heading_deg=np.linspace(0, 200, 5), lean_deg=[3, 2, 1, 0, -1])
    s = traj.signals
    np.testing.assert_allclose(s["forward_speed"], np.linspace(1, 2, 5), atol=1e-12)
    np.testing.assert_allclose(np.degrees(s["heading"]), np.linspace(0, 200, 5), atol=1e-9)
    np.testing.assert_allclose(np.degrees(s["lean"]), [3, 2, 1, 0, -1], atol=1e-9)


# ---------------------------------------------------------------------- cruise_lean
def _cruise(lean_of_t, *, dt=0.02, status="completed", speed_error=0.0):
    th = THRESHOLDS["cruise_lean"]

    def make(params, duration):
        t = np.arange(0.0, duration + dt / 2, dt)
        return recorded(t, speed=th["speed"] + speed_error, lean_deg=lean_of_t(t), status=status, params=params)

    return make


@pytest.mark.parametrize("side", [-1, 1])
def test_cruise_lean_band_pinned(replay, side):
    th = THRESHOLDS["cruise_lean"]
    band = th["band_fraction"] * th["lean_deg"]
    level = band * (1 + side * EPS)
    replay(_cruise(lambda t: np.where(t < 1.0, th["lean_deg"], level)))
    o = run_scenario_named("cruise_lean", CONTROLLER, sc.preset())
    assert o.passed is (side < 0)
    assert o.metrics["final_lean_deg"] == pytest.approx(level, rel=1e-9)
    assert o.metrics["peak_lean_deg"] == pytest.approx(th["lean_deg"], rel=1e-9)
    if side < 0:
        assert o.metrics["lean_settling_time_s"] == pytest.approx(1.0, abs=0.021)


@pytest.mark.parametrize("side", [-1, 1])
def test_cruise_lean_settling_before_the_end_pinned(replay, side):
    # 5 deg exp(-t / tau) enters the 0.25 deg band at tau ln 20: just before or just after the end
    th = THRESHOLDS["cruise_lean"]
    tau = th["duration_s"] * (1 + side * EPS) / math.log(1 / th["band_fraction"])
    replay(_cruise(lambda t: th["lean_deg"] * np.exp(-t / tau)))
    o = run_scenario_named("cruise_lean", CONTROLLER, sc.preset())
    assert o.passed is (side < 0)
    if side < 0:
        assert o.metrics["lean_settling_time_s"] == pytest.approx(tau * math.log(20.0), abs=0.021)
    else:
        assert o.metrics["lean_settling_time_s"] == math.inf


@pytest.mark.parametrize("inside_samples, passed", [(1, False), (2, True)])
def test_cruise_lean_must_settle_before_the_end(replay, inside_samples, passed):
    # inside the band only from the last sample (settling time = the duration itself): not settled
    # before the end; from the sample before it: settled
    dt = 0.02
    replay(_cruise(lambda t: np.where(t < t[-1] - (inside_samples - 0.5) * dt, 5.0, 0.0), dt=dt))
    o = run_scenario_named("cruise_lean", CONTROLLER, sc.preset())
    assert o.passed is passed
    assert o.metrics["lean_settling_time_s"] == pytest.approx(THRESHOLDS["cruise_lean"]["duration_s"]
                                                              - (inside_samples - 1) * dt, abs=1e-9)


def test_cruise_lean_fails_a_run_that_did_not_complete(replay):
    replay(_cruise(lambda t: np.zeros_like(t), status="event"))
    o = run_scenario_named("cruise_lean", CONTROLLER, sc.preset())
    assert not o.passed and o.metrics["lean_settling_time_s"] == math.inf  # no settling time of a failed run


def test_cruise_lean_final_values_are_the_last_samples(replay):
    # lean and speed still changing at the end: the final figures are those of the last sample
    th = THRESHOLDS["cruise_lean"]

    def make(params, duration):
        t = np.arange(0.0, duration + 0.01, 0.02)
        return recorded(t, speed=th["speed"] + 0.001 * t, lean_deg=0.02 * (duration - t) + 0.01, params=params)

    replay(make)
    m = run_scenario_named("cruise_lean", CONTROLLER, sc.preset()).metrics
    assert m["final_lean_deg"] == pytest.approx(0.01, abs=1e-9)
    assert m["final_speed_error_m_s"] == pytest.approx(0.001 * th["duration_s"], rel=1e-6)


def test_cruise_lean_rms_and_torque_metrics_closed_form(replay):
    th = THRESHOLDS["cruise_lean"]
    w = 2 * math.pi / 2.0  # 5 whole periods in 10 s

    def make(params, duration):
        t = np.arange(0.0, duration, 0.01)  # whole periods, no repeated end point
        return recorded(t, speed=th["speed"] + 0.03 * np.sin(w * t), lean_deg=0.0, drive=-2.0 + 4.0 * np.sin(w * t),
                        tilt=3.0 * np.cos(w * t), params=params)

    replay(make)
    m = run_scenario_named("cruise_lean", CONTROLLER, sc.preset()).metrics
    assert m["rms_speed_error_m_s"] == pytest.approx(0.03 / math.sqrt(2), rel=1e-3)
    assert m["peak_drive_torque_nm"] == pytest.approx(6.0, rel=1e-3)
    assert m["rms_drive_torque_nm"] == pytest.approx(math.sqrt(4.0 + 8.0), rel=1e-3)  # mean^2 + a^2/2
    assert m["peak_tilt_torque_nm"] == pytest.approx(3.0, rel=1e-9)
    assert m["rms_tilt_torque_nm"] == pytest.approx(3.0 / math.sqrt(2), rel=1e-3)


# ---------------------------------------------------------------------- speed_steps
def _speed_steps(response, *, offset=0.0, dt=0.005):
    """Forward speed stepping through the references, each step ``prev + (v + offset - prev) r(t - tk)``."""
    th = THRESHOLDS["speed_steps"]
    times = [th["first_step_s"] + k * th["step_time_s"] for k in range(len(th["steps"]))]

    def make(params, duration):
        t = np.arange(0.0, duration + dt / 2, dt)
        v = np.zeros_like(t)
        prev = 0.0
        for tk, vk in zip(times, th["steps"]):
            sel = t >= tk - 1e-12
            v[sel] = prev + (vk + offset - prev) * response(t[sel] - tk)
            prev = vk
        return recorded(t, speed=v, params=params)

    return make


@pytest.mark.parametrize("side", [-1, 1])
def test_speed_steps_rise_time_pinned(replay, side):
    th = THRESHOLDS["speed_steps"]
    length = th["rise_s"] * (1 + side * EPS) / 0.8  # a ramp rises 10-90 % in 0.8 of its length
    replay(_speed_steps(lambda s: ramp(s, length)))
    o = run_scenario_named("speed_steps", CONTROLLER, sc.preset())
    assert o.passed is (side < 0)
    for key in ("step_0_to_1", "step_1_to_3", "step_3_to_5"):
        assert o.metrics[key]["rise_time_s"] == pytest.approx(0.8 * length, abs=0.006)
        assert o.metrics[key]["overshoot_pct"] == 0.0


@pytest.mark.parametrize("side", [-1, 1])
def test_speed_steps_overshoot_pinned(replay, side):
    th = THRESHOLDS["speed_steps"]
    fraction = th["overshoot_pct"] / 100 * (1 + side * EPS)
    zeta = zeta_for_overshoot(fraction)
    replay(_speed_steps(lambda s: second_order(s, zeta, 4.0)))
    o = run_scenario_named("speed_steps", CONTROLLER, sc.preset())
    assert o.passed is (side < 0)
    for key in ("step_0_to_1", "step_1_to_3", "step_3_to_5"):
        assert o.metrics[key]["overshoot_pct"] == pytest.approx(100 * fraction, rel=1e-3)
        assert abs(o.metrics[key]["steady_state_error"]) < 1e-4  # settled: e^{-zeta wn 7 s}


@pytest.mark.parametrize("side", [-1, 1])
@pytest.mark.parametrize("sign", [-1, 1])
def test_speed_steps_steady_state_error_pinned(replay, side, sign):
    th = THRESHOLDS["speed_steps"]
    offset = sign * th["error_m_s"] * (1 + side * EPS)
    replay(_speed_steps(lambda s: ramp(s, 1.0), offset=offset))
    o = run_scenario_named("speed_steps", CONTROLLER, sc.preset())
    assert o.passed is (side < 0)
    for key in ("step_0_to_1", "step_1_to_3", "step_3_to_5"):
        # the last sample of a step's window already belongs to the next step: 1 of 201 samples
        assert o.metrics[key]["steady_state_error"] == pytest.approx(offset, abs=abs(offset) / 150)


def test_speed_steps_fails_one_bad_step_of_three(replay):
    th = THRESHOLDS["speed_steps"]
    good, slow = (lambda s: ramp(s, 1.0)), (lambda s: ramp(s, 1.05 * th["rise_s"] / 0.8))
    # only the last step (3 -> 5 m/s, from 16.5 s) rises too slowly
    replay(_speed_steps(lambda s: np.where(s >= 0, good(s), 0.0)))
    assert run_scenario_named("speed_steps", CONTROLLER, sc.preset()).passed
    last = th["first_step_s"] + 2 * th["step_time_s"]

    def make(params, duration):
        t = np.arange(0.0, duration + 0.0025, 0.005)
        v = np.select([t >= last, t >= last - th["step_time_s"], t >= th["first_step_s"]],
                      [3.0 + 2.0 * slow(t - last), 1.0 + 2.0 * good(t - last + th["step_time_s"]),
                       good(t - th["first_step_s"])], 0.0)
        return recorded(t, speed=v, params=params)

    replay(make)
    o = run_scenario_named("speed_steps", CONTROLLER, sc.preset())
    assert not o.passed
    assert o.metrics["step_3_to_5"]["rise_time_s"] > th["rise_s"] > o.metrics["step_1_to_3"]["rise_time_s"]


# ---------------------------------------------------------------------- heading_step
def _heading(response, dt=0.005):
    th = THRESHOLDS["heading_step"]

    def make(params, duration):
        t = np.arange(0.0, duration + dt / 2, dt)
        return recorded(t, speed=th["speed"], heading_deg=th["step_deg"] * response(t - th["t_step_s"]),
                        params=params)

    return make


@pytest.mark.parametrize("side", [-1, 1])
def test_heading_step_settling_pinned(replay, side):
    th = THRESHOLDS["heading_step"]
    tau = th["settle_s"] * (1 + side * EPS) / math.log(1 / th["band_fraction"])  # enters 2 % at tau ln 50
    replay(_heading(lambda s: first_order(s, tau)))
    o = run_scenario_named("heading_step", CONTROLLER, sc.preset())
    assert o.passed is (side < 0)
    assert o.metrics["heading_settling_time_s"] == pytest.approx(tau * math.log(50.0), abs=0.006)
    assert o.metrics["heading_rise_time_s"] == pytest.approx(tau * math.log(9.0), abs=0.006)
    assert o.metrics["heading_overshoot_pct"] == 0.0


@pytest.mark.parametrize("side", [-1, 1])
def test_heading_step_overshoot_pinned(replay, side):
    th = THRESHOLDS["heading_step"]
    fraction = th["overshoot_pct"] / 100 * (1 + side * EPS)
    replay(_heading(lambda s: second_order(s, zeta_for_overshoot(fraction), 3.0)))
    o = run_scenario_named("heading_step", CONTROLLER, sc.preset())
    assert o.passed is (side < 0)
    assert o.metrics["heading_overshoot_pct"] == pytest.approx(100 * fraction, rel=1e-3)
    assert o.metrics["heading_settling_time_s"] < 3.0
    assert o.metrics["final_heading_error_deg"] == pytest.approx(0.0, abs=1e-6)


# ---------------------------------------------------------------------- figure_eight
def _figure_eight(error_deg, dt=0.05):
    """Heading = the figure-eight's reference + *error_deg(t)*."""
    th = THRESHOLDS["figure_eight"]
    rate = 2 * math.pi / th["loop_s"]

    def make(params, duration):
        t = np.arange(0.0, duration + dt / 2, dt)
        t0, lt = th["t0_s"], th["loop_s"]
        ref = np.select([t < t0, t < t0 + lt, t < t0 + 2 * lt],
                        [0.0, rate * (t - t0), 2 * math.pi - rate * (t - t0 - lt)], 0.0)
        return recorded(t, speed=th["speed"], heading_deg=np.degrees(ref) + error_deg(t), params=params)

    return make


@pytest.mark.parametrize("side", [-1, 1])
def test_figure_eight_rms_error_pinned(replay, side):
    th = THRESHOLDS["figure_eight"]
    level = th["rms_deg"] * (1 + side * EPS)
    replay(_figure_eight(lambda t: np.full_like(t, level)))
    o = run_scenario_named("figure_eight", CONTROLLER, sc.preset())
    assert o.passed is (side < 0)
    assert o.metrics["rms_heading_error_deg"] == pytest.approx(level, rel=1e-6)
    assert o.metrics["peak_heading_error_deg"] == pytest.approx(level, rel=1e-6)


@pytest.mark.parametrize("side", [-1, 1])
def test_figure_eight_peak_error_pinned(replay, side):
    # 1 deg error with one 2 s long excursion to the peak level: RMS about 2.5 deg, within its limit
    th = THRESHOLDS["figure_eight"]
    level = th["peak_deg"] * (1 + side * EPS)
    replay(_figure_eight(lambda t: np.where((t > 20.0) & (t < 22.0), level, -1.0)))
    o = run_scenario_named("figure_eight", CONTROLLER, sc.preset())
    assert o.passed is (side < 0)
    assert o.metrics["peak_heading_error_deg"] == pytest.approx(level, rel=1e-6)
    assert o.metrics["rms_heading_error_deg"] < 0.7 * th["rms_deg"]
    assert o.metrics["turn_radius_nominal_m"] == pytest.approx(th["speed"] * th["loop_s"] / (2 * math.pi), rel=1e-12)


# ---------------------------------------------------------------------- push
def _push(lean_after_push, dt=0.01):
    """Lean zero until the first push, then ``+-lean_after_push(t - t_push)`` after each push (the
    sample at a push time is the state before it, as the scenario records its segments)."""
    th = THRESHOLDS["push"]
    (t1, t2) = th["times_s"]

    def make(params, duration):
        t = np.arange(0.0, duration + dt / 2, dt)
        lean = np.select([t > t2, t > t1], [-lean_after_push(t - t2), lean_after_push(t - t1)], 0.0)
        return recorded(t, speed=th["speed"], lean_deg=lean, params=params)

    return make


@pytest.mark.parametrize("side", [-1, 1])
def test_push_recovery_time_pinned(replay, side):
    # 3 deg exp(-s / tau) is back within 0.5 deg at tau ln 6
    th = THRESHOLDS["push"]
    tau = th["recover_s"] * (1 + side * EPS) / math.log(3.0 / th["band_deg"])
    replay(_push(lambda s: 3.0 * np.exp(-s / tau)))
    o = run_scenario_named("push", CONTROLLER, sc.preset())
    assert o.passed is (side < 0)
    for key in ("push_1", "push_2"):
        assert o.metrics[key]["recovery_time_s"] == pytest.approx(tau * math.log(6.0), abs=0.011)
        assert o.metrics[key]["peak_lean_deg"] == pytest.approx(3.0 * math.exp(-0.01 / tau), rel=1e-9)


@pytest.mark.parametrize("side", [-1, 1])
def test_push_band_pinned(replay, side):
    # after 1 s at 3 deg the lean stays at the band's edge, just inside or just outside
    th = THRESHOLDS["push"]
    level = th["band_deg"] * (1 + side * EPS)
    replay(_push(lambda s: np.where(s < 1.0, 3.0, level)))
    o = run_scenario_named("push", CONTROLLER, sc.preset())
    assert o.passed is (side < 0)
    if side < 0:
        assert o.metrics["push_1"]["recovery_time_s"] == pytest.approx(1.0, abs=0.011)
    else:
        assert o.metrics["push_1"]["recovery_time_s"] == math.inf


# ---------------------------------------------------------------------- mismatch
def test_mismatch_corners_are_the_scaled_plants():
    p = sc.preset()
    f = THRESHOLDS["mismatch"]["fraction"]
    corners = dict(mismatch_corners(p))
    assert len(corners) == 8
    c = corners["mass+_inertia-_damping+"]
    assert c.shell_mass == pytest.approx(p.shell_mass * (1 + f), rel=1e-12)
    assert c.pendulum_mass == pytest.approx(p.pendulum_mass * (1 + f), rel=1e-12)
    np.testing.assert_allclose(c.pendulum_inertia, np.array(p.pendulum_inertia) * (1 - f), rtol=1e-12)
    np.testing.assert_allclose(c.shell_inertia, np.array(p.shell_inertia) * (1 - f), rtol=1e-12)
    for name in ("drive_damping", "tilt_damping", "rolling_damping", "spin_damping"):
        assert getattr(c, name) == pytest.approx(getattr(p, name) * (1 + f), rel=1e-12)
    assert c.shell_radius == p.shell_radius and c.pendulum_offset == p.pendulum_offset
    for bad in (0.0, 1.0, -0.1):
        with pytest.raises(sc.ParameterError):
            mismatch_corners(p, bad)


@pytest.mark.parametrize("side", [-1, 1])
def test_mismatch_speed_error_pinned(replay, side):
    # every corner settles its lean; one corner ends with a speed error at the threshold
    th = THRESHOLDS["mismatch"]
    p = sc.preset()
    heavy = dict(mismatch_corners(p))["mass+_inertia+_damping+"]
    error = th["speed_error_m_s"] * (1 + side * EPS)

    def make(params, duration):
        lean = lambda t: np.where(t < 1.0, 5.0, 0.0)  # noqa: E731
        return _cruise(lean, speed_error=-error if params == heavy else 0.01)(params, duration)

    replay(make)
    o = run_scenario_named("mismatch", CONTROLLER, p)
    assert o.passed is (side < 0)
    assert o.metrics["corners"] == 8
    assert o.metrics["stable_corners"] == (8 if side < 0 else 7)
    assert o.metrics["mass+_inertia+_damping+"]["final_speed_error_m_s"] == pytest.approx(-error, rel=1e-9)


def test_mismatch_runs_the_corners_of_its_fraction(replay):
    p = sc.preset()
    seen = []

    def make(params, duration):
        seen.append(params)
        return _cruise(lambda t: np.where(t < 1.0, 5.0, 0.0))(params, duration)

    replay(make)
    o = run_scenario_named("mismatch", CONTROLLER, p, fraction=0.1, corners=["mass+_inertia-_damping+"])
    assert o.passed and o.metrics["corners"] == 1
    assert seen == [dict(mismatch_corners(p, 0.1))["mass+_inertia-_damping+"]]
    assert seen[0].pendulum_mass == pytest.approx(1.1 * p.pendulum_mass, rel=1e-12)


def test_mismatch_runs_each_corner_for_its_duration_at_its_speed(replay):
    # each corner runs cruise_lean for the mismatch's duration, judged against the mismatch's speed
    th = THRESHOLDS["mismatch"]
    durations = []

    def make(params, duration):
        durations.append(duration)
        t = np.arange(0.0, duration + 0.01, 0.02)
        return recorded(t, speed=2.5 + 0.9 * th["speed_error_m_s"], lean_deg=np.where(t < 1.0, 5.0, 0.0),
                        params=params)

    replay(make)
    o = run_scenario_named("mismatch", CONTROLLER, sc.preset(), duration=4.0, speed=2.5)
    assert durations == [4.0] * 8
    assert o.passed and o.name == "mismatch" and isinstance(o.criterion, str)
    assert o.metrics["mass-_inertia-_damping-"]["final_speed_error_m_s"] == pytest.approx(
        0.9 * th["speed_error_m_s"], rel=1e-9)
    assert set(o.trajectories) == {label for label, _ in mismatch_corners(sc.preset())}
    assert all(float(traj.t[-1]) == pytest.approx(4.0, abs=0.011) for traj in o.trajectories.values())


def test_mismatch_fails_a_corner_whose_lean_does_not_settle(replay):
    p = sc.preset()
    light = dict(mismatch_corners(p))["mass-_inertia-_damping-"]

    def make(params, duration):
        level = 0.3 if params == light else 0.0  # outside the 0.25 deg band for good
        return _cruise(lambda t: np.where(t < 1.0, 5.0, level))(params, duration)

    replay(make)
    o = run_scenario_named("mismatch", CONTROLLER, p)
    assert not o.passed and o.metrics["stable_corners"] == 7
    assert o.metrics["mass-_inertia-_damping-"]["stable"] is False


# ---------------------------------------------------------------------- assert_closed_loop_meets
@pytest.mark.parametrize("side", [-1, 1])
def test_assert_closed_loop_meets_bounds_pinned(replay, side):
    # peak lean 5 deg: an upper bound just above passes, just below fails; a lower bound the other way
    replay(_cruise(lambda t: np.where(t < 1.0, 5.0, 0.0)))
    bound = 5.0 * (1 - side * EPS)
    if side < 0:
        assert_closed_loop_meets(CONTROLLER, sc.preset(), "cruise_lean", bounds={"peak_lean_deg": (None, bound)})
        with pytest.raises(AssertionError):
            assert_closed_loop_meets(CONTROLLER, sc.preset(), "cruise_lean", bounds={"peak_lean_deg": (bound, None)})
    else:
        with pytest.raises(AssertionError):
            assert_closed_loop_meets(CONTROLLER, sc.preset(), "cruise_lean", bounds={"peak_lean_deg": (None, bound)})
        assert_closed_loop_meets(CONTROLLER, sc.preset(), "cruise_lean", bounds={"peak_lean_deg": (bound, None)})
    # nested metrics by their dotted names
    replay(_speed_steps(lambda s: ramp(s, 1.0)))
    rise = 0.8
    assert_closed_loop_meets(CONTROLLER, sc.preset(), "speed_steps",
                             bounds={"step_1_to_3.rise_time_s": (rise * (1 - EPS), rise * (1 + EPS))})
    with pytest.raises(AssertionError):
        assert_closed_loop_meets(CONTROLLER, sc.preset(), "speed_steps",
                                 bounds={"step_1_to_3.rise_time_s": (None, rise * (1 - EPS))})


def test_assert_closed_loop_meets_fails_on_the_criterion_alone(replay):
    replay(_cruise(lambda t: np.full_like(t, 0.3)))  # never within 0.25 deg
    with pytest.raises(AssertionError):
        assert_closed_loop_meets(CONTROLLER, sc.preset(), "cruise_lean")
    replay(_cruise(lambda t: np.full_like(t, 0.2)))
    assert assert_closed_loop_meets(CONTROLLER, sc.preset(), "cruise_lean").passed


# ---------------------------------------------------------------------- the MPC's hard limits
LIMITS = MpcLimits(10.0, 8.0, drive_torque_rate=150.0, tilt_torque_rate=100.0, tilt_deg=12.0,
                   pendulum_pitch_deg=30.0)
TS_MPC = 0.02


def _limit_run(*, tilt=0.0, pitch=0.0, drive=0.0, tilt_torque=0.0, drive_step=0.0, tilt_step=0.0):
    """1 s at 200 Hz with the peaks given; the torques held per 20 ms sample, stepping once by the
    given amounts."""
    t = np.arange(0.0, 1.0 + 0.0025, 0.005)
    bump = np.where((t > 0.4) & (t < 0.45), 1.0, 0.0)
    held = np.floor(t / TS_MPC + 1e-9) >= 30  # from the 31st controller sample on
    return recorded(t, tilt_deg=tilt * bump, pendulum_pitch_deg=pitch * bump,
                    drive=drive * bump + drive_step * held, tilt=tilt_torque * bump + tilt_step * held)


@pytest.mark.parametrize("side", [-1, 1])
@pytest.mark.parametrize("limit", ["tilt_deg", "pendulum_pitch_deg", "drive_torque", "tilt_torque",
                                   "drive_torque_rate", "tilt_torque_rate"])
def test_limit_violations_pinned(limit, side):
    # state limits: honoured to 1e-9 deg, so 1e-3 of the limit beyond is a violation; torques and
    # their rates: honoured to 1e-4 of the limit (the QP's tolerance), so 5e-5 passes and 2e-4 fails
    value = getattr(LIMITS, limit)
    factor = (1 + side * 1e-3) if limit.endswith("_deg") else (1 + 5e-5 if side < 0 else 1 + 2e-4)
    kw = {"tilt_deg": "tilt", "pendulum_pitch_deg": "pitch", "drive_torque": "drive", "tilt_torque": "tilt_torque",
          "drive_torque_rate": "drive_step", "tilt_torque_rate": "tilt_step"}[limit]
    amount = value * factor * (TS_MPC if limit.endswith("_rate") else 1.0)
    limits = LIMITS if limit.endswith("_rate") else dataclasses.replace(LIMITS, drive_torque_rate=math.inf,
                                                                         tilt_torque_rate=math.inf)
    m = limit_violations(_limit_run(**{kw: amount}), limits, TS_MPC)
    assert m["hard_limits_honoured"] is (side < 0), m["violations"]
    key = {"tilt_deg": "tilt_deg", "pendulum_pitch_deg": "pendulum_pitch_deg", "drive_torque": "drive_torque_nm",
           "tilt_torque": "tilt_torque_nm", "drive_torque_rate": "drive_torque_rate_nm_s",
           "tilt_torque_rate": "tilt_torque_rate_nm_s"}[limit]
    expected = value * (factor - 1)
    assert m["violations"][key] == pytest.approx(max(0.0, expected), rel=1e-6, abs=1e-9)
    peak = {"tilt_deg": "peak_tilt_deg", "pendulum_pitch_deg": "peak_pendulum_pitch_deg",
            "drive_torque": "peak_drive_torque_nm", "tilt_torque": "peak_tilt_torque_nm",
            "drive_torque_rate": "peak_drive_torque_rate_nm_s", "tilt_torque_rate": "peak_tilt_torque_rate_nm_s"}[limit]
    assert m[peak] == pytest.approx(value * factor, rel=1e-9)


def test_assert_closed_loop_meets_passes_options_and_inclusive_bounds(replay):
    durations = []

    def make(params, duration):
        durations.append(duration)
        return _cruise(lambda t: np.where(t < 1.0, 5.0, 0.0))(params, duration)

    replay(make)
    outcome = assert_closed_loop_meets(CONTROLLER, sc.preset())  # cruise_lean by default
    assert outcome.name == "cruise_lean" and durations == [10.0]
    peak = outcome.metrics["peak_lean_deg"]
    # the options reach the scenario; a bound equal to the metric holds (the bounds are closed)
    outcome = assert_closed_loop_meets(CONTROLLER, sc.preset(), "cruise_lean", duration=4.0,
                                       bounds={"peak_lean_deg": (peak, peak)})
    assert durations[-1] == 4.0 and float(outcome.trajectories["cruise"].t[-1]) == pytest.approx(4.0, abs=0.011)
    for bad in (5.0, (1.0,), (1.0, 2.0, 3.0)):
        with pytest.raises(sc.ParameterError):
            assert_closed_loop_meets(CONTROLLER, sc.preset(), bounds={"peak_lean_deg": bad})
