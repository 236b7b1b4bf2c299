"""Interoperability judged from outside: files made by the ``spherectl`` commands, references computed
with python-control, CasADi, numpy and DAQP only.

From spherectl this module takes nothing but the objects under judgement -- the python-control
system of ``to_nlsys`` and the python-control controller of ``ScheduledLqr.to_statefbk`` (built
from the files the commands wrote) -- and computes every reference itself, from the files and the
documented conventions (``design.json``'s ``control_law`` and ``qp.formulation``, docs/json.md):

* the open-loop response of ``to_nlsys`` against ``spherectl simulate``'s trajectory, and against
  the CasADi ``dynamics`` that ``spherectl model --export`` saved, wrapped in python-control here;
* the exported gain schedule's torques against the ``table`` of ``spherectl design lqr``'s
  ``design.json``, interpolated with numpy;
* the MPC's torques from ``spherectl design mpc``'s ``design.json`` alone: the QP rebuilt with numpy
  (in the torques themselves, not spherectl's prestabilised variables) and solved with DAQP.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import casadi as ca
import control
import daqp
import numpy as np
import pytest

SPHERECTL = Path(sys.executable).with_name("spherectl")

SCENARIO = """\
name = "open_loop"
duration = 2.0
measure = "none"
[model]
drive = "torque"
tilt = "torque"
[initial]
speed = 1.5
lean_deg = 3.0
tilt_deg = 2.0
[inputs]
drive_torque = -3.0
tilt_torque = 0.5
[options]
rtol = 1e-11
atol = 1e-11
output_step = 0.01
"""


def _run(*args, cwd):
    result = subprocess.run([str(SPHERECTL), *args], cwd=cwd, capture_output=True, text=True, timeout=900)
    assert result.returncode in (0, 1), result.stderr[-2000:]
    return result


def _interpolate(speeds, values, v):
    """Linear in v between grid speeds, held outside (the schedule's rule)."""
    v = min(max(v, speeds[0]), speeds[-1])
    i = int(np.clip(np.searchsorted(speeds, v, side="right") - 1, 0, len(speeds) - 2))
    s = (v - speeds[i]) / (speeds[i + 1] - speeds[i])
    return (1 - s) * values[i] + s * values[i + 1]


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


# ====================================================================== the nonlinear plant
@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    folder = tmp_path_factory.mktemp("external_simulate")
    (folder / "open_loop.toml").write_text(SCENARIO)
    _run("simulate", "open_loop.toml", "--out", "run", "--no-animation", "--quiet", cwd=folder)
    _run("model", "--chart", "simulation", "--export", "model_files", cwd=folder)
    with np.load(folder / "run" / "trajectory.npz") as npz:
        data = {k: npz[k] for k in ("t", "x", "u", "constants")}
        data["metadata"] = json.loads(str(npz["metadata"]))
    return folder, data


def test_to_nlsys_open_loop_response_equals_spherectl_simulate(simulated):
    from spherectl import ModelSpec, RobotParams, build_model
    from spherectl.interop import to_nlsys

    folder, run = simulated
    meta = run["metadata"]
    sys_ = to_nlsys(build_model(ModelSpec(**meta["spec"])), RobotParams.from_dict(meta["parameters"]))
    assert sys_.state_labels == meta["state_names"] and sys_.input_labels == meta["input_names"]
    t, x, u = run["t"], run["x"], run["u"]
    resp = control.input_output_response(sys_, t, u.T, x[0], solve_ivp_method="DOP853",
                                         solve_ivp_kwargs={"rtol": 1e-11, "atol": 1e-11})
    # two integrators (CVODES Adams at 1e-11, DOP853 at 1e-11) on one model
    assert np.max(np.abs(np.asarray(resp.states).T - x)) < 1e-7
    assert np.max(np.abs(x[-1] - x[0])) > 1.0


def test_the_exported_casadi_dynamics_wrapped_by_hand_give_the_same_response(simulated):
    folder, run = simulated
    info = json.loads((folder / "model_files" / "model.json").read_text())
    dynamics = ca.Function.load(str(folder / "model_files" / "dynamics.casadi"))
    names = [str(s) for s in ca.vertsplit(dynamics.sx_in("p"))]  # the Function names its parameters itself
    p = np.array([info["parameter_values"][n] for n in names])
    plant = control.nlsys(lambda t, x, u, params: np.asarray(dynamics(x, u, p, [])).ravel(), None,
                          states=[s["name"] for s in info["state"]], inputs=[s["name"] for s in info["inputs"]],
                          name="by_hand")
    t, x, u = run["t"], run["x"], run["u"]
    resp = control.input_output_response(plant, t, u.T, x[0], solve_ivp_method="DOP853",
                                         solve_ivp_kwargs={"rtol": 1e-11, "atol": 1e-11})
    assert np.max(np.abs(np.asarray(resp.states).T - x)) < 1e-7


# ====================================================================== the gain schedule
@pytest.fixture(scope="module")
def lqr_design(tmp_path_factory):
    folder = tmp_path_factory.mktemp("external_lqr")
    _run("design", "lqr", "lqr_cruise", "--out", "lqr", "--no-verify", cwd=folder)
    path = folder / "lqr" / "design.json"
    return path, json.loads(path.read_text())


def test_exported_gain_schedule_torques_equal_the_design_json_tables(lqr_design):
    from spherectl import ModelSpec, ScheduledLqr, build_model, load_schedule

    path, design = lqr_design
    assert design["conventions"].startswith("spherectl-json-1")
    assert "turn_state_slope" in design["control_law"]
    tab = {k: np.asarray(v, dtype=float) if isinstance(v, list) else v for k, v in design["table"].items()}
    names = design["state_names"]
    ix = {n: i for i, n in enumerate(names)}
    ctrl = ScheduledLqr(load_schedule(path), build_model(ModelSpec())).to_statefbk()
    rng = np.random.default_rng(5)
    for _ in range(50):
        v_ref, heading_ref, w = rng.uniform(0, 6), rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3)
        measured = {n: rng.uniform(-0.3, 0.3) for n in names[:8]}
        measured["axle_rate"] = rng.uniform(-4.0, 32.0)
        measured.update(heading=rng.uniform(-0.8, 0.8), forward_speed=rng.uniform(-1.0, 8.0))
        z = rng.uniform(-0.5, 0.5)
        # the table's operating point at the reference (control_law): trim, plus w times the turn slopes
        x0 = np.zeros(len(names))
        x0[ix["pendulum_pitch"]] = _interpolate(tab["speeds"], tab["pendulum_pitch"], v_ref)
        x0[ix["axle_rate"]] = v_ref / tab["shell_radius"]
        x0 += w * _interpolate(tab["speeds"], tab["turn_state_slope"], v_ref)
        u0 = np.array([_interpolate(tab["speeds"], tab[k], v_ref) for k in ("drive_torque", "tilt_torque")])
        u0 += w * _interpolate(tab["speeds"], tab["turn_input_slope"], v_ref)
        dev = np.array([measured[n] for n in names[:8]] + [measured["heading"] - heading_ref, z]) - np.r_[x0[:8], 0, 0]
        expected = u0 - _interpolate(tab["speeds"], tab["K_discrete"], measured["forward_speed"]) @ dev
        # the controller's inputs, by the names it declares
        values = {f"xd_{n}": x0[ix[n]] for n in names[:8]}
        values.update(xd_heading=heading_ref, xd_speed_error_integral=0.0, ud_drive_torque=u0[0],
                      ud_tilt_torque=u0[1], speed_ref=v_ref, **measured)
        got = ctrl.output(0.0, [z], np.array([values[n] for n in ctrl.input_labels]))
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-10)
        assert ctrl.dynamics(0.0, [z], np.array([values[n] for n in ctrl.input_labels]))[0] == pytest.approx(
            measured["forward_speed"] - v_ref, abs=1e-12)


