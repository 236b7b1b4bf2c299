"""The linear MPC's problem written out in full, for ``design.json``: enough to rebuild its QP without spherectl.

:func:`qp_description` is the ``qp`` entry of the MPC's ``design.json`` (``format_version`` 2): the
scheduled prediction models, the weights, the limits, the slack weights, the constraint tail, the
solver and its settings, and the rules that turn a measurement and a reference into the QP's
data; :func:`check_step` records one controller step (its inputs and the torque spherectl
applied), and :func:`design_check_steps` the first step of each limit scenario and of a
tilt-stop case, which the design file carries under ``qp.check_steps``. A reader with numpy and
DAQP rebuilds the QP from ``qp`` and reproduces each recorded torque to the solver's tolerance
(``tests/test_interop_external.py`` does so from the file alone).

Everything is in SI units and radians, over the design states ``qp.design_states`` (rows and
columns of every matrix) and the inputs ``qp.inputs``. The ``formulation`` entry states the
problem; it is :mod:`spherectl.control.mpc.base` (problem, references, integral action) with
:mod:`spherectl.control.mpc.condensed` (the slacks, one per limit, and the tail), restated so that
no code is needed to read it.
"""

from __future__ import annotations

import math

import numpy as np

from ...exceptions import ParameterError
from ...model.sphere import simulation_model
from ...simulation.initial import InitialCondition
from ..lqr import DESIGN_INPUTS, DESIGN_STATES, STATE_INDEX
from ..scheduled_lqr import Reference, measure_state, wrap_angle
from .base import LinearMpc

__all__ = ["QP_FORMULATION", "qp_description", "check_step", "design_check_steps"]

QP_FORMULATION: str = """\
One step at time t, measured simulation-chart state x, reference r (N = horizon, Ts = sample_time,
h = index of heading_error, I = index of speed_error_integral, wrap(a) = angle a in (-pi, pi]):

1. Measurement (the analysis-chart quantities, names as design_states, plus heading and
   forward_speed v; recorded per check step under 'measured').
2. Stage references k = 0..N ('stage_references' of a check step): speed v_k (clamped to the speed
   grid), heading h_k (null: hold; on a first step the held heading is the measured heading),
   yaw rate w_k.
3. Operating point: trim(v, w) = (xs, us) with, interpolating the schedule linearly in v (held outside
   the grid; s = fraction between grid speeds i and i+1), xs[pendulum_pitch] = pitch(v),
   xs[axle_rate] = v / shell_radius, us = (drive_torque(v), tilt_torque(v)), every other entry 0,
   then xs += w turn_state_slope(v), us += w turn_input_slope(v). x0, u0 = trim(v_0, w_0).
4. Targets: xref[:, k] = xs_k - x0 (k = 0..N); uref[:, k] = us_k - u0 (k < N); heading targets
   H_0 = 0, H_k = H_(k-1) + wrap(h_k - h_(k-1)) (a null h_k repeats h_(k-1)), xref[h, k] = H_k - w_0 k Ts;
   xref[I, k] = 0; offsets c[:, k] = 0 except c[I, k] = Ts (v_0 - v_k) (k < N).
5. Deviation: dev = measured - x0 over the design states; dev[pendulum_pitch] = wrap(...);
   dev[h] = clip(wrap(heading - h_0), +-heading_error_limit); dev[I] = the speed-error integral
   ('integral'). Then xref[h, :] = dev[h] + clip(xref[h, :] - dev[h], +-heading_error_limit).
6. Scheduled model at the measured forward speed v (linear in v between grid speeds, held outside):
   Ad(v), Bd(v), P(v), K(v), heading weight hw(v).
7. QP in the torque deviations u[k] (applied torque = u0 + u[k]) and slacks s >= 0:
     x[0] = dev,  x[k+1] = Ad x[k] + Bd u[k] + c[:, k]                       k = 0..N-1
     cost = sum_{k<N} (x[k]-xref[k])' Qs (x[k]-xref[k]) + hw^2 q_h (x[h,k]-xref[h,k])^2
                      + (u[k]-uref[k])' R (u[k]-uref[k])
            + (x[N]-xref[N])' P(v) (x[N]-xref[N])
            + sum over softened limits j of  N (rho1_j s_j + rho2_j s_j^2)
            + (with a tail) sum_j (rho1_j t_j + rho2_j t_j^2)
     (Qs = weights.stage_state, q_h = weights.stage_heading, R = weights.stage_input)
   torques:  -limit - u0 <= u[k] <= limit - u0                                 k = 0..N-1
   rates:    |u[k] - u[k-1]| <= rate_per_sample,  u[-1] = u_prev - u0 (u_prev = u0 on a first step)
   softened state limits j (tilt, pendulum_pitch, lean; one slack s_j for the whole horizon):
             -b_j - x0[j] - s_j <= x[k][j] <= b_j - x0[j] + s_j                 k = 1..N
   tail (constraint_tail T > 0): x[N+i] = Acl x[N+i-1] + c[:, N-1], Acl = Ad - Bd K(v), i = 1..T,
             -b_j - x0[j] - t_j <= x[N+i][j] <= b_j - x0[j] + t_j with its own slack t_j >= 0.
   The QP is strictly convex (R > 0, rho2 > 0): its solution is unique, whatever variables it is
   written in (spherectl condenses it onto v[k] = u[k] + K x[k] and solves it with DAQP).
8. Torque: u_applied = u0 + u[0], clipped to +-limit and (not on a first step) to
   u_prev +- rate_per_sample. If the solver fails, u_applied = u0 - K(v) dev, clipped the same way.
"""


