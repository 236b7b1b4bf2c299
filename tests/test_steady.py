"""Steady motions: residuals, the closed form of straight rolling, turns and every error path."""

from __future__ import annotations

import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.stability.steady import straight_guess


@pytest.mark.parametrize("speed", [0.0, 0.3, 2.0, 7.5, -3.0])
def test_straight_rolling_residual_and_closed_form(thesis, speed):
    op = sc.straight_rolling(thesis, speed)
    assert op.residual < 1e-10
    assert op.lean == 0.0 and op.tilt == 0.0 and op.normal_rate == 0.0 and op.tilt_torque == 0.0
    p = thesis
    # moment balance about the contact point and on the pendulum (steady.py docstring)
    assert p.pendulum_mass * p.gravity * p.pendulum_offset * math.sin(-op.pendulum_pitch) == pytest.approx(
        p.rolling_damping * p.shell_radius * speed, abs=1e-12)
    assert op.drive_torque == pytest.approx(-(p.rolling_damping * p.shell_radius
                                              + p.drive_damping / p.shell_radius) * speed, abs=1e-12)
    assert op.speed == speed and op.axle_rate == pytest.approx(speed / p.shell_radius)


def test_newton_corrects_a_wrong_guess(thesis, monkeypatch):
    """Newton on the model's equations, not the closed form, decides the answer."""
    import spherectl.stability.steady as steady

    exact = straight_guess(thesis, 2.0)
    monkeypatch.setattr(steady, "straight_guess", lambda p, v: (exact[0] + 0.05, exact[1] * 1.3))
    op = steady.straight_rolling(thesis, 2.0)
    assert op.iterations >= 2
    assert op.residual < 1e-10
    assert op.pendulum_pitch == pytest.approx(exact[0], abs=1e-10)
    assert op.drive_torque == pytest.approx(exact[1], abs=1e-10)


@pytest.mark.parametrize("tilt_mode", ["locked", "passive", "servo", "torque"])
def test_operating_point_is_an_equilibrium_of_each_tilt_mode(thesis, tilt_mode):
    op = sc.straight_rolling(thesis, 1.5) if tilt_mode == "passive" else sc.steady_turn(thesis, 1.5, tilt=0.25)
    model = sc.build_model(sc.ModelSpec(chart="analysis", drive="torque", tilt=tilt_mode))
    x, u, c = op.vectors(tilt_mode, servo_kp=30.0, servo_kd=2.0)
    xdot = model.xdot(x, thesis, u, c)
    red = [i for i, n in enumerate(model.state_names) if n not in sc.CYCLIC_STATES]
    assert np.max(np.abs(xdot[red])) < 1e-10
    # the cyclic coordinates move at the steady rates
    assert xdot[model.index("heading")] == pytest.approx(op.yaw_rate, abs=1e-12)
    assert xdot[model.index("spin")] == pytest.approx(op.spin_rate, abs=1e-12)
    assert math.hypot(xdot[0], xdot[1]) == pytest.approx(abs(op.speed), rel=1e-12)


def test_turn_by_tilt_and_by_radius_agree_and_mirror(thesis):
    left = sc.steady_turn(thesis, 1.0, tilt=0.2)
    assert left.residual < 1e-10
    assert left.yaw_rate > 0 and left.turn_radius > 0
    assert left.turn_radius == pytest.approx(left.speed / left.yaw_rate)
    again = sc.steady_turn(thesis, 1.0, radius=left.turn_radius)
    assert again.residual < 1e-10
    assert again.tilt == pytest.approx(0.2, abs=1e-10)
    right = sc.steady_turn(thesis, 1.0, tilt=-0.2)
    for name in ("lean", "normal_rate", "tilt", "tilt_torque"):
        assert getattr(right, name) == pytest.approx(-getattr(left, name), abs=1e-12)
    for name in ("pendulum_pitch", "axle_rate", "drive_torque"):
        assert getattr(right, name) == pytest.approx(getattr(left, name), abs=1e-12)


