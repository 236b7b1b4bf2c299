"""Benchmark: wall time of 10 s of simulation, spherectl's simulator against scipy's solve_ivp on
the sympy.physics.mechanics + lambdify right-hand side, in the same process.

Run:  python benchmarks/bench_simulate.py [--out benchmarks/results/simulate.json]

Cases (thesis preset; 1 degree initial lean, at rest, drive torque -10 N m):
1. ``nutation``: the nutation scenario's model (tilt locked), 10 s, CVODES Adams, rtol = atol = 1e-8.
2. ``closed_loop``: tilt torque-driven, SpeedHoldPD at 200 Hz (zero-order hold, the plant integrated
   adaptively over each 5 ms sample), 10 s.
3. ``same_physics``: tilt torque-driven with zero tilt torque -- the model the sympy route has --
   simulated 10 s by spherectl and by scipy ``solve_ivp`` (RK45, the same tolerances) driving the
   sympy route's ``rhs``. The sympy route uses ZXY Euler angles, singular with the axle vertical; if
   it fails there, its time to failure is reported with the simulated time reached.
Each figure is the median of several repeats (the baseline: fewer, it is slow); compile and first-call
costs are excluded and reported separately.
"""

from __future__ import annotations

import argparse
import json
import os
import math
import platform
import statistics
import time
from pathlib import Path

import casadi as ca
import numpy as np
import scipy
from scipy.integrate import solve_ivp

import spherectl as sc
from spherectl.fileio import atomic_write_json
from spherectl.model.crosscheck import build_sympy_route

DURATION = 10.0
TOL = 1e-8


def _median_seconds(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/simulate.json"))
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args(argv)
    load_before = list(os.getloadavg())
    params = sc.preset("thesis")
    options = sc.SimulationOptions(method="adams", rtol=TOL, atol=TOL, output_step=0.01)
    start_ic = sc.InitialCondition(lean_deg=1.0)

    locked = sc.build_model(sc.ModelSpec(chart="simulation", tilt="locked"))
    free = sc.build_model(sc.ModelSpec(chart="simulation"))
    start = time.perf_counter()
    sim_locked = sc.Simulator(locked, params, {"tilt_lock_angle": 0.0}, options=options)
    sim_free = sc.Simulator(free, params, options=options)
    setup = time.perf_counter() - start
    x_locked, x_free = start_ic.state(locked, params), start_ic.state(free, params)
    controller = sc.SpeedHoldPD(free, params, sample_time=1 / 200)

    runs = {
        "nutation": lambda: sim_locked.run(x_locked, DURATION, inputs=[-10.0]),
        "closed_loop_200Hz": lambda: sim_free.run(x_free, DURATION, inputs=controller, reference=1.0),
        "same_physics": lambda: sim_free.run(x_free, DURATION, inputs=[-10.0, 0.0]),
    }
    outcomes = {name: fn() for name, fn in runs.items()}  # first calls (integrator construction)
    seconds = {name: _median_seconds(fn, args.repeat) for name, fn in runs.items()}

    route = build_sympy_route()
    pv = params.to_vector()
    torques = np.array([-10.0, 0.0])
    # the same physical start in the sympy route's coordinates (ZXY angles and their rates; all at rest)
    y0 = np.zeros(12)
    y0[3] = math.radians(1.0)
    reached = {}

    def baseline():
        sol = solve_ivp(lambda t, y: route.rhs(y, pv, torques), (0.0, DURATION), y0, method="RK45",
                        rtol=TOL, atol=TOL, t_eval=np.linspace(0.0, DURATION, 1001))
        reached.update(status=int(sol.status), t_end=float(sol.t[-1]), nfev=int(sol.nfev), message=sol.message)
        return sol

    baseline()
    base_seconds = _median_seconds(baseline, max(1, args.repeat // 3))
    ours = outcomes["same_physics"]
    results = {
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                    "casadi": ca.__version__, "scipy": scipy.__version__},
        "duration_s": DURATION,
        "tolerance": TOL,
        "simulator_setup_seconds": setup,
        "evaluation": sim_free.evaluation,
        "seconds": {**seconds, "sympy_solve_ivp_same_physics": base_seconds},
        "real_time_factor": {name: DURATION / s for name, s in seconds.items()},
        "outcome": {name: {"status": tr.status, "reason": tr.reason, "t_end": float(tr.t[-1])}
                    for name, tr in outcomes.items()},
        "baseline": reached,
        "ratios": {"baseline_over_same_physics": base_seconds / seconds["same_physics"],
                   "baseline_over_nutation": base_seconds / seconds["nutation"]},
        "final_state_difference_same_physics": None,
    }
    if reached.get("status") == 0:
        sol = baseline()
        lean_sympy = sol.y[3, -1]
        results["final_state_difference_same_physics"] = {
            "lean_rad": float(abs(lean_sympy - ours.signal("lean")[-1])),
            "x_m": float(abs(sol.y[0, -1] - ours.signal("x")[-1]))}
    results["goals"] = {"open_loop_10s_under_50ms": seconds["nutation"] < 0.05,
                        "at_least_10x_faster_than_baseline": results["ratios"]["baseline_over_same_physics"] >= 10}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    results["load_average"] = {"before": load_before, "after": list(os.getloadavg())}
    atomic_write_json(args.out, results, indent=2)
    print(json.dumps({k: results[k] for k in ("seconds", "real_time_factor", "ratios", "baseline", "outcome",
                                               "final_state_difference_same_physics", "goals")}, indent=2))
    print(f"wrote {args.out}")
    return results


if __name__ == "__main__":
    main()
