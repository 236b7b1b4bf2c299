"""The equations of motion: power balance, constraint, symmetries and agreement of the charts."""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest

import spherectl as sc
from spherectl.model.integrator import integrate
from spherectl.model.rotations import np_rot_z

from .conftest import random_params, random_physical_state

CHARTS = ("simulation", "analysis", "thesis")
MODES = ("torque", "passive", "servo", "locked")


def _constants(model, rng):
    """Random joint constants: lock angles in +-0.5 rad, servo gains kp in [5, 50], kd in [0, 2]."""
    values = []
    for v in model.constants:
        if v.name.endswith("lock_angle"):
            values.append(rng.uniform(-0.5, 0.5))
        elif v.name.endswith("kp"):
            values.append(rng.uniform(5, 50))
        else:
            values.append(rng.uniform(0, 2))
    return np.array(values)


def _locked_state(state: sc.PhysicalState, model, c) -> sc.PhysicalState:
    """*state* with locked joints put at their lock angle and at rest."""
    names = model.constant_names
    alpha, alpha_dot, beta, beta_dot = state.alpha, state.alpha_dot, state.beta, state.beta_dot
    if "drive_lock_angle" in names:
        alpha, alpha_dot = c[names.index("drive_lock_angle")], 0.0
    if "tilt_lock_angle" in names:
        beta, beta_dot = c[names.index("tilt_lock_angle")], 0.0
    return sc.PhysicalState(state.centre, state.shell_rotation, state.shell_omega, alpha, beta, alpha_dot, beta_dot)


def _energy_rate(model):
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", len(model.inputs))
    p = ca.SX.sym("p", len(sc.PARAM_NAMES))
    c = ca.SX.sym("c", len(model.constants))
    energy = model.energy(x, p, c)[0]
    rate = ca.jtimes(energy, x, model.dynamics(x, u, p, c))
    return ca.Function("energy_rate", [x, u, p, c], [rate])


@pytest.mark.parametrize("chart", CHARTS)
@pytest.mark.parametrize("drive, tilt", [("torque", "torque"), ("servo", "passive"), ("locked", "servo"),
                                         ("passive", "locked"), ("locked", "locked")])
def test_power_balance_at_random_states(chart, drive, tilt):
    """d(energy)/dt = input power - dissipation, and dissipation is the four dampers' sum."""
    rng = np.random.default_rng(7)
    model = sc.build_model(sc.ModelSpec(chart=chart, drive=drive, tilt=tilt))
    rate = _energy_rate(model)
    for trial in range(10):
        params = random_params(rng) if trial % 2 else sc.preset()
        c = _constants(model, rng)
        state = _locked_state(random_physical_state(rng), model, c)
        x = model.from_physical(state, params)
        u = rng.uniform(-3, 3, len(model.inputs))
        pv = params.to_vector()
        power = model.power(x=x, u=u, p=pv, c=c)
        de_dt = float(rate(x, u, pv, c))
        balance = float(power["power_balance"])
        scale = 1.0 + abs(float(power["input_power"])) + abs(float(power["dissipated_power"]))
        assert abs(de_dt - balance) < 1e-9 * scale, (trial, de_dt, balance)
        kin = model.kinematics(x=x, p=pv, c=c)
        w_z = float(kin["shell_omega"][2])
        v = np.asarray(kin["centre_velocity"]).ravel()
        explicit = (params.drive_damping * float(kin["drive_rate"]) ** 2
                    + params.tilt_damping * float(kin["tilt_rate"]) ** 2
                    + params.rolling_damping * v @ v + params.spin_damping * w_z**2)
        assert float(power["dissipated_power"]) == pytest.approx(explicit, rel=1e-10, abs=1e-10)


@pytest.mark.parametrize("errata", [("pendulum_inertia",), ("spin_damping",), ("pendulum_inertia", "spin_damping")])
def test_thesis_errata_models_balance_their_own_energy(errata):
    """With the errata the thesis model is still a Lagrangian system: its own energy obeys the
    power balance of its own generalized forces."""
    rng = np.random.default_rng(3)
    model = sc.build_model(sc.ModelSpec(chart="thesis", errata=errata))
    rate = _energy_rate(model)
    for _ in range(5):
        x = model.from_physical(random_physical_state(rng), sc.preset())
        u = rng.uniform(-3, 3, 2)
        pv = sc.preset().to_vector()
        assert float(rate(x, u, pv, [])) == pytest.approx(float(model.power(x, u, pv, [])[2]), rel=1e-9, abs=1e-9)


def test_undamped_energy_conserved_over_10s():
    """Complex 3D motion, no damping or torque: relative energy drift below 1e-8 over 10 s."""
    from spherectl.simulation.thesis_checks import energy_conservation

    result = energy_conservation(sc.preset(), duration=10.0)
    assert result.figures["max_abs_axle_lean_deg"] > 60.0  # the motion really is three-dimensional
    assert result.figures["max_relative_energy_drift"] < 1e-8
    assert result.figures["max_quaternion_norm_drift"] < 1e-9


