"""Benchmark: one controller step, today's route against the route before issue 19, interleaved.

    python benchmarks/bench_step.py [--out benchmarks/results/step.json] [--repeat 5] [--duration 1]
                                    [--only lqr|mpc|structured]

1. ``ScheduledLqr.__call__`` (3 m/s, 5 deg lean, heading held): the compiled step (``new``,
   spherectl/control/lqr_step.py), the Python-float step before it (``scalar``, ``compiled=False``)
   and the array route that one replaced (kept below as :class:`ArrayRouteLqr`: numpy rotations, ``ScheduleTable.gain`` /
   ``trim``, ``np.clip``), ``2000`` calls a repeat, the median of the repeats.
2. The linear MPC (``controllers/mpc_cruise.toml``, its 30-stage constraint tail, condensed route,
   DAQP), horizons 30 and 60, on the cruise case with a 90 degree heading step halfway (the tilt
   limit binds): per-step solve wall times (median, p95) and the solve's own thread CPU time of
   ``new`` (today's route: one BLAS thread per step, the whole-array structured step of
   spherectl/control/mpc/ldp_step.py), ``main`` (the structured step before it, ``ldp_model`` on the
   sparse problem's values), ``before`` (issue 19's filing: dense, ``structured=False``, the stage
   recursion -- a per-stage model of N equal stages takes it -- with OpenBLAS's default threads),
   ``before_one_thread`` (the same on one BLAS thread) and ``new_cached`` (``model_quantum`` 0.01),
   alternating run by run.
3. ``--only structured``: the structured route against the dense one (``structured=False``), both
   today's, at horizons 10, 20, 30 and 60.

The machine is shared: every figure carries the load average at its start and end; read ratios,
not absolute times. Writes the JSON atomically.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import statistics
import time
from pathlib import Path

import numpy as np

import spherectl as sc
import spherectl.control.mpc.base as mpc_base
from spherectl.control.lqr import DESIGN_STATES, STATE_INDEX
from spherectl.control.mpc.base import LinearMpc
from spherectl.control.mpc.condensed import CondensedQp
from spherectl.control.mpc.structured import solve_lower
from spherectl.control.scheduled_lqr import state_indices
from spherectl.fileio import atomic_write_json
from spherectl.model.rotations import np_euler_zxy, np_quat_to_matrix, np_rot_x, np_rot_z
from spherectl.threads import one_blas_thread

ROOT = Path(__file__).resolve().parents[1]


def _wrap(a):
    return float((a + math.pi) % (2.0 * math.pi) - math.pi)


class ArrayRouteLqr(sc.Controller):
    """``ScheduledLqr.__call__`` as it was before issue 19 (numpy arrays throughout): the baseline."""

    def __init__(self, table, model):
        self.table, self.idx = table, state_indices(model)
        self.sample_time = float(table.sample_time)
        self.limits = np.array(table.limits, dtype=float)
        self.reset()

    def reset(self):
        self.integral, self.held = 0.0, None

    def __call__(self, t, x, reference):
        ref = sc.Reference.parse(reference)
        tab, idx = self.table, self.idx
        x = np.asarray(x, dtype=float)
        q, o = idx["quat_w"], idx["omega_x"]
        rot = np_quat_to_matrix(x[q:q + 4])
        heading, lean, spin = np_euler_zxy(rot)
        w = (np_rot_z(heading) @ np_rot_x(lean)).T @ (rot @ x[o:o + 3])
        m = {"lean": lean, "pendulum_pitch": _wrap(spin + x[idx["drive_angle"]]), "tilt": float(x[idx["tilt"]]),
             "lean_rate": float(w[0]), "axle_rate": float(w[1]), "normal_rate": float(w[2]),
             "pendulum_pitch_rate": float(w[1] - w[2] * math.tan(lean) + x[idx["drive_rate"]]),
             "tilt_rate": float(x[idx["tilt_rate"]])}
        speed = float(tab.shell_radius * (w[1] * math.cos(lean) - w[2] * math.sin(lean)))
        if self.held is None:
            self.held = heading
        x0, u0 = tab.trim(ref.speed, ref.yaw_rate)
        dev = np.array([m[s] if s in m else 0.0 for s in DESIGN_STATES]) - x0
        dev[STATE_INDEX["pendulum_pitch"]] = _wrap(dev[STATE_INDEX["pendulum_pitch"]])
        h = self.held if ref.heading is None else ref.heading
        dev[STATE_INDEX["heading_error"]] = np.clip(_wrap(heading - h), -tab.heading_error_limit,
                                                    tab.heading_error_limit)
        dev[STATE_INDEX["speed_error_integral"]] = self.integral
        k = tab.gain(speed)
        u_raw = u0 - k @ dev
        u = np.clip(u_raw, -self.limits, self.limits)
        self.integral += self.sample_time * (speed - ref.speed)
        return u


def lqr_calls(repeat: int) -> dict:
    params = sc.preset("thesis")
    schedule = sc.design_schedule(params, sc.load_lqr_config(ROOT / "controllers" / "lqr_cruise.toml"))
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    x0 = sc.InitialCondition(speed=3.0, lean_deg=5.0).state(model, params)
    ref = sc.Reference(3.0, None)
    cases = {"new": sc.ScheduledLqr(schedule.table(), model),
             "scalar": sc.ScheduledLqr(schedule.table(), model, compiled=False),
             "before": ArrayRouteLqr(schedule.table(), model)}
    for name in ("scalar", "before"):
        np.testing.assert_allclose(cases["new"](0.0, x0, ref), cases[name](0.0, x0, ref), rtol=0, atol=1e-12)
    load = [os.getloadavg()[0]]
    seconds = {k: [] for k in cases}
    calls = 2000
    for _ in range(repeat):
        for name, ctrl in cases.items():
            start = time.perf_counter()
            for _ in range(calls):
                ctrl(0.0, x0, ref)
            seconds[name].append((time.perf_counter() - start) / calls)
    load.append(os.getloadavg()[0])
    med = {k: statistics.median(v) for k, v in seconds.items()}
    return {"median_call_us": {k: 1e6 * v for k, v in med.items()}, "ratio_before_to_new": med["before"] / med["new"],
            "ratio_scalar_to_new": med["scalar"] / med["new"], "load_average_1min": load}


def _staged(original):
    def matrices(self, values):  # the same model as N equal stages: the stage recursion
        n = self.n
        return original(self, dict(values, Acl=np.broadcast_to(values["Acl"], (n, 10, 10)),
                                   Bd=np.broadcast_to(values["Bd"], (n, 10, 2))))
    return matrices


def _main_values(self, speed, dev, x0, u0, xref, uref, c, u_prev):
    """``LinearMpc._step_values`` as it was before the whole-array step (main at c1eb8ba): the parameter
    values of the sparse problem (``Lp``, every bound stage by stage), then ``ldp_model`` per step."""
    return dict(self._parameter_values(speed, dev, x0, u0, xref, uref, c, u_prev), model_key=self._model_key)


def _ldp_data_route(self, values):
    """``CondensedQp.solve_qp``'s structured branch before the whole-array step (``_ldp_data``)."""
    m, f, lo, hi, mats = self._ldp_data(values)
    return self._daqp(self._identity, f, m, lo, hi, lambda y: np.concatenate(
        [y[:self.ns] / self.sqrt_h_slack, solve_lower(mats["chol"], y[self.ns:], transpose=True)]))


