"""Benchmark: the report's MPC step and NMPC run, this tree against a baseline commit, each in its own
process and folder, alternately (CPU seconds; the machine is shared: read ratios).

Run:  python benchmarks/bench_mpc_overhead.py [--baseline-ref 9021317] [--repeat 2]
          [--out benchmarks/results/mpc_overhead.json]

1. ``linear_step_us``: ``LinearMpc.__call__`` of ``controllers/mpc_cruise.toml`` (the report's MPC) on
   one BLAS thread, 1500 steps over 20 cruise states (2 to 2.19 m/s, lean 1 to 2.9 deg), the best of 5.
2. ``nmpc_run_s``: the report's nonlinear MPC (``controllers/nmpc_track.toml``, RTI) on ``cruise_lean``
   (500 steps), CPU of the run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from spherectl.fileio import atomic_write_json  # noqa: E402
from trees import export_commit, run_in_tree  # noqa: E402 -- benchmarks/trees.py, beside this script

CODE = """
import json, time
import spherectl as sc
from spherectl.control.mpc.design import design_mpc, load_mpc_config
from spherectl.control.mpc.nonlinear import NonlinearMpc
from spherectl.control.verification import run_scenario_named
from spherectl.report.nmpc import simulation_model
from spherectl.report.settings import DEFAULT_MPC_DESIGN, DEFAULT_NMPC_DESIGN
from threadpoolctl import threadpool_limits
params = sc.preset("thesis")
schedule, mpc = design_mpc(params, load_mpc_config(DEFAULT_MPC_DESIGN))
model = sc.build_model(sc.ModelSpec(chart="simulation"))
xs = [sc.InitialCondition(speed=2.0 + 0.01 * i, lean_deg=1 + 0.1 * i).state(model, params) for i in range(20)]
ref, best = sc.Reference(2.0, 0.0), []
with threadpool_limits(1):
    for rep in range(5):
        mpc.reset()
        c0 = time.process_time()
        for i in range(1500):
            mpc(0.02 * i, xs[i % 20], ref)
        best.append(1e6 * (time.process_time() - c0) / 1500)
config = load_mpc_config(DEFAULT_NMPC_DESIGN)
nmpc = NonlinearMpc(schedule, simulation_model(), config.limits, horizon=config.horizon, solver=config.solver)
run_scenario_named("cruise_lean", nmpc, params, duration=0.5)
c0 = time.process_time()
run_scenario_named("cruise_lean", nmpc, params)
print(json.dumps({"linear_step_us": min(best), "nmpc_run_s": time.process_time() - c0, "spherectl": sc.__file__}))
"""


def run_once(tree: Path) -> dict:
    return run_in_tree(tree, CODE, what="the MPC run")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-ref", default="9021317")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "mpc_overhead.json")
    args = ap.parse_args()
    runs: dict[str, list] = {"baseline": [], "this": []}
    with tempfile.TemporaryDirectory() as tmp:
        base = export_commit(args.baseline_ref, Path(tmp))
        for i in range(args.repeat):
            for name, tree in (("baseline", base), ("this", ROOT)):
                r = run_once(tree)
                runs[name].append(r)
                print(f"{name} run {i}: linear step {r['linear_step_us']:.0f} us, NMPC run {r['nmpc_run_s']:.2f} s CPU "
                      f"(load {r['load_before'][0]:.2f} -> {r['load_after'][0]:.2f})", flush=True)
    med = {k: {m: statistics.median(r[m] for r in v) for m in ("linear_step_us", "nmpc_run_s")} for k, v in runs.items()}
    ratio = {m: med["baseline"][m] / med["this"][m] for m in ("linear_step_us", "nmpc_run_s")}
    print(f"linear step {med['baseline']['linear_step_us']:.0f} us against {med['this']['linear_step_us']:.0f} us "
          f"({ratio['linear_step_us']:.2f}x); NMPC run {med['baseline']['nmpc_run_s']:.2f} s against "
          f"{med['this']['nmpc_run_s']:.2f} s ({ratio['nmpc_run_s']:.2f}x)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out, {"baseline_ref": args.baseline_ref, "cpus": os.cpu_count(), "runs": runs,
                                 "median": med, "speedup": ratio}, indent=1)


if __name__ == "__main__":
    main()
