"""Design space: the onset speed of the nutation instability over four design parameters.

A Latin hypercube (2000 samples by default) over the pendulum offset ``d`` [m], the mass ratio
``Mp / Ms`` (total mass held), the shell's inertia ratio ``Iyy / Ixx`` (Ixx = Izz held) and the
spin damping ``f4`` [N m s]; each sample's task is an eigenvalue sweep of steady straight
rolling over speed for one tilt mode, which gives the lowest speed at which rolling goes
unstable. Written: the study's records, summary and plots (histogram of the onset speed,
scatter matrix against the four parameters, the region where rolling is unstable somewhere in
the speed range), and ``design_space.json`` with the designs whose onset is highest.

Run:  python analyses/design_space.py --out results/design_space [--samples 2000] [--tilt locked]
      [--workers N] [--backend processes|dask|inprocess] [--scheduler ADDRESS] [--quick]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import spherectl as sc
from spherectl.fileio import atomic_write_json


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder (run again to resume)")
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=9)
    parser.add_argument("--preset", default="thesis")
    parser.add_argument("--tilt", default="locked", choices=("locked", "passive", "servo"))
    parser.add_argument("--servo-kp", type=float, default=None)
    parser.add_argument("--servo-kd", type=float, default=None)
    parser.add_argument("--max-speed", type=float, default=3.0, help="top of the speed range [m/s] (default 3)")
    parser.add_argument("--speeds", type=int, default=31, help="speeds in the sweep grid (default 31)")
    parser.add_argument("--backend", default="processes", choices=sc.BACKENDS)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--scheduler", default=None)
    parser.add_argument("--quick", action="store_true", help="12 samples, 6 speeds, in-process (for the tests)")
    args = parser.parse_args(argv)

    params = sc.preset(args.preset)
    r = params.shell_radius
    task = {"kind": "onset_speed", "tilt_mode": args.tilt,
            "speeds": {"start": 0.0, "stop": args.max_speed, "num": 6 if args.quick else args.speeds}}
    if args.tilt == "servo":
        task.update(servo_kp=args.servo_kp, servo_kd=args.servo_kd)
    study = sc.study_from_dict({
        "name": f"design_space_{args.tilt}",
        "description": "onset speed of straight rolling over d, Mp/Ms, shell Iyy/Ixx and f4",
        "space": {"method": "latin_hypercube", "samples": 12 if args.quick else args.samples, "seed": args.seed,
                  "parameters": {"pendulum_offset": {"low": 0.2 * r, "high": 0.8 * r},
                                 "mass_ratio": {"low": 2.0, "high": 30.0},
                                 "shell_inertia_ratio": {"low": 0.2, "high": 2.0},
                                 "spin_damping": {"low": 0.0, "high": 20.0}}},
        "task": task,
        "figures": {"keep": ["onset_speed", "onset_mode", "onset_frequency", "stable_over_range", "max_growth_rate"],
                    "rank_by": "onset_speed", "worst": "highest", "worst_count": 10},
    }, source="design_space", base=params)
    run = sc.run_study(study, args.out, backend="inprocess" if args.quick else args.backend,
                       workers=None if args.quick else args.workers, scheduler=args.scheduler,
                       progress=not args.quick, criterion="stable_over_range")
    ok = [rec for rec in run.records if rec["status"] == "ok"]
    onset = np.array([rec["figures"]["onset_speed"] for rec in ok if rec["figures"]["onset_speed"] is not None])
    stable = sum(1 for rec in ok if rec["figures"]["stable_over_range"])
    # the sensitivity of the onset to each parameter: rank correlation over the samples with an onset
    from scipy.stats import spearmanr

    with_onset = [rec for rec in ok if rec["figures"]["onset_speed"] is not None]
    sensitivity = {}
    for axis in study.axes:
        if len(with_onset) >= 3:
            rho = spearmanr([rec["parameters"][axis] for rec in with_onset],
                            [rec["figures"]["onset_speed"] for rec in with_onset]).statistic
            sensitivity[axis] = float(rho)
    summary = {"tilt_mode": args.tilt, "samples": study.n_samples, "counts": run.summary["counts"],
               "stable_over_range": stable, "max_speed": args.max_speed,
               "onset_speed": run.summary["figures"].get("onset_speed"),
               "spearman_onset_vs_parameter": sensitivity,
               "highest_onset_designs": (run.summary["worst"] or {}).get("samples", []),
               "backend": run.backend, "seconds": run.seconds}
    atomic_write_json(args.out / "design_space.json", summary, indent=2)
    print(f"{study.n_samples} designs ({run.backend}, {run.seconds:.1f} s): {run.summary['counts']}; "
          f"{stable} stable up to {args.max_speed:g} m/s"
          + (f"; onset from {onset.min():.4g} to {onset.max():.4g} m/s (median {np.median(onset):.4g})" if onset.size else ""))
    for axis, rho in sensitivity.items():
        print(f"  rank correlation of the onset speed with {axis}: {rho:+.2f}")
    return summary


if __name__ == "__main__":
    main()
