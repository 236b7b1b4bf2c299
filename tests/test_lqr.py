"""LQR design: closed forms, agreement with python-control, discretisation, weights, errors."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

import spherectl as sc
from spherectl.control.lqr import DESIGN_STATES, continuous_lqr, discrete_lqr, zoh

DEV = {"lean_deg": 5, "pendulum_pitch_deg": 5, "tilt_deg": 5, "lean_rate_deg_s": 10, "forward_speed": 0.05,
       "normal_rate_deg_s": 30, "pendulum_pitch_rate_deg_s": 20, "tilt_rate_deg_s": 20, "heading_error_deg": 10,
       "speed_error_integral": 0.2}
INP = {"drive_torque": 5, "tilt_torque": 5}


@pytest.fixture(scope="module")
def weights():
    return sc.LqrWeights.bryson(DEV, INP, shell_radius=0.25)


def test_scalar_continuous_riccati_closed_form():
    # xdot = a x + b u, cost q x^2 + r u^2: 2 a p - p^2 b^2 / r + q = 0, positive root
    a, b, q, r = 1.5, 2.0, 3.0, 0.5
    p = r * (a + math.sqrt(a * a + b * b * q / r)) / (b * b)
    k, pm = continuous_lqr([[a]], [[b]], [[q]], [[r]])
    assert pm[0, 0] == pytest.approx(p, rel=1e-12)
    assert k[0, 0] == pytest.approx(b * p / r, rel=1e-12)
    assert a - b * k[0, 0] == pytest.approx(-math.sqrt(a * a + b * b * q / r), rel=1e-12)


def test_scalar_discrete_riccati_closed_form():
    # x+ = a x + b u: p = q + a^2 p r / (r + b^2 p)  ->  b^2 p^2 + (r - a^2 r - q b^2) p - q r = 0
    a, b, q, r = 1.2, 0.5, 2.0, 1.0
    c1 = r - a * a * r - q * b * b
    p = (-c1 + math.sqrt(c1 * c1 + 4 * b * b * q * r)) / (2 * b * b)
    k, pm = discrete_lqr([[a]], [[b]], [[q]], [[r]])
    assert pm[0, 0] == pytest.approx(p, rel=1e-12)
    assert k[0, 0] == pytest.approx(a * b * p / (r + b * b * p), rel=1e-12)
    assert abs(a - b * k[0, 0]) < 1


@pytest.mark.parametrize("speed", [0.5, 3.0, 5.0])
def test_gains_reproduce_python_control(weights, speed):
    d = sc.design_lqr(sc.straight_rolling(sc.preset(), speed), weights, 0.005)
    k, s, _ = control.lqr(d.A, d.B, weights.Q, weights.R)
    np.testing.assert_allclose(d.K_continuous, k, rtol=1e-7, atol=1e-7 * np.max(np.abs(k)))
    np.testing.assert_allclose(d.P_continuous, s, rtol=1e-7, atol=1e-7 * np.max(np.abs(s)))
    kd, sd, _ = control.dlqr(d.Ad, d.Bd, weights.Q * 0.005, weights.R * 0.005)
    np.testing.assert_allclose(d.K_discrete, kd, rtol=1e-6, atol=1e-6 * np.max(np.abs(kd)))
    np.testing.assert_allclose(d.P_discrete, sd, rtol=1e-6, atol=1e-6 * np.max(np.abs(sd)))


def test_discrete_gain_tends_to_continuous_first_order(weights):
    op = sc.straight_rolling(sc.preset(), 3.0)
    kc = sc.design_lqr(op, weights, 0.01).K_continuous
    errors = [np.max(np.abs(sc.design_lqr(op, weights, ts).K_discrete - kc)) for ts in (0.004, 0.002, 0.001)]
    assert errors[0] > errors[1] > errors[2]
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert all(0.8 < o < 1.2 for o in orders), orders


def test_zoh_matches_python_control():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(4, 4)), rng.normal(size=(4, 2))
    ad, bd = zoh(a, b, 0.05)
    sysd = control.c2d(control.ss(a, b, np.eye(4), 0), 0.05, method="zoh")
    np.testing.assert_allclose(ad, sysd.A, atol=1e-12)
    np.testing.assert_allclose(bd, sysd.B, atol=1e-12)


def test_closed_loop_stable_and_nutation_removed(weights):
    op = sc.straight_rolling(sc.preset(), 3.0)
    d = sc.design_lqr(op, weights, 0.005)
    assert max(d.open_loop().real) > 2.0  # open-loop nutation grows at ~2.6 /s
    assert max(d.closed_loop_continuous().real) < -0.2
    assert max(abs(d.closed_loop_discrete())) < 1 - 1e-3


def test_heading_uncontrollable_at_standstill(weights):
    op = sc.straight_rolling(sc.preset(), 0.0)
    with pytest.raises(sc.ParameterError, match="at speed 0 m/s"):
        sc.design_lqr(op, weights, 0.005, heading=True)
    d = sc.design_lqr(op, weights, 0.005, heading=False)
    i = DESIGN_STATES.index("heading_error")
    assert np.all(d.K_discrete[:, i] == 0) and np.all(d.P_discrete[i] == 0)


def test_bryson_rule_units(weights):
    q = np.diag(weights.Q)
    assert q[DESIGN_STATES.index("lean")] == pytest.approx(1 / math.radians(5) ** 2)
    assert q[DESIGN_STATES.index("axle_rate")] == pytest.approx(1 / (0.05 / 0.25) ** 2)
    assert q[DESIGN_STATES.index("speed_error_integral")] == pytest.approx(1 / 0.2 ** 2)
    assert weights.R[0, 0] == pytest.approx(1 / 25)


def test_turn_feedforward_matches_steady_turn():
    p = sc.preset()
    dx, du = sc.turn_trim_slopes(sc.straight_rolling(p, 2.0))
    turn = sc.steady_turn(p, 2.0, radius=20.0)
    w = turn.yaw_rate
    assert w * dx[DESIGN_STATES.index("tilt")] == pytest.approx(turn.tilt, rel=2e-3)
    assert w * dx[DESIGN_STATES.index("lean")] == pytest.approx(turn.lean, rel=2e-3)
    assert w * du[1] == pytest.approx(turn.tilt_torque, rel=2e-3)


@pytest.mark.parametrize("change, match", [
    ({"lean_deg": -2}, r"allowed deviation lean_deg = -2 is not allowed"),
    ({"lean_deg": float("nan")}, r"lean_deg = nan"),
    ({"lean_degs": 2}, r"did you mean 'lean_deg'"),
    ({"heading_error_deg": math.inf}, r"not asymptotically stable.*heading_error"),
])
def test_impossible_weights_rejected(change, match):
    dev = dict(DEV)
    if "lean_degs" in change:
        dev.pop("lean_deg")
    dev.update(change)
    with pytest.raises(sc.ParameterError, match=match):
        w = sc.LqrWeights.bryson(dev, INP, shell_radius=0.25)
        sc.design_lqr(sc.straight_rolling(sc.preset(), 2.0), w, 0.005)


def test_raw_weights_validated():
    n = len(DESIGN_STATES)
    with pytest.raises(sc.ParameterError, match="positive definite"):
        sc.LqrWeights(np.eye(n), np.zeros((2, 2)))
    with pytest.raises(sc.ParameterError, match="negative eigenvalue"):
        sc.LqrWeights(-np.eye(n), np.eye(2))
    with pytest.raises(sc.ParameterError, match="shape"):
        sc.LqrWeights(np.eye(3), np.eye(2))
    with pytest.raises(sc.ParameterError, match="missing for tilt_rate"):
        sc.LqrWeights.bryson({k: v for k, v in DEV.items() if k != "tilt_rate_deg_s"}, INP, shell_radius=0.25)
    with pytest.raises(sc.ParameterError, match="sample_time = 0"):
        sc.design_lqr(sc.straight_rolling(sc.preset(), 1.0), sc.LqrWeights(np.eye(n), np.eye(2)), 0)