def test_rolling_constraint_along_a_trajectory(thesis):
    """The contact point's material velocity, from finite differences of the integrated centre
    and attitude (not from the model's own velocity formulas), vanishes along the motion."""
    rng = np.random.default_rng(11)
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    x0 = model.from_physical(random_physical_state(rng), thesis)
    h = 1e-4
    base = np.linspace(0.0, 2.0, 9)[1:]
    times = np.sort(np.concatenate([[0.0], base - h, base, base + h]))
    sol = integrate(model, x0, times, thesis, u=[2.0, -1.0], rtol=1e-12, atol=1e-12)
    rot = sol.evaluate("geometry", "shell_rotation")
    centre = sol.evaluate("geometry", "centre")
    for k in range(2, len(times) - 1, 3):  # the centre of each (t - h, t, t + h) triple
        v = (centre[k + 1] - centre[k - 1]) / (2 * h)
        skew = (rot[k + 1] - rot[k - 1]) / (2 * h) @ rot[k].T
        omega = 0.5 * np.array([skew[2, 1] - skew[1, 2], skew[0, 2] - skew[2, 0], skew[1, 0] - skew[0, 1]])
        contact = v + np.cross(omega, [0.0, 0.0, -thesis.shell_radius])
        assert np.linalg.norm(contact) < 1e-6 * (1 + np.linalg.norm(v)), (times[k], contact)
    assert np.all(np.abs(centre[:, 2] - thesis.shell_radius) < 1e-14)


def test_thesis_chart_stays_on_the_constraint(thesis):
    """The thesis chart keeps the rolling constraint as equations; it must not drift off them."""
    rng = np.random.default_rng(5)
    model = sc.build_model(sc.ModelSpec(chart="thesis"))
    x0 = model.from_physical(random_physical_state(rng, rate=1.0), thesis)
    sol = integrate(model, x0, np.linspace(0, 1.0, 21), thesis, u=[1.0, 0.5], rtol=1e-11, atol=1e-11)
    residual = sol.evaluate("constraint", "contact_velocity")
    assert np.max(np.abs(residual)) < 1e-8


def _mirror(s: sc.PhysicalState) -> sc.PhysicalState:
    """Reflection in the world X-Z plane: y -> -y. Rotations R -> S R S, angular velocities
    (pseudovectors) -> -S w, drive angle kept, tilt angle reversed."""
    m = np.diag([1.0, -1.0, 1.0])
    return sc.PhysicalState(s.centre * [1, -1], m @ s.shell_rotation @ m, -m @ s.shell_omega,
                            s.alpha, -s.beta, s.alpha_dot, -s.beta_dot)


@pytest.mark.parametrize("chart", ["simulation", "analysis"])
def test_mirror_symmetry(chart, thesis):
    """A left lean gives the mirror image of the motion after a right lean."""
    rng = np.random.default_rng(2)
    model = sc.build_model(sc.ModelSpec(chart=chart))
    s = random_physical_state(rng)
    times = np.linspace(0, 1.5, 4)
    a = integrate(model, model.from_physical(s, thesis), times, thesis, u=[1.5, 0.7], rtol=1e-12, atol=1e-12)
    b = integrate(model, model.from_physical(_mirror(s), thesis), times, thesis, u=[1.5, -0.7],
                  rtol=1e-12, atol=1e-12)
    m = np.diag([1.0, -1.0, 1.0])
    ra, rb = a.evaluate("geometry", "shell_rotation"), b.evaluate("geometry", "shell_rotation")
    pa, pb = a.evaluate("geometry", "pendulum_com"), b.evaluate("geometry", "pendulum_com")
    for k in range(len(times)):
        np.testing.assert_allclose(rb[k], m @ ra[k] @ m, atol=1e-8)
        np.testing.assert_allclose(pb[k], m @ pa[k], atol=1e-9)
    # and the motion is not trivially symmetric by itself
    assert np.max(np.abs(pa[-1, 1] - pa[0, 1])) > 1e-2


def test_yaw_and_translation_invariance(thesis):
    rng = np.random.default_rng(4)
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    s = random_physical_state(rng)
    turn, shift = np_rot_z(1.1), np.array([3.0, -2.0])
    moved = sc.PhysicalState(turn[:2, :2] @ s.centre + shift, turn @ s.shell_rotation, turn @ s.shell_omega,
                             s.alpha, s.beta, s.alpha_dot, s.beta_dot)
    times = np.linspace(0, 1.5, 4)
    a = integrate(model, model.from_physical(s, thesis), times, thesis, u=[1.0, 0.4], rtol=1e-12, atol=1e-12)
    b = integrate(model, model.from_physical(moved, thesis), times, thesis, u=[1.0, 0.4], rtol=1e-12, atol=1e-12)
    shift3 = np.array([*shift, 0.0])
    for k in range(len(times)):
        np.testing.assert_allclose(b.evaluate("geometry", "shell_rotation")[k],
                                   turn @ a.evaluate("geometry", "shell_rotation")[k], atol=1e-8)
        np.testing.assert_allclose(b.evaluate("geometry", "pendulum_com")[k],
                                   turn @ a.evaluate("geometry", "pendulum_com")[k] + shift3, atol=1e-8)


