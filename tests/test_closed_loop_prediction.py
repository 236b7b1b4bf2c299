"""The discrete closed loop on the nonlinear plant, sample by sample, against its linear prediction.

From a tiny deviation about straight rolling at a grid speed of the schedule, the design states the
controller sees at each sample (measured from the simulated state, its own speed-error integral)
must follow ``x[k+1] = (Ad - Bd K) x[k]`` of the grid design -- the zero-order hold of the plant at
the sample time and the forward-Euler integrator ``z[k+1] = z[k] + Ts (v - v_ref)`` -- and the
torques it applies must be ``u0 - K x[k]``. The nonlinear terms are second order in the deviation
(about 1e-3 of it here, measured: 1.2e-3), so the tolerance 5e-3 leaves the prediction no room for
a torque applied one sample late (5.8e-2 at 200 Hz, 0.34 at 50 Hz, measured and asserted below),
a hold that is not zero-order at the sample times, or an integrator in other units (seconds
instead of ``Ts``, rad/s of axle rate instead of m/s of speed: factors 200 and 4).

The unconstrained MPC (no limit reachable) equals the LQR at every step (Bellman, see
:mod:`spherectl.control.mpc.base`), so its closed loop must follow the same prediction, for each
route.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import spherectl as sc
from spherectl.control import Reference, ScheduledLqr, measure
from spherectl.control.lqr import DESIGN_STATES
from spherectl.control.mpc import LinearMpc, MpcLimits
from spherectl.simulation.controller import Controller

SPEED = 3.0
"""[m/s] a grid speed of both schedules."""

TOLERANCE = 5e-3
"""Largest prediction error, relative to the largest scaled deviation along the run."""


class Recorder(Controller):
    """Calls *inner* and records ``(t, x, integral before the call, u)`` of every sample; with
    ``late=n`` it hands the plant the output of *n* samples before (a deliberately wrong loop)."""

    def __init__(self, inner, late: int = 0):
        self.inner, self.late = inner, late
        self.sample_time = inner.sample_time

    def reset(self) -> None:
        self.inner.reset()
        self.rows = []

    def __call__(self, t, x, reference):
        z = self.inner.integral
        u = np.asarray(self.inner(t, x, reference), dtype=float)
        self.rows.append((t, np.array(x), z, u.copy()))
        return self.rows[max(0, len(self.rows) - 1 - self.late)][3]


@pytest.fixture(scope="module")
def lqr_schedule():
    return sc.design_schedule(sc.preset(), sc.load_lqr_config("controllers/lqr_cruise.toml"))


@pytest.fixture(scope="module")
def mpc_schedule():
    cfg = dataclasses.replace(sc.load_lqr_config("controllers/lqr_cruise.toml"), sample_rate=50.0,
                              speeds=(0.0, 0.25, 1.0, 2.0, 3.0, 4.0))
    return sc.design_schedule(sc.preset(), cfg)


def closed_loop_errors(schedule, controller, model, *, late=0, duration=1.0):
    """Run from a tiny deviation at :data:`SPEED`; ``(state errors, sizes, input error, input size)``,
    the states scaled by Bryson's allowed deviations of the design (``1 / sqrt(Q_ii)``)."""
    p = sc.preset()
    op = sc.straight_rolling(p, SPEED)
    design = schedule.designs[list(schedule.speeds).index(SPEED)]
    x0 = sc.InitialCondition(speed=SPEED + 0.002, heading_deg=0.05, lean_deg=0.05, tilt_deg=-0.05,
                             pendulum_pitch_deg=math.degrees(op.pendulum_pitch) + 0.1).state(model, p)
    rec = Recorder(controller, late)
    sim = sc.Simulator(model, p, options=sc.SimulationOptions(output_step=schedule.config.sample_time))
    traj = sim.run(x0, duration, rec, reference=Reference(SPEED, 0.0))
    assert traj.status == "completed"
    x_trim, u_trim = schedule.table().trim(SPEED)
    measured = []
    for _, x, z, _ in rec.rows:
        m = measure(x, model, p)
        dev = np.array([m[s] if s in m else 0.0 for s in DESIGN_STATES]) - x_trim
        dev[DESIGN_STATES.index("heading_error")] = m["heading"]  # reference heading 0
        dev[DESIGN_STATES.index("speed_error_integral")] = z
        measured.append(dev)
    measured = np.array(measured)
    acl = design.Ad - design.Bd @ design.K_discrete
    predicted = [measured[0]]
    for _ in range(len(measured) - 1):
        predicted.append(acl @ predicted[-1])
    predicted = np.array(predicted)
    scale = 1.0 / np.sqrt(np.diag(design.weights.Q))
    errors = np.max(np.abs(measured - predicted) / scale, axis=0)
    sizes = np.max(np.abs(predicted) / scale, axis=0)
    du_predicted = -predicted @ design.K_discrete.T
    u_error = float(np.max(np.abs(np.array([r[3] for r in rec.rows]) - (u_trim + du_predicted))))
    return errors, sizes, u_error, float(np.max(np.abs(du_predicted)))


