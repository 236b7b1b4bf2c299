"""Cross-check of the CasADi "analysis chart" model against an independent sympy derivation."""

import time

import casadi as ca
import numpy as np
import pytest

import spherectl as sc
from spherectl.model.crosscheck import build_sympy_route, finite_difference_jacobian

THESIS = sc.preset("thesis").to_vector()
assert THESIS[:15].tolist() == [1, 0.25, 0.25, 0.15, 0.25, 15, 0.1, 2, 2, 3, 9.81, 0.1, 0.1, 0.2, 10.0]


def _random_params(rng):
    """Positive masses, physically realisable inertias (triangle inequality), d < r, damping on."""

    def inertia(scale):
        a, b, c = rng.uniform(0.2, 1.0, 3) * scale  # second moments of a mass distribution
        return [b + c, a + c, a + b]

    r = rng.uniform(0.15, 0.5)
    return np.array(
        [rng.uniform(0.5, 5), r, *inertia(0.3), rng.uniform(2, 20), rng.uniform(0.1, 0.9) * r,
         *inertia(1.0), rng.uniform(5, 15), *rng.uniform(0.01, 1.0, 3), rng.uniform(0.5, 10)]
        + [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.01, 0.1, -np.pi, np.pi, 0.0, 0.0]
    )


def _random_extension(rng, base):
    """*base* with every real-robot extension term on (issue 15): a hub, an offset shell centre of
    mass, Coulomb friction and stiction on both joints, tilt end stops inside the sampled tilts."""
    p = base.copy()
    r = p[1]
    a, b, c = rng.uniform(0.2, 1.0, 3) * 0.05
    p[15:33] = [rng.uniform(0.5, 3), rng.uniform(0.1, 0.5) * r, b + c, a + c, a + b,
                *rng.uniform(-0.1, 0.1, 3) * r, *rng.uniform(0.1, 1.0, 4), rng.uniform(0.2, 0.5),
                rng.uniform(0.3, 1.0), -0.5, 0.6, rng.uniform(10, 100), rng.uniform(1, 10)]
    return p


_BASE = _random_params(np.random.default_rng(20240611))
PARAM_SETS = {"thesis": THESIS, "random": _BASE,
              "extension": _random_extension(np.random.default_rng(15), _BASE)}


def _random_states(rng, n):
    """Sympy-route states: x, y, psi, phi (|phi| <= 1.2), theta, alpha, beta, then 5 rates."""
    out = []
    for _ in range(n):
        pos = rng.uniform(-3, 3, 2)
        angles = rng.uniform(-np.pi, np.pi, 5)
        angles[1] = rng.uniform(-1.2, 1.2)
        rates = rng.uniform(-5, 5, 5)
        out.append(np.concatenate([pos, angles, rates]))
    return out


BUILD_WALL_SECONDS: dict[str, float] = {}


@pytest.fixture(scope="module")
def route():
    start = time.perf_counter()
    built = build_sympy_route()
    BUILD_WALL_SECONDS["symbolic"] = time.perf_counter() - start
    return built


@pytest.fixture(scope="module")
def casadi_route():
    """The CasADi model as a function of the sympy-route state, giving the sympy-route rhs.

    Returns a casadi.Function ``(X[12], u[2], p[15]) -> (rhs[12], d rhs / d X [12x12])``,
    where ``rhs = [xdot, ydot, psi_dot, phi_dot, theta_dot, alpha_dot, beta_dot, psi_ddot,
    phi_ddot, theta_ddot, alpha_ddot, beta_ddot]`` is computed from the analysis chart.
    """
    model = sc.build_model(sc.ModelSpec(chart="analysis"))
    assert model.state_names == [
        "x", "y", "heading", "lean", "spin", "pendulum_pitch", "tilt",
        "lean_rate", "axle_rate", "normal_rate", "pendulum_pitch_rate", "tilt_rate",
    ]
    xs = ca.SX.sym("x", 12)
    us = ca.SX.sym("u", 2)
    ps = ca.SX.sym("p", len(sc.PARAM_NAMES))
    xd = model.dynamics(xs, us, ps, ca.SX(0, 1))
    qd = xd[:7]
    qdd = ca.jtimes(qd, xs, xd)
    euler_rhs = ca.vertcat(
        xd[0:2], qd[2:5], qd[5] - qd[4], qd[6],  # coordinate rates, alpha = gamma - theta
        qdd[2:5], qdd[5] - qdd[4], qdd[6],  # psi, phi, theta, alpha, beta accelerations
    )
    analysis_rhs = ca.Function("analysis_rhs", [xs, us, ps], [euler_rhs])

    X = ca.SX.sym("X", 12)
    phi, theta, alpha, beta = X[3], X[4], X[5], X[6]
    dpsi, dphi, dtheta, dalpha, dbeta = (X[i] for i in range(7, 12))
    to_analysis = ca.vertcat(
        X[0], X[1], X[2], phi, theta, theta + alpha, beta,
        dphi, dtheta + dpsi * ca.sin(phi), dpsi * ca.cos(phi), dtheta + dalpha, dbeta,
    )
    rhs = analysis_rhs(to_analysis, us, ps)
    return ca.Function("euler_rhs", [X, us, ps], [rhs, ca.jacobian(rhs, X)])


