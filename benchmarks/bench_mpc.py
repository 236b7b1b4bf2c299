"""Benchmark: MPC solve times per step in closed loop on the nonlinear plant (issue 6).

    python benchmarks/bench_mpc.py [--out benchmarks/results] [--duration 4]

Linear MPC, horizon 30, 10 states, 2 inputs, 50 Hz, limits of controllers/mpc_cruise.toml, on the
cruise-from-a-5-degree-lean case at 3 m/s followed by a 90 degree heading step (the tilt limit
binds): the condensed route (states eliminated, DAQP, with the design file's 30-stage
constraint tail), the direct OSQP route (cvxpy's compiled
data, in-place updates), the cvxpy DPP problem re-solved with warm start (OSQP, and Clarabel), and
the same cvxpy problem rebuilt every step (baseline). Nonlinear MPC, horizon 20: IPOPT (baseline),
CasADi's SQP (qrqp) and the real-time iteration (Gauss-Newton SQP, one condensed DAQP QP a step).
Every case runs in this process, one after the other, so the ratios compare like with like.
Goals: linear median < 2 ms and p95 < 5 ms, nonlinear median < 20 ms. Writes
benchmarks/results/mpc.json (atomically).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import spherectl as sc


def run(controller, params, model, duration):
    x0 = sc.InitialCondition(speed=3.0, lean_deg=5.0).state(model, params)
    ref = lambda t: sc.Reference(3.0, math.radians(90.0) if t >= duration / 2 else 0.0)  # noqa: E731
    start = time.perf_counter()
    traj = sc.Simulator(model, params).run(x0, duration, controller, reference=ref)
    st = controller.log.statistics()
    return {"status": traj.status, "wall_s": time.perf_counter() - start,
            **{k: st[k] for k in ("steps", "median_s", "p95_s", "max_s", "mean_s", "share_over_sample_period",
                                   "fallbacks", "median_iterations", "max_iterations")}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    ap.add_argument("--duration", type=float, default=4.0, help="[s] simulated per case")
    ap.add_argument("--skip-nonlinear", action="store_true")
    args = ap.parse_args()
    params = sc.preset()
    cfg = sc.load_mpc_config(Path(__file__).parent.parent / "controllers" / "mpc_cruise.toml")
    schedule, _ = sc.design_mpc(params, cfg)
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    results = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                           "load_average": list(os.getloadavg())}, "linear": {}, "nonlinear": {}}
    # (route, solver, simulated seconds, horizon, model_quantum [m/s]): today's condensed route condenses
    # afresh every step (quantum 0); with a quantum it keeps the condensed matrices per quantised speed
    cases = [("condensed", "daqp", args.duration, 30, 0.0), ("condensed", "daqp", args.duration, 30, 0.01),
             ("condensed", "daqp", args.duration, 60, 0.0), ("condensed", "daqp", args.duration, 60, 0.01),
             ("osqp_direct", "osqp", args.duration, 30, 0.0), ("cvxpy", "osqp", args.duration, 30, 0.0),
             ("cvxpy", "clarabel", args.duration, 30, 0.0), ("cvxpy_rebuild", "osqp", min(args.duration, 1.0), 30, 0.0)]
    for route, solver, dur, horizon, quantum in cases:
        tail = cfg.constraint_tail if route == "condensed" else 0  # the design file's constraint tail
        mpc = sc.LinearMpc(schedule, model, cfg.limits, horizon=horizon, route=route, solver=solver,
                           constraint_tail=tail, model_quantum=quantum)
        name = f"{route}/{solver}" + (f"/h{horizon}" if horizon != 30 else "") + (f"/cached{quantum:g}" if quantum else "")
        results["linear"][name] = r = run(mpc, params, model, dur)
        print(f"linear {name}: median {1e3 * r['median_s']:.2f} ms, p95 {1e3 * r['p95_s']:.2f} ms, "
              f"max {1e3 * r['max_s']:.1f} ms, over period {100 * r['share_over_sample_period']:.1f} %, "
              f"fallbacks {r['fallbacks']}", flush=True)
    if not args.skip_nonlinear:
        for solver in ("rti", "sqp", "ipopt"):
            nm = sc.NonlinearMpc(schedule, model, cfg.limits, horizon=20, solver=solver,
                                 compiled=solver == "rti")  # rti: the model's cached library, no NLP jit
            duration = args.duration if solver == "rti" else min(args.duration, 2.0)
            results["nonlinear"][solver] = r = run(nm, params, model, duration)
            print(f"nonlinear {solver}: median {1e3 * r['median_s']:.1f} ms, p95 {1e3 * r['p95_s']:.1f} ms, "
                  f"max {1e3 * r['max_s']:.1f} ms, median iterations {r['median_iterations']}, fallbacks "
                  f"{r['fallbacks']}", flush=True)
    lin, nl = results["linear"], results["nonlinear"]
    base = lin["cvxpy_rebuild/osqp"]["median_s"]
    results["ratios"] = {"linear_median_speedup_vs_rebuild": {k: base / v["median_s"] for k, v in lin.items()},
                         "cached_vs_todays_condensed_h30_median": lin["condensed/daqp"]["median_s"]
                         / lin["condensed/daqp/cached0.01"]["median_s"],
                         "cached_vs_todays_condensed_h60_median": lin["condensed/daqp/h60"]["median_s"]
                         / lin["condensed/daqp/h60/cached0.01"]["median_s"],
                         "warm_cvxpy_vs_cached_h30_median": lin["cvxpy/osqp"]["median_s"]
                         / lin["condensed/daqp/cached0.01"]["median_s"],
                         "direct_osqp_vs_cached_h30_median": lin["osqp_direct/osqp"]["median_s"]
                         / lin["condensed/daqp/cached0.01"]["median_s"]}
    if nl:
        results["ratios"]["nonlinear_median_speedup_vs_ipopt"] = {k: nl["ipopt"]["median_s"] / v["median_s"]
                                                                   for k, v in nl.items()}
    results["goals"] = {"linear_median_s": 0.002, "linear_p95_s": 0.005, "nonlinear_median_s": 0.020}
    print("cached condensing against today's condensed route, median: horizon 30 "
          f"{results['ratios']['cached_vs_todays_condensed_h30_median']:.2f}x, horizon 60 "
          f"{results['ratios']['cached_vs_todays_condensed_h60_median']:.2f}x; warm cvxpy/direct OSQP against it: "
          f"{results['ratios']['warm_cvxpy_vs_cached_h30_median']:.1f}x / "
          f"{results['ratios']['direct_osqp_vs_cached_h30_median']:.1f}x; load average {os.getloadavg()}")
    print("median speed-up against the rebuilt cvxpy problem:",
          ", ".join(f"{k} {v:.0f}x" for k, v in results["ratios"]["linear_median_speedup_vs_rebuild"].items()))
    if nl:
        print("median speed-up against IPOPT:",
              ", ".join(f"{k} {v:.1f}x" for k, v in results["ratios"]["nonlinear_median_speedup_vs_ipopt"].items()))
    args.out.mkdir(parents=True, exist_ok=True)
    tmp = args.out / ".mpc.json.tmp"
    tmp.write_text(json.dumps(results, indent=1))
    os.replace(tmp, args.out / "mpc.json")


if __name__ == "__main__":
    main()