@pytest.mark.parametrize("drive, tilt", [("torque", "torque"), ("servo", "locked"), ("locked", "passive")])
def test_charts_agree(drive, tilt):
    """Same physical initial state, damping and torques on: the three charts (two derivation
    methods: Kane for simulation/analysis, Lagrange multipliers for thesis) give the same shell
    rotation and pendulum centre of mass after 1 s to 1e-8."""
    rng = np.random.default_rng(12)
    for trial in range(3):
        params = sc.preset() if trial == 0 else random_params(rng)
        models = {chart: sc.build_model(sc.ModelSpec(chart=chart, drive=drive, tilt=tilt)) for chart in CHARTS}
        c = _constants(models["simulation"], rng)
        state = _locked_state(random_physical_state(rng, rate=2.0), models["simulation"], c)
        u = rng.uniform(-2, 2, len(models["simulation"].inputs))
        finals = {}
        for chart, model in models.items():
            sol = integrate(model, model.from_physical(state, params), [0.0, 1.0], params, u=u, c=c,
                            rtol=1e-12, atol=1e-12)
            finals[chart] = (sol.evaluate("geometry", "shell_rotation")[-1],
                             sol.evaluate("geometry", "pendulum_com")[-1])
        for chart in ("analysis", "thesis"):
            np.testing.assert_allclose(finals[chart][0], finals["simulation"][0], atol=1e-8)
            np.testing.assert_allclose(finals[chart][1], finals["simulation"][1], atol=1e-8)


@pytest.mark.parametrize("errata", [("pendulum_inertia",), ("spin_damping",)])
def test_thesis_errata_change_the_motion(errata, thesis):
    from spherectl.simulation.thesis_checks import AGREEMENT_STATE, chart_agreement

    deviation = chart_agreement(thesis, AGREEMENT_STATE, errata=errata)["thesis"]
    assert deviation["rotation"] > 1e-4 and deviation["pendulum_com_m"] > 1e-5


def test_pendulum_inertia_erratum_vanishes_for_an_isotropic_pendulum(thesis):
    """DESIGN.md: the two pendulum energies agree for an isotropic pendulum."""
    from spherectl.simulation.thesis_checks import AGREEMENT_STATE, chart_agreement

    iso = thesis.replace(pendulum_inertia=(2.0, 2.0, 2.0))
    deviation = chart_agreement(iso, AGREEMENT_STATE, errata=("pendulum_inertia",))["thesis"]
    assert deviation["rotation"] < 1e-8


def test_parameters_are_inputs_not_rebuilt(thesis):
    spec = sc.ModelSpec(chart="analysis")
    model = sc.build_model(spec)
    assert sc.build_model(sc.ModelSpec(chart="analysis")) is model
    x = np.zeros(model.nx)
    x[model.index("axle_rate")] = 4.0
    a = model.xdot(x, thesis, u=[1.0, 0.0])
    b = model.xdot(x, thesis.replace(pendulum_mass=5.0), u=[1.0, 0.0])
    assert not np.allclose(a, b)


def test_every_state_is_documented():
    # every mode of each joint with the other joint free, and both locked, in every chart
    combos = {(d, "torque") for d in MODES} | {("torque", t) for t in MODES} | {("locked", "locked")}
    for chart, (drive, tilt) in itertools.product(CHARTS, sorted(combos)):
        model = sc.build_model(sc.ModelSpec(chart=chart, drive=drive, tilt=tilt))
        assert model.nx == model.dynamics.size1_in(0)
        assert len(model.inputs) == model.dynamics.size1_in(1)
        assert len(model.constants) == model.dynamics.size1_in(3)
        for v in model.state + model.inputs + model.constants:
            assert v.name and v.unit and len(v.description) > 10
        assert len(set(model.state_names)) == model.nx
        assert model.dynamics.name_in() == ["x", "u", "p", "c"]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"chart": "analysys"}, r"chart = 'analysys' is not a chart \(did you mean 'analysis'\?\)"),
        ({"tilt": "lock"}, r"tilt = 'lock' is not a joint mode \(did you mean 'locked'\?\)"),
        ({"drive": "free"}, r"drive = 'free' is not a joint mode"),
        ({"chart": "thesis", "errata": ("spin",)}, r"errata entry 'spin' is unknown \(did you mean 'spin_damping'\?\)"),
        ({"errata": ("spin_damping",)}, r"apply to the thesis formulation only"),
    ],
)
def test_spec_errors(kwargs, match):
    with pytest.raises(sc.ModelSpecError, match=match):
        sc.ModelSpec(**kwargs)


def test_vector_size_errors(thesis):
    model = sc.build_model(sc.ModelSpec(chart="simulation", tilt="locked"))
    with pytest.raises(ValueError, match=r"u has 2 entries; .* takes 1: \['drive_torque'\]"):
        model.xdot(np.zeros(model.nx), thesis, u=[0.0, 0.0], c=[0.0])
    with pytest.raises(ValueError, match=r"c has 0 entries; .* takes 1: \['tilt_lock_angle'\]"):
        model.xdot(np.zeros(model.nx), thesis, u=[0.0])