def _cruise_case(duration: float):
    """The linear MPC's benchmark case: ``controllers/mpc_cruise.toml`` designed on the thesis
    parameters, 3 m/s with a 5 deg lean, a 90 degree heading step halfway through *duration* (the
    tilt limit binds); ``(cfg, schedule, model, x0, ref, sim)``."""
    params = sc.preset()
    cfg = sc.load_mpc_config(ROOT / "controllers" / "mpc_cruise.toml")
    schedule, _ = sc.design_mpc(params, cfg)
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    x0 = sc.InitialCondition(speed=3.0, lean_deg=5.0).state(model, params)

    def ref(t):
        return sc.Reference(3.0, math.radians(90.0) if t >= duration / 2 else 0.0)

    return cfg, schedule, model, x0, ref, sc.Simulator(model, params)


def mpc_steps(repeat: int, duration: float) -> dict:
    """Per-step solve times of the linear MPC at horizons 30 and 60, four routes alternating run by run:
    ``new`` (today's: one BLAS thread, the whole-array structured step, ldp_step.py), ``main`` (the
    structured step before it: ``ldp_model`` on the sparse problem's parameter values), ``before``
    (issue 19's filing: dense, the stage recursion, OpenBLAS's default threads) and
    ``before_one_thread`` (the same on one BLAS thread: the baseline without the threads' waiting,
    which a loaded machine inflates); ``new_cached`` is ``new`` with ``model_quantum`` 0.01 (the model's
    part kept per 0.01 m/s: not the same QP, so left out of the torque comparison)."""
    cfg, schedule, model, x0, ref, sim = _cruise_case(duration)
    original, init = CondensedQp._matrices, CondensedQp.__init__
    step_route, by_step = LinearMpc._step_values, CondensedQp._solve_values_by_step
    dense = lambda self, *a, **kw: init(self, *a, **kw, structured=False)  # noqa: E731 - the stage recursion
    # name: (BLAS threads, CondensedQp._matrices, CondensedQp.__init__, the structured step's values, solve_qp's
    # 2-D branch)
    variants = {"new": (one_blas_thread, original, init, step_route, by_step),
                "main": (one_blas_thread, original, init, _main_values, _ldp_data_route),
                "before": (contextlib.nullcontext, _staged(original), dense, step_route, by_step),
                "before_one_thread": (one_blas_thread, _staged(original), dense, step_route, by_step),
                "new_cached": (one_blas_thread, original, init, step_route, by_step)}  # model_quantum 0.01
    out = {}
    solve_method = LinearMpc._solve
    cpu_now: list = []

    def timed(self, *args):  # the solve's own CPU time (this thread's): robust to the machine's load
        start = time.thread_time()
        try:
            return solve_method(self, *args)
        finally:
            cpu_now.append(time.thread_time() - start)

    LinearMpc._solve = timed
    try:
        for horizon in (30, 60):
            load = [os.getloadavg()[0]]
            solve = {k: [] for k in variants}
            cpu = {k: [] for k in variants}
            torques = {}
            for _ in range(repeat):
                for name, (threads, matrices, constructor, route, qp_branch) in variants.items():
                    mpc_base.one_blas_thread, CondensedQp._matrices = threads, matrices
                    CondensedQp.__init__, CondensedQp._solve_values_by_step = constructor, qp_branch
                    LinearMpc._step_values = route
                    mpc = sc.LinearMpc(schedule, model, cfg.limits, horizon=horizon, constraint_tail=cfg.constraint_tail,
                                       model_quantum=0.01 if name == "new_cached" else 0.0)
                    cpu_now.clear()
                    traj = sim.run(x0, duration, mpc, reference=ref)
                    solve[name] += [r.solve_seconds for r in mpc.log.records]
                    cpu[name] += cpu_now
                    torques[name] = traj.u
            load.append(os.getloadavg()[0])
            stats = {k: {"median_ms": 1e3 * float(np.median(v)), "p95_ms": 1e3 * float(np.percentile(v, 95)),
                         "steps": len(v), "median_thread_cpu_ms": 1e3 * float(np.median(cpu[k]))}
                     for k, v in solve.items()}
            cpu_ratio = lambda k: stats[k]["median_thread_cpu_ms"] / stats["new"]["median_thread_cpu_ms"]  # noqa: E731
            out[f"horizon_{horizon}"] = {
                **stats, "median_ratio_before_to_new": stats["before"]["median_ms"] / stats["new"]["median_ms"],
                "median_ratio_before_one_thread_to_new": (stats["before_one_thread"]["median_ms"]
                                                          / stats["new"]["median_ms"]),
                "median_ratio_main_to_new": stats["main"]["median_ms"] / stats["new"]["median_ms"],
                "p95_ratio_before_to_new": stats["before"]["p95_ms"] / stats["new"]["p95_ms"],
                # the one-thread routes' own CPU time (the threaded "before" spends part of its in other threads)
                "thread_cpu_ratio_before_one_thread_to_new": cpu_ratio("before_one_thread"),
                "thread_cpu_ratio_main_to_new": cpu_ratio("main"),
                "median_ratio_new_to_new_cached": stats["new"]["median_ms"] / stats["new_cached"]["median_ms"],
                # the cached variant predicts with the model at the nearest 0.01 m/s: not the same QP
                "max_torque_difference_nm": float(max(np.max(np.abs(torques["new"] - torques[k]))
                                                      for k in variants if k not in ("new", "new_cached"))),
                "load_average_1min": load}
    finally:
        mpc_base.one_blas_thread, CondensedQp._matrices, CondensedQp.__init__ = one_blas_thread, original, init
        CondensedQp._solve_values_by_step, LinearMpc._step_values = by_step, step_route
        LinearMpc._solve = solve_method
    return out


