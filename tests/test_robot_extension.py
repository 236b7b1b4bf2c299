"""The real-robot extension of the model (issue 15): two-stage pendulum, shell centre-of-mass
offset, joint friction, tilt end stops, the stand chart.

The independent sympy derivation covers every new term in tests/test_crosscheck.py (the
``extension`` parameter set); here: today's model unchanged bit for bit, the reduction of the
two-stage pendulum to one stage, and limiting cases by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.model.integrator import integrate

# xdot of today's model computed with main at c7158ae, before the extension (same states and
# inputs as below): the extension at its defaults must not change a single bit.
MAIN_XDOT = {
    "simulation": [0.09078947368421052, 0.07201754385964912, 0.03833333333333326, 0.025000000000000012,
                   0.21500000000000002, 0.375, 0.7666666666666666, 0.9, -5.622448221584064, 0.4562092792721828,
                   -0.2507981559798601, 2.6678155680975313, 3.2871272972201964],
    "thesis": [0.16153846153846163, 0.2846153846153847, 0.4076923076923078, 0.5307692307692309, 0.653846153846154,
               0.776923076923077, 0.9, -2.7743202811756382, 2.8923412962857458, -0.9694170394437454,
               0.6916706973784552, -0.32266426955038696, 0.9426598138268306, 4.634510352899388],
}


@pytest.mark.parametrize("chart", sorted(MAIN_XDOT))
def test_extension_at_its_defaults_is_todays_model_bit_for_bit(chart):
    model = sc.build_model(sc.ModelSpec(chart=chart))
    x = np.linspace(-0.7, 0.9, model.nx)
    if chart == "simulation":
        x[2:6] = [0.9, 0.1, -0.3, 0.2]
    assert model.xdot(x, sc.preset("thesis"), u=[0.5, -0.2]).tolist() == MAIN_XDOT[chart]
    # and today's files: the thesis robot's dict has no extension key, and reads back the same
    assert list(sc.preset("thesis").to_dict()) == [
        "shell_mass", "shell_radius", "shell_inertia", "pendulum_mass", "pendulum_offset", "pendulum_inertia",
        "gravity", "drive_damping", "tilt_damping", "rolling_damping", "spin_damping"]
    assert sc.RobotParams.from_dict(sc.preset("thesis").to_dict()) == sc.preset("thesis")


def _two_stage():
    return sc.preset("thesis").replace(hub_mass=3.0, hub_offset=0.04, hub_inertia=(0.05, 0.04, 0.03),
                                       pendulum_mass=12.0, pendulum_offset=0.12)


def _combined(p: sc.RobotParams) -> sc.RobotParams:
    """One rigid pendulum equivalent to hub + bob with the tilt held at 0: both centres of mass on
    the -z axis, so the combined principal axes are the common ones (parallel-axis theorem)."""
    m = p.pendulum_mass + p.hub_mass
    d = (p.pendulum_mass * p.pendulum_offset + p.hub_mass * p.hub_offset) / m
    shift = p.pendulum_mass * (p.pendulum_offset - d) ** 2 + p.hub_mass * (p.hub_offset - d) ** 2
    ip, ih = p.pendulum_inertia, p.hub_inertia
    inertia = (ip[0] + ih[0] + shift, ip[1] + ih[1] + shift, ip[2] + ih[2])
    return p.replace(hub_mass=0.0, hub_offset=0.0, hub_inertia=(0.0, 0.0, 0.0), pendulum_mass=m,
                     pendulum_offset=d, pendulum_inertia=inertia)


@pytest.mark.parametrize("chart", ["simulation", "analysis", "thesis"])
def test_two_stage_pendulum_with_locked_tilt_is_one_rigid_pendulum(chart):
    two = _two_stage()
    one = _combined(two)
    model = sc.build_model(sc.ModelSpec(chart=chart, tilt="locked"))
    rng = np.random.default_rng(3)
    for _ in range(5):
        state = sc.PhysicalState(rng.uniform(-1, 1, 2), _rotation(rng), rng.uniform(-2, 2, 3),
                                 rng.uniform(-1, 1), 0.0, rng.uniform(-2, 2), 0.0)
        x = model.from_physical(state, two)
        u = rng.uniform(-2, 2, 1)
        a, b = model.xdot(x, two, u=u, c=[0.0]), model.xdot(x, one, u=u, c=[0.0])
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10)
    # with the tilt free the hub does not tilt: the two are different robots
    free = sc.build_model(sc.ModelSpec(chart=chart))
    state = sc.PhysicalState(np.zeros(2), np.eye(3), np.zeros(3), 0.3, 0.4, 0.0, 0.0)
    assert not np.allclose(free.xdot(free.from_physical(state, two), two, u=[0.0, 0.0]),
                           free.xdot(free.from_physical(state, one), one, u=[0.0, 0.0]), atol=1e-6)


def _rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _extrema(t, y):
    """Times and values of the interior local extrema of a sampled signal (parabolic refinement)."""
    i = np.where((np.diff(np.sign(np.diff(y))) != 0))[0] + 1
    out_t, out_y = [], []
    for k in i:
        y0, y1, y2 = y[k - 1], y[k], y[k + 1]
        den = y0 - 2 * y1 + y2
        s = 0.5 * (y0 - y2) / den if den != 0 else 0.0
        out_t.append(t[k] + s * (t[1] - t[0]))
        out_y.append(y1 - 0.25 * (y0 - y2) * s)
    return np.array(out_t), np.array(out_y)


def test_stand_periods_by_hand_hub_swings_with_the_drive_not_with_the_tilt():
    p = _two_stage().replace(drive_damping=0.0, tilt_damping=0.0)
    amp = math.radians(1.0)
    g = p.gravity
    # drive swing (tilt locked): hub and bob swing together about the axle
    j = p.pendulum_inertia[1] + p.pendulum_mass * p.pendulum_offset**2 + p.hub_inertia[1] + p.hub_mass * p.hub_offset**2
    t_drive = 2 * math.pi * math.sqrt(j / (g * (p.pendulum_mass * p.pendulum_offset + p.hub_mass * p.hub_offset)))
    # tilt swing (drive locked): the bob alone
    t_tilt = 2 * math.pi * math.sqrt((p.pendulum_inertia[0] + p.pendulum_mass * p.pendulum_offset**2)
                                     / (g * p.pendulum_mass * p.pendulum_offset))
    correction = 1 + amp**2 / 16  # finite amplitude, first order
    for drive, tilt, name, expected in (("passive", "locked", "drive_angle", t_drive),
                                        ("locked", "passive", "tilt", t_tilt)):
        model = sc.build_model(sc.ModelSpec(chart="stand", drive=drive, tilt=tilt))
        times = np.linspace(0.0, 3.2 * expected, 6001)
        sol = integrate(model, [amp, 0.0], times, p, c=[0.0], rtol=1e-12, atol=1e-12)
        te, _ = _extrema(times, sol.signal(name))
        measured = 2 * float(np.mean(np.diff(te)))
        assert measured == pytest.approx(expected * correction, rel=2e-5)


def test_coulomb_friction_decays_the_stand_swing_linearly():
    fc = 0.3
    p = _two_stage().replace(tilt_damping=0.0, tilt_coulomb=fc, friction_velocity=1e-3)
    k = p.pendulum_mass * p.gravity * p.pendulum_offset
    model = sc.build_model(sc.ModelSpec(chart="stand", drive="locked", tilt="passive"))
    times = np.linspace(0.0, 6.0, 24001)
    sol = integrate(model, [0.15, 0.0], times, p, c=[0.0], rtol=1e-10, atol=1e-12)
    _, peaks = _extrema(times, sol.signal("tilt"))
    mags = np.abs(peaks[:6])
    assert mags[-1] < 0.5 * mags[0]
    # energy balance between successive extrema: k (cos a2 - cos a1) = Fc (a1 + a2), i.e. a drop
    # of about 2 Fc / k per half swing whatever the amplitude (viscous damping: proportional to it)
    drops = -np.diff(mags)
    np.testing.assert_allclose(drops, 2 * fc / k, rtol=0.03)
    exact = k * (np.cos(mags[1:]) - np.cos(mags[:-1])) / (mags[1:] + mags[:-1])
    np.testing.assert_allclose(exact, fc, rtol=0.01)


def test_stiction_adds_breakaway_torque_near_rest_only():
    base = sc.preset("thesis").replace(tilt_coulomb=0.5, tilt_stiction=0.3, friction_velocity=0.001,
                                       stribeck_velocity=0.05, tilt_damping=0.0)
    model = sc.build_model(sc.ModelSpec(chart="stand", drive="locked", tilt="passive"))
    j = base.pendulum_inertia[0] + base.pendulum_mass * base.pendulum_offset**2
    for rate, torque in ((0.01, 0.5 + 0.3 * math.exp(-0.04)), (1.0, 0.5), (-0.01, 0.5 + 0.3 * math.exp(-0.04))):
        acc = model.xdot([0.0, rate], base, c=[0.0])[1]
        assert -acc * j == pytest.approx(torque * math.tanh(rate / 0.001), rel=1e-9)


def test_tilt_end_stop_is_a_conservative_spring_plus_hunt_crossley_damping():
    p = sc.preset("thesis").replace(tilt_damping=0.0, tilt_upper=0.2, tilt_lower=-0.2, tilt_stop_stiffness=2000.0)
    model = sc.build_model(sc.ModelSpec(chart="stand", drive="locked", tilt="passive"))
    times = np.linspace(0.0, 2.0, 4001)
    sol = integrate(model, [0.0, 3.0], times, p, c=[0.0], rtol=1e-11, atol=1e-12)
    beta = sol.signal("tilt")
    energy = sol.evaluate("energy", "energy")
    assert beta.max() > 0.2 and beta.min() < -0.2  # it hit both stops
    assert np.ptp(energy) < 1e-6 * abs(energy[0] - energy.min() + 1.0)
    # the penetration by hand: all kinetic energy at contact goes into the stop (and gravity)
    j = p.pendulum_inertia[0] + p.pendulum_mass * p.pendulum_offset**2
    mgd = p.pendulum_mass * p.gravity * p.pendulum_offset
    e_contact = 0.5 * j * 9.0 - mgd * (1 - math.cos(0.2))
    pen = beta.max() - 0.2
    assert 0.5 * 2000.0 * pen**2 + mgd * (math.cos(0.2) - math.cos(0.2 + pen)) == pytest.approx(e_contact, rel=1e-3)
    # Hunt-Crossley damping dissipates, only in contact
    damped = integrate(model, [0.0, 3.0], times, p.replace(tilt_stop_damping=500.0), c=[0.0], rtol=1e-11, atol=1e-12)
    e2 = damped.evaluate("energy", "energy")
    b2 = damped.signal("tilt")
    free = (b2 < 0.2) & (b2 > -0.2)
    assert e2[-1] < e2[0] - 0.1
    assert np.all(np.abs(np.diff(e2)[free[1:] & free[:-1]]) < 1e-6)


def test_tilt_stop_events_in_simulation():
    p = sc.preset("thesis").replace(tilt_upper=0.1, tilt_stop_stiffness=5000.0, tilt_stop_damping=100.0)
    model = sc.build_model(sc.ModelSpec(chart="simulation", drive="passive", tilt="passive"))
    x0 = model.from_physical(sc.PhysicalState(np.zeros(2), np.eye(3), np.zeros(3), 0.0, 0.0, 0.0, 2.0), p)
    opts = sc.SimulationOptions(tilt_stop_events=True, stop_at_events=False, method="bdf", output_step=0.001)
    traj = sc.Simulator(model, p, options=opts).run(x0, 0.3)
    names = [e.name for e in traj.events]
    assert names and names[0] == "tilt_stop_upper"
    tilt = traj.x[:, model.index("tilt")]
    first = traj.t[np.argmax(tilt > 0.1)]
    assert traj.events[0].time == pytest.approx(first, abs=1.5e-3)
    assert tilt.max() < 0.1 + 0.05  # the stop holds it
    # without stiffness there is no stop, hence no event
    soft = sc.Simulator(model, p.replace(tilt_stop_stiffness=0.0), options=opts).run(x0, 0.3)
    assert not soft.events


@pytest.mark.parametrize("field,value,match", [
    ("hub_mass", -1.0, "hub_mass = -1.0 is not allowed"),
    ("hub_inertia", (1.0, 0.1, 0.1), "hub_inertia .* triangle inequality"),
    ("friction_velocity", 0.0, "friction_velocity = 0.0 rad/s is not allowed: it must be > 0"),
    ("tilt_upper", -4.0, "tilt_lower = .* must be < tilt_upper"),
    ("shell_com_offset", (0.3, 0.0, 0.0), "shell_com_offset = .* must be < shell_radius"),
    ("tilt_coulomb", -0.1, "tilt_coulomb = -0.1 is not allowed"),
])
def test_extension_parameters_are_validated(field, value, match):
    with pytest.raises(sc.ParameterError, match=match):
        sc.preset("thesis").replace(**{field: value})
