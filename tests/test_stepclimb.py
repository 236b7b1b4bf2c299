"""The planar step-climb model: energy, contact forces, and the thesis's claims of 3.2.2 on the prototype."""

from __future__ import annotations


import numpy as np
import pytest

import spherectl as sc

PROTOTYPE = sc.preset("prototype")
H_MAX = sc.max_step_from_rest(PROTOTYPE.com_displacement, PROTOTYPE.shell_radius)


@pytest.fixture(scope="module")
def cmg_step():
    """The 13 cm CMG climb of figure 3-7, densely sampled."""
    return sc.simulate_step_climb(PROTOTYPE, sc.cmg_climb_setup(0.13, sc.prototype_cmg()), samples_per_second=2000)


def test_pendulum_alone_climbs_just_below_the_closed_form_step_and_not_just_above():
    below = sc.simulate_step_climb(PROTOTYPE, sc.StepClimbSetup(step_height=0.98 * H_MAX), samples_per_second=50)
    above = sc.simulate_step_climb(PROTOTYPE, sc.StepClimbSetup(step_height=1.02 * H_MAX), samples_per_second=50)
    assert below.outcome == "climbed" and below.liftoff_time == 0.0
    assert above.outcome == "no_climb" and above.liftoff_time is None and set(above.phase) == {"double"}
    # quasi-static climb: the friction it needs is that of the weight on the edge at lift-off, cot(eps0)
    bound = sc.static_friction_bound(0.98 * H_MAX, PROTOTYPE.shell_radius)
    assert below.required_friction == pytest.approx(bound, rel=0.02)
    # the drive motor holds the horizontal pendulum: Mp g d
    assert below.peak_drive_torque == pytest.approx(12 * 9.81 * 0.1, rel=0.02)


@pytest.mark.parametrize("height, slowest", [(0.10, 0.75), (0.13, 1.0)])
def test_cmgs_climb_the_hole_and_the_step_in_half_a_second_to_a_second(height, slowest):
    setup = sc.cmg_climb_setup(height, sc.prototype_cmg())
    with_cmg = sc.simulate_step_climb(PROTOTYPE, setup, samples_per_second=20)
    without = sc.simulate_step_climb(PROTOTYPE, setup.replace(cmg=None), samples_per_second=20)
    assert with_cmg.outcome == "climbed" and 0.4 < with_cmg.climb_time < slowest
    assert without.outcome == "no_climb"
    # traction: far above the pendulum-alone climb, at least the static bound at lift-off
    assert with_cmg.required_friction > sc.static_friction_bound(height, PROTOTYPE.shell_radius)
    assert with_cmg.required_friction > 1.5


def test_the_cmg_manoeuvre_fails_well_above_the_thesis_step():
    result = sc.simulate_step_climb(PROTOTYPE, sc.cmg_climb_setup(0.17, sc.prototype_cmg()), samples_per_second=20)
    assert result.outcome in ("no_climb", "lost_contact") and result.climb_time is None


def test_contact_forces_agree_with_finite_differences_of_the_centre_of_mass(cmg_step):
    r = cmg_step
    p = PROTOTYPE
    edge = r.phase == "edge"
    t = r.time[edge]
    gamma = r.state[edge, 1]
    com = r.centre[edge] + p.pendulum_mass / p.total_mass * p.pendulum_offset * np.column_stack([-np.sin(gamma), -np.cos(gamma)])
    velocity = np.gradient(com, t, axis=0)
    accel = np.gradient(velocity, t, axis=0)
    centre_velocity = np.gradient(r.centre[edge], t, axis=0)
    force = p.total_mass * (accel + [0.0, p.gravity]) + p.rolling_damping * centre_velocity
    eps = r.contact_angle[edge]
    normal = force[:, 0] * -np.cos(eps) + force[:, 1] * np.sin(eps)
    friction = force[:, 0] * np.sin(eps) + force[:, 1] * np.cos(eps)
    inner = slice(5, -5)
    assert np.allclose(normal[inner], r.normal_force[edge][inner], rtol=2e-3, atol=0.05)
    assert np.allclose(friction[inner], r.friction_force[edge][inner], rtol=2e-3, atol=0.05)
    # the reported coefficient is the largest |F_t| / N along the climb
    ratio = np.abs(friction[inner]) / normal[inner]
    assert np.max(ratio) == pytest.approx(r.required_friction, rel=2e-3)
    assert np.max(ratio) <= r.required_friction * (1 + 1e-6) + 2e-3


def test_slip_is_detected_just_below_the_required_friction(cmg_step):
    mu = cmg_step.required_friction
    setup = sc.cmg_climb_setup(0.13, sc.prototype_cmg())
    slips = sc.simulate_step_climb(PROTOTYPE, setup.replace(friction=0.99 * mu), samples_per_second=20)
    grips = sc.simulate_step_climb(PROTOTYPE, setup.replace(friction=1.01 * mu), samples_per_second=20)
    assert slips.outcome == "slipped" and slips.events[-1][1] == "slipped"
    assert slips.events[-1][0] < cmg_step.required_friction_time + 1e-6
    assert grips.outcome == "climbed" and grips.climb_time == pytest.approx(cmg_step.climb_time, rel=1e-6)


