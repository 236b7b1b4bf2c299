"""Linearisation: exact Jacobians, closed-form and simulated checks, symmetry, the independent route."""

from __future__ import annotations

import numpy as np
import pytest

import spherectl as sc
from spherectl.simulation.thesis_checks import rocking_frequency, undamped
from spherectl.model.integrator import integrate


def _reduced_xdot(op, tilt_mode, **gains):
    model = sc.build_model(sc.ModelSpec(chart="analysis", drive="torque", tilt=tilt_mode))
    x0, u0, c = op.vectors(tilt_mode, **gains)
    red = [i for i, n in enumerate(model.state_names) if n not in sc.CYCLIC_STATES]

    def f(xr, u):
        x = x0.copy()
        x[red] = xr
        return model.xdot(x, op.params, u, c)[red]

    return f, x0[red], u0


@pytest.mark.parametrize("tilt_mode,gains", [("locked", {}), ("passive", {}), ("torque", {}),
                                             ("servo", {"servo_kp": 25.0, "servo_kd": 1.5})])
def test_jacobian_matches_central_differences(thesis, tilt_mode, gains):
    op = sc.straight_rolling(thesis, 2.5) if tilt_mode == "passive" else sc.steady_turn(thesis, 2.5, tilt=0.3)
    lin = sc.linearise(op, tilt_mode, **gains)
    f, xr, u = _reduced_xdot(op, tilt_mode, **gains)
    h = 1e-6
    a_fd = np.column_stack([(f(xr + h * e, u) - f(xr - h * e, u)) / (2 * h) for e in np.eye(xr.size)])
    b_fd = np.column_stack([(f(xr, u + h * e) - f(xr, u - h * e)) / (2 * h) for e in np.eye(u.size)])
    np.testing.assert_allclose(lin.A, a_fd, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(lin.B, b_fd, rtol=1e-6, atol=1e-7)
    assert lin.input_names[0] == "drive_torque"
    assert lin.system.nstates == xr.size


def test_state_space_names_and_inputs(thesis):
    op = sc.straight_rolling(thesis, 1.0)
    lin = sc.linearise(op, "servo", servo_kp=20.0, servo_kd=1.0)
    assert lin.state_names == ["lean", "pendulum_pitch", "tilt", "lean_rate", "axle_rate", "normal_rate",
                               "pendulum_pitch_rate", "tilt_rate"]
    assert lin.input_names == ["drive_torque", "tilt_reference"]
    assert sc.linearise(op, "torque").input_names == ["drive_torque", "tilt_torque"]
    assert lin.dropped_states == ("x", "y", "heading", "spin")
    assert lin.operating_point is op


def test_low_speed_lean_mode_tends_to_the_rocking_frequency(thesis):
    p = undamped(thesis)
    expected = rocking_frequency(p)
    errors = []
    for speed in (1e-2, 1e-3, 1e-4):
        sweep = sc.speed_sweep(p, [speed, 2 * speed], "locked")
        lean = [j for j, label in enumerate(sweep.labels[0]) if label == "lean/nutation"]
        assert len(lean) == 2
        errors.append(abs(np.max(np.abs(sweep.eigenvalues[0, lean].imag)) - expected) / expected)
    assert errors[-1] < 1e-4
    assert errors[0] > errors[1] > errors[2]


def _measured_growth_and_frequency(lin, tilt_mode, periods=3.0, eps=1e-6):
    """Simulate the nonlinear model from the operating point plus eps * Re(mode shape)."""
    op = lin.operating_point
    ev, vec = np.linalg.eig(lin.A)
    j = int(np.argmax(ev.real + 1e-9 * np.sign(ev.imag)))
    lam, shape = ev[j], vec[:, j]
    shape = shape / shape[lin.state_names.index("lean")]
    model = sc.build_model(sc.ModelSpec(chart="analysis", drive="torque", tilt=tilt_mode))
    x0, u, c = op.vectors(tilt_mode)
    red = [i for i, n in enumerate(model.state_names) if n not in sc.CYCLIC_STATES]
    x0 = x0.copy()
    x0[red] += eps * shape.real
    period = 2 * np.pi / abs(lam.imag)
    times = np.linspace(0.0, periods * period, int(periods * 400) + 1)
    sol = integrate(model, x0, times, op.params, u=u, c=c, rtol=1e-12, atol=1e-14)
    lean = sol.signal("lean") - op.lean
    # frequency from the zero crossings, growth from the extrema (both exact for e^(st) cos(wt + p))
    s = np.sign(lean)
    k = np.nonzero(s[:-1] * s[1:] < 0)[0]
    crossings = times[k] - lean[k] * (times[k + 1] - times[k]) / (lean[k + 1] - lean[k])
    omega = np.pi / np.mean(np.diff(crossings))
    ext = [i for i in range(1, len(lean) - 1) if abs(lean[i]) >= abs(lean[i - 1]) and abs(lean[i]) > abs(lean[i + 1])]
    t_ext, y_ext = [], []
    for i in ext:  # parabola through three samples
        y0, y1, y2 = np.abs(lean[i - 1:i + 2])
        dt = times[1] - times[0]
        off = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
        t_ext.append(times[i] + off * dt)
        y_ext.append(y1 - 0.25 * (y0 - y2) * off)
    sigma = np.polyfit(t_ext, np.log(y_ext), 1)[0]
    return lam, sigma, omega


@pytest.mark.parametrize("speed", [1.0, 3.0])
def test_unstable_eigenvalue_matches_nonlinear_simulation(thesis, speed):
    lin = sc.linearise(sc.straight_rolling(thesis, speed), "locked")
    lam, sigma, omega = _measured_growth_and_frequency(lin, "locked")
    assert lam.real > 0  # the lean/nutation mode is unstable at these speeds (thesis parameters)
    assert sigma == pytest.approx(lam.real, rel=0.02)
    assert omega == pytest.approx(abs(lam.imag), rel=0.02)


def test_unstable_turn_matches_nonlinear_simulation(thesis):
    lin = sc.linearise(sc.steady_turn(thesis, 2.0, tilt=0.2), "torque")
    lam, sigma, omega = _measured_growth_and_frequency(lin, "torque")
    assert lam.real > 0
    assert sigma == pytest.approx(lam.real, rel=0.02)
    assert omega == pytest.approx(abs(lam.imag), rel=0.02)


@pytest.mark.parametrize("tilt_mode", ["locked", "torque", "servo"])
def test_left_and_right_turns_have_identical_spectra(thesis, tilt_mode):
    gains = {"servo_kp": 20.0, "servo_kd": 1.0} if tilt_mode == "servo" else {}
    left = sc.linearise(sc.steady_turn(thesis, 1.5, tilt=0.25), tilt_mode, **gains).eigenvalues()
    right = sc.linearise(sc.steady_turn(thesis, 1.5, tilt=-0.25), tilt_mode, **gains).eigenvalues()
    np.testing.assert_allclose(np.sort_complex(left), np.sort_complex(right), rtol=0, atol=1e-10)
    straight = sc.linearise(sc.straight_rolling(thesis, 1.5), tilt_mode, **gains).eigenvalues()
    assert np.max(np.abs(np.sort_complex(left) - np.sort_complex(straight))) > 1e-3  # the turn matters


@pytest.mark.parametrize("case", ["straight", "turn"])
def test_independent_sympy_derivation_agrees(thesis, case):
    from spherectl.model.crosscheck import build_sympy_route, route_reduced_jacobian, route_state_from_analysis

    route = _route()
    op = sc.straight_rolling(thesis, 2.0) if case == "straight" else sc.steady_turn(thesis, 1.0, tilt=0.2)
    x, u, _ = op.vectors("torque")
    state = route_state_from_analysis(x)
    # the operating point is steady in the independent derivation too
    assert np.max(np.abs(route.rhs(state, thesis.to_vector(), u)[7:])) < 1e-10
    block, leak = route_reduced_jacobian(route.jacobian(state, thesis.to_vector(), u))
    assert leak < 1e-10
    theirs = np.sort_complex(np.linalg.eigvals(block))
    ours = np.sort_complex(sc.linearise(op, "torque").eigenvalues())
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-7)
    assert build_sympy_route is not None