def test_operating_point_saves_json(tmp_path, thesis):
    import json

    op = sc.steady_turn(thesis, 2.0, tilt=0.1)
    data = json.loads(op.save(tmp_path / "op.json").read_text())
    assert data["kind"] == "turn" and data["params"]["pendulum_mass"] == 15.0
    assert data["yaw_rate"] == pytest.approx(op.yaw_rate)
    assert "speed" in op.summary() or "m/s" in op.summary()


# ---------------------------------------------------------------------- error paths
def test_impossible_speed_says_why(thesis):
    vmax = sc.max_straight_speed(thesis)
    assert vmax == pytest.approx(15 * 9.81 * 0.1 / (0.2 * 0.25))
    assert sc.straight_rolling(thesis, 0.99 * vmax).residual < 1e-10
    with pytest.raises(sc.SteadyMotionError, match=r"pendulum's weight can react at most .*horizontal"):
        sc.straight_rolling(thesis, 1.01 * vmax)
    with pytest.raises(sc.SteadyMotionError, match="not possible"):
        sc.steady_turn(thesis, -1.01 * vmax, tilt=0.1)


def test_bad_arguments(thesis):
    with pytest.raises(sc.ParameterError, match="speed = 'fast' must be a number"):
        sc.straight_rolling(thesis, "fast")
    with pytest.raises(sc.ParameterError, match="finite"):
        sc.straight_rolling(thesis, float("nan"))
    with pytest.raises(sc.ParameterError, match="exactly one of tilt"):
        sc.steady_turn(thesis, 1.0)
    with pytest.raises(sc.ParameterError, match="exactly one of tilt"):
        sc.steady_turn(thesis, 1.0, tilt=0.1, radius=3.0)
    with pytest.raises(sc.ParameterError, match=r"\|tilt\| < pi/2"):
        sc.steady_turn(thesis, 1.0, tilt=2.0)
    with pytest.raises(sc.ParameterError, match=r"\|radius\| > shell_radius"):
        sc.steady_turn(thesis, 1.0, radius=0.1)
    with pytest.raises(sc.ParameterError, match="steps = 0"):
        sc.steady_turn(thesis, 1.0, tilt=0.1, steps=0)
    with pytest.raises(sc.SteadyMotionError, match="nonzero speed"):
        sc.steady_turn(thesis, 0.0, tilt=0.1)


def test_turn_beyond_reach_is_an_error(thesis):
    # a tight turn at speed: the continuation in curvature meets no solution (or an impossible one)
    with pytest.raises(sc.SteadyMotionError, match="steady turn"):
        sc.steady_turn(thesis, 5.0, radius=0.3)


def test_vectors_error_paths(thesis):
    turn = sc.steady_turn(thesis, 1.0, tilt=0.2)
    with pytest.raises(sc.SteadyMotionError, match="passive tilt joint .* cannot hold it"):
        turn.vectors("passive")
    with pytest.raises(sc.ParameterError, match="needs both servo gains"):
        turn.vectors("servo")
    with pytest.raises(sc.ParameterError, match="servo_kp = -1.0 is not allowed"):
        turn.vectors("servo", servo_kp=-1.0, servo_kd=0.0)
    with pytest.raises(sc.ParameterError, match="servo_kd = -0.5 is not allowed"):
        turn.vectors("servo", servo_kp=1.0, servo_kd=-0.5)
    with pytest.raises(sc.ModelSpecError, match="tilt mode 'lockd' .*did you mean 'locked'"):
        turn.vectors("lockd")


def test_non_axisymmetric_shell_is_refused(thesis):
    lopsided = thesis.replace(shell_inertia=(0.25, 0.15, 0.3))
    with pytest.raises(sc.NotAnEquilibriumError, match="periodic orbit.*Floquet"):
        sc.straight_rolling(lopsided, 1.0)
    with pytest.raises(sc.NotAnEquilibriumError, match="not axisymmetric"):
        sc.steady_turn(lopsided, 1.0, tilt=0.1)