def test_energy_is_conserved_with_cmgs_and_no_damping():
    """Free pendulum and gimbals, no damping: rolling, plastic impact at the edge, pivoting on it.
    Between impacts E = T2 + V drifts by less than 1e-9 of itself (rtol 1e-9); impacts lose energy."""
    params = PROTOTYPE.replace(drive_damping=0.0, rolling_damping=0.0)
    setup = sc.StepClimbSetup(step_height=0.03, cmg=sc.prototype_cmg(), pendulum_mode="free", gimbal_mode="free",
                              start_gap=0.02, start_speed=3.0, pendulum_start=-0.3, gimbal_start=0.2,
                              start_gimbal_rate=1.0, duration=0.4)
    r = sc.simulate_step_climb(params, setup, samples_per_second=500)
    kinds = [kind for _, kind in r.events]
    assert kinds[0] == "touch" and "edge" in set(r.phase)
    assert np.ptp(r.state[:, 2]) > 0.01  # the gimbals move, driven by the gyroscopic coupling
    boundaries = [0.0] + [t for t, _ in r.events] + [r.time[-1]]
    for a, b in zip(boundaries[:-1], boundaries[1:]):
        inside = (r.time > a + 1e-9) & (r.time < b - 1e-9)
        if inside.sum() > 2:
            energy = r.energy[inside]
            assert np.ptp(energy) < 1e-9 * np.max(np.abs(energy))
    touch = r.events[0][0]
    assert r.energy[r.time > touch + 1e-9][0] < r.energy[r.time < touch - 1e-9][-1]


def test_work_of_the_servos_balances_the_energy(cmg_step):
    r = cmg_step
    work = np.concatenate([[0.0], np.cumsum(0.5 * (r.input_power[1:] + r.input_power[:-1]) * np.diff(r.time))])
    change = r.energy - r.energy[0]
    assert np.max(change) > 20.0  # it lifts 15 kg by 13 cm and more
    assert np.max(np.abs(change - work)) < 1e-4 * np.max(change)


def test_a_rolling_approach_touches_the_edge_and_climbs():
    setup = sc.StepClimbSetup(step_height=0.5 * H_MAX, start_gap=0.02, start_speed=0.5, duration=3.0)
    r = sc.simulate_step_climb(PROTOTYPE, setup, samples_per_second=50)
    assert [kind for _, kind in r.events][0] == "touch" and r.outcome == "climbed"
    assert r.time[r.phase == "floor"].max() == pytest.approx(r.events[0][0], abs=1e-9)


def test_simulated_max_step_of_the_pendulum_alone_brackets_the_closed_form():
    found = sc.max_climbable_step(PROTOTYPE, sc.StepClimbSetup(step_height=H_MAX, duration=5.0),
                                  low=0.9 * H_MAX, high=1.1 * H_MAX, tolerance=1e-4)
    assert 0.985 * H_MAX < found <= H_MAX


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: sc.simulate_step_climb(PROTOTYPE, sc.StepClimbSetup(step_height=0.3)),
         r"step_height = 0.3 m must satisfy 0 < step_height < shell_radius = 0.23"),
        (lambda: sc.StepClimbSetup(step_height=0.1, gimbal_start=2.0), r"gimbal_start = 2.0 rad must satisfy"),
        (lambda: sc.StepClimbSetup(step_height=0.1, pendulum_mode="locked"), r"pendulum_mode = 'locked' must be 'servo' or 'free'"),
        (lambda: sc.StepClimbSetup(step_height=0.1, start_speed=1.0), r"start_speed = 1.0 rad/s with start_gap = 0"),
        (lambda: sc.StepClimbSetup(step_height=0.1, friction=0.0), r"friction = 0.0 must be > 0"),
        (lambda: sc.StepClimbSetup(step_height=0.1).replace(frction=1.0), r"unknown StepClimbSetup field 'frction'"),
        (lambda: sc.cmg_climb_setup(0.1, None, gimbal_amplitude=0.0), r"gimbal_amplitude = 0.0 rad must satisfy"),
        (lambda: sc.static_friction_bound(0.3, 0.23), r"step_height = 0.3 m must satisfy"),
        (lambda: sc.max_climbable_step(PROTOTYPE, sc.StepClimbSetup(step_height=0.01), low=0.02, high=0.03),
         r"low = 0.02 m: the manoeuvre does not climb it"),
        (lambda: sc.simulate_step_climb(PROTOTYPE, sc.StepClimbSetup(step_height=0.01), samples_per_second=0),
         r"samples_per_second = 0 must be > 0"),
    ],
)
def test_errors(make, message):
    with pytest.raises(sc.ParameterError, match=message):
        make()