def qp_description(mpc: LinearMpc) -> dict:
    """The ``qp`` entry of ``design.json`` for a linear MPC on the condensed route (module docstring).

    Raises
    ------
    ParameterError
        For another route: the sparse routes solve a QP with a slack per stage and no tail.
    """
    if not isinstance(mpc, LinearMpc) or mpc.route != "condensed":
        raise ParameterError(f"the QP is written out for a LinearMpc on route 'condensed'; got "
                             f"{type(mpc).__name__} route {getattr(mpc, 'route', None)!r}")
    models, table, lim = mpc.models, mpc.table, mpc.limits
    ts, h = mpc.sample_time, STATE_INDEX["heading_error"]
    q = mpc.schedule.designs[0].weights.Q * ts
    q_rest = q.copy()
    q_rest[h, :] = 0.0
    q_rest[:, h] = 0.0
    soft = []
    for name, deg, lin, quad in (("tilt", lim.tilt_deg, lim.state_penalty_linear, lim.state_penalty_quadratic),
                                 ("pendulum_pitch", lim.pendulum_pitch_deg, lim.state_penalty_linear,
                                  lim.state_penalty_quadratic),
                                 ("lean", lim.lean_deg, lim.lean_penalty_linear, lim.lean_penalty_quadratic)):
        if math.isfinite(deg):
            soft.append({"state": name, "limit_deg": deg, "bound_rad": mpc.limits.tightened(deg),
                         "slack_linear_per_stage": float(lin), "slack_quadratic_per_stage": float(quad)})
    return {
        "formulation": QP_FORMULATION,
        "design_states": list(DESIGN_STATES),
        "inputs": list(DESIGN_INPUTS),
        "horizon": mpc.horizon,
        "sample_time": ts,
        "constraint_tail": mpc.constraint_tail,
        "heading_error_limit": table.heading_error_limit,
        "shell_radius": table.shell_radius,
        "schedule": {
            "speeds": models.speeds, "Ad": models.Ad, "Bd": models.Bd, "P": models.P, "K": table.K_discrete,
            "heading_weight": models.heading_weight, "pendulum_pitch": table.pendulum_pitch,
            "drive_torque": table.drive_torque, "tilt_torque": table.tilt_torque,
            "turn_state_slope": table.turn_state_slope, "turn_input_slope": table.turn_input_slope,
        },
        "weights": {"stage_state": q_rest, "stage_heading": float(q[h, h]),
                    "stage_input": mpc.schedule.designs[0].weights.R * ts},
        "limits": {"torque": lim.torque, "torque_rate_per_sample": lim.torque_rate * ts, "state_margin": lim.state_margin,
                   "softened": soft},
        "solver": {"name": "daqp", "settings": {"iter_limit": mpc.max_iter}, "infinity": 1e30,
                   "warm_start": "dual_start from the previous step's multipliers; a first step starts cold"},
        "check_steps": [],
    }


