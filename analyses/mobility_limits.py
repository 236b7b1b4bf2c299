"""Mobility limits of thesis chapter 2.6 for a robot: limits, usable volume (fig. 2-16), figs. 2-17 and 2-18.

Usage::

    python analyses/mobility_limits.py --out results/mobility [--preset prototype] [--quick]

Writes ``mobility_limits.json`` (the limits of the robot, the figure 2-16 volume fractions beside
the thesis's, and the prototype figures of 3.2.2), ``fig_2_16_volume.png``, ``fig_2_17.png`` and
``fig_2_18.png``. Headless (matplotlib's own figures, no pyplot); public API only.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

import spherectl as sc
from spherectl.figures import new_figure, save_figure


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--preset", default="prototype", help="robot preset (default: prototype)")
    parser.add_argument("--quick", action="store_true", help="coarser curves (for the tests)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    params = sc.preset(args.preset)
    limits = sc.mobility_limits(params)
    n = 60 if args.quick else 400

    ratios = np.linspace(0.0, 0.95, n)
    fractions = np.array([sc.usable_volume_fraction(k, 1.0) for k in ratios])
    fig, (ax_curve, ax_caps) = new_figure(1, 2, figsize=(10, 4))
    ax_curve.plot(ratios, 100 * fractions)
    thesis = sc.THESIS_MOBILITY_FIGURES["volume_fraction"]
    for label, k in {"1/3": 1 / 3, "1/2": 1 / 2, "2/3": 2 / 3}.items():
        ax_curve.plot([k], [100 * sc.usable_volume_fraction(k, 1.0)], "o", color="C1")
        ax_curve.plot([k], [100 * thesis[label]], "x", color="k")
    ax_curve.set_xlabel("CM displacement x / R")
    ax_curve.set_ylabel("usable volume [%] (o computed, x thesis)")
    ax_curve.grid(True, alpha=0.3)
    phi = np.linspace(0, 2 * math.pi, 200)
    for i, k in enumerate((0.0, 1 / 3, 1 / 2, 2 / 3)):
        cx = 2.4 * i
        ax_caps.plot(cx + np.cos(phi), np.sin(phi), "k", lw=1)
        h = sc.cap_height_for_displacement(k, 1.0)
        zs = np.linspace(-1.0, -1.0 + h, 50)
        half = np.sqrt(np.clip(1 - zs**2, 0, None))
        ax_caps.fill_betweenx(zs, cx - half, cx + half, color="0.7")
        ax_caps.plot([cx], [-k], "C3o", ms=4)
        ax_caps.text(cx, 1.15, f"x = {k:.2f} R\n{100 * sc.usable_volume_fraction(k, 1.0):.0f} %", ha="center", fontsize=8)
    ax_caps.set_aspect("equal")
    ax_caps.axis("off")
    fig.suptitle("Usable volume for a CM displacement (thesis fig. 2-16; massless shell, uniform mass)")
    save_figure(fig, args.out / "fig_2_16_volume.png", dpi=90, tight=False)
    save_figure(sc.plot_limit_geometry(limits.com_displacement, limits.shell_radius), args.out / "fig_2_17.png",
                dpi=90, tight=False)
    save_figure(sc.plot_mobility_limits(limits), args.out / "fig_2_18.png", dpi=90, tight=False)

    data = {
        "preset": args.preset,
        "limits": limits.to_dict(),
        "volume_fraction": {label: {"computed": sc.usable_volume_fraction(k, 1.0), "thesis": thesis[label]}
                            for label, k in {"1/3": 1 / 3, "1/2": 1 / 2, "2/3": 2 / 3}.items()},
        "at_R/2": {"max_incline_deg": math.degrees(sc.max_incline(0.5, 1.0)),
                   "max_step_ratio": sc.max_step_from_rest(0.5, 1.0)},
        "prototype_R/3": {"max_incline_deg": math.degrees(sc.max_incline(0.23 / 3, 0.23)),
                          "max_step": sc.max_step_from_rest(0.23 / 3, 0.23)},
    }
    path = sc.write_json_atomic(data, args.out / "mobility_limits.json")
    print(f"{args.preset}: max incline {limits.max_incline_deg:.2f} deg, max step {100 * limits.max_step:.3f} cm, "
          f"usable volume {100 * limits.usable_volume_fraction:.1f} %; wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