# ====================================================================== the MPC
@pytest.fixture(scope="module")
def mpc_design(tmp_path_factory):
    folder = tmp_path_factory.mktemp("external_mpc")
    _run("design", "mpc", "mpc_cruise", "--out", "mpc", "--scenarios", "--limit-scenarios",
         "torque_limit_acceleration", cwd=folder)
    return json.loads((folder / "mpc" / "design.json").read_text())


def _mpc_torque(qp: dict, step: dict, *, softened: bool = True, tail: bool = True) -> np.ndarray:
    """The step's torque from ``qp`` by ``qp["formulation"]``: targets, scheduled model, the QP in the
    torque deviations U (not spherectl's prestabilised variables) with one slack per softened limit
    (and one per limit for the tail), solved by DAQP; *softened* / *tail* False drop those rows."""
    names = qp["design_states"]
    ix = {n: i for i, n in enumerate(names)}
    h, integral = ix["heading_error"], ix["speed_error_integral"]
    n, ts = qp["horizon"], qp["sample_time"]
    n_tail = qp["constraint_tail"] if tail else 0
    sch = {k: np.asarray(v, dtype=float) for k, v in qp["schedule"].items()}
    speeds, hlim, nx, nu = sch["speeds"], qp["heading_error_limit"], len(names), len(qp["inputs"])

    def trim(v, w):
        xs = np.zeros(nx)
        xs[ix["pendulum_pitch"]] = _interpolate(speeds, sch["pendulum_pitch"], v)
        xs[ix["axle_rate"]] = v / qp["shell_radius"]
        us = np.array([_interpolate(speeds, sch[k], v) for k in ("drive_torque", "tilt_torque")])
        return xs + w * _interpolate(speeds, sch["turn_state_slope"], v), us + w * _interpolate(
            speeds, sch["turn_input_slope"], v)

    m, stages = step["measured"], step["stage_references"]
    x0, u0 = trim(stages[0]["speed"], stages[0]["yaw_rate"])
    h0 = m["heading"] if stages[0]["heading"] is None else stages[0]["heading"]
    xref, uref, c = np.zeros((n + 1, nx)), np.zeros((n, nu)), np.zeros((n, nx))
    h_prev, h_acc = h0, 0.0
    for k, st in enumerate(stages):
        xk, uk = trim(st["speed"], st["yaw_rate"])
        xref[k] = xk - x0
        hk = h_prev if st["heading"] is None else st["heading"]
        h_acc, h_prev = h_acc + _wrap(hk - h_prev), hk
        xref[k, h], xref[k, integral] = h_acc - stages[0]["yaw_rate"] * k * ts, 0.0
        if k < n:
            uref[k] = uk - u0
            c[k, integral] = ts * (stages[0]["speed"] - st["speed"])
    dev = np.array([m.get(s, 0.0) for s in names]) - x0
    dev[ix["pendulum_pitch"]] = _wrap(dev[ix["pendulum_pitch"]])
    dev[h] = np.clip(_wrap(m["heading"] - h0), -hlim, hlim)
    dev[integral] = step["integral"]
    xref[:, h] = dev[h] + np.clip(xref[:, h] - dev[h], -hlim, hlim)
    v = m["forward_speed"]
    ad, bd, p, k_gain = (_interpolate(speeds, sch[key], v) for key in ("Ad", "Bd", "P", "K"))
    hw = _interpolate(speeds, sch["heading_weight"], v)
    q_stage = np.asarray(qp["weights"]["stage_state"]).copy()
    q_stage[h, h] += hw ** 2 * qp["weights"]["stage_heading"]
    r_stage = np.asarray(qp["weights"]["stage_input"])
    # X[k] = free[k] + G[k] U
    g = np.zeros((n + 1, nx, n * nu))
    free = np.zeros((n + 1, nx))
    free[0] = dev
    for k in range(n):
        g[k + 1] = ad @ g[k]
        g[k + 1][:, k * nu:(k + 1) * nu] = bd
        free[k + 1] = ad @ free[k] + c[k]
    hess, grad = np.zeros((n * nu, n * nu)), np.zeros(n * nu)
    for k in range(n + 1):
        w_k = q_stage if k < n else p
        hess += 2 * g[k].T @ w_k @ g[k]
        grad += 2 * g[k].T @ w_k @ (free[k] - xref[k])
    for k in range(n):
        sl = slice(k * nu, (k + 1) * nu)
        hess[sl, sl] += 2 * r_stage
        grad[sl] += -2 * r_stage @ uref[k]
    soft = qp["limits"]["softened"] if softened else []
    ns = len(soft) * (2 if n_tail else 1)
    nz = ns + n * nu
    hz, fz = np.zeros((nz, nz)), np.zeros(nz)
    hz[ns:, ns:], fz[ns:] = hess, grad
    for j, s in enumerate(soft):
        hz[j, j], fz[j] = 2 * n * s["slack_quadratic_per_stage"], n * s["slack_linear_per_stage"]
        if n_tail:
            hz[len(soft) + j, len(soft) + j] = 2 * s["slack_quadratic_per_stage"]
            fz[len(soft) + j] = s["slack_linear_per_stage"]
    rows, lower, upper = [], [], []

    def row(coeff_u, coeff_s, lo, hi):
        r = np.zeros(nz)
        r[ns:], r[:ns] = coeff_u, coeff_s
        rows.append(r)
        lower.append(lo)
        upper.append(hi)

    torque = np.asarray(qp["limits"]["torque"])
    rate = np.asarray(qp["limits"]["torque_rate_per_sample"])
    u_prev = np.zeros(nu) if step["u_prev"] is None else np.asarray(step["u_prev"]) - u0
    none = np.zeros(ns)
    for k in range(n):
        for j in range(nu):
            e = np.zeros(n * nu)
            e[k * nu + j] = 1.0
            row(e, none, -torque[j] - u0[j], torque[j] - u0[j])
            d = e.copy()
            if k:
                d[(k - 1) * nu + j] = -1.0
            prev = 0.0 if k else u_prev[j]
            row(d, none, prev - rate[j], prev + rate[j])
    acl = ad - bd @ k_gain
    g_tail, free_tail = [], []
    gk, fk = g[n], free[n]
    for _ in range(n_tail):
        gk, fk = acl @ gk, acl @ fk + c[n - 1]
        g_tail.append(gk)
        free_tail.append(fk)
    for j, s in enumerate(soft):
        i, b = ix[s["state"]], s["bound_rad"]
        for gs, fs, slack in [(g[k], free[k], j) for k in range(1, n + 1)] + \
                             [(gt, ft, len(soft) + j) for gt, ft in zip(g_tail, free_tail)]:
            e = np.zeros(ns)
            e[slack] = 1.0
            row(gs[i], -e, -np.inf, b - x0[i] - fs[i])   # x - s <= b - x0
            row(gs[i], e, -b - x0[i] - fs[i], np.inf)    # x + s >= -b - x0
    big = qp["solver"]["infinity"]
    lo = np.concatenate([np.zeros(ns), np.maximum(lower, -big)])  # the slacks' bounds first (simple bounds)
    hi = np.concatenate([np.full(ns, big), np.minimum(upper, big)])
    z, _, flag, _ = daqp.solve(hz, fz, np.array(rows), hi, lo, np.zeros(len(hi), dtype=np.int32))
    assert flag == 1, flag
    u = np.clip(u0 + np.asarray(z)[ns:ns + nu], -torque, torque)
    if step["u_prev"] is not None:
        u = np.clip(u, np.asarray(step["u_prev"]) - rate, np.asarray(step["u_prev"]) + rate)
    return u


