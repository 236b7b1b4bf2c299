"""Benchmark: MPC solve times per step in closed loop on the nonlinear plant (issue 6).

    python benchmarks/bench_mpc.py [--out benchmarks/results] [--duration 4] [--skip-nonlinear] [--skip-dompc]
                                   [--skip-linear] [--skip-sqp-ipopt]

Linear MPC, horizon 30, 10 states, 2 inputs, 50 Hz, limits of controllers/mpc_cruise.toml, on the
cruise-from-a-5-degree-lean case at 3 m/s followed by a 90 degree heading step (the tilt limit
binds): the condensed route (states eliminated, DAQP, with the design file's 30-stage
constraint tail), the direct OSQP route (cvxpy's compiled
data, in-place updates), the cvxpy DPP problem re-solved with warm start (OSQP, and Clarabel), and
the same cvxpy problem rebuilt every step (baseline). Nonlinear MPC, horizon 20: IPOPT (baseline),
CasADi's SQP (qrqp) and the real-time iteration (Gauss-Newton SQP, one condensed DAQP QP a step).
The fair peer a user would pick, do-mpc 5.1.2 (``pip install -e '.[bench]'``; skipped with a note
when absent), on the same problems (``benchmarks/dompc_peer.py``: same model, weights, horizon,
limits, references and closed loop): the nonlinear MPC (horizon 20) and the linear MPC's sparse QP
(horizon 30), both IPOPT through do-mpc. Before the closed loops, the first inputs from the
initial state are compared between the routes (``first_input_agreement``, N m). The do-mpc NMPC
runs between two runs of the RTI, and its ratio is against the slower of the two.
Every case runs in this process, one after the other, so the ratios compare like with like; the
load average is recorded before and after.
Goals: linear median < 2 ms and p95 < 5 ms, nonlinear median < 20 ms. Writes
benchmarks/results/mpc.json (atomically).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import platform
import time
from pathlib import Path

import numpy as np

import spherectl as sc
from spherectl.fileio import atomic_write_json

sys.path.insert(0, str(Path(__file__).parent))  # the do-mpc peer beside this file

try:  # the do-mpc peer is optional (the bench extra)
    from dompc_peer import DO_MPC_VERSION, DoMpcLinear, DoMpcNonlinear
except ImportError as exc:  # pragma: no cover - without the bench extra
    DO_MPC_VERSION, _DOMPC_MISSING = None, str(exc)


def run(controller, params, model, duration):
    x0 = sc.InitialCondition(speed=3.0, lean_deg=5.0).state(model, params)
    ref = lambda t: sc.Reference(3.0, math.radians(90.0) if t >= duration / 2 else 0.0)  # noqa: E731
    start = time.perf_counter()
    traj = sc.Simulator(model, params).run(x0, duration, controller, reference=ref)
    st = controller.log.statistics()
    return {"status": traj.status, "wall_s": time.perf_counter() - start,
            **{k: st[k] for k in ("steps", "median_s", "p95_s", "max_s", "mean_s", "share_over_sample_period",
                                   "fallbacks", "median_iterations", "max_iterations")}}


def first_inputs(schedule, model, cfg, skip_nonlinear):
    """First torques from the initial state of the closed loops along each route, and their largest
    differences [N m]; returns ``(agreement, {"linear": DoMpcLinear, "nonlinear": DoMpcNonlinear})``
    (reset, ready for the closed loops)."""
    params = schedule.params
    x0 = sc.InitialCondition(speed=3.0, lean_deg=5.0).state(model, params)
    ref = sc.Reference(3.0, 0.0)
    out, peers = {}, {}
    start = time.perf_counter()
    peers["linear"] = DoMpcLinear(schedule, model, cfg.limits, horizon=30)
    out["dompc_linear_setup_s"] = time.perf_counter() - start
    u_peer = peers["linear"](0.0, x0, ref)
    for name, kw in (("cvxpy/clarabel (eps 1e-9)", dict(route="cvxpy", solver="clarabel", eps=1e-9)),
                     ("condensed/daqp", dict(route="condensed", solver="daqp", constraint_tail=cfg.constraint_tail))):
        u = sc.LinearMpc(schedule, model, cfg.limits, horizon=30, **kw)(0.0, x0, ref)
        out[f"linear do-mpc vs {name}"] = float(np.max(np.abs(u_peer - u)))
    out["linear do-mpc first torques"] = u_peer.tolist()
    if not skip_nonlinear:
        start = time.perf_counter()
        peers["nonlinear"] = DoMpcNonlinear(schedule, model, cfg.limits, horizon=20)
        out["dompc_nonlinear_setup_s"] = time.perf_counter() - start
        u_peer = peers["nonlinear"](0.0, x0, ref)
        for solver in ("ipopt", "rti"):
            u = sc.NonlinearMpc(schedule, model, cfg.limits, horizon=20, solver=solver, compiled=solver == "rti")(0.0, x0, ref)
            out[f"nonlinear do-mpc vs {solver}"] = float(np.max(np.abs(u_peer - u)))
        out["nonlinear do-mpc first torques"] = u_peer.tolist()
    for peer in peers.values():
        peer.reset()
    print("first inputs:", json.dumps(out), flush=True)
    return out, peers


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    ap.add_argument("--duration", type=float, default=4.0, help="[s] simulated per case")
    ap.add_argument("--skip-nonlinear", action="store_true")
    ap.add_argument("--skip-dompc", action="store_true", help="leave out the do-mpc peer (its set-up takes ~10 s)")
    ap.add_argument("--skip-linear", action="store_true", help="leave out the linear MPC cases")
    ap.add_argument("--skip-sqp-ipopt", action="store_true", help="nonlinear: the RTI (and do-mpc) only")
    args = ap.parse_args()
    params = sc.preset()
    cfg = sc.load_mpc_config(Path(__file__).parent.parent / "controllers" / "mpc_cruise.toml")
    schedule, _ = sc.design_mpc(params, cfg)
    model = sc.build_model(sc.ModelSpec(chart="simulation"))
    dompc = DO_MPC_VERSION is not None and not args.skip_dompc
    results = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                           "load_average": list(os.getloadavg())}, "linear": {}, "nonlinear": {},
               "do_mpc": DO_MPC_VERSION if dompc else ("skipped" if args.skip_dompc else f"absent: {_DOMPC_MISSING}")}
    if dompc:
        results["first_input_agreement"], peers = first_inputs(schedule, model, cfg, args.skip_nonlinear)
    # (route, solver, simulated seconds, horizon, model_quantum [m/s]): today's condensed route condenses
    # afresh every step (quantum 0); with a quantum it keeps the condensed matrices per quantised speed
    cases = [("condensed", "daqp", args.duration, 30, 0.0), ("condensed", "daqp", args.duration, 30, 0.01),
             ("condensed", "daqp", args.duration, 60, 0.0), ("condensed", "daqp", args.duration, 60, 0.01),
             ("osqp_direct", "osqp", args.duration, 30, 0.0), ("cvxpy", "osqp", args.duration, 30, 0.0),
             ("cvxpy", "clarabel", args.duration, 30, 0.0), ("cvxpy_rebuild", "osqp", min(args.duration, 1.0), 30, 0.0)]
    for route, solver, dur, horizon, quantum in ([] if args.skip_linear else cases):
        tail = cfg.constraint_tail if route == "condensed" else 0  # the design file's constraint tail
        mpc = sc.LinearMpc(schedule, model, cfg.limits, horizon=horizon, route=route, solver=solver,
                           constraint_tail=tail, model_quantum=quantum)
        name = f"{route}/{solver}" + (f"/h{horizon}" if horizon != 30 else "") + (f"/cached{quantum:g}" if quantum else "")
        results["linear"][name] = r = run(mpc, params, model, dur)
        print(f"linear {name}: median {1e3 * r['median_s']:.2f} ms, p95 {1e3 * r['p95_s']:.2f} ms, "
              f"max {1e3 * r['max_s']:.1f} ms, over period {100 * r['share_over_sample_period']:.1f} %, "
              f"fallbacks {r['fallbacks']}", flush=True)
    if dompc and not args.skip_linear:
        results["linear"]["do-mpc/ipopt"] = r = run(peers["linear"], params, model, min(args.duration, 1.0))
        print(f"linear do-mpc/ipopt: median {1e3 * r['median_s']:.2f} ms, p95 {1e3 * r['p95_s']:.2f} ms", flush=True)
    if not args.skip_nonlinear:
        # do-mpc between two runs of the RTI (the load may change during the run): its ratio is taken
        # against the slower of the two RTI medians
        order = ["rti"] + (["do-mpc", "rti/again"] if dompc else []) + ([] if args.skip_sqp_ipopt else ["sqp", "ipopt"])
        for solver in order:
            if solver == "do-mpc":
                nm, duration = peers["nonlinear"], min(args.duration, 2.0)
            else:
                name = solver.split("/")[0]
                nm = sc.NonlinearMpc(schedule, model, cfg.limits, horizon=20, solver=name,
                                     compiled=name == "rti")  # rti: the model's cached library, no NLP jit
                duration = args.duration if name == "rti" else min(args.duration, 2.0)
            results["nonlinear"][solver] = r = run(nm, params, model, duration)
            print(f"nonlinear {solver}: median {1e3 * r['median_s']:.1f} ms, p95 {1e3 * r['p95_s']:.1f} ms, "
                  f"max {1e3 * r['max_s']:.1f} ms, median iterations {r['median_iterations']}, fallbacks "
                  f"{r['fallbacks']} (load {os.getloadavg()[0]:.2f})", flush=True)
    lin, nl = results["linear"], results["nonlinear"]
    results["ratios"] = {}
    if lin:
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
    if "do-mpc/ipopt" in lin:
        results["ratios"]["dompc_linear_over_condensed_h30_median"] = {
            k: lin["do-mpc/ipopt"]["median_s"] / lin[k]["median_s"] for k in ("condensed/daqp", "condensed/daqp/cached0.01")}
    if "do-mpc" in nl:
        results["ratios"]["dompc_nonlinear_over_rti_median"] = nl["do-mpc"]["median_s"] / max(
            nl["rti"]["median_s"], nl["rti/again"]["median_s"])
        results["goals"] = {"rti_at_least_100x_dompc": results["ratios"]["dompc_nonlinear_over_rti_median"] >= 100}
    if "ipopt" in nl:
        results["ratios"]["nonlinear_median_speedup_vs_ipopt"] = {k: nl["ipopt"]["median_s"] / v["median_s"]
                                                                   for k, v in nl.items()}
    results.setdefault("goals", {}).update({"linear_median_s": 0.002, "linear_p95_s": 0.005, "nonlinear_median_s": 0.020})
    if lin:
        print("cached condensing against today's condensed route, median: horizon 30 "
              f"{results['ratios']['cached_vs_todays_condensed_h30_median']:.2f}x, horizon 60 "
              f"{results['ratios']['cached_vs_todays_condensed_h60_median']:.2f}x; warm cvxpy/direct OSQP against it: "
              f"{results['ratios']['warm_cvxpy_vs_cached_h30_median']:.1f}x / "
              f"{results['ratios']['direct_osqp_vs_cached_h30_median']:.1f}x; load average {os.getloadavg()}")
        print("median speed-up against the rebuilt cvxpy problem:",
              ", ".join(f"{k} {v:.0f}x" for k, v in results["ratios"]["linear_median_speedup_vs_rebuild"].items()))
    if "ipopt" in nl:
        print("median speed-up against IPOPT:",
              ", ".join(f"{k} {v:.1f}x" for k, v in results["ratios"]["nonlinear_median_speedup_vs_ipopt"].items()))
    for key in ("dompc_linear_over_condensed_h30_median", "dompc_nonlinear_over_rti_median"):
        if key in results["ratios"]:
            print(f"{key}: {results['ratios'][key]}")
    results["machine"]["load_average_after"] = list(os.getloadavg())
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out / "mpc.json", results)


if __name__ == "__main__":
    main()
