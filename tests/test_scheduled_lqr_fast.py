"""ScheduledLqr's scalar step against the array route it replaced (issue 19, item 1).

The reference here is the law of :mod:`spherectl.control.scheduled_lqr` written on arrays, as the
controller computed it before: the attitude from :func:`np_quat_to_matrix` and :func:`np_euler_zxy`,
the axle-frame rates from ``(Rz Rx)^T R omega`` with numpy matrices, the gain and the trim from
:meth:`ScheduleTable.gain` and :meth:`ScheduleTable.trim`, ``np.clip`` saturation and the clamp
rule on arrays. The two must give the same torques and integrator to 1e-12 along closed-loop runs
(saturating, turning, held heading) and at random states.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.control.lqr import DESIGN_STATES, STATE_INDEX
from spherectl.control.scheduled_lqr import measure_state, state_indices
from spherectl.model.rotations import np_euler_zxy, np_quat_to_matrix, np_rot_x, np_rot_z


def _wrap(a):
    return float((a + math.pi) % (2.0 * math.pi) - math.pi)


def _measure_arrays(x, idx, radius):
    q = idx["quat_w"]
    rot = np_quat_to_matrix(x[q:q + 4])
    heading, lean, spin = np_euler_zxy(rot)
    frame = np_rot_z(heading) @ np_rot_x(lean)
    o = idx["omega_x"]
    w = frame.T @ (rot @ x[o:o + 3])
    spin_rate = w[1] - w[2] * math.tan(lean)
    return {"heading": heading, "lean": lean, "spin": spin,
            "pendulum_pitch": _wrap(spin + x[idx["drive_angle"]]), "tilt": float(x[idx["tilt"]]),
            "lean_rate": float(w[0]), "axle_rate": float(w[1]), "normal_rate": float(w[2]),
            "pendulum_pitch_rate": float(spin_rate + x[idx["drive_rate"]]), "tilt_rate": float(x[idx["tilt_rate"]]),
            "forward_speed": float(radius * (w[1] * math.cos(lean) - w[2] * math.sin(lean)))}


class _ArrayLqr(sc.Controller):
    """The array route (module docstring), with its own integrator and held heading."""

    def __init__(self, table, model, discrete=True):
        self.table, self.discrete, self.idx = table, discrete, state_indices(model)
        self.sample_time = float(table.sample_time)
        self.limits = np.array(table.limits, dtype=float)
        self.reset()

    def reset(self):
        self.integral, self.held, self.saturated_samples = 0.0, None, 0

    def __call__(self, t, x, reference):
        ref = sc.Reference.parse(reference)
        tab = self.table
        m = _measure_arrays(np.asarray(x, dtype=float), self.idx, tab.shell_radius)
        if ref.heading is None:
            if self.held is None:
                self.held = m["heading"]
            heading_ref = self.held
        else:
            heading_ref = ref.heading
        x0, u0 = tab.trim(ref.speed, ref.yaw_rate)
        dev = np.array([m[s] if s in m else 0.0 for s in DESIGN_STATES]) - x0
        dev[STATE_INDEX["pendulum_pitch"]] = _wrap(dev[STATE_INDEX["pendulum_pitch"]])
        i_h, i_z = STATE_INDEX["heading_error"], STATE_INDEX["speed_error_integral"]
        dev[i_h] = np.clip(_wrap(m["heading"] - heading_ref), -tab.heading_error_limit, tab.heading_error_limit)
        dev[i_z] = self.integral
        k = tab.gain(m["forward_speed"], discrete=self.discrete)
        u_raw = u0 - k @ dev
        u = np.clip(u_raw, -self.limits, self.limits)
        saturated = u != u_raw
        self.saturated_samples += int(np.any(saturated))
        step = tab.sample_time * (m["forward_speed"] - ref.speed)
        if tab.anti_windup == "clamp" and np.any(saturated):
            push = -k[:, i_z] * step
            if np.any(saturated & (np.sign(push) == np.sign(u_raw)) & (push != 0.0)):
                step = 0.0
        self.integral += step
        return u


@pytest.fixture(scope="module")
def table():
    return sc.design_schedule(sc.preset(), sc.load_lqr_config("controllers/lqr_cruise.toml")).table()


def test_measure_state_equals_the_array_route(model):
    rng = np.random.default_rng(3)
    idx = state_indices(model)
    params = sc.preset()
    for _ in range(200):
        ic = sc.InitialCondition(speed=rng.uniform(-2.0, 8.0), lean_deg=rng.uniform(-60, 60),
                                 pendulum_pitch_deg=rng.uniform(-170, 170), tilt_deg=rng.uniform(-20, 20),
                                 lean_rate_deg_s=rng.uniform(-90, 90), heading_deg=rng.uniform(-179, 179))
        x = ic.state(model, params)
        x[model.index("omega_x"):model.index("omega_x") + 3] += rng.normal(size=3)  # any body rates
        x[model.index("quat_w"):model.index("quat_w") + 4] *= rng.uniform(0.5, 2.0)  # unnormalised
        got, want = measure_state(x, idx, params.shell_radius), _measure_arrays(x, idx, params.shell_radius)
        assert got.keys() == want.keys()
        for name in want:
            assert got[name] == pytest.approx(want[name], abs=1e-12, rel=1e-12), name


@pytest.mark.parametrize("discrete", [True, False])
def test_random_states_give_the_array_routes_torques(table, model, discrete):
    """Speeds below, inside and above the grid (held gains), turns, the clamp rule at the limits."""
    rng = np.random.default_rng(19)
    params = sc.preset()
    small = dataclasses.replace(table, limits=(0.5, 0.3))  # saturates often: the clamp rule decides
    saturated = 0
    for tab in (table, small):
        fast, ref_route = sc.ScheduledLqr(tab, model, discrete=discrete), _ArrayLqr(tab, model, discrete)
        for _ in range(150):
            ic = sc.InitialCondition(speed=rng.uniform(-1.0, 8.0), lean_deg=rng.uniform(-10, 10),
                                     pendulum_pitch_deg=rng.uniform(-20, 20), tilt_deg=rng.uniform(-5, 5),
                                     lean_rate_deg_s=rng.uniform(-20, 20), heading_deg=rng.uniform(-20, 20))
            x = ic.state(model, params)
            heading = None if rng.uniform() < 0.3 else rng.uniform(-3.0, 3.0)
            ref = sc.Reference(rng.uniform(table.speeds[0], table.speeds[-1]), heading, rng.uniform(-0.3, 0.3))
            u_fast, u_ref = fast(0.0, x, ref), ref_route(0.0, x, ref)
            assert isinstance(u_fast, np.ndarray) and u_fast.shape == (2,)
            np.testing.assert_allclose(u_fast, u_ref, rtol=0, atol=1e-12)
            assert fast.integral == pytest.approx(ref_route.integral, abs=1e-12)
        assert fast.saturated_samples == ref_route.saturated_samples
        saturated += fast.saturated_samples
    assert saturated > 50  # the clamp branch was exercised


def test_closed_loop_runs_equal_the_array_route(table, model):
    """A heading step while accelerating, saturating: the whole trajectory agrees."""
    params = sc.preset()
    tab = dataclasses.replace(table, limits=(1.5, 1.0))
    x0 = sc.InitialCondition(speed=1.0, lean_deg=4.0).state(model, params)
    sim = sc.Simulator(model, params)

    def ref(t):
        return sc.Reference(3.0 if t > 0.5 else 1.0, 0.6 if t > 1.0 else None, 0.1 if t > 2.0 else 0.0)

    fast = sc.ScheduledLqr(tab, model)
    a = sim.run(x0, 3.0, fast, reference=ref)
    b = sim.run(x0, 3.0, _ArrayLqr(tab, model), reference=ref)
    assert fast.saturated_samples > 0
    np.testing.assert_allclose(a.signal("drive_torque"), b.signal("drive_torque"), rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.signal("tilt_torque"), b.signal("tilt_torque"), rtol=0, atol=1e-9)


def test_reference_outside_the_grid_is_refused(table, model):
    ctrl = sc.ScheduledLqr(table, model)
    x = sc.InitialCondition(speed=1.0).state(model, sc.preset())
    with pytest.raises(sc.ParameterError, match="reference speed 99"):
        ctrl(0.0, x, 99.0)