def test_mpc_torques_rebuilt_from_design_json_alone(mpc_design):
    design = mpc_design
    assert design["format"] == "spherectl.mpc_design" and design["format_version"] == 2
    assert design["conventions"].startswith("spherectl-json-1") and "config" in design and "problem" in design
    qp = design["qp"]
    steps = {s["label"]: s for s in qp["check_steps"]}
    assert set(steps) == {"torque_limit_acceleration", "tilt_stop", "yaw_rate_reversal"}
    for label, step in steps.items():
        np.testing.assert_allclose(_mpc_torque(qp, step), step["torque"], rtol=0, atol=1e-6, err_msg=label)
    # the rebuilt numbers depend on the written limits: without them the torques differ
    for label in ("tilt_stop", "yaw_rate_reversal"):
        assert np.max(np.abs(_mpc_torque(qp, steps[label], softened=False) - steps[label]["torque"])) > 0.5, label
    assert np.max(np.abs(_mpc_torque(qp, steps["yaw_rate_reversal"], tail=False)
                         - steps["yaw_rate_reversal"]["torque"])) > 0.5
    # and the first step of the run is the rate limit from the operating torque
    first = steps["torque_limit_acceleration"]
    assert first["u_prev"] is None and first["torque"][0] == pytest.approx(
        first["u0"][0] - qp["limits"]["torque_rate_per_sample"][0], abs=1e-9)
