"""Headline study: where and why steady straight rolling of the thesis robot loses stability.

For each tilt mode (locked, passive, servo) it sweeps the speed, reports every onset speed with
the crossing mode and its shape (the eigenvector in named states), and reruns the sweep with
each damper switched off in turn (drive f1, tilt f2, rolling f3, spin f4) to show which load
terms drive the instability. Writes ``nutation.json``, ``nutation.md`` and, per tilt mode,
the sweep files and plots under ``OUT/<tilt>/``.

Run:  python analyses/nutation_sweep.py --out results/nutation [--quick]
      [--servo-kp 20 --servo-kd 1] [--speeds 0:10:1000]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import spherectl as sc
from spherectl.fileio import atomic_write_json, atomic_write_text

DAMPERS = ("drive_damping", "tilt_damping", "rolling_damping", "spin_damping")


def _describe(sweep: sc.SpeedSweep) -> dict:
    return {
        "onsets": [o.to_dict() for o in sweep.onsets],
        "growth_rate_at_highest_speed": float(sweep.growth_rates[-1]),
        "stable_at_lowest_speed": bool(sweep.growth_rates[0] <= sc.NEUTRAL_TOL),
    }


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--preset", default="thesis")
    parser.add_argument("--speeds", default="0:10:1000", help="START:STOP:N [m/s]")
    parser.add_argument("--servo-kp", type=float, default=20.0, help="tilt servo stiffness [N m/rad]")
    parser.add_argument("--servo-kd", type=float, default=1.0, help="tilt servo damping [N m s/rad]")
    parser.add_argument("--quick", action="store_true", help="coarse speed grid, no plots for the damper study")
    args = parser.parse_args(argv)

    start, stop, n = args.speeds.split(":")
    speeds = np.linspace(float(start), float(stop), 60 if args.quick else int(n))
    params = sc.preset(args.preset)
    modes = {"locked": {}, "passive": {}, "servo": {"servo_kp": args.servo_kp, "servo_kd": args.servo_kd}}
    report = {"parameters": params.to_dict(), "speeds_m_s": [float(speeds[0]), float(speeds[-1]), int(speeds.size)],
              "servo_gains": {"kp": args.servo_kp, "kd": args.servo_kd}, "tilt_modes": {}}
    lines = [f"# Stability of straight rolling, preset `{args.preset}`", "",
             f"Speeds {speeds[0]:g} to {speeds[-1]:g} m/s ({speeds.size} points); servo kp = {args.servo_kp:g} "
             f"N m/rad, kd = {args.servo_kd:g} N m s/rad.", ""]
    for tilt, gains in modes.items():
        sweep = sc.speed_sweep(params, speeds, tilt, **gains)
        sweep.save(args.out / tilt)
        sweep.plot(args.out / tilt)
        entry = _describe(sweep)
        entry["modes"] = sweep.modes()
        entry["without"] = {}
        lines.append(f"## tilt {tilt}")
        if sweep.onsets:
            for o in sweep.onsets:
                main_states = sorted(o.shape, key=lambda k: -o.shape[k][0])[:3]
                lines.append(f"- onset {o.speed:.6f} m/s, {o.direction}: {o.label}, frequency "
                             f"{abs(o.eigenvalue.imag):.4g} rad/s; largest in {', '.join(main_states)}")
        else:
            lines.append(f"- no onset between {speeds[0]:g} and {speeds[-1]:g} m/s "
                         f"({'stable' if sweep.growth_rates[-1] <= 0 else 'unstable'} throughout)")
        lines.append(f"- growth rate at {speeds[-1]:g} m/s: {sweep.growth_rates[-1]:.4g} 1/s")
        for damper in DAMPERS:
            variant = sc.speed_sweep(params.replace(**{damper: 0.0}), speeds, tilt, **gains)
            entry["without"][damper] = _describe(variant)
            first = [f"{o.speed:.4f} ({o.direction}, {o.label})" for o in variant.onsets] or ["none"]
            lines.append(f"- without {damper}: onsets {'; '.join(first)}; growth at {speeds[-1]:g} m/s "
                         f"{variant.growth_rates[-1]:.4g} 1/s")
        lines.append("")
        report["tilt_modes"][tilt] = entry
    atomic_write_json(args.out / "nutation.json", report, indent=1)
    atomic_write_text(args.out / "nutation.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return report


if __name__ == "__main__":
    main()