def _check(errors, sizes, u_error, u_size):
    assert len(errors) == len(DESIGN_STATES)
    assert u_size > 0.1  # the deviation moves the torques (0.2-0.25 N m)
    # every state takes part: none of them is a negligible share of the run's deviation
    assert np.all(sizes > 0.05 * np.max(sizes)), dict(zip(DESIGN_STATES, sizes))
    bad = {s: float(e / np.max(sizes)) for s, e in zip(DESIGN_STATES, errors) if e > TOLERANCE * np.max(sizes)}
    assert not bad, bad
    assert u_error < TOLERANCE * u_size


def test_scheduled_lqr_follows_its_discrete_linear_prediction(lqr_schedule, model):
    _check(*closed_loop_errors(lqr_schedule, ScheduledLqr(lqr_schedule.table(), model), model))


def test_integrator_state_has_the_units_of_its_prediction(lqr_schedule, model):
    # the speed-error integral [m] on its own, 1 % of its own size over 2 s
    errors, sizes, _, _ = closed_loop_errors(lqr_schedule, ScheduledLqr(lqr_schedule.table(), model), model,
                                             duration=2.0)
    i = DESIGN_STATES.index("speed_error_integral")
    assert errors[i] < 0.01 * sizes[i]


def test_one_sample_late_output_leaves_the_prediction(lqr_schedule, model):
    # the test's own power: a torque applied one 5 ms sample late is ten times outside the tolerance
    errors, sizes, _, _ = closed_loop_errors(lqr_schedule, ScheduledLqr(lqr_schedule.table(), model), model, late=1)
    assert np.max(errors) > 10 * TOLERANCE * np.max(sizes)


@pytest.mark.parametrize("route, solver", [("condensed", "daqp"), ("osqp_direct", "osqp"), ("cvxpy", "clarabel")])
def test_unconstrained_mpc_follows_the_lqr_prediction(mpc_schedule, model, route, solver):
    mpc = LinearMpc(mpc_schedule, model, MpcLimits(1e6, 1e6), horizon=10, route=route, solver=solver, eps=1e-9,
                    max_iter=20000)
    _check(*closed_loop_errors(mpc_schedule, mpc, model, duration=2.0))
    assert not mpc.log.fallbacks and len(mpc.log) == 100


def test_one_sample_late_mpc_leaves_the_prediction(mpc_schedule, model):
    mpc = LinearMpc(mpc_schedule, model, MpcLimits(1e6, 1e6), horizon=10)
    errors, sizes, _, _ = closed_loop_errors(mpc_schedule, mpc, model, late=1, duration=2.0)
    assert np.max(errors) > 10 * TOLERANCE * np.max(sizes)