def check_step(mpc: LinearMpc, x, reference, *, t: float = 0.0, label: str = "", integral: float = 0.0,
               u_prev=None) -> dict:
    """One step of *mpc* from state *x* with *reference* at time *t*, the controller reset first
    (cold solver, heading held from this step) and then given the speed-error *integral* [m] and
    the torques *u_prev* [N m] applied last (None: a first step): what the step reads and the
    torque it applies."""
    mpc.reset()
    x = np.asarray(x, dtype=float)
    mpc.integral = float(integral)
    mpc._u_prev = None if u_prev is None else np.asarray(u_prev, dtype=float).copy()
    u = mpc(t, x, reference)
    record = mpc.log.records[-1]
    stages = mpc._stage_references(t, reference)
    m = measure_state(x, mpc._idx, mpc.table.shell_radius)
    x0, u0 = mpc.table.trim(stages[0].speed, stages[0].yaw_rate)
    dev = np.array([m[s] if s in m else 0.0 for s in DESIGN_STATES]) - x0
    h0 = m["heading"] if stages[0].heading is None else stages[0].heading
    dev[STATE_INDEX["pendulum_pitch"]] = wrap_angle(dev[STATE_INDEX["pendulum_pitch"]])
    lim = mpc.table.heading_error_limit
    dev[STATE_INDEX["heading_error"]] = float(np.clip(wrap_angle(m["heading"] - h0), -lim, lim))
    dev[STATE_INDEX["speed_error_integral"]] = float(integral)
    unconstrained = u0 - mpc.table.gain(m["forward_speed"]) @ dev
    mpc.reset()
    return {"label": label, "time": float(t), "measured": {k: float(v) for k, v in m.items()},
            "integral": float(integral), "u_prev": None if u_prev is None else np.asarray(u_prev, dtype=float),
            "stage_references": [{"speed": r.speed, "heading": r.heading, "yaw_rate": r.yaw_rate} for r in stages],
            "deviation": dev, "u0": u0, "torque": np.asarray(u, dtype=float), "unconstrained_torque": unconstrained,
            "status": record.status, "fallback": record.fallback, "state_slack": record.state_slack}


def design_check_steps(mpc: LinearMpc, params, scenarios) -> list[dict]:
    """The steps ``design.json`` carries under ``qp.check_steps``.

    * The first step of each limit scenario of *scenarios* (``(name, initial condition, reference
      function of time)``, the function as the simulator calls it, :func:`~spherectl.control.mpc.prediction.previewed`):
      the torque each run applied first. (A first step may move each torque only ``rate * Ts``
      from the operating torque, which these do: the rate limit decides them.)
    * ``tilt_stop``: at 3 m/s, tilted 10 deg and tilting on at 10 deg/s towards the 12 deg stop,
      asked to turn, the LQR's torque applied last: the tilt limit of the horizon holds the tilt
      torque back, strictly inside its rate and torque limits (by about 2 N m against the LQR).
    * ``yaw_rate_reversal``: turning left at 15 deg/s with the tilt at 9 deg, asked to turn right at
      15 deg/s: the constraint tail holds the tilt torque back (the horizon alone would not),
      again strictly inside the input limits.
    """
    model = simulation_model()
    steps = [check_step(mpc, ic.state(model, params), ref(0.0), label=name) for name, ic, ref in scenarios]
    for label, ic, ref, keep_tilt in (
            ("tilt_stop", InitialCondition(speed=3.0, tilt_deg=10.0, tilt_rate_deg_s=10.0, lean_deg=1.0),
             Reference(3.0, 0.2), True),
            ("yaw_rate_reversal", InitialCondition(speed=2.0, tilt_deg=9.0, yaw_rate_deg_s=15.0),
             Reference(2.0, None, -math.radians(15.0)), False)):
        x = ic.state(model, params)
        lqr = check_step(mpc, x, ref)["unconstrained_torque"]
        u_prev = np.clip(lqr if keep_tilt else np.array([lqr[0], 0.0]), -mpc.limits.torque, mpc.limits.torque)
        steps.append(check_step(mpc, x, ref, label=label, u_prev=u_prev))
    return steps
