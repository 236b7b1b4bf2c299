"""The CMG pair in the 3D model: still gimbals change nothing but inertia, the output torque is
thesis eq. 3.13, and the flywheels' spin energy survives gimbal motion."""

from __future__ import annotations

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.simulation.thesis_checks import undamped
from spherectl.model.integrator import integrate

from .conftest import random_physical_state

SPIN_INERTIA, TRANSVERSE_INERTIA = 0.010, 0.006  # kg m^2 per rotor (thesis 3.2.1: 10 g m^2)
SPIN = 10000 * 2 * math.pi / 60  # 10000 rpm


def _with_cmg(state: sc.PhysicalState, **cmg) -> sc.PhysicalState:
    return sc.PhysicalState(state.centre, state.shell_rotation, state.shell_omega, state.alpha, state.beta,
                            state.alpha_dot, state.beta_dot, **cmg)


@pytest.mark.parametrize("chart", ["simulation", "analysis"])
def test_still_gimbals_only_add_inertia(chart):
    """Gimbals locked at 0 with counter-rotating rotors: the net spin momentum is zero, and the
    robot moves exactly as one without CMGs whose pendulum carries the rotors' transverse inertia
    (2 It about the pendulum's y and z axes; nothing about x, where the rotors spin freely)."""
    rng = np.random.default_rng(21)
    params = sc.preset()
    with_cmg = sc.build_model(sc.ModelSpec(chart=chart, cmg="locked"))
    plain = sc.build_model(sc.ModelSpec(chart=chart))
    ixx, iyy, izz = params.pendulum_inertia
    heavier = params.replace(pendulum_inertia=(ixx, iyy + 2 * TRANSVERSE_INERTIA, izz + 2 * TRANSVERSE_INERTIA))
    state = random_physical_state(rng, rate=2.0)
    x_cmg = with_cmg.from_physical(_with_cmg(state, flywheel_spin=(SPIN, -SPIN)), params)
    c = [0.0, SPIN_INERTIA, TRANSVERSE_INERTIA]
    a = integrate(with_cmg, x_cmg, [0.0, 1.0], params, u=[1.0, -0.5], c=c, rtol=1e-12, atol=1e-12)
    b = integrate(plain, plain.from_physical(state, heavier), [0.0, 1.0], heavier, u=[1.0, -0.5],
                  rtol=1e-12, atol=1e-12)
    for output in ("shell_rotation", "pendulum_com"):
        np.testing.assert_allclose(a.evaluate("geometry", output)[-1], b.evaluate("geometry", output)[-1], atol=1e-8)
    # and with co-rotating rotors (net momentum 2 L) the motion is different: the test can fail
    x_co = with_cmg.from_physical(_with_cmg(state, flywheel_spin=(SPIN, SPIN)), params)
    co = integrate(with_cmg, x_co, [0.0, 1.0], params, u=[1.0, -0.5], c=c, rtol=1e-10, atol=1e-10)
    assert np.max(np.abs(co.evaluate("geometry", "shell_rotation")[-1] - b.evaluate("geometry", "shell_rotation")[-1])) > 1e-2


@pytest.mark.parametrize("delta", np.radians([0.0, 20.0, 45.0, 70.0, 89.0]))
def test_output_torque_is_thesis_3_13(delta):
    """Robot at rest, pendulum locked in the shell, gimbals turning at delta_dot: the pair's
    torque on the robot about the axle is -2 L cos(delta) delta_dot (eq. 3.13, L = Is W), which
    rolls the rigid robot about its contact line with inertia
    I_c = Iyy_s + Iyy_p + 2 It cos^2(delta) + Ms r^2 + Mp (r - d)^2."""
    params = sc.preset()
    model = sc.build_model(sc.ModelSpec(chart="simulation", drive="locked", tilt="locked", cmg="torque"))
    rate = 3.0
    state = _with_cmg(sc.PhysicalState(np.zeros(2), np.eye(3), np.zeros(3), 0.0, 0.0, 0.0, 0.0),
                      gimbal_angle=delta, gimbal_rate=rate, flywheel_spin=(SPIN, -SPIN))
    x = model.from_physical(state, params)
    xdot = model.xdot(x, params, u=[0.0], c=[0.0, 0.0, SPIN_INERTIA, TRANSVERSE_INERTIA])
    torque = -2 * SPIN_INERTIA * SPIN * math.cos(delta) * rate
    p = params
    inertia = (p.shell_inertia[1] + p.pendulum_inertia[1] + 2 * TRANSVERSE_INERTIA * math.cos(delta) ** 2
               + p.shell_mass * p.shell_radius**2 + p.pendulum_mass * (p.shell_radius - p.pendulum_offset) ** 2)
    names = model.state_names
    assert xdot[names.index("omega_y")] == pytest.approx(torque / inertia, rel=1e-10, abs=1e-12)
    for other in ("omega_x", "omega_z", "gimbal_rate", "flywheel_1_spin", "flywheel_2_spin"):
        assert abs(xdot[names.index(other)]) < 1e-9
    momentum = np.asarray(model.cmg(x, params.to_vector(), [0.0, 0.0, SPIN_INERTIA, TRANSVERSE_INERTIA])[0]).ravel()
    np.testing.assert_allclose(momentum, [0.0, 2 * SPIN_INERTIA * SPIN * math.sin(delta), 0.0], atol=1e-9)


