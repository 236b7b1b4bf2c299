"""Robustness: how likely the closed-loop verification criteria hold under +-20 % uncertainty.

The plant's masses, inertias and dampers are each drawn uniformly within +-20 % of the thesis
values (a Latin hypercube, 1000 samples by default; the shell stays axisymmetric, its Ixx = Izz
drawn together); the controller is designed once for the nominal robot and verified on every
sampled plant:

1. the gain-scheduled LQR of ``controllers/lqr_cruise.toml`` on the verification scenarios of
   :mod:`spherectl.control.verification` (default ``cruise_lean`` and ``push``: the open-loop
   nutation case and sideways impulses while cruising);
2. the simple ``SpeedHoldPD`` baseline (task ``speed_hold``: speed held, lean bounded and
   decaying).

Reported: the probability that each criterion holds, with a 95 % Wilson interval, among the
samples that are robots (pendulum inertias that break the triangle inequality are counted as
invalid, not as failures) and among all samples. An MPC is not in spherectl yet: when a task
kind for it is registered (``mpc_verification``), it is studied the same way; until then the
script says so.

Run:  python analyses/robustness.py --out results/robustness [--samples 1000] [--workers N]
      [--backend processes|dask|inprocess] [--scheduler ADDRESS] [--scenarios cruise_lean push] [--quick]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import spherectl as sc
from spherectl.fileio import atomic_write_json, atomic_write_text

DESIGN = Path(__file__).resolve().parent.parent / "controllers" / "lqr_cruise.toml"
MPC_DESIGN = Path(__file__).resolve().parent.parent / "controllers" / "mpc_cruise.toml"
UNCERTAIN = ("shell_mass", "pendulum_mass", "shell_inertia_transverse", "shell_inertia_yy", "pendulum_inertia_xx",
             "pendulum_inertia_yy", "pendulum_inertia_zz", "drive_damping", "tilt_damping", "rolling_damping",
             "spin_damping")
MPC_KIND = "mpc_verification"


def space(samples: int, seed: int, fraction: float) -> dict:
    """The uncertain parameters: each uniform within +-fraction of its nominal value."""
    return {"method": "latin_hypercube", "samples": samples, "seed": seed,
            "parameters": {axis: {"relative": fraction} for axis in UNCERTAIN}}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder (run again to resume)")
    parser.add_argument("--samples", type=int, default=1000, help="Monte Carlo samples (default 1000)")
    parser.add_argument("--seed", type=int, default=2024)
    parser.add_argument("--fraction", type=float, default=0.2, help="relative uncertainty (default 0.2: +-20 %%)")
    parser.add_argument("--scenarios", nargs="+", default=["cruise_lean", "push"],
                        help="verification scenarios of spherectl.control.verification (default: cruise_lean push)")
    parser.add_argument("--design", type=Path, default=DESIGN, help="LQR design file")
    parser.add_argument("--mpc-design", type=Path, default=MPC_DESIGN, help="MPC design file")
    parser.add_argument("--controllers", nargs="+", default=["lqr", "speed_hold_pd", "mpc"],
                        choices=["lqr", "speed_hold_pd", "mpc"], help="which controllers to study (default: all)")
    parser.add_argument("--backend", default="processes", choices=sc.BACKENDS)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--scheduler", default=None, help="Dask scheduler address (implies --backend dask)")
    parser.add_argument("--quick", action="store_true",
                        help="4 samples, cruise_lean shortened to 2 s, in-process (for the tests)")
    args = parser.parse_args(argv)

    samples = 4 if args.quick else args.samples
    scenarios = ["cruise_lean"] if args.quick else args.scenarios
    options = {"cruise_lean": {"duration": 2.0}} if args.quick else {}
    backend = "inprocess" if args.quick else args.backend
    workers = None if args.quick else args.workers
    studies = {
        "lqr": {"name": "robustness_lqr",
                "description": f"scheduled LQR ({args.design.name}) designed for nominal, verified on the sample",
                "space": space(samples, args.seed, args.fraction),
                "task": {"kind": "lqr_verification", "design": str(args.design), "scenarios": scenarios,
                         "options": options, "design_for": "nominal"}},
        "speed_hold_pd": {"name": "robustness_speed_hold_pd",
                          "description": "SpeedHoldPD baseline (no model of the nutation) on the sample",
                          "space": space(samples, args.seed, args.fraction),
                          "task": {"kind": "speed_hold", "speed": 0.5,
                                   "duration": 2.0 if args.quick else 6.0}},
    }
    if MPC_KIND in sc.TASKS:
        studies["mpc"] = {"name": "robustness_mpc",
                          "description": f"MPC ({args.mpc_design.name}) designed for nominal, verified on the sample",
                          "space": space(samples, args.seed, args.fraction),
                          "task": {"kind": MPC_KIND, "design": str(args.mpc_design), "scenarios": scenarios,
                                   "options": options, "design_for": "nominal"}}
        mpc_note = None
    else:
        mpc_note = (f"MPC: not studied (no task kind {MPC_KIND!r} is registered); "
                    "only the LQR and the PD baseline are verified here.")
        print(mpc_note)

    studies = {key: value for key, value in studies.items() if key in args.controllers}
    report = {"samples": samples, "fraction": args.fraction, "uncertain_parameters": list(UNCERTAIN),
              "scenarios": scenarios, "mpc": mpc_note, "controllers": {}}
    for key, data in studies.items():
        study = sc.study_from_dict(data, source=f"robustness:{key}")
        criterion = "all_passed" if key != "speed_hold_pd" else "all_criteria"
        run = sc.run_study(study, args.out / key, backend=backend, workers=workers, scheduler=args.scheduler,
                           progress=not args.quick, criterion=criterion)
        s = run.summary
        criteria = {name: {k: d[k] for k in ("probability", "ci95", "probability_all_samples", "evaluated", "true")}
                    for name, d in s["figures"].items() if d["kind"] == "boolean"}
        report["controllers"][key] = {"description": data["description"], "counts": s["counts"], "criteria": criteria,
                                      "backend": run.backend, "seconds": run.seconds,
                                      "samples_per_second": run.throughput}
        print(f"{key}: {s['counts']} ({run.backend}, {run.seconds:.1f} s)")
        for name, c in criteria.items():
            lo, hi = c["ci95"]
            print(f"  P({name}) = {c['probability']:.3f}  (95 % {lo:.3f} .. {hi:.3f}, {c['evaluated']} valid samples; "
                  f"{c['probability_all_samples']:.3f} of all)")
    atomic_write_json(args.out / "robustness.json", report, indent=2)
    atomic_write_text(args.out / "robustness.md", _markdown(report))
    return report


def _markdown(report: dict) -> str:
    lines = [f"# Robustness under +-{100 * report['fraction']:g} % uncertainty ({report['samples']} samples)", "",
             f"Uncertain: {', '.join(report['uncertain_parameters'])}.", ""]
    if report["mpc"]:
        lines += [report["mpc"], ""]
    for key, c in report["controllers"].items():
        lines += [f"## {key}: {c['description']}", "", f"Samples: {c['counts']}", "",
                  "| criterion | P (valid samples) | 95 % interval | P (all samples) |", "|---|---|---|---|"]
        for name, d in c["criteria"].items():
            lines.append(f"| {name} | {d['probability']:.3f} | {d['ci95'][0]:.3f} .. {d['ci95'][1]:.3f} | "
                         f"{d['probability_all_samples']:.3f} |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