_ROUTE = []


def _route():
    if not _ROUTE:
        from spherectl.model.crosscheck import build_sympy_route

        _ROUTE.append(build_sympy_route())
    return _ROUTE[0]


def test_navigation_states(thesis):
    op = sc.straight_rolling(thesis, 2.0)
    lin = sc.linearise(op, "locked", navigation=True)
    assert lin.state_names[-3:] == ["heading_error", "along_track", "cross_track"]
    n = lin.state_names.index
    r = thesis.shell_radius
    # heading error integrates the yaw rate; cross-track grows with the speed times the heading error
    assert lin.A[n("heading_error"), n("normal_rate")] == pytest.approx(1.0)
    assert lin.A[n("cross_track"), n("heading_error")] == pytest.approx(2.0)
    assert lin.A[n("along_track"), n("axle_rate")] == pytest.approx(r)
    # straight rolling: the navigation states add three zero eigenvalues and change nothing else
    base = np.sort_complex(sc.linearise(op, "locked").eigenvalues())
    aug = lin.eigenvalues()
    extra = aug[np.argsort(np.abs(aug))][:3]
    assert np.max(np.abs(extra)) < 1e-9
    rest = np.sort_complex(aug[np.argsort(np.abs(aug))][3:])
    np.testing.assert_allclose(rest, base, atol=1e-9)


def test_navigation_in_a_turn_keeps_the_moving_frame(thesis):
    op = sc.steady_turn(thesis, 1.0, tilt=0.2)
    lin = sc.linearise(op, "locked", navigation=True)
    n = lin.state_names.index
    assert lin.A[n("along_track"), n("cross_track")] == pytest.approx(op.yaw_rate)
    assert lin.A[n("cross_track"), n("along_track")] == pytest.approx(-op.yaw_rate)


def test_saves_json(tmp_path, thesis):
    import json

    lin = sc.linearise(sc.straight_rolling(thesis, 1.0), "passive")
    data = json.loads(lin.save(tmp_path / "lin.json").read_text())
    assert data["states"] == lin.state_names and len(data["A"]) == 8
    assert data["operating_point"]["speed"] == 1.0


def test_error_paths(thesis):
    turn = sc.steady_turn(thesis, 1.0, tilt=0.2)
    with pytest.raises(sc.SteadyMotionError, match="passive tilt joint"):
        sc.linearise(turn, "passive")
    with pytest.raises(sc.ParameterError, match="needs both servo gains"):
        sc.linearise(turn, "servo")
    with pytest.raises(sc.ModelSpecError, match="tilt mode 'free' is not one of"):
        sc.linearise(turn, "free")
    op = sc.straight_rolling(thesis, 1.0)
    lopsided = sc.OperatingPoint(**{**op.__dict__, "params": thesis.replace(shell_inertia=(0.2, 0.15, 0.25))})
    with pytest.raises(sc.NotAnEquilibriumError, match="Floquet multipliers"):
        sc.linearise(lopsided, "locked")
