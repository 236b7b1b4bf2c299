"""Benchmark: identification time, IPOPT multiple shooting with exact CasADi derivatives against a
scipy ``least_squares`` single-shooting fit with finite-difference Jacobians, on the same problem, in
the same run (issue 15).

    python benchmarks/bench_identify.py [--segment 0] [--repeat 1]

The problem is ``spherectl/data/roboball/stand_study.toml`` (RoboBall's stand log, one free swing:
steer viscous and Coulomb friction, the bob's roll inertia, the sensor offset and the swing's initial
state). The baseline minimises the same residual (the same RK4 model, evaluated numerically through
the CasADi single-shooting Function, no derivatives) from the same starting point with
``scipy.optimize.least_squares(method="trf", jac="2-point")`` and the same bounds. It prints both
times, their ratio, the costs and the parameters (same optimum?), and the load average.
"""

from __future__ import annotations

import argparse
import os
import time
from importlib.resources import files

import numpy as np
from scipy.optimize import least_squares

from spherectl.identification.solve import identify
from spherectl.identification.study import build_problem, load_study


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--segment", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    study = load_study(files("spherectl.data") / "roboball" / "stand_study.toml")
    study.logs = [(study.logs[0][0], [args.segment])]
    problem = build_problem(study)
    fn = problem.single_shooting()
    residual = fn.factory("r_only", ["z"], ["r"])
    seg = problem.segments[0]
    z0 = np.concatenate([[f.initial for f in problem.free], np.zeros(len(problem.offsets)),
                         seg.x0_guess[problem.estimated_states]])
    lower = np.concatenate([[f.lower for f in problem.free], np.full(z0.size - len(problem.free), -np.inf)])
    upper = np.concatenate([[f.upper for f in problem.free], np.full(z0.size - len(problem.free), np.inf)])
    print(f"load average before: {os.getloadavg()}")
    t_ipopt, t_gn, t_scipy = [], [], []
    for _ in range(args.repeat):
        start = time.perf_counter()
        ours = identify(problem, method="ipopt")
        t_ipopt.append(time.perf_counter() - start)
        start = time.perf_counter()
        gn = identify(problem, method="gauss-newton")
        t_gn.append(time.perf_counter() - start)
        start = time.perf_counter()
        base = least_squares(lambda z: np.asarray(residual(z)).ravel(), z0, bounds=(lower, upper), method="trf",
                             jac="2-point", x_scale="jac", xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=2000)
        t_scipy.append(time.perf_counter() - start)
    names = [f.name for f in problem.free] + [f"offset.{s}" for s in problem.offsets]
    print(f"{'':<22s} {'MS IPOPT exact':>16s} {'SS GN exact J':>16s} {'SS scipy FD':>16s}")
    print(f"{'time [s] (best)':<22s} {min(t_ipopt):>16.2f} {min(t_gn):>16.2f} {min(t_scipy):>16.2f}")
    print(f"{'cost 0.5|r|^2':<22s} {ours.cost:>16.6f} {gn.cost:>16.6f} {base.cost:>16.6f}")
    print(f"{'iterations / nfev':<22s} {ours.iterations:>16d} {gn.iterations:>16d} {base.nfev:>16d}")
    ours_z = np.concatenate([ours.values, list(ours.offsets.values())])
    gn_z = np.concatenate([gn.values, list(gn.offsets.values())])
    for n, a, g, b in zip(names, ours_z, gn_z, base.x):
        print(f"{n:<22s} {a:>16.6g} {g:>16.6g} {b:>16.6g}")
    print(f"ratio scipy FD / IPOPT: {min(t_scipy) / min(t_ipopt):.2f}x; scipy FD / exact-J GN: "
          f"{min(t_scipy) / min(t_gn):.2f}x (best of {args.repeat}); load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
