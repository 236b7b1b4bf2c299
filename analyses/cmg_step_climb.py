"""Step climbing with and without the dual CMG pair (thesis 3.2.2, figures 3-6 and 3-7).

Usage::

    python analyses/cmg_step_climb.py --out results/climb [--quick]

On the ``prototype`` preset: the pendulum alone just below and just above the closed-form step,
then the CMG manoeuvre (gimbals swept from +15 to -15 degrees in 0.8 s, pendulum held forward)
out of a 10 cm hole and up a 13 cm step, each also without the pair. Writes ``cmg_step_climb.json``
(outcomes, climb times, required friction coefficients), a time-series plot and snapshots per CMG
climb, and ``climb_130mm.gif``. Headless (matplotlib's own figures, no pyplot; PillowWriter); public API only.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import spherectl as sc
from spherectl.figures import save_figure


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--quick", action="store_true", help="fewer samples and GIF frames (for the tests)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    params = sc.preset("prototype")
    cmg = sc.prototype_cmg()
    rate = 40.0 if args.quick else 200.0
    h_max = sc.mobility_limits(params).max_step

    data = {"closed_form_max_step": h_max, "pendulum_alone": {}, "cmg": {}}
    for factor in (0.98, 1.02):
        result = sc.simulate_step_climb(params, sc.StepClimbSetup(step_height=factor * h_max), samples_per_second=rate)
        data["pendulum_alone"][f"{factor:.2f}_max_step"] = result.summary()
        print(f"pendulum alone, {100 * factor * h_max:.3f} cm: {result.outcome}")
    for name, h in (("hole_100mm", 0.10), ("step_130mm", 0.13)):
        setup = sc.cmg_climb_setup(h, cmg)
        result = sc.simulate_step_climb(params, setup, samples_per_second=rate)
        without = sc.simulate_step_climb(params, setup.replace(cmg=None), samples_per_second=rate)
        data["cmg"][name] = {"with_cmg": result.summary(), "without_cmg": without.summary(),
                             "static_friction_bound": sc.static_friction_bound(h, params.shell_radius)}
        save_figure(result.plot(), args.out / f"{name}_timeseries.png", dpi=80, tight=False)
        save_figure(sc.plot_climb_snapshots(result, count=6), args.out / f"{name}_snapshots.png", dpi=80, tight=False)
        print(f"{name}: with CMGs {result.outcome} in {result.climb_time} s, needs mu >= "
              f"{result.required_friction:.2f}; without CMGs {without.outcome}")
        if name == "step_130mm":
            sc.animate_climb(result, args.out / "climb_130mm.gif", frames=10 if args.quick else 40)
    path = sc.write_json_atomic(data, args.out / "cmg_step_climb.json")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