@pytest.mark.parametrize("pset", sorted(PARAM_SETS))
def test_accelerations_match_casadi(route, casadi_route, pset):
    params = PARAM_SETS[pset]
    rng = np.random.default_rng(7 if pset == "thesis" else 8)
    worst = 0.0
    for state in _random_states(rng, 25):
        torques = rng.uniform(-3, 3, 2)
        ours = route.rhs(state, params, torques)
        theirs = np.asarray(casadi_route(state, torques, params)[0]).ravel()
        # xdot, ydot (rolling constraint) and the five Euler-angle accelerations
        idx = [0, 1, 7, 8, 9, 10, 11]
        np.testing.assert_allclose(ours[idx], theirs[idx], rtol=1e-9, atol=1e-9)
        # the coordinate rates must also be consistent with the chart conversion
        np.testing.assert_allclose(ours[2:7], theirs[2:7], rtol=1e-12, atol=1e-12)
        worst = max(worst, float(np.max(np.abs(ours - theirs))))
    assert worst < 1e-8


def test_jacobian_matches_casadi_and_finite_differences(route, casadi_route):
    rng = np.random.default_rng(11)
    for params, state in zip(PARAM_SETS.values(), _random_states(rng, 2)):
        torques = rng.uniform(-3, 3, 2)
        jac = route.jacobian(state, params, torques)
        assert jac.shape == (12, 12)
        jac_ca = np.asarray(casadi_route(state, torques, params)[1])
        scale = max(1.0, float(np.max(np.abs(jac_ca))))
        np.testing.assert_allclose(jac, jac_ca, rtol=1e-8, atol=1e-9 * scale)
        jac_fd = finite_difference_jacobian(route.rhs, state, params, torques)
        np.testing.assert_allclose(jac, jac_fd, rtol=1e-6, atol=1e-6 * scale)


def test_route_timings_add_up_and_the_jacobian_method_is_what_it_says(route):
    # the phases it times are the build's wall time, measured around it here, less the set-up
    wall = BUILD_WALL_SECONDS["symbolic"]
    assert 0.5 * wall <= route.derive_seconds + route.lambdify_seconds <= wall
    assert 0.0 < route.jacobian_seconds <= route.lambdify_seconds
    assert route.jacobian_method == "symbolic"
    # a zero budget for the symbolic Jacobian: it is differentiated, found over budget, and the
    # route says so and falls back to central differences of its own rhs
    fd = build_sympy_route(jacobian_budget_s=0.0)
    assert fd.jacobian_method == "finite-difference" and fd.jacobian_seconds > 0.0
    rng = np.random.default_rng(3)
    state, torques = _random_states(rng, 1)[0], rng.uniform(-3, 3, 2)
    np.testing.assert_array_equal(fd.rhs(state, THESIS, torques), route.rhs(state, THESIS, torques))
    np.testing.assert_array_equal(fd.jacobian(state, THESIS, torques),
                                  finite_difference_jacobian(fd.rhs, state, THESIS, torques))
    # the symbolic one is not a finite difference: it differs from it by the truncation error only
    sym, num = route.jacobian(state, THESIS, torques), fd.jacobian(state, THESIS, torques)
    scale = float(np.max(np.abs(sym)))
    assert 0.0 < float(np.max(np.abs(sym - num))) < 1e-6 * scale
    with pytest.raises(ValueError, match=r"expected state \(12\), params \(33\), torques \(2\); got 11"):
        route.rhs(np.zeros(11), THESIS, [0, 0])
