"""Design maps: the onset speed of the nutation instability over two pairs of design parameters.

1. pendulum offset ``d`` [m] against the mass ratio ``Mp / Ms`` (total mass held fixed);
2. spin damping ``f4`` [N m s] against the shell's inertia ratio ``Iyy / Ixx`` (Ixx = Izz fixed).

Each map is the lowest speed at which steady straight rolling loses stability (refined to 1e-6
m/s), for the chosen tilt mode, written as ``<name>.json``, ``<name>.csv`` and a contour plot
``<name>.png`` in the output folder.

Run:  python analyses/design_map.py --out results/design [--tilt locked] [--size 50] [--quick]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import spherectl as sc


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--preset", default="thesis")
    parser.add_argument("--tilt", default="locked", choices=("locked", "passive", "servo"))
    parser.add_argument("--servo-kp", type=float, default=None)
    parser.add_argument("--servo-kd", type=float, default=None)
    parser.add_argument("--size", type=int, default=30, help="grid points per axis (default 30)")
    parser.add_argument("--max-speed", type=float, default=10.0, help="top of the speed range [m/s]")
    parser.add_argument("--quick", action="store_true", help="6 x 6 grids and a coarse speed grid")
    args = parser.parse_args(argv)

    size = 6 if args.quick else args.size
    speeds = np.linspace(0.0, args.max_speed, 20 if args.quick else 60)
    params = sc.preset(args.preset)
    gains = {"servo_kp": args.servo_kp, "servo_kd": args.servo_kd} if args.tilt == "servo" else {}
    r = params.shell_radius
    maps = {
        "offset_vs_mass_ratio": {"pendulum_offset": np.linspace(0.1 * r, 0.8 * r, size),
                                 "mass_ratio": np.linspace(2.0, 30.0, size)},
        "spin_damping_vs_inertia_ratio": {"spin_damping": np.linspace(0.0, 20.0, size),
                                          "shell_inertia_ratio": np.linspace(0.2, 2.0, size)},
    }
    summary = {}
    for name, axes in maps.items():
        result = sc.parameter_sweep(params, axes, speeds, args.tilt, progress=not args.quick, **gains)
        result.save(args.out, name=name)
        result.plot(args.out, name=name)
        finite = result.onset_speed[np.isfinite(result.onset_speed)]
        summary[name] = {"points": int(result.onset_speed.size), "with_onset": int(finite.size),
                         "min_onset_m_s": float(finite.min()) if finite.size else None,
                         "max_onset_m_s": float(finite.max()) if finite.size else None}
        print(f"{name}: {finite.size} of {result.onset_speed.size} designs lose stability below "
              f"{speeds[-1]:g} m/s" + (f"; onset from {finite.min():.4g} to {finite.max():.4g} m/s" if finite.size else ""))
    return summary


if __name__ == "__main__":
    main()