def mpc_structured(repeat: int, duration: float, horizons=(10, 20, 30, 60)) -> dict:
    """The condensed route's structured solve (the Hessian by its backward recursion, DAQP handed the
    LDP form: spherectl/control/mpc/structured.py) against today's route before it (``2 R' R`` and
    DAQP's own factoring, ``CondensedQp(structured=False)``), horizon by horizon, the two alternating
    run by run on the cruise case with the heading step (the tilt limit binds)."""
    cfg, schedule, model, x0, ref, sim = _cruise_case(duration)
    original = CondensedQp.__init__
    variants = {"structured": True, "today": False}
    solve = {(h, k): [] for h in horizons for k in variants}
    cpu = {(h, k): 0.0 for h in horizons for k in variants}  # process CPU time of the runs: robust to load
    torques, load = {}, [os.getloadavg()[0]]
    try:
        for _ in range(repeat):
            for horizon in horizons:
                for name, structured in variants.items():
                    CondensedQp.__init__ = (lambda self, *a, _s=structured, **kw:  # noqa: E731
                                            original(self, *a, **kw, structured=_s))
                    mpc = sc.LinearMpc(schedule, model, cfg.limits, horizon=horizon, constraint_tail=cfg.constraint_tail)
                    start = time.process_time()
                    traj = sim.run(x0, duration, mpc, reference=ref)
                    cpu[horizon, name] += time.process_time() - start
                    solve[horizon, name] += [r.solve_seconds for r in mpc.log.records]
                    torques[horizon, name] = traj.u
    finally:
        CondensedQp.__init__ = original
    load.append(os.getloadavg()[0])
    out = {"load_average_1min": load, "sample_period_ms": 1e3 * mpc.sample_time}
    for horizon in horizons:
        stats = {k: {"median_ms": 1e3 * float(np.median(solve[horizon, k])),
                     "p95_ms": 1e3 * float(np.percentile(solve[horizon, k], 95)), "steps": len(solve[horizon, k])}
                 for k in variants}
        out[f"horizon_{horizon}"] = {
            **stats, "median_ratio_today_to_structured": stats["today"]["median_ms"] / stats["structured"]["median_ms"],
            "p95_ratio_today_to_structured": stats["today"]["p95_ms"] / stats["structured"]["p95_ms"],
            "run_cpu_s": {k: cpu[horizon, k] for k in variants},
            "run_cpu_ratio_today_to_structured": cpu[horizon, "today"] / cpu[horizon, "structured"],
            "max_torque_difference_nm": float(np.max(np.abs(torques[horizon, "structured"] - torques[horizon, "today"])))}
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "step.json")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--duration", type=float, default=1.0, help="[s] simulated per MPC run")
    ap.add_argument("--only", choices=("lqr", "mpc", "structured"), help="run one part only")
    args = ap.parse_args(argv)
    result = {"cpus": os.cpu_count()}
    if args.only in (None, "lqr"):
        result["lqr_call"] = lqr_calls(args.repeat)
    if args.only in (None, "mpc"):
        result["linear_mpc"] = mpc_steps(max(1, args.repeat // 2), args.duration)
    if args.only in (None, "structured"):
        with one_blas_thread():
            result["linear_mpc_structured"] = mpc_structured(max(1, args.repeat // 2), args.duration)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out, result, indent=2)
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
