"""Latency and sample-rate sweep of the output-feedback designs (issue 16): where each stops meeting its criteria.

    python analyses/estimation_sweep.py --out results/estimation_sweep [--quick] [--latencies 0.2 0.4]
                                     [--scenarios push mismatch] [--only lqr] [--sample-rates 200]

Runs :func:`spherectl.control.output_feedback.latency_sweep` for the LQR of
``controllers/lqr_cruise_imu.toml`` (sensor rates 200 and 50 Hz) and the MPC of
``controllers/mpc_cruise_imu.toml`` (50 Hz) over sensor latencies, on the scenarios ``cruise_lean`` and
``heading_step`` with the estimator in the loop, and writes ``estimation_sweep.json`` (atomically): per
grid point pass/fail and the metrics, per scenario and rate the first failing latency.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import spherectl as sc
from spherectl.control.mpc.design import design_mpc, load_mpc_config
from spherectl.control.output_feedback import latency_sweep
from spherectl.control.verification import SCENARIOS
from spherectl.data import builtin_path
from spherectl.fileio import atomic_write_json
from spherectl.model.sphere import simulation_model


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/estimation_sweep")
    parser.add_argument("--quick", action="store_true", help="cruise_lean only, fewer latencies")
    parser.add_argument("--latencies", type=float, nargs="+", help="[s] the latencies (default per mode)")
    parser.add_argument("--scenarios", nargs="+", choices=SCENARIOS,
                        help="verification scenarios (default cruise_lean and heading_step; --quick: cruise_lean)")
    parser.add_argument("--only", choices=("lqr", "mpc"), help="sweep one design only")
    parser.add_argument("--sample-rates", type=float, nargs="+",
                        help="[Hz] the LQR design's sensor rates (default 200 and 50; divisors of its 200 Hz)")
    args = parser.parse_args(argv)
    params = sc.preset()
    scenarios = tuple(args.scenarios) if args.scenarios else (
        ("cruise_lean",) if args.quick else ("cruise_lean", "heading_step"))
    latencies = tuple(args.latencies) if args.latencies else ((0.0, 0.05, 0.1) if args.quick
                                                              else (0.0, 0.02, 0.05, 0.1, 0.2))
    out = {}
    if args.only in (None, "lqr"):
        lqr_config = sc.load_lqr_config(builtin_path("controllers", "lqr_cruise_imu"))
        lqr = sc.ScheduledLqr(sc.design_schedule(params, lqr_config).table(), simulation_model())
        out["lqr_cruise_imu"] = latency_sweep(lqr, params, lqr_config.estimator, latencies=latencies,
                                              sample_rates=tuple(args.sample_rates or (200.0, 50.0)),
                                              scenarios=scenarios, speeds=lqr_config.speeds)
        path = atomic_write_json(Path(args.out) / "estimation_sweep.json", out, indent=1)  # the LQR's, kept
    if args.only in (None, "mpc"):
        mpc_config = load_mpc_config(builtin_path("controllers", "mpc_cruise_imu"))
        schedule, mpc = design_mpc(params, mpc_config)
        out["mpc_cruise_imu"] = latency_sweep(mpc, params, mpc_config.estimator, latencies=latencies,
                                              sample_rates=(50.0,), scenarios=scenarios,
                                              speeds=tuple(schedule.speeds))
        path = atomic_write_json(Path(args.out) / "estimation_sweep.json", out, indent=1)
    for name, result in out.items():
        print(name, "first failing latency [s] per scenario and sensor rate:", result["first_failing_latency"])
    print("wrote", path)
    return out


if __name__ == "__main__":
    main()