def test_spin_energy_unchanged_by_gimbal_motion():
    """No damping, free gimbal set swinging: total energy is conserved and the rotors' spin
    energy 1/2 Is (w1^2 + w2^2) does not change while the gimbals turn through a large angle."""
    params = undamped(sc.preset())
    model = sc.build_model(sc.ModelSpec(chart="simulation", cmg="passive"))
    rng = np.random.default_rng(5)
    state = _with_cmg(random_physical_state(rng, rate=1.0), gimbal_angle=0.2, gimbal_rate=4.0,
                      flywheel_spin=(SPIN, -0.7 * SPIN))
    c = [SPIN_INERTIA, TRANSVERSE_INERTIA]
    times = np.linspace(0.0, 2.0, 41)
    sol = integrate(model, model.from_physical(state, params), times, params, u=[0.0, 0.0], c=c,
                    rtol=1e-12, atol=1e-12, method="adams")
    assert np.ptp(sol.signal("gimbal_angle")) > 0.5
    energy = sol.evaluate("energy", "energy")
    spin = sol.evaluate("cmg", "spin_energy")
    assert np.max(np.abs(energy - energy[0])) / abs(energy[0]) < 1e-8
    assert np.max(np.abs(spin - spin[0])) / spin[0] < 1e-10
    rotor = sol.evaluate("cmg", "rotor_energy")
    assert np.ptp(rotor) > 1e-3  # the rotors' transverse energy does change: the test is not vacuous


def test_cmg_spec_errors():
    with pytest.raises(sc.ModelSpecError, match=r"cmg = 'on' is not a gimbal mode"):
        sc.ModelSpec(cmg="on")
    with pytest.raises(sc.ModelSpecError, match=r"not in the thesis chart"):
        sc.ModelSpec(chart="thesis", cmg="torque")


@pytest.mark.parametrize("spec", [sc.ModelSpec(chart="simulation", cmg="torque", incline=True),
                                  sc.ModelSpec(chart="analysis", cmg="servo", tilt="passive"),
                                  sc.ModelSpec(chart="thesis", incline=True)])
def test_power_balance_with_cmg_and_incline(spec):
    from .test_model import _energy_rate

    rng = np.random.default_rng(9)
    model = sc.build_model(spec)
    rate = _energy_rate(model)
    defaults = {"cmg_spin_inertia": SPIN_INERTIA, "cmg_transverse_inertia": TRANSVERSE_INERTIA, "incline": 0.3,
                "gimbal_servo_kp": 5.0, "gimbal_servo_kd": 0.5}
    c = [defaults[name] for name in model.constant_names]
    for _ in range(5):
        state = _with_cmg(random_physical_state(rng), gimbal_angle=rng.uniform(-1, 1), gimbal_rate=rng.uniform(-3, 3),
                          flywheel_spin=(SPIN, -SPIN))
        x = model.from_physical(state, sc.preset())
        u = rng.uniform(-2, 2, len(model.inputs))
        pv = sc.preset().to_vector()
        power = model.power(x=x, u=u, p=pv, c=c)
        assert float(rate(x, u, pv, c)) == pytest.approx(float(power["power_balance"]), rel=1e-9, abs=1e-8)
