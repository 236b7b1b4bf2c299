"""Benchmark: one EKF output-feedback run (the report's LQR + EKF design on cruise_lean), this tree against a
baseline commit, CPU seconds, each tree in its own process, alternately.

Run:  python benchmarks/bench_ekf_loop.py [--baseline-ref 9021317] [--pairs 3] [--runs 4]
          [--out benchmarks/results/ekf_loop.json]

Each process builds the loop once (warm: the EKF's Functions and compiled C), then times ``--runs`` runs of
``cruise_lean`` (2000 samples) with the consistency and the error record the report's ``estimation``
stage reads from each, and reports the best CPU time; it also times, per call, the loop's conversions of the
truth and of the estimate and its record of an update (``timeit``, best of 3). The baseline commit is
exported with ``git archive``; both run with this interpreter from their own source trees (the child runs
in the tree, which goes first on ``sys.path``), alternately, so that load affects both alike. Written
atomically, with the load average before and after each run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # this tree's spherectl for the atomic writer
from spherectl.fileio import atomic_write_json  # noqa: E402
from trees import export_commit, run_in_tree  # noqa: E402 -- benchmarks/trees.py, beside this script

CODE = """
import json, sys, time, timeit
import spherectl
from spherectl.control.lqr_config import load_lqr_config
from spherectl.control.output_feedback import consistency
from spherectl.control.schedule import design_schedule
from spherectl.control.scheduled_lqr import ScheduledLqr
from spherectl.control.verification import run_scenario_named
from spherectl.estimation.design import output_feedback
from spherectl.model.params import preset
from spherectl.model.sphere import simulation_model
from spherectl.report.estimation import DEFAULT_IMU_DESIGN, error_record
params = preset("thesis"); config = load_lqr_config(DEFAULT_IMU_DESIGN); est = config.estimator
controller = ScheduledLqr(design_schedule(params, config).table(), simulation_model())
loop = output_feedback(controller, params, est, speeds=tuple(config.speeds), seed=0)
run_scenario_named("cruise_lean", loop, params, duration=1)
best = float("inf")
for _ in range(int(sys.argv[1])):
    c0 = time.process_time()
    loop = output_feedback(controller, params, est, speeds=tuple(config.speeds), seed=0)
    out = run_scenario_named("cruise_lean", loop, params)
    consistency(loop.log, len(loop.em.nees_indices), loop.em.ny)
    error_record(loop)
    best = min(best, time.process_time() - c0)
x = next(iter(out.trajectories.values())).x[-1].copy()
z = loop.filter.z.copy()
per_call = lambda f: min(timeit.repeat(f, number=2000, repeat=3)) / 2000 * 1e6
print(json.dumps({"cpu_s": best, "truth_us": per_call(lambda: loop.true_estimator_state(x)),
                  "estimate_us": per_call(lambda: loop.simulation_state(z)),
                  "record_us": per_call(lambda: loop._record(0, z)), "spherectl": spherectl.__file__}))
"""

FIGURES = ("cpu_s", "truth_us", "estimate_us", "record_us")


def run_once(tree: Path, runs: int) -> dict:
    return run_in_tree(tree, CODE, str(runs), what="the EKF run")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-ref", default="9021317")
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "ekf_loop.json")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = export_commit(args.baseline_ref, Path(tmp))
        runs: dict[str, list] = {"baseline": [], "this": []}
        for i in range(args.pairs):
            for name, tree in (("baseline", base), ("this", ROOT)):
                r = run_once(tree, args.runs)
                runs[name].append(r)
                print(f"{name} pair {i}: CPU {r['cpu_s']:.3f} s; truth {r['truth_us']:.1f} us, estimate "
                      f"{r['estimate_us']:.1f} us, record {r['record_us']:.1f} us "
                      f"(load {r['load_before'][0]:.2f} -> {r['load_after'][0]:.2f})", flush=True)
    med = {k: {f: statistics.median(r[f] for r in v) for f in FIGURES} for k, v in runs.items()}
    result = {"benchmark": "ekf_loop", "baseline_ref": args.baseline_ref, "cpus": os.cpu_count(), "runs": runs,
              "median": med, "speedup_cpu": med["baseline"]["cpu_s"] / med["this"]["cpu_s"]}
    print(f"cruise_lean with the EKF: CPU {med['baseline']['cpu_s']:.3f} s against {med['this']['cpu_s']:.3f} s "
          f"({result['speedup_cpu']:.2f}x); per call: truth {med['baseline']['truth_us']:.1f} -> "
          f"{med['this']['truth_us']:.1f} us, estimate {med['baseline']['estimate_us']:.1f} -> "
          f"{med['this']['estimate_us']:.1f} us, record {med['baseline']['record_us']:.1f} -> "
          f"{med['this']['record_us']:.1f} us")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out, result, indent=1)


if __name__ == "__main__":
    main()
